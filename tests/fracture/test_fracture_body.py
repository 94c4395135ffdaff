"""Fracture on a distributed CutBody: the same cuts as the serial core on the whole
mesh, on any number of ranks. Runs serially and on 2 and 3 ranks."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import CutState, ParentMesh, build_topology, cut_cells_with_planes
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles
from vnode_dolfinx.fracture import Fracture, fracture_body_step


def _arrays(kind):
    if kind == "tet":
        return box_tetrahedra((8, 3, 3), (2.0, 0.75, 0.75)), 0.25
    return rectangle_triangles((16, 6), (2.0, 0.75)), 0.125


def _notch(state, x0):
    pm = state.parent
    vx = pm.x[pm.cells][:, :, 0]
    cen = pm.x[pm.cells].mean(axis=1)
    cells = np.flatnonzero((vx.min(axis=1) < x0) & (vx.max(axis=1) > x0) & (cen[:, 1] < 0.3))
    n = np.zeros((len(cells), pm.gdim))
    n[:, 0] = 1.0
    return cut_cells_with_planes(state, cells, x0 * n, n)


def _sigma(num_cells, gdim, s=2.0, angle_deg=20.0):
    a = np.deg2rad(angle_deg)
    n = np.array([np.cos(a), np.sin(a), 0.0])[:gdim]
    return np.tile(s * np.outer(n, n), (num_cells, 1, 1))


def _options(pm, h):
    cen = pm.x[pm.cells].mean(axis=1)
    return dict(
        tensile_threshold=(1.0, 10.0, 10.0),
        beta1=10.0,
        initiation_budget=1,
        seeds=[[0.25] + [0.5] * (pm.gdim - 1)],
        seed_radii=1.5 * h,
        no_crack=cen[:, 1] > 0.7 - 1e-9,
    )


def _edge_lams(pm, state, vertex_gid):
    e = np.flatnonzero(state.has_node)
    g = np.sort(vertex_gid[pm.edges[e]], axis=1)
    return {(int(a), int(b)): float(v) for (a, b), v in zip(g, state.lam[e])}


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("kind", ["tet", "tri"])
def test_same_cuts_on_any_number_of_ranks(comm, assert_all, kind):
    (x, c), h = _arrays(kind)
    x0 = 1.0 + 0.5 * h
    pm = ParentMesh.from_arrays(x, c, reorient=True)
    fr = Fracture(pm, **_options(pm, h))
    state = _notch(CutState.empty(pm), x0)
    sig = _sigma(pm.num_cells, pm.gdim)
    for _ in range(30):
        new = fr.step(state, sig)
        if new is state:
            break
        state = new
    ref_cells = set(state.cut_cells.tolist())
    ref_lam = _edge_lams(pm, state, np.arange(pm.num_vertices))
    ref_summary = build_topology(state).summary()
    assert fr.initiations_used == 1

    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)
    body.apply_cut(_notch, x0)
    lp = body.local.parent
    fb = Fracture(lp, **_options(lp, h))
    sl = _sigma(lp.num_cells, lp.gdim)
    rebuilds = 0
    for _ in range(30):
        t = fracture_body_step(body, fb, sl)
        if t is None:
            break
        rebuilds += 1
    assert_all(fb.initiations_used == 1, f"initiations {fb.initiations_used}")
    got_cells = set(body.local.cell_gid[body.state.cut_cells].tolist())
    mine = set(body.local.cell_gid.tolist())
    assert_all(got_cells == (ref_cells & mine), "cut cells differ from the serial core")
    got_lam = _edge_lams(lp, body.state, body.local.vertex_gid)
    ok = all(abs(ref_lam.get(k, np.nan) - v) < 1e-12 for k, v in got_lam.items())
    assert_all(ok, "embedded node fractions differ from the serial core")
    all_cells = set().union(*comm.allgather(got_cells))
    assert_all(all_cells == ref_cells, "union of cut cells differs")
    assert_all(body.summary() == ref_summary, f"{body.summary()} != {ref_summary}")


def test_bad_sigma_raises_on_every_rank(comm):
    (x, c), h = _arrays("tri")
    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)
    fb = Fracture(body.local.parent, 1.0)
    with pytest.raises(ValueError, match="sigma_cells"):
        fracture_body_step(body, fb, np.zeros((1, 2, 2)))
    other = Fracture(ParentMesh.from_arrays(x, c, reorient=True), 1.0)
    with pytest.raises(ValueError, match="fracture"):
        fracture_body_step(body, other, np.zeros((body.local.parent.num_cells, 2, 2)))
    assert comm.allreduce(1) == comm.size


@pytest.mark.mpi(2, 3)
def test_grain_regions_and_seed_budgets_same_on_any_number_of_ranks(comm, assert_all):
    from vnode_dolfinx.fracture import grain_regions

    x, c = rectangle_triangles((16, 16), (1.0, 1.0))
    pm = ParentMesh.from_arrays(x, c, reorient=True)
    seeds = np.array([[0.25, 0.5], [0.75, 0.5]])
    a = np.deg2rad(35.0)
    field = grain_regions(pm, seeds, [[np.cos(a), np.sin(a)], [np.cos(a), -np.sin(a)]])
    F = np.tile([[1.0, 0.2], [0.0, 1.0]], (pm.num_cells, 1, 1))

    def opts(tensor):
        return dict(
            tensile_threshold=(1.0, 10.0),
            beta2=2.0,
            grain=tensor,
            seeds=seeds,
            seed_radii=0.07,
            seed_budget=1,
            initiation_budget=None,
        )

    sig = np.tile(0.5 * np.eye(2), (pm.num_cells, 1, 1))
    fr = Fracture(pm, **opts(field.tensor))
    state = CutState.empty(pm)
    for _ in range(30):
        new = fr.step(state, sig, deformation_gradient=F)
        if new is state:
            break
        state = new
    ref_cells = set(state.cut_cells.tolist())
    assert len(ref_cells) > 10 and fr.region_used.tolist() == [1, 1]

    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)
    lp = body.local.parent
    gid = body.local.cell_gid  # per-cell options: the global field, by global id
    fb = Fracture(lp, **opts(field.tensor[gid]))
    for _ in range(30):
        if fracture_body_step(body, fb, sig[gid], deformation_gradient=F[gid]) is None:
            break
    got = set(gid[body.state.cut_cells].tolist())
    assert_all(got == (ref_cells & set(gid.tolist())), "cut cells differ from the serial core")
    assert_all(fb.region_used.tolist() == [1, 1], f"region use {fb.region_used}")
