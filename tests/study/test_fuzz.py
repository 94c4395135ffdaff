"""The fuzz campaign of the cut core (vnode_dolfinx.study.fuzz, ``vnode-study fuzz``)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from vnode_dolfinx.core import CutState, build_topology, cut_plane, material_surface
from vnode_dolfinx.study import cli, cmd_fuzz, fuzz

#: Sequences per kind of the slow tier's fixed-seed campaign: the first of the
#: 10,000-sequence campaign of docs/reliability.md (about 80 s of one core in all).
SLOW_SEQUENCES = 1000


def test_cli_kinds_are_the_campaign_kinds():
    assert cmd_fuzz.KINDS == fuzz.KINDS


def test_sequences_are_reproducible_and_independent_of_n():
    a = fuzz.sequence_ops("tet", 5, 17)
    b = fuzz.sequence_ops("tet", 5, 17)
    assert a[0] == b[0] and len(a[1]) == len(b[1])
    for x, y in zip(a[1], b[1]):
        assert x[0] == y[0]
        for p, q in zip(x[1:], y[1:]):
            np.testing.assert_array_equal(np.asarray(p), np.asarray(q))
    r2, r4 = (
        fuzz.run_campaign(2, seed=2, kinds=["tri"]),
        fuzz.run_campaign(4, seed=2, kinds=["tri"]),
    )
    assert r2.sequences == {"tri": 2} and r4.sequences == {"tri": 4}
    assert r4.steps["tri"] > r2.steps["tri"]


@pytest.fixture(scope="module")
def two_steps():
    parent = fuzz.fuzz_mesh("tet")
    s0 = CutState.empty(parent)
    t0 = build_topology(s0)
    t1 = build_topology(cut_plane(s0, [0.5, 0.47, 0.5], [0.2, 1.0, 0.1]), previous=t0)
    return t0, t1


def test_a_valid_step_passes_every_check(two_steps):
    t0, t1 = two_steps
    assert fuzz.step_failures(t1, t0) == {}
    assert fuzz.surface_pinches(material_surface(t1)) == 0


def _swap_two(a):
    b = np.array(a)
    b[[0, -1]] = b[[-1, 0]]
    return b


@pytest.mark.parametrize(
    "change, check",
    [
        (lambda t: {"cell_old": _swap_two(t.cell_old)}, "maps"),
        (lambda t: {"node_old": _swap_two(t.node_old)}, "maps"),
        (lambda t: {"volume_fraction": t.volume_fraction * (1 + 1e-9)}, "volume"),
        (lambda t: {"volume_fraction": np.where(t.volume_fraction < 1, 1.5, 1.0)}, "fractions"),
        (lambda t: {"node_is_real": np.zeros_like(t.node_is_real)}, "real_nodes"),
    ],
)
def test_each_checker_finds_its_defect(two_steps, change, check):
    """A tampered topology fails the check meant for it (the checkers can fail)."""
    t0, t1 = two_steps
    bad = dataclasses.replace(t1, **change(t1))
    assert check in fuzz.step_failures(bad, t0, surface=material_surface(t1))


def test_an_open_surface_fails_closedness(two_steps):
    t0, t1 = two_steps
    s = material_surface(t1)
    open_surface = dataclasses.replace(s, faces=s.faces[1:], face_replica=s.face_replica[1:])
    assert "surface_closed" in fuzz.step_failures(t1, t0, surface=open_surface)


@pytest.mark.parametrize("kind", fuzz.KINDS)
def test_a_short_campaign_has_no_failure(kind):
    report = fuzz.run_campaign(6, seed=11, kinds=[kind])
    assert report.num_failed == 0, report.examples
    assert report.sequences[kind] == 6 and report.steps[kind] > 6


def test_command_writes_table_csv_and_json(tmp_path, capsys, comm):
    out = tmp_path / f"fuzz{comm.rank}"
    assert (
        cli.main(["fuzz", "--n", "3", "--rank-every", "0", "--malformed", "40", "--out", str(out)])
        == 0
    )
    if comm.rank == 0:
        text = capsys.readouterr().out
        assert "surface_volume" in text and "0 failed" in text
        data = json.loads((out / "fuzz.json").read_text())
        assert data["failed_sequences"] == 0 and len(data["rows"]) == 3
        assert data["malformed"]["calls"] == 120 == data["malformed"]["refused"]
        assert (out / "fuzz.csv").read_text().startswith("kind,sequences,cuts")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--kind", "cube"], "--kind: unknown kind(s) cube"),
        (["--n", "0"], "--n must be a positive number"),
        (["--rank-every", "-1"], "--rank-every must be >= 0"),
        (["--malformed", "-1"], "--malformed must be >= 0"),
    ],
)
def test_bad_usage_exits_2(tmp_path, capsys, comm, argv, message):
    assert cli.main(["fuzz", "--out", str(tmp_path / f"o{comm.rank}"), *argv]) == 2
    if comm.rank == 0:
        assert message in capsys.readouterr().err


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("kind, index", [("tet", 10), ("shell", 1)])
def test_a_sequence_through_a_cutbody_matches_the_serial_core(comm, assert_all, kind, index):
    variant, ops = fuzz.sequence_ops(kind, 0, index)
    fails = fuzz.rank_failures(comm, kind, variant, ops)
    assert_all(fails == {}, str(fails))


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("kind", fuzz.KINDS)
def test_fixed_seed_campaign_has_no_failure(kind):
    """The CI subset of the campaign of docs/reliability.md (seed 0, the first
    sequences of each kind); pinches are counted, not failed (issue 15)."""
    report = fuzz.run_campaign(SLOW_SEQUENCES, seed=0, kinds=[kind])
    assert report.num_failed == 0, report.examples
