"""Dynamics accuracy study (vnode_dolfinx.study.dynamics_accuracy, ``vnode-study
dynamics``): the smallest case of each, the reference formulas, rank independence and
the command's error handling. The full study runs from the command, not here."""

from __future__ import annotations

from dataclasses import replace

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.study import cli
from vnode_dolfinx.study.convergence import richardson
from vnode_dolfinx.study.dynamics_accuracy import (
    CantileverCase,
    PulseCase,
    check_cantilever,
    check_pulse,
    cracked_beam_frequencies,
    run_modal,
    run_pulse,
)
from vnode_dolfinx.study.dynamics_study import modal_acceptance, pulse_acceptance

# the smallest cases: 3 cells across the beam depth; a short bar of 20 cells
MODAL = CantileverCase(n=3)
PULSE = PulseCase(length=0.5, cut_at=0.3537, sensor_at=0.15, duration=0.1, n=20)


# ------------------------------------------------------------------ references
def test_uncracked_beam_roots():
    """Zero crack compliance: the classic cantilever roots beta L = 1.8751, 4.6941,
    7.8548 (Euler-Bernoulli)."""
    case = CantileverCase()
    f = cracked_beam_frequencies(case)
    EI, rhoA, L = case.E * case.depth**3 / 12, case.density * case.depth, case.length
    beta_L = np.sqrt(2 * np.pi * np.asarray(f["uncracked"]) / np.sqrt(EI / rhoA)) * L
    assert np.allclose(beta_L, [1.875104, 4.694091, 7.854757], rtol=1e-5)
    # a crack lowers every frequency, the first (largest moment at the crack) most
    drop = 1 - np.asarray(f["cracked"]) / np.asarray(f["uncracked"])
    assert (drop > 0).all() and drop[0] > 0.05


@pytest.mark.parametrize("p", [1.0, 2.0])
def test_richardson_recovers_limit_and_order(p):
    hs = np.array([0.1, 0.05, 0.025])
    f = np.stack([3.0 + 0.7 * hs**p, -1.0 - 2.0 * hs**p], axis=1)
    r = richardson(hs, f)
    assert np.allclose(r["value"], [3.0, -1.0], rtol=1e-12)
    assert np.allclose(r["order"], p, rtol=1e-9)


def test_richardson_needs_three_sizes():
    with pytest.raises(ValueError, match="3 mesh sizes"):
        richardson([0.1, 0.05], [[1.0], [1.1]])


# ------------------------------------------------------------------ smallest cases
@pytest.fixture(scope="module")
def modal_runs():
    return {
        (m, rule): run_modal(replace(MODAL, method=m, mass_rule=rule), MPI.COMM_SELF)
        for m, rule in (("conforming", "fraction"), ("embedded", "fraction"), ("embedded", "paper"))
    }


def test_modal_smallest(modal_runs):
    """Embedded (fraction rule) and conforming agree to a few per cent already on 3
    cells across the depth; the paper rule (full replicas) stiffens the cracked
    section, so its first frequency is the highest."""
    conf = np.asarray(modal_runs["conforming", "fraction"].frequencies)
    frac = np.asarray(modal_runs["embedded", "fraction"].frequencies)
    paper = np.asarray(modal_runs["embedded", "paper"].frequencies)
    assert conf.shape == (3,) and (np.diff(conf) > 0).all()
    assert np.allclose(frac, conf, rtol=0.03)
    assert paper[0] > frac[0] > conf[0]
    assert modal_runs["embedded", "fraction"].cut_cells > 0
    assert modal_runs["conforming", "fraction"].cut_cells == 0
    # P1 triangles are too stiff in bending: above the converged value (the beam
    # formula is within a few per cent of it for mode 1)
    beam = cracked_beam_frequencies(MODAL)["cracked"]
    assert conf[0] > beam[0]


@pytest.fixture(scope="module")
def pulse_runs():
    return {
        (m, rule): run_pulse(replace(PULSE, method=m, mass_rule=rule), MPI.COMM_SELF)
        for m, rule in (("conforming", "fraction"), ("embedded", "fraction"), ("embedded", "paper"))
    }


def test_pulse_smallest(pulse_runs):
    """The reflected pulse is tensile and arrives near the analytic time; the paper
    rule's full replicas move the free face beyond the cut, so its reflection comes
    later than the fraction rule's."""
    for r in pulse_runs.values():
        assert r.amplitude > 0.3 and 0.5 < r.incident < 1.5
        assert r.dt <= 0.5 * r.dt_critical * (1 + 1e-12)
        # the analytic time is taken where the sensor column's mean stress lives
        assert abs(r.sensor_position - PULSE.sensor_at) <= 0.5 * PULSE.h + 1e-12
        assert r.arrival_reference == pytest.approx(PULSE.arrival_at(r.sensor_position))
    conf, frac, paper = (
        pulse_runs["conforming", "fraction"],
        pulse_runs["embedded", "fraction"],
        pulse_runs["embedded", "paper"],
    )
    assert abs(conf.arrival_error) < 6.0  # 4 cells per pulse: a rough pulse
    assert paper.arrival > frac.arrival + 2 * frac.dt


