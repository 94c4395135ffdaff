"""Exact triangle-triangle intersection of a surface: constructed cases (crossing,
touching, coplanar, shared vertices and edges), exact predicates, brute force."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from _surfaces import cube_surface, two_cubes

from vnode_dolfinx.collisions.intersect import (
    orient3d,
    segment_triangle,
    surface_self_intersections,
    triangle_pairs_intersect,
)
from vnode_dolfinx.core.meshgen import torus_triangles

pytestmark = pytest.mark.serial  # arrays only: no communicator (tests/conftest.py)

TRI = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]


def pair(t1, t2):
    """Intersection verdict of two separate triangles ``(3, 3)``."""
    x = np.vstack((t1, t2)).astype(float)
    return bool(triangle_pairs_intersect([[0, 1, 2], [3, 4, 5]], x, [[0, 1]])[0])


@pytest.mark.parametrize(
    ("other", "expected"),
    [
        ([[0.2, 0.2, -0.5], [0.2, 0.2, 0.5], [0.3, 0.9, 0.1]], True),  # crossing
        ([[0.2, 0.2, 0.1], [0.3, 0.3, 1.0], [0.5, 0.2, 1.0]], False),  # above
        ([[0.2, 0.2, 0.0], [0.3, 0.3, 1.0], [0.5, 0.2, 1.0]], True),  # vertex on face
        ([[0.5, 0.5, 0.0], [0.6, 0.6, 1.0], [0.9, 0.5, 1.0]], True),  # vertex on edge
        ([[0.0, 0.0, 0.0], [-1.0, 0.0, 1.0], [0.0, -1.0, 1.0]], True),  # vertex on vertex
        ([[0.2, 0.2, 1e-300], [0.3, 0.3, 1.0], [0.5, 0.2, 1.0]], False),  # just above
        ([[0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 1.0]], True),  # edge lies on face
        ([[0.2, 0.2, 0.0], [0.5, 0.2, 0.0], [0.2, 0.5, 0.0]], True),  # coplanar inside
        ([[0.8, 0.8, 0.0], [2.0, 0.8, 0.0], [0.8, 2.0, 0.0]], False),  # coplanar apart
        ([[0.5, 0.5, 0.0], [2.0, 0.5, 0.0], [0.5, 2.0, 0.0]], True),  # coplanar touching
        ([[-0.5, 0.5, 0.0], [2.0, 0.5, 0.0], [0.5, 2.0, 0.0]], True),  # coplanar crossing
        ([[2.0, 0.0, -1.0], [2.0, 0.0, 1.0], [2.0, 1.0, 0.0]], False),  # far
    ],
)
def test_constructed_pairs(other, expected):
    assert pair(TRI, other) is expected
    assert pair(other, TRI) is expected  # symmetric


def test_shared_vertex_and_edge_touching_is_not_intersection():
    x = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, -1, 0.3], [-1, 0, 0.5]], float)
    f = [[0, 1, 2], [0, 3, 4]]
    assert not triangle_pairs_intersect(f, x, [[0, 1]])[0]  # touch only at vertex 0
    x[3], x[4] = [1.0, 1.0, 0.0], [0.5, -0.5, 0.0]  # coplanar, overlapping cones
    assert triangle_pairs_intersect(f, x, [[0, 1]])[0]
    x[3], x[4] = [0.3, 0.3, -1.0], [0.3, 0.3, 1.0]  # opposite edge pierces the face
    assert triangle_pairs_intersect(f, x, [[0, 1]])[0]
    # shared edge 0-1: bent (a fold of a surface) vs folded flat onto each other
    x = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 0.5, 0.1]], float)
    f = [[0, 1, 2], [1, 0, 3]]
    assert not triangle_pairs_intersect(f, x, [[0, 1]])[0]
    x[3] = [0.5, -0.5, 0.0]  # flat, other side
    assert not triangle_pairs_intersect(f, x, [[0, 1]])[0]
    x[3] = [0.5, 0.5, 0.0]  # flat, same side: overlap
    assert triangle_pairs_intersect(f, x, [[0, 1]])[0]
    # duplicated face
    assert triangle_pairs_intersect([[0, 1, 2], [2, 1, 0]], x, [[0, 1]])[0]


def test_orient3d_exact_on_near_coplanar_points():
    rng = np.random.default_rng(3)
    a, b, c = rng.random((3, 200, 3))
    u, v = rng.random((2, 200, 1))
    d = a + u * (b - a) + v * (c - a)  # on the plane up to rounding
    d += rng.choice([-1.0, 0.0, 1.0], size=(200, 1)) * 1e-17 * rng.random((200, 3))
    got = orient3d(a, b, c, d)
    for i in range(200):
        F = [[Fraction(float(t)) for t in p[i]] for p in (a, b, c, d)]
        m = [[F[k][j] - F[3][j] for j in range(3)] for k in range(3)]
        det = (
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        )
        assert got[i] == (det > 0) - (det < 0)


def test_segment_triangle_edges_and_ends():
    tri = np.array(TRI)[None].repeat(4, axis=0)
    p = np.array([[0.5, 0.5, -1.0], [0.2, 0.2, 0.0], [0.6, 0.6, -1.0], [-1.0, 0.5, 0.0]])
    q = np.array([[0.5, 0.5, 1.0], [0.2, 0.2, 1.0], [0.6, 0.6, 1.0], [2.0, 0.5, 0.0]])
    hit = segment_triangle(p, q, tri[:, 0], tri[:, 1], tri[:, 2])
    assert hit.tolist() == [True, True, False, True]


def test_closed_surfaces_do_not_self_intersect():
    x, f = torus_triangles(20, 10)
    assert len(surface_self_intersections(f, x)) == 0
    x, f = cube_surface(3)
    assert len(surface_self_intersections(f, x)) == 0


def test_interpenetrating_and_touching_cubes():
    x, f, _ = two_cubes((0.9, 0.2, 0.1))
    pairs = surface_self_intersections(f, x)
    assert len(pairs) > 0
    assert np.all(pairs[:, 0] < pairs[:, 1])
    x, f, n = two_cubes((1.0, 0.2, 0.1))  # face to face: coplanar overlap
    assert len(surface_self_intersections(f, x)) > 0
    x, f, n = two_cubes((1.0 + 1e-12, 0.2, 0.1))
    assert len(surface_self_intersections(f, x)) == 0
    ig = np.zeros(len(f), bool)
    ig[len(f) // 2 :] = True
    x, f, _ = two_cubes((0.9, 0.2, 0.1))
    assert len(surface_self_intersections(f, x, ignore=ig)) == 0


def test_matches_brute_force_on_random_soup():
    rng = np.random.default_rng(0)
    n = 60
    c = rng.random((n, 1, 3)) * 2.0
    x = (c + 0.4 * rng.standard_normal((n, 3, 3))).reshape(-1, 3)
    x = np.vstack((x, x[:30] + 1e-3))  # some faces sharing vertices with others
    f = np.arange(3 * n).reshape(-1, 3)
    f = np.vstack((f, [[0, 1, 3 * n], [4, 3 * n + 1, 3 * n + 2], [7, 8, 3 * n + 3]]))
    i, j = np.triu_indices(len(f), 1)
    every = np.stack((i, j), axis=1)
    brute = every[triangle_pairs_intersect(f, x, every)]
    got = surface_self_intersections(f, x)
    assert len(brute) > 10
    assert np.array_equal(got, brute)


def test_bad_input():
    x, f = cube_surface(1)
    x = x.copy()
    x[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        surface_self_intersections(f, x)
    with pytest.raises(ValueError, match="outside"):
        surface_self_intersections(f + 100, cube_surface(1)[0])
    with pytest.raises(ValueError, match="ignore"):
        surface_self_intersections(f, cube_surface(1)[0], ignore=np.zeros(3, bool))
