"""The Kalthoff-Winkler study: wave speeds, the angle and speed measurements, a coarse
run and the ``vnode-study fracture`` command's bad usage."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.study import cli
from vnode_dolfinx.study.kalthoff import (
    crack_angle,
    crack_speeds,
    quick_setup,
    rayleigh_speed,
    run_kalthoff,
    wave_speeds,
)


# ------------------------------------------------------------------ wave speeds
def test_rayleigh_speed_of_a_poisson_solid():
    """nu = 1/4 (lambda = mu): c_R / c_s = sqrt(2 - 2 / sqrt(3)) exactly (Rayleigh)."""
    c_d, c_s, c_r = wave_speeds(1.0e9, 0.25, 1000.0)
    assert c_d / c_s == pytest.approx(np.sqrt(3.0), rel=1e-12)
    assert c_r / c_s == pytest.approx(np.sqrt(2.0 - 2.0 / np.sqrt(3.0)), rel=1e-10)


# c_R / c_s as tabulated to three digits in the textbooks (e.g. Graff, Wave Motion in
# Elastic Solids, 1975, section 6.1; Achenbach, Wave Propagation in Elastic Solids)
TABULATED = {0.0: 0.874, 0.1: 0.893, 0.2: 0.911, 0.3: 0.927, 0.4: 0.942}


@pytest.mark.parametrize("nu", sorted(TABULATED))
def test_rayleigh_speed_against_tabulated_ratios(nu):
    E, rho = 190.0e9, 8000.0
    c_s = np.sqrt(E / (2 * (1 + nu)) / rho)
    assert rayleigh_speed(E, nu, rho) / c_s == pytest.approx(TABULATED[nu], abs=6e-4)


def test_rayleigh_speed_of_maraging_steel():
    assert rayleigh_speed(190.0e9, 0.3, 8000.0) == pytest.approx(2803.0, abs=1.0)
    # plane stress has a slower dilatational wave, hence a (slightly) slower c_R
    assert rayleigh_speed(190.0e9, 0.3, 8000.0, plane_stress=True) < 2803.0


@pytest.mark.parametrize("bad", [(0.0, 0.3, 1.0), (1.0, 0.5, 1.0), (1.0, 0.3, -1.0)])
def test_wave_speeds_reject_bad_material(bad):
    with pytest.raises(ValueError, match="wave_speeds"):
        wave_speeds(*bad)


# ------------------------------------------------------------------ the angle
@pytest.mark.parametrize("degrees", [20.0, 63.0, 70.0, 135.0])
def test_crack_angle_of_a_straight_noisy_path(degrees):
    rng = np.random.default_rng(3)
    tip = np.array([0.05, 0.025])
    d = np.array([np.cos(np.radians(degrees)), np.sin(np.radians(degrees))])
    s = np.sort(rng.uniform(1e-4, 0.02, 40))
    normal = np.array([-d[1], d[0]])
    path = tip + s[:, None] * d + rng.normal(0, 1e-5, 40)[:, None] * normal
    assert crack_angle(path, tip) == pytest.approx(degrees, abs=0.2)


def test_crack_angle_uses_the_initial_part_within_the_radius():
    """A path at 70 degrees for 10 mm that then turns to 20 degrees: the radius picks
    the initial direction; without a radius the fit sees the turn."""
    tip = np.zeros(2)
    a, b = np.radians(70.0), np.radians(20.0)
    first = np.linspace(1e-3, 0.01, 10)[:, None] * [np.cos(a), np.sin(a)]
    turn = first[-1] + np.linspace(1e-3, 0.03, 30)[:, None] * [np.cos(b), np.sin(b)]
    path = np.concatenate([first, turn])
    assert crack_angle(path, tip, radius=0.0101) == pytest.approx(70.0, abs=1e-9)
    assert crack_angle(path, tip) < 50.0
    # the axis: the same path against the notch axis pointing the other way
    assert crack_angle(path, tip, axis=(-1.0, 0.0), radius=0.0101) == pytest.approx(110.0)


def test_crack_angle_without_points_and_bad_axis():
    assert np.isnan(crack_angle(np.zeros((0, 2)), (0.0, 0.0)))
    assert np.isnan(crack_angle([[1.0, 1.0]], (0.0, 0.0), radius=0.5))
    with pytest.raises(ValueError, match="axis"):
        crack_angle([[1.0, 1.0]], (0.0, 0.0), axis=(0.0, 0.0))


# ------------------------------------------------------------------ the speed
def test_crack_speeds():
    t = np.linspace(0.0, 10e-6, 51)
    mean, peak = crack_speeds(t, 1500.0 * t, 1e-6)
    assert mean == pytest.approx(1500.0) and peak == pytest.approx(1500.0)
    # a burst at 4000 m/s for 2 us in the middle: the peak sees it, the mean less so
    mid = 0.5 * (t[1:] + t[:-1])
    v = np.where((mid > 4e-6) & (mid < 6e-6), 4000.0, 1000.0)
    L = np.concatenate([[0.0], np.cumsum(v * np.diff(t))])
    mean, peak = crack_speeds(t, L, 2e-6)
    assert mean == pytest.approx(1600.0, rel=1e-9)
    assert peak == pytest.approx(4000.0, rel=1e-9)
    assert all(np.isnan(crack_speeds([1.0], [0.0], 1.0)))
    assert np.isnan(crack_speeds([0.0, 1.0], [0.0, 1.0], 2.0)[1])


# ------------------------------------------------------------------ a coarse run
SHORT = quick_setup(t_end=31.0e-6)  # the crack starts near 28 us on this mesh


@pytest.fixture(scope="module")
def coarse():
    return run_kalthoff(MPI.COMM_WORLD, SHORT)


def test_coarse_run_grows_a_crack_from_the_notch_tip(coarse, assert_all):
    r = coarse
    s = r.setup
    assert_all(abs(r.tip[1] - s.notch_offset) < 1e-12, f"tip {r.tip}")
    assert_all(abs(r.tip[0] - s.notch_length) < s.tip_size, f"tip {r.tip}")
    assert_all(len(r.path) > 0 and r.initiation_time < s.t_end, "no crack grew")
    # the crack starts at the tip and runs away from the impacted strip (y > 25 mm)
    dist = np.linalg.norm(r.path - r.tip, axis=1)
    assert_all(dist.min() < 1.5 * s.tip_size, f"first node {dist.min()} from the tip")
    assert_all((r.path[:, 1] > s.notch_offset - 1e-9).all(), "crack into the impacted strip")
    assert_all(0.0 < r.angle < 90.0, f"angle {r.angle}")
    assert_all(r.rayleigh == pytest.approx(2803.0, abs=1.0), "Rayleigh speed")
    assert_all(r.history.shape[1] == 2 and (np.diff(r.history[:, 1]) > 0).all(), "history")
    assert_all(len(r.path_time) == len(r.path), "path times")


@pytest.mark.mpi
def test_coarse_run_is_rank_independent(coarse, assert_all):
    """The crack on COMM_WORLD equals the one each rank computes alone."""
    world = MPI.COMM_WORLD
    if world.size == 1:
        pytest.skip("needs several ranks")
    alone = run_kalthoff(MPI.COMM_SELF, SHORT)
    same = (
        alone.path.shape == coarse.path.shape
        and np.allclose(alone.path, coarse.path, rtol=0, atol=1e-12)
        and alone.steps == coarse.steps
        and alone.cut_cells == coarse.cut_cells
    )
    assert_all(same, f"{len(alone.path)} vs {len(coarse.path)} crack nodes")


# ------------------------------------------------------------------ the command
def _file_under(tmp):
    f = tmp / "a_file"
    f.write_text("x")
    return str(f / "sub")


BAD_USAGE = {
    "not-a-number": lambda tmp: ["fracture", "--sizes", "4,abc", "--out", str(tmp)],
    "negative-size": lambda tmp: ["fracture", "--sizes", "4,-1", "--out", str(tmp)],
    "no-size": lambda tmp: ["fracture", "--sizes", "", "--out", str(tmp)],
    "zero-time": lambda tmp: ["fracture", "--t-end", "0", "--out", str(tmp)],
    "zero-threshold": lambda tmp: ["fracture", "--threshold", "-5", "--out", str(tmp)],
    "out-under-file": lambda tmp: ["fracture", "--out", _file_under(tmp)],
    "unknown-case": lambda tmp: ["fracture", "--cases", "kalthoff,bogus", "--out", str(tmp)],
    "zero-drop-steps": lambda tmp: ["fracture", "--drop-steps", "0", "--out", str(tmp)],
    "bad-drop-threshold": lambda tmp: ["fracture", "--drop-thresholds", "1e4,x", "--out", str(tmp)],
}


@pytest.mark.parametrize("name", sorted(BAD_USAGE))
def test_fracture_bad_usage_is_error_and_status_2(name, tmp_path_factory, capsys, comm):
    tmp = tmp_path_factory.mktemp("fracture")
    code = cli.main(BAD_USAGE[name](tmp))
    err = capsys.readouterr().err
    assert code == 2
    if comm.rank == 0:
        assert err.startswith("error: ") and len(err.splitlines()) == 1, err
    assert not (tmp / "fracture.csv").exists()  # no work started


def test_fracture_command_writes_its_report(mpi_tmp_path, capsys, comm):
    """The smallest run of both cases: one coarse Kalthoff-Winkler mesh for 5 us (before
    any crack: the report copes with none), one drop step. Status 1 (no angle, so the
    angle check fails); the files are there."""
    argv = ["fracture", "--quick", "--sizes", "16", "--t-end", "5", "--drop-steps", "1"]
    code = cli.main([*argv, "--out", str(mpi_tmp_path)])
    out = capsys.readouterr().out
    assert code == 1
    if comm.rank == 0:
        md = (mpi_tmp_path / "fracture.md").read_text()
        assert "Kalthoff-Winkler" in md and "block dropped" in md
        assert (mpi_tmp_path / "fracture.csv").read_text().startswith("h_mm,")
        assert (mpi_tmp_path / "fracture_drop.csv").exists()
        assert (mpi_tmp_path / "kalthoff_h16mm.png").exists()
        assert "written to" in out
