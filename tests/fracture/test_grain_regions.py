"""Grain regions grown from seeds, region and seed initiation budgets, shells (flat
and curved sheets), grain in world space. Pure NumPy."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.core import CutState, ParentMesh, build_topology, cut_cells_with_planes
from vnode_dolfinx.core.meshgen import rectangle_triangles, sheet_triangles
from vnode_dolfinx.fracture import Fracture, cut_normals, grain_regions, world_grain
from vnode_dolfinx.fracture.criterion import face_adjacency


@pytest.fixture(scope="module")
def square():
    x, cells = rectangle_triangles((16, 16))
    return ParentMesh.from_arrays(x, cells)


def centroids(pm):
    return pm.x[pm.cells].mean(axis=1)


def run(fr, state, sigma, steps=60, **kw):
    for _ in range(steps):
        new = fr.step(state, sigma, **kw)
        if new is state:
            break
        state = new
    return state


def test_regions_grow_by_face_adjacency_to_the_nearest_seed(square):
    seeds = np.array([[0.25, 0.5], [0.75, 0.5]])
    field = grain_regions(square, seeds, [[1.0, 0.0], [0.0, 2.0]], passes=0)
    cen = centroids(square)
    assert set(np.unique(field.region)) == {0, 1}
    # every region is face-connected and holds its seed
    A = face_adjacency(square)
    for r in (0, 1):
        cells = np.flatnonzero(field.region == r)
        from scipy.sparse.csgraph import connected_components

        assert connected_components(A[cells][:, cells])[0] == 1
    # cells near a seed belong to it (graph distance is not Euclidean, so only near)
    for r, s in enumerate(seeds):
        assert (field.region[np.linalg.norm(cen - s, axis=1) < 0.15] == r).all()
    # sharp regions: g g^T with the region's unit direction
    assert np.allclose(field.tensor[field.region == 1], np.diag([0.0, 1.0]))
    assert np.allclose(np.abs(field.direction[field.region == 0, 0]), 1.0)


def test_ties_go_to_the_smaller_seed_index(square):
    c = 40
    field = grain_regions(square, np.array([c, c]), [[1.0, 0.0], [0.0, 1.0]], passes=0)
    assert (field.region == 0).all()
    # both seeds at the same distance from every cell of a symmetric ring: index 0 wins
    f2 = grain_regions(square, np.array([c, c]), [[0.0, 1.0], [1.0, 0.0]], passes=0)
    assert np.allclose(f2.direction[:, 1] ** 2, 1.0)


def test_smoothing_blends_only_near_region_boundaries(square):
    seeds = np.array([[0.25, 0.5], [0.75, 0.5]])
    a = np.deg2rad(30.0)
    dirs = [[np.cos(a), np.sin(a)], [np.cos(a), -np.sin(a)]]
    field = grain_regions(square, seeds, dirs, passes=2)
    cen = centroids(square)
    # interior: every cell within 0.2 (three rings) is of the same region
    dist = np.linalg.norm(cen[:, None] - cen[None], axis=2)
    other = field.region[None, :] != field.region[:, None]
    deep = ~(other & (dist < 0.2)).any(axis=1)
    assert deep.sum() > square.num_cells // 3
    assert np.allclose(field.strength[deep], 1.0)
    blend = field.strength < 1 - 1e-9
    assert blend.any() and (other & (dist < 0.2)).any(axis=1)[blend].all()
    assert (field.strength > 0.5 - 1e-12).all()
    # directions are unit and agree with the region's own direction in the interior
    assert np.allclose(np.linalg.norm(field.direction, axis=1), 1.0)
    assert (np.einsum("ij,j->i", field.direction[deep & (cen[:, 0] < 0.5)], dirs[0]) > 0.999).all()


def test_grain_field_decides_crack_directions_per_region(square):
    seeds = np.array([[0.25, 0.5], [0.75, 0.5]])
    a = np.deg2rad(35.0)
    dirs = np.array([[np.cos(a), np.sin(a)], [np.cos(a), -np.sin(a)]])
    field = grain_regions(square, seeds, dirs, passes=1)
    sigma = np.tile(0.5 * np.eye(2), (square.num_cells, 1, 1))  # below threshold alone
    fr = Fracture(
        square,
        (1.0, 10.0),
        beta2=2.0,
        grain=field,
        seeds=seeds,
        seed_radii=0.06,
        seed_budget=1,
        initiation_budget=None,
        min_quality=0.6,
    )
    st = run(fr, CutState.empty(square), sigma)
    assert fr.initiations_used == 2 and fr.region_used.tolist() == [1, 1]
    cells, n = cut_normals(st)
    for r in (0, 1):
        inside = field.strength[cells] > 0.999
        mine = inside & (field.region[cells] == r)
        assert mine.sum() >= 4
        assert (np.abs(n[mine] @ dirs[r]) >= 0.6).all()


def test_region_budgets(square):
    cen = centroids(square)
    regions = np.where(cen[:, 0] < 0.5, 0, 1)
    regions[cen[:, 1] > 0.8] = -1  # no crack starts here
    sigma = np.tile(np.diag([2.0, 0.0]), (square.num_cells, 1, 1))
    fr = Fracture(
        square, 1.0, initiation_budget=None, initiation_regions=regions, region_budgets=[2, 3]
    )
    st = fr.step(CutState.empty(square), sigma)
    got = regions[st.cut_cells]
    assert sorted(got.tolist()) == [0, 0, 1, 1, 1]
    assert fr.region_used.tolist() == [2, 3]
    # the global budget caps on top of the regions', largest excess first
    s2 = sigma.copy()
    s2[:, 0, 0] += 0.01 * cen[:, 0]
    fr = Fracture(square, 1.0, initiation_budget=2, initiation_regions=regions, region_budgets=5)
    st = fr.step(CutState.empty(square), s2)
    assert len(st.cut_cells) == 2 and (regions[st.cut_cells] == 1).all()
    empty = CutState.empty(square)
    assert fr.step(empty, s2) is empty  # budget spent


def test_world_grain_maps_like_a_normal():
    rng = np.random.default_rng(1)
    F = np.eye(3) + 0.3 * rng.normal(size=(5, 3, 3))
    g = rng.normal(size=(5, 3))
    g /= np.linalg.norm(g, axis=1)[:, None]
    W = world_grain(g[:, :, None] * g[:, None, :], F)
    n = np.einsum("nji,nj->ni", np.linalg.inv(F), g)  # F^{-T} g
    n /= np.linalg.norm(n, axis=1)[:, None]
    assert np.allclose(W, n[:, :, None] * n[:, None, :])
    # a material line dx with g . dx = 0 stays orthogonal to the mapped grain
    t = np.cross(g, rng.normal(size=(5, 3)))
    assert np.allclose(np.einsum("ni,ni->n", n, np.einsum("nij,nj->ni", F, t)), 0.0)


def test_grain_follows_a_shear_in_world_space(square):
    # grain planes x = const; the shear x' = x + y maps them to x' - y' = const
    F = np.tile([[1.0, 1.0], [0.0, 1.0]], (square.num_cells, 1, 1))
    sigma = np.zeros((square.num_cells, 2, 2))
    kw = dict(beta2=2.0, grain=[1.0, 0.0], initiation_budget=1, seeds=[[0.5, 0.5]], seed_radii=0.1)
    st = Fracture(square, 1.0, **kw).step(CutState.empty(square), sigma, deformation_gradient=F)
    rest = Fracture(square, 1.0, grain_world=False, **kw).step(
        CutState.empty(square), sigma, deformation_gradient=F
    )
    _, n_world = cut_normals(st)
    _, n_rest = cut_normals(rest)
    assert abs(n_rest[0] @ [1.0, 0.0]) > 0.99
    assert abs(n_world[0] @ (np.array([1.0, -1.0]) / np.sqrt(2))) > 0.99


def _curved_sheet(n, lengths, amplitude):
    x, cells = sheet_triangles(n, lengths)
    x[:, 2] = amplitude * np.sin(np.pi * x[:, 1] / lengths[1])  # curved across the bar
    return x, cells


@pytest.mark.parametrize("amplitude", [0.0, 0.3])
def test_shell_normal_is_projected_onto_the_triangle(amplitude):
    x, cells = _curved_sheet((16, 8), (2.0, 1.0), amplitude)
    pm = ParentMesh.from_arrays(x, cells, reorient=True)
    h = 2.0 / 16
    x0 = 1.0 + 0.5 * h
    xv = pm.x[pm.cells]
    lay = (xv[:, :, 0].min(axis=1) < x0) & (xv[:, :, 0].max(axis=1) > x0)
    notch = np.flatnonzero(lay & (xv[:, :, 1].mean(axis=1) < 0.2))
    nrm = np.tile([1.0, 0.0, 0.0], (len(notch), 1))
    st0 = cut_cells_with_planes(CutState.empty(pm), notch, x0 * nrm, nrm)
    # tension along x leaning 72 degrees out of the sheet: unprojected, no corner cut
    # would reach the quality threshold (cos 72 = 0.31 < 0.5)
    tn = np.cross(xv[:, 1] - xv[:, 0], xv[:, 2] - xv[:, 0])
    tn /= np.linalg.norm(tn, axis=1)[:, None]
    tx = np.tile([1.0, 0.0, 0.0], (pm.num_cells, 1))
    a = np.deg2rad(72.0)
    d = np.cos(a) * tx + np.sin(a) * tn
    sigma = 2.0 * d[:, :, None] * d[:, None, :]
    st = run(Fracture(pm, (1.0, 10.0), beta1=0.5, passes=0, initiation_budget=0), st0, sigma)
    cut = st.cut_cells
    assert len(cut) == lay.sum()  # the whole layer, corner cuts only
    assert (np.abs(centroids(pm)[cut, 0] - x0) <= 1.5 * h).all()
    assert build_topology(st).num_fragments == 2
    _, n = cut_normals(st)
    assert (np.abs(np.einsum("ij,ij->i", n, tn[cut])) < 1e-9).all()  # in the sheet


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"initiation_regions": np.zeros(3, dtype=int), "region_budgets": 1}, "initiation_regions"),
        ({"initiation_regions": "square", "region_budgets": 1}, "initiation_regions"),
        ({"initiation_regions": -2}, "initiation_regions"),
        ({"initiation_regions": 0}, "region_budgets"),
        ({"initiation_regions": 3, "region_budgets": [1, 2]}, "region_budgets"),
        ({"initiation_regions": 0, "region_budgets": -1}, "region_budgets"),
        ({"region_budgets": 1}, "region_budgets"),
        ({"seed_budget": 1}, "seed_budget"),
        ({"grain": np.zeros((4, 2, 2))}, "grain"),
        ({"grain": np.zeros((5, 2))}, "grain"),
    ],
)
def test_bad_region_and_grain_options_raise(square, kwargs, name):
    nc = square.num_cells
    kw = {
        k: (
            np.full(nc, v, dtype=np.int64)
            if k == "initiation_regions" and np.ndim(v) == 0 and not isinstance(v, str)
            else v
        )
        for k, v in kwargs.items()
    }
    if name == "grain" and np.shape(kw["grain"])[0] == 5:
        kw["grain"] = np.zeros((nc, 2))
    with pytest.raises(ValueError, match=name):
        Fracture(square, 1.0, **kw)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"seeds": np.zeros((2, 3))}, "seeds"),
        ({"seeds": np.array([10**6])}, "seeds"),
        ({"directions": [[1.0, 0.0]]}, "directions"),
        ({"directions": [[1.0, 0.0], [0.0, 0.0]]}, "directions"),
        ({"passes": -1}, "passes"),
    ],
)
def test_bad_grain_regions_raise(square, kwargs, name):
    kw = {"seeds": np.array([[0.2, 0.2], [0.8, 0.8]]), "directions": [[1.0, 0.0], [0.0, 1.0]]}
    kw.update(kwargs)
    with pytest.raises(ValueError, match=name):
        grain_regions(square, kw.pop("seeds"), kw.pop("directions"), **kw)


def test_bad_deformation_gradient_raises(square):
    fr = Fracture(square, 1.0, grain=[1.0, 0.0], beta2=1.0)
    with pytest.raises(ValueError, match="deformation_gradient"):
        fr.step(
            CutState.empty(square),
            np.zeros((square.num_cells, 2, 2)),
            deformation_gradient=np.zeros((3, 2, 2)),
        )
