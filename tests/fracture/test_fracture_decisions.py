"""Fracture decisions (issue 17): partition-free smoothing, the tie rule, rings of
crack growth within a step, the default initiation rule, later-cut thresholds and
compressive fracture; each test fails when its feature is switched off. The last
test runs a user-written dynamic fracture scene (no rounding anywhere) on 1 rank and
on all ranks and compares cut cells by global id, fragments and events.

Pure NumPy except the last test (collective, ``mpi(2, 3)``).
"""

from __future__ import annotations

import logging

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import CutState, ParentMesh, build_topology, cut_cells_with_planes
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles, sheet_triangles
from vnode_dolfinx.dynamics import BackwardEuler, Grip, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture, smooth_stress
from vnode_dolfinx.physics import NeoHookean

RNG_SEEDS = range(6)


@pytest.fixture(scope="module")
def square():
    x, c = rectangle_triangles((8, 8))
    return ParentMesh.from_arrays(x, c, reorient=True)


def _tension(pm, s, direction):
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    return np.tile(s * np.outer(d, d), (pm.num_cells, 1, 1))


def _noisy(sigma, seed, rel=1e-13):
    """``sigma`` with round-off sized noise (what another partition computes)."""
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(sigma.shape) * rel * np.abs(sigma).max()
    return sigma + 0.5 * (noise + np.swapaxes(noise, 1, 2))


# ------------------------------------------------------------------ smoothing order
@pytest.mark.parametrize("seed", [0, 1])
def test_smoothing_is_bitwise_independent_of_the_cell_numbering(seed):
    """Summed in ascending key (global id) order, a renumbered mesh gives the same bits
    (the plain sparse product sums in local order and does not)."""
    x, c = box_tetrahedra((3, 2, 2))
    pm = ParentMesh.from_arrays(x, c)
    rng = np.random.default_rng(seed)
    sigma = rng.standard_normal((pm.num_cells, 3, 3)) * 1e3
    perm = rng.permutation(pm.num_cells)  # local cell i is global cell perm[i]
    pp = ParentMesh.from_arrays(x, c[perm])
    ref = smooth_stress(pm, sigma, 3)
    got = smooth_stress(pp, sigma[perm], 3, key=perm)
    assert np.array_equal(got, ref[perm])


# ------------------------------------------------------------------------ tie rule
def _decisions(fr, pm, sigma):
    st = fr.step(CutState.empty(pm), sigma)
    return tuple(st.cut_cells.tolist()), tuple(st.mask[st.cut_cells].tolist())


@pytest.mark.parametrize("case", ["biaxial_shell", "uniform_budget"])
def test_round_off_does_not_change_decisions(case, square):
    """Exact ties (equal biaxial stress: any in-plane normal; a uniform field: every
    cell has the same excess) perturbed by round-off give the same cuts with the tie
    rule, and different ones without it (``tie_tolerance=0``)."""
    if case == "biaxial_shell":
        x, c = sheet_triangles((6, 6), (1.0, 1.0))
        pm = ParentMesh.from_arrays(x, c, reorient=True)
        sigma = np.tile(np.diag([2.0, 2.0, 0.0]), (pm.num_cells, 1, 1))
        opts = dict(initiation_budget=None, initiations_per_step=None, passes=0)
    else:
        pm = square
        sigma = _tension(pm, 2.0, [1.0, 0.3])
        opts = dict(initiation_budget=3, passes=2)
    runs = {}
    for tol in (1e-7, 0.0):
        runs[tol] = {
            _decisions(Fracture(pm, 1.0, tie_tolerance=tol, **opts), pm, s)
            for s in [_noisy(sigma, k) for k in RNG_SEEDS]
        }
    assert len(runs[1e-7]) == 1, "round-off changed the decisions despite the tie rule"
    assert len(runs[0.0]) > 1, "this case has no tie to break (the test cannot fail)"


