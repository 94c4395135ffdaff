"""Graded plate meshes, per-cell cuts of a body (initial and later), and what they buy."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import CutError
from vnode_dolfinx.study.convergence import make_case
from vnode_dolfinx.study.plates import (
    check_case,
    crack_cuts,
    cut_crack,
    plate_mesh,
    run_sif,
)


@pytest.mark.parametrize("mesh", ["structured", "unstructured"])
def test_graded_meshes_are_fine_at_the_tip(mesh):
    """Both methods get the same grading: cells of about h/refine at the tip, h far away."""
    n, refine = 10, 8
    for method in ("embedded", "conforming"):
        case = make_case("sent", 0.3, h=1.0 / n, mesh=mesh, method=method, refine=refine)
        x, cells = plate_mesh(case)
        size = np.linalg.norm(x[cells[:, 1]] - x[cells[:, 0]], axis=1)
        cen = x[cells].mean(axis=1)
        r = np.linalg.norm(cen - [0.3, 1.0], axis=1)
        assert size[r < 0.02].max() < 2.5 * case.tip_h, method
        assert size[r > 0.6].max() > 0.5 * case.h, method


def test_grading_makes_small_meshes_accurate():
    """SENT a/W = 0.3: graded (n = 10, refine 32) is within 2 % for both methods with
    fewer unknowns than a uniform n = 80 mesh that gives about the same error."""
    for method in ("embedded", "conforming"):
        res = run_sif(make_case("sent", 0.3, h=0.1, method=method, refine=32))
        assert abs(res.tips[0]["error_K_I"]) < 0.02, (method, res.tips)
        assert res.num_dofs < 5000
        assert res.tips[0]["tip_offset"] < 1e-12


@pytest.mark.parametrize("kw, message", [({"refine": 0.5}, "refine"), ({"growth": 1.0}, "growth")])
def test_bad_grading(kw, message):
    with pytest.raises(ValueError, match=message):
        check_case(make_case("sent", 0.3, **kw))


@pytest.mark.mpi(1, 2)
def test_initial_cuts_equal_a_later_cut(comm, assert_all):
    """CutBody(cuts=...) makes one simulation mesh, already cut, equal to an uncut body
    cut afterwards with cut_cells (what cut_crack does)."""
    case = make_case("centre", 0.4, h=1.0 / 20)
    x, cells = plate_mesh(case) if comm.rank == 0 else (None, None)
    sel, pts, nrm, tips = crack_cuts(*plate_mesh(case), case.plate)
    first = CutBody.from_arrays(comm, x, cells, cuts=(sel, pts, nrm))
    later = CutBody.from_arrays(comm, x, cells)
    tips_later = cut_crack(later, case.plate)
    assert_all(first.epoch == 0 and later.epoch == 1, "epochs")
    assert_all(first.summary() == later.summary(), f"{first.summary()} {later.summary()}")
    assert_all(first.summary()["cut_cells"] == len(sel), "cut cells")
    assert_all(np.allclose(tips, tips_later, atol=1e-14), "tips")
    vol = first.material_volume()
    assert_all(np.isclose(vol, 2.0, rtol=1e-12), f"volume {vol}")


@pytest.mark.mpi(1, 2)
@pytest.mark.parametrize(
    "args, message",
    [
        (([10**6], [[0.5, 1.0]], [[0.0, 1.0]]), "out of range"),
        (([0, 1], [[0.5, 1.0]], [[0.0, 1.0]]), "shape"),
        (([0], [[50.0, 50.0]], [[0.0, 1.0]]), "cell 0"),
        (([3], [[0.5, 1.0]], [[0.0, 0.0]]), "non-zero"),
    ],
)
def test_cut_cells_bad_input_raises_on_all_ranks(comm, assert_all, args, message):
    case = make_case("sent", 0.3, h=0.25)
    x, cells = plate_mesh(case) if comm.rank == 0 else (None, None)
    body = CutBody.from_arrays(comm, x, cells)
    before = body.state
    try:
        body.cut_cells(*args)
        got = None
    except CutError as e:
        got = str(e)
    assert_all(got is not None and message in got, f"got {got!r}")
    assert_all(body.state is before and body.epoch == 0, "state changed")


def test_cut_cells_of_the_whole_line_on_comm_self():
    """A rank that holds none of the listed cells takes part and changes nothing."""
    case = make_case("sent", 0.3, h=0.1)
    x, cells = plate_mesh(case)
    body = CutBody.from_arrays(MPI.COMM_SELF, x, cells)
    tr = body.cut_cells(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)))
    assert not tr.changed and tr.new_mesh is body.mesh
    sel, pts, nrm, _ = crack_cuts(x, cells, case.plate)
    tr = body.cut_cells(sel, pts, nrm)
    assert tr.changed and body.summary()["cut_cells"] == len(sel)


def test_cli_sif_refine(capsys, comm):
    import json

    from vnode_dolfinx.study import cli

    assert (
        cli.main(["sif", "--edge-crack", "0.3", "--h", "0.1", "--refine", "8", "--indent", "0"])
        == 0
    )
    out = capsys.readouterr().out
    if comm.rank == 0:
        d = json.loads(out)
        assert d["case"]["refine"] == 8 and d["case"]["growth"] == 1.2
        assert abs(d["tips"][0]["error_K_I"]) < 0.04
    assert cli.main(["sif", "--edge-crack", "0.3", "--refine", "0.5"]) == 2
