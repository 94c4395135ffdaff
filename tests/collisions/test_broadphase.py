"""Broad phase against brute force, and the whole-surface CCD."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vnode_dolfinx.collisions import broadphase as bp
from vnode_dolfinx.collisions import ccd
from vnode_dolfinx.collisions.continuous import build_queries, surface_ccd
from vnode_dolfinx.core.meshgen import sheet_triangles, torus_triangles

pytestmark = pytest.mark.serial  # arrays only: no communicator (tests/conftest.py)


def lexsorted(p):
    return p[np.lexsort((p[:, 1], p[:, 0]))]


def random_boxes(rng, n, scale, size):
    c = rng.random((n, 3)) * scale
    return c, c + rng.random((n, 3)) * size


@pytest.mark.parametrize("seed", range(12))
def test_aabb_overlaps_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(1, 400, size=2)
    la, ha = random_boxes(rng, n, rng.choice([1.0, 10.0]), rng.choice([0.0, 0.05, 0.3, 3.0]))
    lb, hb = random_boxes(rng, m, 1.0, rng.choice([0.0, 0.05, 0.3]))
    if seed % 3 == 0:  # snap to a lattice: touching faces, edges and corners
        la, lb = np.round(la * 8) / 8, np.round(lb * 8) / 8
        ha, hb = np.maximum(la, np.round(ha * 8) / 8), np.maximum(lb, np.round(hb * 8) / 8)
    ref = bp.brute_force_overlaps(la, ha, lb, hb)
    assert np.array_equal(bp.aabb_overlaps(la, ha, lb, hb), ref)
    assert np.array_equal(bp.aabb_overlaps(la, ha), bp.brute_force_overlaps(la, ha))
    # any cell size gives the same set
    for h in (0.01, 0.3, 5.0):
        got = bp.aabb_overlaps(la, ha, cell_size=h)
        assert np.array_equal(got, bp.brute_force_overlaps(la, ha))


def test_aabb_overlaps_degenerate_sets():
    empty = np.zeros((0, 3))
    one = np.zeros((1, 3))
    assert bp.aabb_overlaps(empty, empty).shape == (0, 2)
    assert bp.aabb_overlaps(one, one).shape == (0, 2)
    assert bp.aabb_overlaps(one, one, one, one).tolist() == [[0, 0]]
    same = np.zeros((5, 3))  # five identical points
    assert len(bp.aabb_overlaps(same, same)) == 10
    # one huge box among many small ones (tested directly, not hashed)
    rng = np.random.default_rng(1)
    lo, hi = random_boxes(rng, 300, 1.0, 0.01)
    lo[7], hi[7] = -5.0, 5.0
    assert np.array_equal(bp.aabb_overlaps(lo, hi), bp.brute_force_overlaps(lo, hi))
    ref = bp.brute_force_overlaps(lo[:50], hi[:50], lo, hi)
    assert np.array_equal(bp.aabb_overlaps(lo[:50], hi[:50], lo, hi), ref)


def perturbed_torus(rng, nu, nv, motion):
    x, f = torus_triangles(nu, nv)
    x = x + 0.02 * rng.standard_normal(x.shape)
    return f, x, x + motion * rng.standard_normal(x.shape)


@pytest.mark.parametrize("seed", range(8))
def test_candidates_equal_brute_force(seed):
    rng = np.random.default_rng(seed)
    nu, nv = rng.integers(6, 30), rng.integers(4, 14)
    f, x0, x1 = perturbed_torus(rng, nu, nv, rng.choice([0.0, 0.05, 0.3]))
    inflation = rng.choice([0.0, 0.01])
    c = bp.candidates(f, x0, x1, inflation=inflation)
    r = bp.brute_force_candidates(f, x0, x1, inflation=inflation)
    assert np.array_equal(lexsorted(c.vf), r.vf)
    assert np.array_equal(lexsorted(c.ee), r.ee)
    assert np.array_equal(c.edges, r.edges)
    # no pair shares a vertex
    assert not (f[c.vf[:, 1]] == c.vf[:, :1]).any()
    ea, eb = c.edges[c.ee[:, 0]], c.edges[c.ee[:, 1]]
    assert not (ea[:, :, None] == eb[:, None, :]).any()
    assert (c.ee[:, 0] < c.ee[:, 1]).all()


def test_candidates_triangle_soup_and_static():
    rng = np.random.default_rng(5)
    x0 = rng.random((300, 3))
    f = rng.permutation(300).reshape(100, 3)  # disjoint triangles
    x1 = x0 + 0.05 * rng.standard_normal(x0.shape)
    for b in (x1, None):
        c = bp.candidates(f, x0, b)
        r = bp.brute_force_candidates(f, x0, b)
        assert np.array_equal(lexsorted(c.vf), r.vf) and np.array_equal(lexsorted(c.ee), r.ee)


def test_candidates_skip_unused_vertices():
    x, f = sheet_triangles(3)
    x = np.vstack([x, [[0.5, 0.5, 0.0]]])  # a vertex on the sheet but in no face
    c = bp.candidates(f, x, x)
    assert (c.vf[:, 0] < len(x) - 1).all()


def test_bad_input():
    x, f = sheet_triangles(2)
    with pytest.raises(ValueError, match="x0 must have shape"):
        bp.candidates(f, x[:, :2], x[:, :2])
    with pytest.raises(ValueError, match="x1 must have the shape"):
        bp.candidates(f, x, x[:-1])
    bad = x.copy()
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match="x1 has NaN.*vertex 4"):
        bp.candidates(f, x, bad)
    with pytest.raises(ValueError, match="face 3 .* outside"):
        g = f.copy()
        g[3, 1] = len(x)
        bp.candidates(g, x, x)
    with pytest.raises(ValueError, match="repeats a vertex"):
        g = f.copy()
        g[0, 1] = g[0, 0]
        bp.candidates(g, x, x)
    with pytest.raises(ValueError, match="integers"):
        bp.candidates(f.astype(float), x, x)
    with pytest.raises(ValueError, match="inflation"):
        bp.candidates(f, x, x, inflation=-1.0)
    with pytest.raises(ValueError, match="edge 0"):
        bp.candidates(f, x, x, edges=[[0, 0]])
    with pytest.raises(ValueError, match="lo > hi"):
        bp.aabb_overlaps(np.ones((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        bp.aabb_overlaps(np.ones((2, 2)), np.ones((2, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        bp.aabb_overlaps(np.full((2, 3), np.nan), np.ones((2, 3)))
    with pytest.raises(ValueError, match="cell_size"):
        bp.aabb_overlaps(np.zeros((2, 3)), np.ones((2, 3)), cell_size=0.0)


# ------------------------------------------------------------------ surface CCD


def test_surface_ccd_falling_sheet():
    """A sheet falls from z = 1 through a sheet at z = 0 (offset so vertices hit faces)."""
    xa, fa = sheet_triangles(4)
    xb, fb = sheet_triangles(4, z=1.0)
    xb[:, :2] += 0.1  # offset in the plane
    x0 = np.vstack([xa, xb])
    faces = np.vstack([fa, fb + len(xa)])
    x1 = x0.copy()
    x1[len(xa) :, 2] -= 2.0  # falls to z = -1: crosses z = 0 at t = 1/2
    res = surface_ccd(faces, x0, x1)
    assert len(res.vf) > 0 and len(res.ee) > 0
    assert 0.5 - 1e-6 <= res.toi <= 0.5
    assert np.all((res.vf_toi >= 0.5 - 1e-6) & (res.vf_toi <= 0.5))
    # every reported vertex-face pair involves one vertex of each sheet
    top = res.vf[:, 0] >= len(xa)
    assert np.array_equal(top, faces[res.vf[:, 1], 0] < len(xa))


def test_surface_ccd_no_motion_no_collision():
    x, f = torus_triangles(20, 10)
    res = surface_ccd(f, x, x)
    assert res.vf.shape == (0, 2) and res.ee.shape == (0, 2) and res.toi == np.inf
    assert res.num_candidates[0] > 0  # neighbours overlap as boxes, never as geometry


def test_surface_ccd_equals_all_pairs():
    """On a small self-intersecting motion, the pipeline equals CCD of all pairs."""
    rng = np.random.default_rng(3)
    f, x0, x1 = perturbed_torus(rng, 10, 6, 0.3)
    res = surface_ccd(f, x0, x1)
    e = bp.surface_edges(f)
    # all pairs not sharing a vertex
    nv, nf, ne = len(x0), len(f), len(e)
    v, fi = np.meshgrid(np.arange(nv), np.arange(nf), indexing="ij")
    vf = np.stack((v.ravel(), fi.ravel()), axis=1)
    vf = vf[~(f[vf[:, 1]] == vf[:, :1]).any(axis=1)]
    i, j = np.triu_indices(ne, 1)
    ee = np.stack((i, j), axis=1)
    ee = ee[~(e[i][:, :, None] == e[j][:, None, :]).any(axis=(1, 2))]
    allc = bp.Candidates(vf=vf, ee=ee, edges=e)
    q = build_queries(allc, f, x0, x1)
    hv = ccd.vertex_face(q[0], q[1]).hit
    he = ccd.edge_edge(q[2], q[3]).hit
    assert hv.sum() > 0 and he.sum() > 0
    assert np.array_equal(lexsorted(res.vf), lexsorted(vf[hv]))
    assert np.array_equal(lexsorted(res.ee), lexsorted(ee[he]))


def test_surface_ccd_min_distance_and_bad_input():
    xa, fa = sheet_triangles(2)
    xb, fb = sheet_triangles(2, z=0.05)
    x0 = np.vstack([xa, xb])
    faces = np.vstack([fa, fb + len(xa)])
    assert surface_ccd(faces, x0, x0).toi == np.inf
    res = surface_ccd(faces, x0, x0, min_distance=0.1)
    assert res.toi == 0.0
    with pytest.raises(ValueError, match="min_distance"):
        surface_ccd(faces, x0, x0, min_distance=-1.0)
    with pytest.raises(ValueError, match="NaN"):
        bad = x0.copy()
        bad[0, 0] = np.nan
        surface_ccd(faces, bad, x0)


@pytest.mark.parametrize("key_bits", [62, 26, 22])
def test_coarsened_columns_equal_brute_force(monkeypatch, key_bits):
    """Too few bits for the packed sort keys coarsens the columns (down to a single one
    here) and gives the same set; too many boxes for a single column is a clear error."""
    monkeypatch.setattr(bp, "_KEY_BITS", key_bits)
    rng = np.random.default_rng(11)
    la, ha = random_boxes(rng, 500, 1.0, 0.08)
    lb, hb = random_boxes(rng, 300, 1.0, 0.03)
    assert np.array_equal(bp.aabb_overlaps(la, ha), bp.brute_force_overlaps(la, ha))
    assert np.array_equal(bp.aabb_overlaps(la, ha, lb, hb), bp.brute_force_overlaps(la, ha, lb, hb))
    f, x0, x1 = perturbed_torus(rng, 16, 8, 0.05)
    c, r = bp.candidates(f, x0, x1), bp.brute_force_candidates(f, x0, x1)
    assert np.array_equal(lexsorted(c.vf), r.vf) and np.array_equal(lexsorted(c.ee), r.ee)
    monkeypatch.setattr(bp, "_KEY_BITS", 10)
    with pytest.raises(ValueError, match="too many boxes"):
        bp.aabb_overlaps(la, ha)


def test_ordinals_are_exact():
    """Ranks keep order and equality exactly, also for values closer than any
    quantisation of the range would resolve (and -0.0 == 0.0)."""
    v = np.array([1.0, np.nextafter(1.0, 2.0), -0.0, 0.0, 1e300, -1e-300, 1.0, 5e-324])
    r, table = bp._ordinals(v)
    assert np.array_equal(table[r], v)
    assert np.array_equal(r[:, None] < r[None, :], v[:, None] < v[None, :])
    assert np.array_equal(r[:, None] == r[None, :], v[:, None] == v[None, :])
    # boxes a rounding apart: apart, not touching
    lo = np.array([[0.0, 0.0, 0.0], [np.nextafter(1.0, 2.0), 0.0, 0.0]])
    hi = lo + np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    assert bp.aabb_overlaps(lo, hi).shape == (0, 2)
    lo[1, 0] = 1.0
    assert bp.aabb_overlaps(lo, hi).tolist() == [[0, 1]]


def test_touching_lattice():
    """Unit cubes on a lattice touch along faces, edges and corners (every closed
    contact counts)."""
    g = np.stack(np.meshgrid(*[np.arange(6.0)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    lo, hi = g, g + 1.0
    got = bp.aabb_overlaps(lo, hi)
    assert np.array_equal(got, bp.brute_force_overlaps(lo, hi))
    # every pair of cubes at most one step apart along each axis: 13 directions
    steps = [d for d in itertools.product((-1, 0, 1), repeat=3) if d > (0, 0, 0)]
    assert len(got) == sum(np.prod([6 - abs(k) for k in d]) for d in steps)
    shifted = lo + 1e-12  # just apart from the originals' upper faces (not touching)
    ref = bp.brute_force_overlaps(lo, hi, shifted + 1.0, shifted + 2.0)
    assert np.array_equal(bp.aabb_overlaps(lo, hi, shifted + 1.0, shifted + 2.0), ref)


def test_bimodal_box_sizes(monkeypatch):
    """Many huge boxes among small ones: the coarse-grid path equals brute force."""
    monkeypatch.setattr(bp, "_DIRECT_MAX", 8)
    rng = np.random.default_rng(2)
    lo, hi = random_boxes(rng, 1500, 10.0, 0.01)
    big = rng.random(1500) < 0.1
    hi[big] = lo[big] + 5.0 + rng.random((big.sum(), 3)) * 5.0
    hi[:20] = lo[:20] + 40.0  # a few huge even at the coarse scale
    calls = []
    inner = bp._big_pairs
    monkeypatch.setattr(bp, "_big_pairs", lambda *a: calls.append(a[0].lo.shape[1]) or inner(*a))
    assert np.array_equal(bp.aabb_overlaps(lo, hi), bp.brute_force_overlaps(lo, hi))
    assert np.array_equal(
        bp.aabb_overlaps(lo[:700], hi[:700], lo[700:], hi[700:]),
        bp.brute_force_overlaps(lo[:700], hi[:700], lo[700:], hi[700:]),
    )
    assert max(calls) > 8  # the coarse grid was used


@pytest.mark.parametrize("dense", [0.0, 0.6, 2.0])
@pytest.mark.parametrize("one_word", [True, False])
def test_pair_words_equal_brute_force(monkeypatch, one_word, dense):
    """The one-word test (column-local ranks, with flat or per-axis column tables) and
    the two-word test (global ranks), with self pairs by slices all the way, for the
    long ranges only, or never, give the brute-force set on lattices of touching
    boxes, random boxes and tori; the path taken is the one asked for."""
    monkeypatch.setattr(bp, "_ONE_WORD", one_word)
    monkeypatch.setattr(bp, "_DENSE", dense)
    used = []
    inner = bp._words
    monkeypatch.setattr(bp, "_words", lambda *a: used.append(a[3]) or inner(*a))
    rng = np.random.default_rng(4)
    g = np.stack(np.meshgrid(*[np.arange(5.0)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    lo, hi = random_boxes(rng, 600, 10.0, 2e-3)
    lo[::3] = hi[::3]  # points among tiny boxes
    for la, ha, h in ((g, g + 1.0, None), (g, g + 0.5, 0.3), (lo, hi, None), (lo, hi, 1e-3)):
        got = bp.aabb_overlaps(la, ha, cell_size=h)
        assert np.array_equal(got, bp.brute_force_overlaps(la, ha))
        got = bp.aabb_overlaps(la[::2], ha[::2], la[1::2], ha[1::2], cell_size=h)
        assert np.array_equal(got, bp.brute_force_overlaps(la[::2], ha[::2], la[1::2], ha[1::2]))
    f, x0, x1 = perturbed_torus(rng, 20, 9, 0.05)
    c, r = bp.candidates(f, x0, x1), bp.brute_force_candidates(f, x0, x1)
    assert np.array_equal(lexsorted(c.vf), r.vf) and np.array_equal(lexsorted(c.ee), r.ee)
    if one_word:
        assert all(s is not None for s in used)
        assert {s[2] for s in used} == {True, False}  # flat tables, and per axis (1e-3)
    else:
        assert all(s is None for s in used)


def test_one_word_limit_falls_back(monkeypatch):
    """Columns spanning more ranks than the local fields hold use the two-word test."""
    monkeypatch.setattr(bp, "_G1", 4)
    used = []
    inner = bp._words
    monkeypatch.setattr(bp, "_words", lambda *a: used.append(a[3]) or inner(*a))
    rng = np.random.default_rng(6)
    lo, hi = random_boxes(rng, 400, 1.0, 0.1)
    assert np.array_equal(bp.aabb_overlaps(lo, hi), bp.brute_force_overlaps(lo, hi))
    assert used and all(s is None for s in used)


def test_extreme_coordinates(recwarn):
    """Ranges that overflow a float subtraction, denormal boxes and one box spanning
    nearly all of float64: the same set as brute force, without warnings."""
    rng = np.random.default_rng(8)
    lo = rng.random((60, 3)) * 1e308 * rng.choice([-1.0, 1.0], (60, 3))
    hi = np.maximum(lo, lo * (1.0 + 1e-3 * rng.random((60, 3))))
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    lo[0], hi[0] = -1.7e308, 1.7e308
    assert np.array_equal(bp.aabb_overlaps(lo, hi), bp.brute_force_overlaps(lo, hi))
    lo = rng.random((200, 3)) * 1e-310
    hi = lo + rng.random((200, 3)) * 1e-311
    assert np.array_equal(bp.aabb_overlaps(lo, hi), bp.brute_force_overlaps(lo, hi))
    x = rng.random((30, 3)) * 1e300
    f = np.arange(30).reshape(10, 3)
    c, r = bp.candidates(f, x, -x), bp.brute_force_candidates(f, x, -x)
    assert np.array_equal(lexsorted(c.vf), r.vf) and np.array_equal(lexsorted(c.ee), r.ee)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