def test_tie_rule_starts_cracks_by_global_id(square):
    """Equal excesses: the budget goes to the smallest keys (global ids)."""
    sigma = _tension(square, 2.0, [1.0, 0.0])
    key = np.arange(square.num_cells)[::-1].copy()  # global id of cell i
    st = Fracture(square, 1.0, initiation_budget=2, passes=0).step(
        CutState.empty(square), _noisy(sigma, 3), key=key
    )
    assert sorted(key[st.cut_cells].tolist()) == [0, 1]


# --------------------------------------------------------------------------- rings
def _notched_strip():
    x, c = rectangle_triangles((16, 8), (2.0, 1.0))
    pm = ParentMesh.from_arrays(x, c, reorient=True)
    x0 = 1.0 + 0.5 / 8
    xv = pm.x[pm.cells]
    lay = (xv[:, :, 0].min(axis=1) < x0) & (xv[:, :, 0].max(axis=1) > x0)
    notch = np.flatnonzero(lay & (xv[:, :, 1].mean(axis=1) < 0.2))
    n = np.tile([1.0, 0.0], (len(notch), 1))
    return pm, cut_cells_with_planes(CutState.empty(pm), notch, x0 * n, n), lay


@pytest.mark.parametrize("rings", [1, 3, 50])
def test_rings_per_step_bound_crack_growth_per_step(rings):
    """A crack that the stress drives through the strip: at most ``rings`` rings per
    step; with enough rings it runs through in one step."""
    pm, st, lay = _notched_strip()
    fr = Fracture(pm, (1.0, 10.0), beta1=10.0, initiation_budget=0, max_rings_per_step=rings)
    sigma = _tension(pm, 2.0, [1.0, 0.0])
    steps = 0
    while True:
        new = fr.step(st, sigma)
        if new is st:
            break
        assert len(new.cut_cells) - len(st.cut_cells) <= 2 * rings + 2
        st, steps = new, steps + 1
    assert build_topology(st).num_fragments == 2
    assert set(st.cut_cells.tolist()) == set(np.flatnonzero(lay).tolist())
    if rings == 50:
        assert steps == 1
    if rings == 1:
        assert steps >= 10
    if rings == 3:
        assert steps <= (10 + 2) // 2


# ---------------------------------------------------------- default initiation rule
def test_default_initiation_cracks_a_loaded_body_and_spares_an_unloaded_one(square):
    fr = Fracture(square, 1.0)  # the defaults
    assert fr.warnings == []
    empty = CutState.empty(square)
    assert fr.step(empty, np.zeros((square.num_cells, 2, 2))) is empty
    sigma = _tension(square, 2.0, [1.0, 0.0])
    st = fr.step(empty, sigma)
    assert len(st.cut_cells) == 1  # one crack starts per step, not every cell at once
    grown = fr.step(st, sigma)
    assert len(grown.cut_cells) > 1 and fr.initiations_used == 1  # it grows, no new one


@pytest.mark.parametrize(
    "options, warned",
    [
        (dict(initiation_budget=0), "initiation_budget=0: no crack can start"),
        (dict(initiations_per_step=0), "initiations_per_step=0: no crack can start"),
        (dict(initiation_budget=None), "every cell above the threshold starts its own"),
        (dict(initiation_budget=None, initiations_per_step=2), None),
        (dict(initiation_budget=5), None),
    ],
)
def test_budgets_that_make_fracture_impossible_or_unbounded_warn(caplog, square, options, warned):
    caplog.set_level(logging.WARNING, logger="vnode_dolfinx")
    fr = Fracture(square, 1.0, **options)
    assert [w for w in fr.warnings if warned and warned in w] == (
        [] if warned is None else fr.warnings
    )
    assert bool(fr.warnings) == (warned is not None)
    logged = [r.getMessage() for r in caplog.records if r.name.startswith("vnode_dolfinx")]
    assert logged == (fr.warnings if MPI.COMM_WORLD.rank == 0 else [])


@pytest.mark.parametrize(
    "options", [dict(max_rings_per_step=0), dict(initiations_per_step=-1), dict(tie_tolerance=-1)]
)
def test_bad_new_options_raise(square, options):
    with pytest.raises(ValueError, match=next(iter(options))):
        Fracture(square, 1.0, **options)


