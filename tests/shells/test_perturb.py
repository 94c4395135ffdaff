"""The in-plane perturbation after shell fracture (perturb_cracks, paper section 6.2)."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest
from scipy.spatial import cKDTree

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import gather_surface
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.core import meshgen
from vnode_dolfinx.dynamics import Mechanics, PaperNewmark, ScheduledCut
from vnode_dolfinx.physics import NeoHookean
from vnode_dolfinx.shells import (
    CrackPerturbation,
    ShellMechanics,
    ShellModel,
    perturb_cracks,
    shell_scene,
)

MAT = NeoHookean(E=1e6, nu=0.3, density=500.0)
SHELL = ShellModel(0.01)
SHEET_CUT = ((0.43, 0.0, 0.0), (1.0, 0.3, 0.0))
SPHERE_CUT = ((0.0, 0.0, 0.113), (0.2, 0.1, 1.0))


def longest_edge(x, cells):
    e = x[cells] - x[np.roll(cells, 1, axis=1)]
    return float(np.linalg.norm(e, axis=2).max())


def sheet(comm):
    x, c = meshgen.sheet_triangles((6, 4), lengths=(1.0, 0.5))
    body = CutBody.from_arrays(comm, x, c)
    body.cut_plane(*SHEET_CUT)
    return ShellMechanics(body, MAT, SHELL)


def sphere(comm):
    x, c = meshgen.sphere_triangles(3, 1.0)
    body = CutBody.from_arrays(comm, x, c)
    body.cut_plane(*SPHERE_CUT)
    return ShellMechanics(body, MAT, SHELL)


def all_rows(sys, a):
    """Rows of owned blocks of every rank, sorted by block key (same on every rank)."""
    n = sys.n_owned
    parts = sys.comm.allgather((sys.block_keys()[:n], np.asarray(a)[:n]))
    keys = np.concatenate([p[0] for p in parts])
    rows = np.concatenate([p[1] for p in parts])
    return keys[np.argsort(keys)], rows[np.argsort(keys)]


def intersections(sys, comm):
    frame = gather_surface(sys.body, sys.u)
    n = len(surface_self_intersections(frame.faces, frame.x)) if comm.rank == 0 else 0
    return comm.bcast(n), frame


def closest_distinct_vertices(frame):
    d, _ = cKDTree(frame.x).query(frame.x, k=2)
    return float(d[:, 1].min())


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("make", [sheet, sphere])
def test_rims_coincide_before_and_separate_after(make, comm, assert_all):
    sys = make(comm)
    before, frame0 = intersections(sys, comm)
    gap0 = closest_distinct_vertices(frame0) if comm.rank == 0 else 0.0
    assert_all(before > 0 and comm.bcast(gap0) == 0.0, f"rims not coincident: {before}")
    X = sys.kin.X.copy()
    v0 = sys.arr(sys.v).copy()
    info = perturb_cracks(sys, check=surface_self_intersections)
    size = np.linalg.norm(np.ptp(np.concatenate(comm.allgather(X)), axis=0))
    assert_all(np.isclose(info.amount, 1e-9 * size), f"default amount {info.amount}")
    assert_all(info.intersections == 0, f"intersections after: {info.intersections}")
    after, frame = intersections(sys, comm)
    assert_all(after == 0, f"intersections after: {after}")
    gap = comm.bcast(closest_distinct_vertices(frame) if comm.rank == 0 else 0.0)
    assert_all(gap >= info.amount, f"rims {gap} apart, amount {info.amount}")
    u = sys.arr(sys.u)
    moved = np.linalg.norm(u, axis=1)
    # moved nodes by exactly `amount`; all others (interior of both sides) unmoved
    ok = np.all((moved == 0.0) | np.isclose(moved, info.amount, rtol=1e-9))
    assert_all(ok, "a node moved by something else than amount")
    n_moved = comm.allreduce(int((moved[: sys.n_owned] > 0).sum()))
    assert_all(n_moved == info.moved_nodes > 0, f"{n_moved} vs {info.moved_nodes}")
    # only nodes of cut cells move: none farther from the cut plane than one edge
    point, normal = SHEET_CUT if make is sheet else SPHERE_CUT
    normal = np.asarray(normal) / np.linalg.norm(normal)
    h = longest_edge(
        *(
            meshgen.sheet_triangles((6, 4), (1.0, 0.5))
            if make is sheet
            else meshgen.sphere_triangles(3, 1.0)
        )
    )
    far = np.abs((X - np.asarray(point)) @ normal) > h
    assert_all(np.all(moved[far] == 0.0) and far.any(), "a node away from the cut moved")
    assert_all(np.array_equal(sys.arr(sys.v), v0), "velocities changed")
    if make is sheet:  # in plane: nothing moves out of the sheet's plane z = 0
        assert_all(np.all(u[:, 2] == 0.0), "a node left the plane")


@pytest.mark.mpi(2, 3)
def test_rank_independent(comm, assert_all):
    world = sphere(comm)
    perturb_cracks(world, amount=1e-6)
    keys_w, u_w = all_rows(world, world.arr(world.u))
    serial = sphere(MPI.COMM_SELF)
    perturb_cracks(serial, amount=1e-6)
    keys_s, u_s = all_rows(serial, serial.arr(serial.u))
    assert_all(np.array_equal(keys_w, keys_s), "block keys differ")
    assert_all(np.allclose(u_w, u_s, rtol=0, atol=1e-18), "displacements depend on ranks")


@pytest.mark.mpi(2)
@pytest.mark.parametrize("amount", [-1e-9, np.nan, np.inf, "x"])
def test_bad_amount_raises_before_moving(amount, comm):
    sys = sheet(comm)
    with pytest.raises(ValueError, match="amount"):
        perturb_cracks(sys, amount=amount)
    assert np.all(sys.arr(sys.u) == 0.0)


@pytest.mark.mpi(2)
def test_volume_body_raises(comm):
    x, c = meshgen.box_tetrahedra(2)
    body = CutBody.from_arrays(comm, x, c)
    body.cut_plane((0.31, 0.0, 0.0), (1.0, 0.0, 0.0))
    sys = Mechanics(body, MAT)
    with pytest.raises(ValueError, match="shell"):
        perturb_cracks(sys)
    assert np.all(sys.arr(sys.u) == 0.0)


@pytest.mark.mpi(2, 3)
def test_scene_hook_moves_only_new_cuts(comm, assert_all):
    x, c = meshgen.sheet_triangles((8, 2), lengths=(1.0, 0.25))
    body = CutBody.from_arrays(comm, x, c)
    hook = CrackPerturbation(amount=1e-7, check=surface_self_intersections)
    cuts = [
        ScheduledCut(0.0, lambda b: b.cut_plane((0.32, 0.0, 0.0), (1.0, 0.0, 0.0))),
        ScheduledCut(2e-4, lambda b: b.cut_plane((0.71, 0.0, 0.0), (1.0, 0.0, 0.0))),
    ]
    scene = shell_scene(
        body, MAT, SHELL, PaperNewmark(), dt=1e-4, cuts=cuts, after_topology_change=[hook]
    )
    scene.run(steps=4)
    assert_all(len(hook.history) == 2, f"{len(hook.history)} calls")
    first, second = hook.history
    # the second call moves only the second crack's replicas (the strip is 2 cells
    # high: both cracks cut the same number of cells)
    assert_all(
        first.cut_replicas == second.cut_replicas > 0,
        f"{first.cut_replicas} then {second.cut_replicas} replicas",
    )
    assert_all(first.intersections == 0 and second.intersections == 0, "intersections")
