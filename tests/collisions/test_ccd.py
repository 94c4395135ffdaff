"""Continuous collision detection: sample queries with exact ground truth, constructed
cases with a known time of impact, symmetries and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vnode_dolfinx.collisions import ccd
from vnode_dolfinx.collisions.samples import load_sample_queries

pytestmark = pytest.mark.serial  # arrays only: no communicator (tests/conftest.py)

SAMPLES = Path(__file__).parents[2] / ".." / "shared" / "data" / "ccd-sample-queries"

#: False positives measured on the sample data (tolerance 1e-6); the tests allow a
#: little slack so that a harmless change of the split heuristic does not fail them,
#: while a real loss of tightness does. Ground truth has 435 collisions in 7,279.
FP_BOUND = {"vertex-face": 100, "edge-edge": 140}

TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def vf_query(p0, p1, tri0=TRI, tri1=None):
    """One vertex-face query ``(1, 4, 3)`` at t0 and t1 (static triangle by default)."""
    tri1 = tri0 if tri1 is None else tri1
    x0 = np.vstack([np.asarray(p0, float)[None], np.asarray(tri0, float)])[None]
    x1 = np.vstack([np.asarray(p1, float)[None], np.asarray(tri1, float)])[None]
    return x0, x1


def ee_query(a0, a1, b0, b1):
    """One edge-edge query from edge a ``(2, 3)`` and edge b ``(2, 3)`` at t0 and t1."""
    x0 = np.vstack([a0, b0]).astype(float)[None]
    x1 = np.vstack([a1, b1]).astype(float)[None]
    return x0, x1


# ----------------------------------------------------------------------------- samples


@pytest.fixture(scope="module", params=["vertex-face", "edge-edge"])
def samples(request):
    if not SAMPLES.is_dir():
        pytest.skip(f"CCD sample queries not found at {SAMPLES.resolve()} (../shared/data)")
    kind = request.param
    data = load_sample_queries(SAMPLES, kind)
    fn = ccd.vertex_face if kind == "vertex-face" else ccd.edge_edge
    return kind, data, fn


def test_sample_queries_no_false_negatives(samples, record_property):
    kind, data, fn = samples
    res = fn(data.x0, data.x1)
    fn_mask = data.truth & ~res.hit
    fp_mask = ~data.truth & res.hit
    record_property(f"{kind}_false_positives", int(fp_mask.sum()))
    print(
        f"{kind}: {data.truth.size} queries, {int(data.truth.sum())} collide, "
        f"false negatives {int(fn_mask.sum())}, false positives {int(fp_mask.sum())}"
    )
    assert not fn_mask.any(), (
        f"{kind}: false negatives in scenes {sorted(set(data.scene[fn_mask]))}, "
        f"queries {np.flatnonzero(fn_mask)[:10]}"
    )
    assert fp_mask.sum() <= FP_BOUND[kind]
    assert np.all(np.isfinite(res.toi) == res.hit)
    assert np.all((res.toi[res.hit] >= 0.0) & (res.toi[res.hit] <= 1.0))
    assert not ccd.ccd_stats().budget_exhausted.any()


def test_sample_scenes_all_present(samples):
    kind, data, _ = samples
    assert len(set(data.scene)) == 11
    total = {"vertex-face": 3085, "edge-edge": 4194}[kind]
    assert data.truth.size == total


def test_sample_queries_symmetries(samples):
    """Relabelling the points of a query (same geometry) never loses a collision."""
    kind, data, fn = samples
    truth = data.truth
    if kind == "vertex-face":
        perm = [0, 2, 3, 1]  # rotate the triangle's vertices
    else:
        perm = [3, 2, 1, 0]  # swap the edges and reverse both
    res = fn(data.x0[:, perm], data.x1[:, perm])
    assert not (truth & ~res.hit).any()


def test_sample_time_reversal(samples):
    """Time reversal: a hit of the query is a hit of the reversed query too."""
    kind, data, fn = samples
    fwd = fn(data.x0, data.x1)
    bwd = fn(data.x1, data.x0)
    assert not (data.truth & ~bwd.hit).any()
    # both directions report contact exactly on the same true collisions
    assert np.array_equal(fwd.hit & data.truth, bwd.hit & data.truth)


# ------------------------------------------------------------------- vertex-face cases


@pytest.mark.parametrize(
    "p0, p1, toi",
    [
        ([0.25, 0.25, 1.0], [0.25, 0.25, -1.0], 0.5),  # through the interior at t = 1/2
        ([0.25, 0.25, 0.0], [0.25, 0.25, 1.0], 0.0),  # touching at t = 0, leaving
        ([0.25, 0.25, 1.0], [0.25, 0.25, 0.0], 1.0),  # touching exactly at t = 1
        ([0.5, 0.0, 1.0], [0.5, 0.0, -1.0], 0.5),  # through the midpoint of edge f0 f1
        ([0.5, 0.5, 1.0], [0.5, 0.5, -1.0], 0.5),  # through the midpoint of edge f1 f2
        ([0.0, 0.5, 1.0], [0.0, 0.5, -1.0], 0.5),  # through the midpoint of edge f0 f2
        ([1.0, 0.0, 1.0], [1.0, 0.0, -3.0], 0.25),  # through the vertex f1
        ([0.0, 0.0, -1.0], [0.0, 0.0, 1.0], 0.5),  # through the vertex f0, from below
        ([0.0, 1.0, 0.5], [0.0, 1.0, -0.5], 0.5),  # through the vertex f2
        ([-1.0, 0.25, 0.0], [1.0, 0.25, 0.0], 0.5),  # coplanar: enters across edge f0 f2
        ([0.25, 0.25, 0.0], [0.5, 0.25, 0.0], 0.0),  # coplanar: sliding inside
        ([2.0, -1.0, 0.0], [-2.0, 3.0, 0.0], 0.25),  # coplanar: along the line x + y = 1
        ([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.5),  # coplanar: along edge f0 f1 to f0
    ],
)
def test_vertex_face_known_toi(p0, p1, toi):
    res = ccd.vertex_face(*vf_query(p0, p1))
    assert res.hit[0]
    assert res.toi[0] <= toi  # a lower bound ...
    assert res.toi[0] >= toi - 1e-6  # ... and a tight one


@pytest.mark.parametrize(
    "p0, p1",
    [
        ([0.5 + 1e-4, 0.5 + 1e-4, 1.0], [0.5 + 1e-4, 0.5 + 1e-4, -1.0]),  # beside edge f1 f2
        ([1.0 + 1e-4, 0.0, 1.0], [1.0 + 1e-4, 0.0, -1.0]),  # beside vertex f1
        ([-1e-4, 0.5, 1.0], [-1e-4, 0.5, -1.0]),  # beside edge f0 f2
        ([0.25, 0.25, 1.0], [0.25, 0.25, 1e-4]),  # stops short of the face
        ([0.25, 0.25, 1e-4], [0.25, 0.25, 1.0]),  # starts just above and leaves
        ([-1.0, 2.0, 0.0], [1.0, 2.0, 0.0]),  # coplanar, misses
        ([-1.0, -1e-4, 0.0], [2.0, -1e-4, 0.0]),  # coplanar, grazes edge f0 f1 at 1e-4
        ([0.25, 0.25, 1.0], [0.25, 0.25, 1.0]),  # resting above
    ],
)
def test_vertex_face_near_misses(p0, p1):
    res = ccd.vertex_face(*vf_query(p0, p1))
    assert not res.hit[0]
    assert res.toi[0] == np.inf


#: Places on the triangle TRI: interior, the three edge midpoints, the three vertices.
FACE_PLACES = {
    "interior": [0.25, 0.25, 0.0],
    "edge f0f1": [0.5, 0.0, 0.0],
    "edge f1f2": [0.5, 0.5, 0.0],
    "edge f2f0": [0.0, 0.5, 0.0],
    "vertex f0": [0.0, 0.0, 0.0],
    "vertex f1": [1.0, 0.0, 0.0],
    "vertex f2": [0.0, 1.0, 0.0],
}
#: Motions along the normal with contact at t* (start and end heights above the face).
NORMAL_MOTIONS = {0.0: (0.0, 1.0), 0.5: (1.0, -1.0), 1.0: (1.0, 0.0)}


@pytest.mark.parametrize("t_star", sorted(NORMAL_MOTIONS))
@pytest.mark.parametrize("place", sorted(FACE_PLACES))
def test_vertex_face_contact_at_every_place_and_end_time(place, t_star):
    """Contact exactly at t = 0, 1/2 and 1, in the interior, on every edge and vertex;
    the same motion shifted off the closed face by 1e-4 is a miss."""
    z0, z1 = NORMAL_MOTIONS[t_star]
    c = np.asarray(FACE_PLACES[place])
    res = ccd.vertex_face(*vf_query(c + [0, 0, z0], c + [0, 0, z1]))
    assert res.hit[0]
    assert t_star - 1e-6 <= res.toi[0] <= t_star
    # off the face: away from the centroid, in the plane
    out = c + 1e-4 * (c - [1 / 3, 1 / 3, 0.0]) / np.linalg.norm(c - [1 / 3, 1 / 3, 0.0])
    if place != "interior":
        assert not ccd.vertex_face(*vf_query(out + [0, 0, z0], out + [0, 0, z1])).hit[0]


@pytest.mark.parametrize("t_star", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("ua, vb", [(0.0, 0.0), (1.0, 1.0), (0.0, 0.5), (0.5, 1.0), (0.5, 0.5)])
def test_edge_edge_contact_at_ends_and_end_times(ua, vb, t_star):
    """Edge a (along x) meets edge b (along y) at a's point ua and b's point vb, exactly
    at t = 0, 1/2 or 1 (endpoints of one or both edges included)."""
    a = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    b = b + (a[0] + ua * (a[1] - a[0])) - (b[0] + vb * (b[1] - b[0]))  # touch at t*
    z0, z1 = NORMAL_MOTIONS[t_star]
    lift0, lift1 = np.array([0, 0, z0]), np.array([0, 0, z1])
    res = ccd.edge_edge(*ee_query(a + lift0, a + lift1, b, b))
    assert res.hit[0]
    assert t_star - 1e-6 <= res.toi[0] <= t_star
    # edge b moved 1e-4 beyond the end it touches (or sideways): a miss
    shift = np.array([0.0, 1e-4 if vb == 0.0 else -1e-4, 0.0]) if vb in (0.0, 1.0) else None
    if shift is not None:
        assert not ccd.edge_edge(*ee_query(a + lift0, a + lift1, b + shift, b + shift)).hit[0]


def test_vertex_face_moving_and_rotating_triangle():
    # triangle falls through a resting point; a tilted triangle sweeps a point
    x0, x1 = vf_query([0.2, 0.2, 0.0], [0.2, 0.2, 0.0], TRI + [0, 0, 1.0], TRI - [0, 0, 3.0])
    res = ccd.vertex_face(x0, x1)
    assert res.hit[0] and 0.25 - 1e-6 <= res.toi[0] <= 0.25
    # the triangle's corner f2 rises through z = 0.5 at t = 1/2: point (0, 0.5, 0.25)
    tri1 = TRI.copy()
    tri1[2, 2] = 1.0  # f2 goes from z = 0 to z = 1: the plane tilts about the x axis
    x0, x1 = vf_query([0.0, 0.5, 0.25], [0.0, 0.5, 0.25], TRI, tri1)
    res = ccd.vertex_face(x0, x1)
    assert res.hit[0] and 0.5 - 1e-6 <= res.toi[0] <= 0.5


def test_vertex_face_degenerate_triangle():
    tri = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])  # collinear: a segment
    hit = ccd.vertex_face(*vf_query([1.5, 1.0, 0.0], [1.5, -1.0, 0.0], tri)).hit[0]
    miss = ccd.vertex_face(*vf_query([2.5, 1.0, 0.0], [2.5, -1.0, 0.0], tri)).hit[0]
    assert hit and not miss
    tri = np.zeros((3, 3))  # a point
    assert ccd.vertex_face(*vf_query([-1.0, 0, 0], [1.0, 0, 0], tri)).hit[0]
    assert not ccd.vertex_face(*vf_query([-1.0, 1e-3, 0], [1.0, 1e-3, 0], tri)).hit[0]


def test_vertex_face_min_distance():
    x0, x1 = vf_query([0.25, 0.25, 1.0], [0.25, 0.25, 0.01])
    assert not ccd.vertex_face(x0, x1).hit[0]
    res = ccd.vertex_face(x0, x1, min_distance=0.02)
    assert res.hit[0]
    # at distance 0.02: z(t) = 1 - 0.99 t = 0.02 -> t = 0.98 / 0.99
    assert 0.98 / 0.99 - 1e-5 <= res.toi[0] <= 0.98 / 0.99
    assert not ccd.vertex_face(x0, x1, min_distance=0.005).hit[0]


# --------------------------------------------------------------------- edge-edge cases


@pytest.mark.parametrize(
    "a0, a1, b0, b1, toi",
    [
        # a along x falls through b along y: crossing at the midpoints at t = 1/2
        (
            [[0, 0.5, 1], [1, 0.5, 1]],
            [[0, 0.5, -1], [1, 0.5, -1]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            0.5,
        ),
        # crossing at an endpoint of b
        (
            [[0, 0, 1], [1, 0, 1]],
            [[0, 0, -1], [1, 0, -1]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            0.5,
        ),
        # endpoint meets endpoint
        (
            [[0, 0, 1], [1, 0, 1]],
            [[0, 0, -1], [1, 0, -1]],
            [[1, 0, 0], [1, 1, 0]],
            [[1, 0, 0], [1, 1, 0]],
            0.5,
        ),
        # touching at t = 0, separating
        (
            [[0, 0.5, 0], [1, 0.5, 0]],
            [[0, 0.5, 1], [1, 0.5, 1]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            0.0,
        ),
        # touching exactly at t = 1
        (
            [[0, 0.5, 1], [1, 0.5, 1]],
            [[0, 0.5, 0], [1, 0.5, 0]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            1.0,
        ),
        # parallel edges, overlapping, meet (collinear) at t = 1/2
        (
            [[0, 0, 1], [1, 0, 1]],
            [[0, 0, -1], [1, 0, -1]],
            [[0.5, 0, 0], [1.5, 0, 0]],
            [[0.5, 0, 0], [1.5, 0, 0]],
            0.5,
        ),
        # parallel edges meeting end to end
        (
            [[0, 0, 1], [1, 0, 1]],
            [[0, 0, -1], [1, 0, -1]],
            [[1, 0, 0], [2, 0, 0]],
            [[1, 0, 0], [2, 0, 0]],
            0.5,
        ),
        # coplanar (z = 0): a sweeps across b along x
        (
            [[-1, 0, 0], [-1, 1, 0]],
            [[1, 0, 0], [1, 1, 0]],
            [[0, 0.5, 0], [0, 2, 0]],
            [[0, 0.5, 0], [0, 2, 0]],
            0.5,
        ),
        # coplanar and collinear: a slides along its line into b
        (
            [[-3, 0, 0], [-2, 0, 0]],
            [[1, 0, 0], [2, 0, 0]],
            [[0, 0, 0], [1, 0, 0]],
            [[0, 0, 0], [1, 0, 0]],
            0.5,
        ),
        # both move: a down, b up, meeting at t = 1/4
        (
            [[0, 0.5, 1], [1, 0.5, 1]],
            [[0, 0.5, -1], [1, 0.5, -1]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            [[0.5, 0, 2], [0.5, 1, 2]],
            0.25,
        ),
        # a degenerate edge (a point) hits b's interior
        (
            [[0.5, 0.5, 1], [0.5, 0.5, 1]],
            [[0.5, 0.5, -1], [0.5, 0.5, -1]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            0.5,
        ),
    ],
)
def test_edge_edge_known_toi(a0, a1, b0, b1, toi):
    res = ccd.edge_edge(*ee_query(a0, a1, b0, b1))
    assert res.hit[0]
    assert toi - 1e-6 <= res.toi[0] <= toi


@pytest.mark.parametrize(
    "a0, a1, b0, b1",
    [
        # passes just beyond b's endpoint
        (
            [[0, 0, 1], [1, 0, 1]],
            [[0, 0, -1], [1, 0, -1]],
            [[0.5, 1e-4, 0], [0.5, 1, 0]],
            [[0.5, 1e-4, 0], [0.5, 1, 0]],
        ),
        # parallel edges, disjoint along their line
        (
            [[0, 0, 1], [1, 0, 1]],
            [[0, 0, -1], [1, 0, -1]],
            [[1 + 1e-4, 0, 0], [2, 0, 0]],
            [[1 + 1e-4, 0, 0], [2, 0, 0]],
        ),
        # parallel edges passing each other 1e-4 apart
        (
            [[0, 0, 1], [1, 0, 1]],
            [[0, 0, -1], [1, 0, -1]],
            [[0, 1e-4, 0], [1, 1e-4, 0]],
            [[0, 1e-4, 0], [1, 1e-4, 0]],
        ),
        # stops short
        (
            [[0, 0.5, 1], [1, 0.5, 1]],
            [[0, 0.5, 1e-4], [1, 0.5, 1e-4]],
            [[0.5, 0, 0], [0.5, 1, 0]],
            [[0.5, 0, 0], [0.5, 1, 0]],
        ),
        # coplanar, never overlapping
        (
            [[-1, 0, 0], [-1, 1, 0]],
            [[1, 0, 0], [1, 1, 0]],
            [[0, 1 + 1e-4, 0], [0, 2, 0]],
            [[0, 1 + 1e-4, 0], [0, 2, 0]],
        ),
        # skew and static
        (
            [[0, 0, 1], [1, 0, 1]],
            [[0, 0, 1], [1, 0, 1]],
            [[0.5, -1, 0], [0.5, 1, 0]],
            [[0.5, -1, 0], [0.5, 1, 0]],
        ),
    ],
)
def test_edge_edge_near_misses(a0, a1, b0, b1):
    res = ccd.edge_edge(*ee_query(a0, a1, b0, b1))
    assert not res.hit[0]
    assert res.toi[0] == np.inf


def test_edge_edge_min_distance():
    q = ee_query(
        [[0, 0.5, 1], [1, 0.5, 1]],
        [[0, 0.5, 0.01], [1, 0.5, 0.01]],
        [[0.5, 0, 0], [0.5, 1, 0]],
        [[0.5, 0, 0], [0.5, 1, 0]],
    )
    assert not ccd.edge_edge(*q).hit[0]
    res = ccd.edge_edge(*q, min_distance=0.02)
    assert res.hit[0] and 0.98 / 0.99 - 1e-5 <= res.toi[0] <= 0.98 / 0.99


# ------------------------------------------------------------------ property tests

dyadic = st.integers(-64, 64).map(lambda k: k / 32.0)  # exact in float64
times = st.sampled_from([0.0, 0.25, 0.5, 0.75, 1.0])
weights = st.sampled_from([0.0, 0.25, 0.5, 0.75, 1.0])


@settings(max_examples=30, deadline=None)
@given(
    tri=st.lists(st.lists(dyadic, min_size=3, max_size=3), min_size=3, max_size=3),
    vel=st.lists(st.lists(dyadic, min_size=3, max_size=3), min_size=4, max_size=4),
    ts=times,
    u=weights,
    v=weights,
)
def test_vertex_face_constructed_contacts(tri, vel, ts, u, v):
    """Exact dyadic queries with a contact at a known time are hits with toi <= t*."""
    if u + v > 1.0:
        u, v = u, 1.0 - u
    tri = np.asarray(tri)
    vel = np.asarray(vel)
    p = tri[0] + u * (tri[1] - tri[0]) + v * (tri[2] - tri[0])  # exact: dyadic
    pts = np.vstack([p[None], tri])  # positions at t*
    x0 = pts - ts * vel
    x1 = pts + (1.0 - ts) * vel
    res = ccd.vertex_face(x0[None], x1[None])
    assert res.hit[0]
    assert res.toi[0] <= ts


@settings(max_examples=30, deadline=None)
@given(
    ends=st.lists(st.lists(dyadic, min_size=3, max_size=3), min_size=3, max_size=3),
    vel=st.lists(st.lists(dyadic, min_size=3, max_size=3), min_size=4, max_size=4),
    ts=times,
    u=weights,
    v=weights,
)
def test_edge_edge_constructed_contacts(ends, vel, ts, u, v):
    """Edge b is placed through the point at u on edge a, at time t*."""
    ends = np.asarray(ends)
    a0, a1, d = ends
    c = a0 + u * (a1 - a0)  # contact point, exact
    if v == 1.0:
        b0, b1 = c - d, c
    else:  # c = b0 + v (b1 - b0) with b1 - b0 = d / (1 - v) scaled to stay dyadic
        b0 = c - v * 4.0 * d
        b1 = b0 + 4.0 * d
    pts = np.vstack([a0, a1, b0, b1])
    vel = np.asarray(vel)
    res = ccd.edge_edge((pts - ts * vel)[None], (pts + (1.0 - ts) * vel)[None])
    assert res.hit[0]
    assert res.toi[0] <= ts


def test_batch_equals_single_queries():
    rng = np.random.default_rng(7)
    x0 = rng.random((64, 4, 3))
    x1 = x0 + 0.5 * rng.standard_normal((64, 4, 3))
    for fn in (ccd.vertex_face, ccd.edge_edge):
        batch = fn(x0, x1)
        small = fn(x0, x1, chunk_size=5, boxes_per_round=3)
        assert np.array_equal(batch.hit, small.hit)
        single = [fn(x0[i : i + 1], x1[i : i + 1]) for i in range(0, 64, 9)]
        assert np.array_equal(batch.hit[::9], [s.hit[0] for s in single])
        assert np.array_equal(batch.toi[::9], [s.toi[0] for s in single])


def test_empty_batch():
    res = ccd.vertex_face(np.zeros((0, 4, 3)), np.zeros((0, 4, 3)))
    assert res.hit.shape == (0,) and res.toi.shape == (0,)


def test_budget_exhaustion_is_conservative():
    # a point resting on the face for the whole step: the zero set is a segment
    x0, x1 = vf_query([0.1, 0.1, 0.0], [0.8, 0.1, 0.0])
    res = ccd.vertex_face(x0, x1, max_checks=1)
    assert res.hit[0] and res.toi[0] == 0.0
    assert ccd.ccd_stats().budget_exhausted[0]


# ------------------------------------------------------------------------ bad input


@pytest.mark.parametrize("fn", [ccd.vertex_face, ccd.edge_edge])
def test_bad_input(fn):
    good = np.zeros((2, 4, 3))
    with pytest.raises(ValueError, match=r"shape \(n, 4, 3\)"):
        fn(np.zeros((2, 3, 3)), np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match=r"shape \(n, 4, 3\)"):
        fn(np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="same shape"):
        fn(good, np.zeros((3, 4, 3)))
    bad = good.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="x1 has NaN.*query 1"):
        fn(good, bad)
    bad[1, 2, 0] = np.inf
    with pytest.raises(ValueError, match="x0 has NaN or infinite"):
        fn(bad, good)
    bad[1, 2, 0] = 1e200
    with pytest.raises(ValueError, match="rescale"):
        fn(bad, good)
    with pytest.raises(ValueError, match="tolerance"):
        fn(good, good, tolerance=-1.0)
    with pytest.raises(ValueError, match="min_distance"):
        fn(good, good, min_distance=np.nan)
    with pytest.raises(ValueError, match="max_checks"):
        fn(good, good, max_checks=0)


@pytest.mark.parametrize("kind", ["vertex-face", "edge-edge"])
def test_constructed_contacts_batch(kind):
    """Thousands of exact dyadic queries with a contact at a known time t*."""
    rng = np.random.default_rng(42)
    n = 2000
    pts = rng.integers(-64, 65, size=(n, 4, 3)) / 32.0
    vel = rng.integers(-64, 65, size=(n, 4, 3)) / 32.0
    ts = rng.integers(0, 5, size=n) / 4.0
    u = rng.integers(0, 5, size=n) / 4.0
    v = rng.integers(0, 5, size=n) / 4.0
    if kind == "vertex-face":
        v = np.minimum(v, 1.0 - u)
        f0, f1, f2 = pts[:, 1], pts[:, 2], pts[:, 3]
        pts[:, 0] = f0 + u[:, None] * (f1 - f0) + v[:, None] * (f2 - f0)
        fn = ccd.vertex_face
    else:  # move edge b so that its point at v is edge a's point at u
        c = pts[:, 0] + u[:, None] * (pts[:, 1] - pts[:, 0])
        shift = c - (pts[:, 2] + v[:, None] * (pts[:, 3] - pts[:, 2]))
        pts[:, 2:] += shift[:, None, :]
        fn = ccd.edge_edge
    x0 = pts - ts[:, None, None] * vel
    x1 = pts + (1.0 - ts)[:, None, None] * vel
    res = fn(x0, x1)
    assert res.hit.all()
    assert np.all(res.toi <= ts)
