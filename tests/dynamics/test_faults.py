"""Faults during a run (docs/reliability.md): NaN in the state, a failed Newton solve and
a cell inverted beyond the policy's limit each stop the scene with a SimulationFault
naming the step, time and cell (global id) on every rank, the last periodic checkpoint
kept; with retries, the step is taken again from exactly its start with a smaller step."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core.meshgen import rectangle_triangles
from vnode_dolfinx.dynamics import (
    BackwardEuler,
    BodyForce,
    FaultPolicy,
    Gravity,
    Grip,
    PaperNewmark,
    PeriodicCheckpoints,
    Scene,
    SimulationFault,
    read_checkpoint,
)
from vnode_dolfinx.physics import NeoHookean

X, CELLS = rectangle_triangles((4, 2), (2.0, 1.0))
CORNER = int(np.flatnonzero((X[:, 0] == 2.0) & (X[:, 1] == 1.0))[0])
CORNER_CELLS = np.flatnonzero((CELLS == CORNER).any(axis=1))
# the body force is integrated, so a NaN at the corner reaches its cells' nodes: the
# fault names the smallest cell touching one of them
NEAR = int(np.flatnonzero(np.isin(CELLS, CELLS[CORNER_CELLS]).any(axis=1)).min())
DT = 1e-3


def scene_with(integrator, comm=MPI.COMM_WORLD, force=None, g=-9.81, **options):
    """A clamped 2 x 1 plate of 16 triangles under gravity (and ``force``)."""
    body = CutBody.from_arrays(
        comm, X if comm.rank == 0 else None, CELLS if comm.rank == 0 else None
    )
    loads = [Gravity((0.0, g))] + ([BodyForce(force)] if force is not None else [])
    return Scene(
        body,
        NeoHookean(E=1e5, nu=0.3, density=100.0),
        integrator,
        dt=DT,
        loads=loads,
        grips=[Grip(lambda x: x[:, 0] < 1e-9, 0.0)],
        pc="lu",
        **options,
    )


def nan_force(lo: float, hi: float = np.inf):
    """A zero force, NaN at the top right corner for ``lo < t < hi``."""

    def f(t, x):
        out = np.zeros_like(x)
        if lo < t < hi:
            out[(np.abs(x[:, 0] - 2.0) < 1e-12) & (np.abs(x[:, 1] - 1.0) < 1e-12)] = np.nan
        return out

    return f


def _fault(scene, steps):
    try:
        scene.run(steps=steps)
    except SimulationFault as e:
        return e
    return None


@pytest.mark.mpi(2, 3)
def test_nan_stops_naming_step_time_and_cell_and_keeps_the_last_checkpoint(
    mpi_tmp_path, assert_all
):
    every = PeriodicCheckpoints(mpi_tmp_path, steps=1, keep=2)
    scene = scene_with(PaperNewmark(), force=nan_force(2.5 * DT), checkpoints=every)
    e = _fault(scene, 5)
    assert_all(e is not None, "no fault")
    msg = str(e)
    assert_all(e.kind == "nan" and e.step == 3 and e.t == pytest.approx(2 * DT), msg)
    assert_all(e.cell == NEAR, f"cell {e.cell}, expected {NEAR}")
    assert_all("step 3 at t = 0.002 s (dt = 0.001 s) failed: NaN or inf" in msg, msg)
    assert_all(f"cell {NEAR} (global parent cell id)" in msg, msg)
    last = mpi_tmp_path / "checkpoint_000000002.npz"
    assert_all(e.checkpoint == str(last) and f"last checkpoint: {last}" in msg, msg)
    meta, _ = read_checkpoint(last, MPI.COMM_WORLD)
    assert_all(meta["step"] == 2, str(meta))


def test_failed_newton_solve_stops_naming_the_step(assert_all):
    newton = BackwardEuler(max_iterations=1, max_halvings=0, rtol=1e-14, stol=0.0)
    scene = scene_with(newton, g=-2e3)
    e = _fault(scene, 3)
    assert_all(e is not None, "no fault")
    msg = str(e)
    assert_all(e.kind == "solver" and e.step == 1 and "Newton did not converge" in msg, msg)
    assert_all(0 <= e.cell < len(CELLS) and "smallest det F" in msg, msg)
    # the same with retries: smaller steps converge in one iteration... or fail again
    retry = scene_with(
        BackwardEuler(max_iterations=1, max_halvings=0, rtol=1e-14, stol=0.0),
        g=-2e3,
        faults=FaultPolicy(retries=2),
    )
    e2 = _fault(retry, 1)
    assert_all(e2 is not None and e2.dt == pytest.approx(DT / 4), f"{e2}")


def test_inversion_beyond_the_limit_stops_naming_the_cell(assert_all):
    scene = scene_with(PaperNewmark(), g=-200.0, faults=FaultPolicy(min_jacobian=0.999))
    e = _fault(scene, 50)
    assert_all(e is not None and e.kind == "inversion", f"{e}")
    sys_ = scene.system
    J = np.linalg.det(sys_.deformation_gradient())[: sys_.kin.num_owned_cells]
    pg = scene.body.cell_parent_gid[: len(J)]
    mine = (float(J.min()), int(pg[np.argmin(J)])) if len(J) else (np.inf, -1)
    want = min(MPI.COMM_WORLD.allgather(mine))
    assert_all(want[0] < 0.999 and e.cell == want[1], f"{e}; smallest J {want}")
    assert_all(f"det F = {want[0]:.6g} below min_jacobian = 0.999" in str(e), str(e))


def test_a_retried_step_is_the_smaller_step_taken_directly(assert_all):
    bad = scene_with(
        PaperNewmark(), force=nan_force(2.6 * DT, 3.5 * DT), faults=FaultPolicy(retries=1)
    )
    infos = [bad.step() for _ in range(3)]
    good = scene_with(PaperNewmark(), force=nan_force(np.inf))
    for dt in (DT, DT, DT / 2):
        good.step(dt)
    a, b = bad.system, good.system
    same = np.array_equal(a.arr(a.u), b.arr(b.u)) and np.array_equal(a.arr(a.v), b.arr(b.v))
    assert_all(infos[2].extra["retries"] == 1 and infos[2].dt == DT / 2, f"{infos[2]}")
    assert_all(same and a.t == b.t and a.step_count == 3, "the retried step differs")


def test_bad_policies_are_refused():
    with pytest.raises(ValueError, match="retries must be an integer >= 0"):
        FaultPolicy(retries=-1)
    with pytest.raises(ValueError, match=r"factor must lie in \(0, 1\)"):
        FaultPolicy(factor=1.0)