# ------------------------------------------------- later cuts and compressive fracture
@pytest.mark.parametrize("stress, cuts", [(1.5, 1), (2.5, 2), (3.5, 3)])
def test_second_and_third_cuts_need_their_higher_thresholds(stress, cuts):
    """Tension in changing directions: thresholds (1, 2, 3) leave every cell with one,
    two or three cuts; a single threshold 1 (the feature off) cuts each three times."""
    x, c = box_tetrahedra((2, 2, 2))
    pm = ParentMesh.from_arrays(x, c)
    got = {}
    for thresholds in ((1.0, 2.0, 3.0), 1.0):
        rng = np.random.default_rng(0)
        fr = Fracture(pm, thresholds, passes=0, initiation_budget=None, min_quality=0.0)
        st = CutState.empty(pm)
        for _ in range(8):
            st = fr.step(st, _tension(pm, stress, rng.standard_normal(3)))
        got[thresholds] = np.bincount(
            [bin(int(m)).count("1") for m in st.mask], minlength=4
        ).tolist()
    assert got[(1.0, 2.0, 3.0)][cuts] == pm.num_cells, got
    assert got[1.0][3] == pm.num_cells, got


def test_compressive_fracture_cuts_across_the_compression(square):
    """Uniaxial compression beyond the compressive threshold breaks, the cut normal
    along the compression axis; without a compressive threshold it does not."""
    sigma = _tension(square, -3.0, [0.0, 1.0])
    empty = CutState.empty(square)
    off = Fracture(square, 1.0, initiation_budget=None, passes=0)
    assert off.step(empty, sigma) is empty
    on = Fracture(square, 1.0, compressive_threshold=2.0, initiation_budget=None, passes=0)
    st = on.step(empty, sigma)
    assert len(st.cut_cells) > 0
    from vnode_dolfinx.fracture import cut_normals

    _, n = cut_normals(st)
    assert (np.abs(n[:, 1]) >= 0.5).all()
    weaker = Fracture(square, 1.0, compressive_threshold=4.0, initiation_budget=None, passes=0)
    assert weaker.step(empty, sigma) is empty


# ------------------------------------------------- a user scene on 1, 2 and 3 ranks
def _user_scene(comm):
    """A slab pulled apart by its grips; no notch, no rounding: the default rule
    starts the crack, the rings grow it."""
    x, c = rectangle_triangles((8, 4), (2.0, 1.0))
    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)
    fr = SceneFracture(Fracture(body.local.parent, 6.0e4, beta1=2.0e4, max_rings_per_step=2))
    grips = [
        Grip(lambda X: X[:, 1] > 1.0 - 1e-9, 0.0, velocity=(0.0, 0.05)),
        Grip(lambda X: X[:, 1] < 1e-9, 0.0, velocity=(0.0, -0.05)),
    ]
    scene = Scene(
        body,
        NeoHookean(E=2.0e6, nu=0.3, density=1000.0),
        BackwardEuler(rtol=1e-10),
        dt=0.1,
        grips=grips,
        pc="lu",
        fracture=fr,
    )
    for _ in range(8):  # it cracks at step 3 and is through at step 7
        scene.step()
    own = body.local.owned & (body.state.mask != 0)
    cut = np.concatenate(comm.allgather(body.local.cell_gid[own]))
    events = [(e.step, e.cut_cells, e.fragments) for e in fr.events]
    return sorted(cut.tolist()), body.summary()["fragments"], events


@pytest.mark.mpi(2, 3)
def test_user_scene_cracks_the_same_on_any_number_of_ranks(comm, assert_all):
    if comm.size == 1:
        pytest.skip("compares a 1-rank run with this run: needs several ranks")
    ref = _user_scene(MPI.COMM_SELF) if comm.rank == 0 else None
    ref = comm.bcast(ref, root=0)
    got = _user_scene(comm)
    assert_all(len(ref[0]) > 0 and ref[2], f"the reference did not crack: {ref}")
    assert_all(got == ref, f"{comm.size} ranks: {got} != 1 rank: {ref}")