def test_acceptance_summaries():
    rows = [
        {
            "curve": "conforming",
            "method": "conforming",
            "mesh": "structured",
            "n": 5,
            "error": 0.02,
        },
        {
            "curve": "conforming",
            "method": "conforming",
            "mesh": "structured",
            "n": 10,
            "error": 0.005,
        },
        {"curve": "e", "method": "embedded", "mesh": "structured", "n": 10, "error": 0.012},
    ]
    acc = modal_acceptance(rows)
    assert acc["n"] == 10 and acc["embedded"] == {"e": (0.012, False)}
    prow = [
        {
            "curve": "x",
            "order": 2,
            "n": 50,
            "arrival_error_steps": 2.0,
            "amplitude_error_signed": 0.01,
        },
        {
            "curve": "x",
            "order": 2,
            "n": 100,
            "arrival_error_steps": 0.5,
            "amplitude_error_signed": -0.015,
        },
        {
            "curve": "be",
            "order": 1,
            "n": 100,
            "arrival_error_steps": 0.5,
            "amplitude_error_signed": -0.4,
        },
    ]
    pa = pulse_acceptance(prow)
    assert list(pa) == ["x"] and pa["x"]["n"] == 100 and pa["x"]["ok_at_finest"]


# ------------------------------------------------------------------ bad input
BAD_CASES = [
    (replace(MODAL, crack_depth=0.3), "crack depth"),
    (replace(MODAL, crack_at=-1.0), "crack position"),
    (replace(MODAL, mass_rule="heavy"), "mass rule"),
    (replace(MODAL, modes=0), "modes"),
    (replace(PULSE, cut_at=0.35, n=20), "grid line"),
    (replace(PULSE, sensor_at=0.05), "within the pulse length"),
    (replace(PULSE, integrator="rk4"), "integrator"),
    (replace(PULSE, cfl=0.0), "cfl"),
]


def test_bad_cases_raise():
    # one test for all (each test pays the conftest's gc and barrier)
    for case, match in BAD_CASES:
        check = check_cantilever if isinstance(case, CantileverCase) else check_pulse
        with pytest.raises(ValueError, match=match):
            check(case)


def _under_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    return str(f / "sub")


BAD = {
    "two-reference-sizes": lambda tmp: ["--reference-n", "5", "10"],
    "pulse-n-too-small": lambda tmp: ["--cases", "pulse", "--pulse-n", "1"],
    "crack-too-deep": lambda tmp: ["--cases", "modal", "--crack-depth", "0.5"],
    "cut-on-grid-line": lambda tmp: ["--cases", "pulse", "--cut-at", "0.7", "--pulse-n", "50"],
    "repeat-zero": lambda tmp: ["--repeat", "0"],
    "out-under-file": lambda tmp: ["--out", _under_file(tmp)],
    "unknown-integrator": lambda tmp: ["--integrators", "rk4"],
}


def test_cli_bad_usage(tmp_path, capsys):
    """``error: ...`` and status 2 before any work, for every bad option."""
    for name in sorted(BAD):
        argv = ["dynamics", *BAD[name](tmp_path)]
        if "--out" not in argv:
            argv += ["--out", str(tmp_path / "out")]
        try:
            code = cli.main(argv)
        except SystemExit as e:  # argparse's own errors
            code = e.code
        err = capsys.readouterr().err
        assert code == 2, name
        assert MPI.COMM_WORLD.rank != 0 or "error" in err, name  # printed by rank 0
        assert not (tmp_path / "out" / "dynamics.md").exists(), name


def test_cli_writes_the_report(tmp_path):
    """The command end to end at the smallest sizes: CSV, markdown with the reach-time
    tables and the acceptance lines, PNG."""
    argv = ["dynamics", "--out", str(tmp_path), "--name", "tiny", "--methods", "conforming"]
    argv += ["--mass-rules", "fraction", "--modal-n", "3", "4", "--reference-n", "3", "4", "6"]
    argv += ["--modes", "1", "--pulse-n", "20", "--integrators", "paper-newmark"]
    assert cli.main(argv) == 0
    if MPI.COMM_WORLD.rank == 0:
        text = (tmp_path / "tiny.md").read_text()
        assert "first reaches the error" in text and "first reaches the amplitude" in text
        assert "Acceptance" in text and "paper-newmark, conforming" in text
        assert (tmp_path / "tiny.png").stat().st_size > 0


# ------------------------------------------------------------------ ranks
@pytest.mark.mpi
def test_rank_independent_errors(assert_all):
    """Serial (COMM_SELF) and distributed (COMM_WORLD) runs of every case give the
    same frequencies and pulse errors to 1e-10."""
    world, local = MPI.COMM_WORLD, MPI.COMM_SELF
    if world.size == 1:
        pytest.skip("needs more than one rank")
    for method in ("embedded", "conforming"):
        c = replace(MODAL, method=method)
        fw = np.asarray(run_modal(c, world).frequencies)
        fs = np.asarray(run_modal(c, local).frequencies)
        rel = float(np.max(np.abs(fw / fs - 1)))
        assert_all(rel < 1e-10, f"modal {method}: serial and parallel differ by {rel:.2e}")
    # the explicit scheme on the smallest bar; an implicit one on a coarser, wider bar
    # (fewer steps: every Newton step has a dozen collective reductions)
    for c in (PULSE, replace(PULSE, n=10, height=0.1, integrator="newmark")):
        integ = c.integrator
        pw, ps = run_pulse(c, world), run_pulse(c, local)
        d = max(
            abs(pw.arrival_error - ps.arrival_error), abs(pw.amplitude_error - ps.amplitude_error)
        )
        assert_all(d < 1e-10, f"pulse {integ}: serial and parallel errors differ by {d:.2e}")
