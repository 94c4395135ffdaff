"""Fracture and its control on the pure NumPy core (paper section 7, issue 6).

Pure NumPy: under mpirun every rank runs these independently.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vnode_dolfinx.core import CutState, ParentMesh, build_topology, cut_cells_with_planes
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles
from vnode_dolfinx.fracture import Fracture, smooth_stress
from vnode_dolfinx.fracture.criterion import cut_normals, propagation_direction

NX = 12
LENGTHS = (3.0, 1.0, 1.0)
H = LENGTHS[0] / NX
X0 = 1.5 + 0.5 * H  # notch plane, mid-layer so no vertex lies on it
NOTCH_DEPTH = 0.3


@pytest.fixture(scope="module")
def bar():
    x, cells = box_tetrahedra((NX, 4, 4), LENGTHS)
    return ParentMesh.from_arrays(x, cells)


def layer(pm):
    vx = pm.x[pm.cells][:, :, 0]
    return (vx.min(axis=1) < X0) & (vx.max(axis=1) > X0)


def centroids(pm):
    return pm.x[pm.cells].mean(axis=1)


def notched(pm):
    cells = np.flatnonzero(layer(pm) & (centroids(pm)[:, 1] < NOTCH_DEPTH))
    m = len(cells)
    return cut_cells_with_planes(
        CutState.empty(pm), cells, np.tile([X0, 0, 0], (m, 1)), np.tile([1.0, 0, 0], (m, 1))
    )


def uniaxial(pm, s, angle_deg=0.0):
    a = np.deg2rad(angle_deg)
    n = np.array([np.cos(a), np.sin(a), 0.0])
    return np.tile(s * np.outer(n, n), (pm.num_cells, 1, 1))


def run(fr, state, sigma, steps=40):
    history = [state]
    for _ in range(steps):
        new = fr.step(state, sigma)
        if new is state:
            break
        state = new
        history.append(state)
    return state, history


def test_below_threshold_nothing_breaks(bar):
    st = notched(bar)
    fr = Fracture(bar, (1.0, 10.0, 10.0), initiation_budget=None)
    assert fr.step(st, uniaxial(bar, 0.99)) is st
    assert fr.step(st, uniaxial(bar, 1.01)) is not st
    # the propagation bias counts towards the threshold (uncut cells at the crack)
    fr = Fracture(bar, (1.0, 10.0, 10.0), beta1=0.5)
    assert fr.step(st, uniaxial(bar, 0.49)) is st
    assert fr.step(st, uniaxial(bar, 0.51)) is not st
    # compression below the compressive threshold does not break either
    fr = Fracture(bar, 1.0, compressive_threshold=5.0, initiation_budget=None)
    assert fr.step(st, uniaxial(bar, -4.9)) is st
    assert fr.step(st, uniaxial(bar, -5.5)) is not st


def test_initiation_only_at_allowed_points_then_extension(bar):
    st0 = CutState.empty(bar)
    sigma = uniaxial(bar, 2.0)
    # no initiation allowed, no crack: nothing happens however high the stress
    assert Fracture(bar, 1.0, initiation_budget=0).step(st0, 100 * sigma) is st0
    seed = np.array([[X0, 0.5, 0.5]])
    fr = Fracture(
        bar, (1.0, 10.0, 10.0), beta1=5.0, initiation_budget=1, seeds=seed, seed_radii=0.6 * H
    )
    st, hist = run(fr, st0, sigma, steps=6)
    first = hist[1].cut_cells
    assert len(first) == 1
    assert np.linalg.norm(centroids(bar)[first[0]] - seed[0]) <= 0.6 * H
    assert fr.initiations_used == 1
    for old, new in itertools.pairwise(hist[1:]):
        added = np.setdiff1d(new.cut_cells, old.cut_cells)
        assert len(added) > 0
        # every new cut extends the crack of the previous step: one of its edges
        # already had an embedded node
        touched = old.has_node[bar.cell_edges[added]].any(axis=1)
        assert touched.all()


def test_initiation_budget_and_region(bar):
    st0 = CutState.empty(bar)
    region = centroids(bar)[:, 0] > 2.5
    fr = Fracture(bar, 1.0, initiation_budget=3, initiation_cells=region)
    st = fr.step(st0, uniaxial(bar, 2.0))
    assert len(st.cut_cells) == 3 and region[st.cut_cells].all()
    st2 = Fracture.step(fr, CutState.empty(bar), uniaxial(bar, 2.0))
    assert len(st2.cut_cells) == 0  # budget spent


@pytest.mark.parametrize("angle", [0.0, 20.0])
def test_notched_bar_mode_one_cracks_straight_through(bar, angle):
    fr = Fracture(bar, (1.0, 10.0, 10.0), beta1=10.0, initiation_budget=0)
    st, _ = run(fr, notched(bar), uniaxial(bar, 2.0, angle))
    cut = st.cut_cells
    dist = np.abs(centroids(bar)[cut, 0] - X0)
    assert dist.max() <= 1.5 * H  # within one element layer of the notch plane
    assert layer(bar)[cut].sum() == layer(bar).sum()
    assert build_topology(st).num_fragments == 2


def test_no_crack_region_is_never_cut(bar):
    forbidden = centroids(bar)[:, 1] > 0.6
    fr = Fracture(bar, (1.0, 10.0, 10.0), beta1=10.0, no_crack=forbidden, initiation_budget=None)
    st, _ = run(fr, notched(bar), uniaxial(bar, 1e6))
    assert len(st.cut_cells) > len(notched(bar).cut_cells)
    assert not forbidden[st.cut_cells].any()
    assert build_topology(st).num_fragments == 1


def test_prescored_crack_follows_phi(bar):
    xv = bar.x

    def phi_of(p):
        return p[:, 0] - (1.5 + 0.3 * np.sin(np.pi * p[:, 1]) * np.cos(np.pi * p[:, 2]) - 0.07)

    phi = phi_of(xv)
    fr = Fracture(
        bar,
        1.0,
        prescore_phi=phi,
        initiation_budget=1,
        seeds=[[1.5 + 0.3 - 0.07, 0.5, 0.5]],
        seed_radii=1.5 * H,
    )
    st, _ = run(fr, CutState.empty(bar), uniaxial(bar, 2.0))
    cut = st.cut_cells
    assert len(cut) > 20
    assert fr.prescored[cut].all()
    e, pos = st.embedded_positions()
    assert np.abs(phi_of(pos)).max() <= H  # nodes on phi = 0 within an element size
    assert build_topology(st).num_fragments == 2


def test_smoothing_preserves_uniform_and_weighted_mean(bar):
    sig = uniaxial(bar, 3.0, 10.0)
    assert np.allclose(smooth_stress(bar, sig, 4), sig)
    rng = np.random.default_rng(0)
    s = rng.normal(size=(bar.num_cells, 3, 3))
    sm = smooth_stress(bar, s, 1)
    assert sm.std() < s.std()
    assert np.array_equal(smooth_stress(bar, s, 0), s)


def test_propagation_direction_is_the_crack_normal(bar):
    st = notched(bar)
    c, n = cut_normals(st)
    assert np.allclose(np.abs(n[:, 0]), 1.0)
    p = propagation_direction(st)
    near = np.linalg.norm(p, axis=1) > 0
    assert near.any() and (st.mask[near] == 0).all()
    assert np.allclose(np.abs(p[near, 0]), 1.0)
    pf = propagation_direction(st, "face")
    assert (np.linalg.norm(pf, axis=1) > 0).any()


def test_grain_bias_decides_the_crack_direction():
    x, cells = rectangle_triangles((12, 12))
    pm = ParentMesh.from_arrays(x, cells)
    sigma = np.tile(np.eye(2) * 0.5, (pm.num_cells, 1, 1))  # below threshold alone
    fr = Fracture(
        pm,
        1.0,
        beta2=2.0,
        grain=[0.0, 1.0],
        initiation_budget=1,
        seeds=[[0.5, 0.5]],
        seed_radii=0.1,
        min_quality=0.6,
    )
    st, _ = run(fr, CutState.empty(pm), sigma, steps=30)
    assert len(st.cut_cells) >= 6
    _, n = cut_normals(st)
    assert np.abs(n[:, 1]).min() >= 0.6  # crack normals follow the grain
    assert build_topology(st).num_fragments == 2


def test_per_cell_thresholds(bar):
    st = notched(bar)
    T = np.full((bar.num_cells, 3), 10.0)
    T[centroids(bar)[:, 1] < 0.6] = 1.0
    fr = Fracture(bar, T, beta1=5.0)  # biased max eigenvalue 7: breaks only where T = 1
    new, _ = run(fr, st, uniaxial(bar, 2.0))
    added = np.setdiff1d(new.cut_cells, st.cut_cells)
    assert len(added) > 0 and (centroids(bar)[added, 1] < 0.6 + H).all()


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"tensile_threshold": 0.0}, "tensile_threshold"),
        ({"tensile_threshold": (1.0, -2.0)}, "tensile_threshold"),
        ({"tensile_threshold": (1.0, 2.0, 3.0, 4.0)}, "tensile_threshold"),
        ({"compressive_threshold": -1.0}, "compressive_threshold"),
        ({"grain": [0.0, 0.0, 0.0]}, "grain"),
        ({"grain": [1.0, 0.0]}, "grain"),
        ({"beta1": np.ones(5)}, "beta1"),
        ({"prescore_phi": np.ones(7)}, "prescore_phi"),
        ({"no_crack": np.ones(3, dtype=bool)}, "no_crack"),
        ({"initiation_budget": -1}, "initiation_budget"),
        ({"seeds": [[0.0, 0.0, 0.0]]}, "seed_radii"),
        ({"seeds": [[0.0, 0.0, 0.0]], "seed_radii": 0.0}, "seed_radii"),
        ({"passes": -1}, "passes"),
        ({"min_quality": 2.0}, "min_quality"),
        ({"bias_adjacency": "vertex"}, "bias_adjacency"),
    ],
)
def test_bad_options_raise(bar, kwargs, name):
    kw = {"tensile_threshold": 1.0}
    kw.update(kwargs)
    T = kw.pop("tensile_threshold")
    with pytest.raises(ValueError, match=name):
        Fracture(bar, T, **kw)


def test_bad_step_input_raises(bar):
    fr = Fracture(bar, 1.0)
    with pytest.raises(ValueError, match="sigma_cells"):
        fr.step(CutState.empty(bar), np.zeros((3, 3, 3)))
    x, cells = box_tetrahedra(2)
    other = ParentMesh.from_arrays(x, cells)
    with pytest.raises(ValueError, match="state"):
        fr.step(CutState.empty(other), np.zeros((other.num_cells, 3, 3)))


@pytest.mark.parametrize("shell", [False, True])
def test_triangles_and_shells_crack_through(shell):
    from vnode_dolfinx.core.meshgen import sheet_triangles

    gen = sheet_triangles if shell else rectangle_triangles
    x, cells = gen((16, 8), (2.0, 1.0))
    pm = ParentMesh.from_arrays(x, cells, reorient=True)
    h = 2.0 / 16
    x0 = 1.0 + 0.5 * h
    xv = pm.x[pm.cells]
    lay = (xv[:, :, 0].min(axis=1) < x0) & (xv[:, :, 0].max(axis=1) > x0)
    nn = np.flatnonzero(lay & (xv[:, :, 1].mean(axis=1) < 0.3))
    nrm = np.zeros((len(nn), pm.gdim))
    nrm[:, 0] = 1.0
    st = cut_cells_with_planes(CutState.empty(pm), nn, x0 * nrm, nrm)
    d = np.zeros(pm.gdim)
    d[:2] = np.cos(0.35), np.sin(0.35)
    sigma = np.tile(2.0 * np.outer(d, d), (pm.num_cells, 1, 1))
    st, _ = run(Fracture(pm, (1.0, 10.0), beta1=10.0, initiation_budget=0), st, sigma)
    dist = np.abs(xv[st.cut_cells].mean(axis=1)[:, 0] - x0)
    assert dist.max() <= 1.5 * h
    assert build_topology(st).num_fragments == 2
