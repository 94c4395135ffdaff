"""Exact cut geometry under cut sequences: earlier pieces never move, fractions stay in
(0, 1], sculpted corner material is held by real nodes (issue: exact cut geometry under every
cut sequence; the material surface's pinches: test_surface_manifold.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from vnode_dolfinx.core import (
    CutState,
    ParentMesh,
    build_topology,
    cut_level_set,
    cut_plane,
    material_surface,
    sculpt,
)
from vnode_dolfinx.core.meshgen import box_tetrahedra

UNIT_TET = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)


def clipped_volume(x: np.ndarray, point, normal) -> float:
    """Volume of the part of the tetrahedron ``x (4, 3)`` where
    ``(p - point) . normal <= 0`` (a convex polytope: hull of its corners on that side
    and the plane's crossings of the edges)."""
    phi = (x - np.asarray(point, float)) @ np.asarray(normal, float)
    pts = [x[i] for i in range(4) if phi[i] <= 0]
    for i in range(4):
        for j in range(i + 1, 4):
            if (phi[i] <= 0) != (phi[j] <= 0):
                pts.append(x[i] + phi[i] / (phi[i] - phi[j]) * (x[j] - x[i]))
    return float(ConvexHull(np.array(pts)).volume)


def replica_conservation_error(new, old) -> float:
    """Largest ``|material of an old replica - sum of its new replicas'|`` over the
    old replicas, as a fraction of their parent cell's volume."""
    moved = np.bincount(new.cell_old, weights=new.material_volume, minlength=old.num_replicas)
    err = np.abs(moved - old.material_volume) / old.parent.volume[old.cell_parent]
    return float(err.max()) if len(err) else 0.0


# Two quad cuts of the unit tetrahedron that cross: {0,1}|{2,3} then another pair.
CROSSINGS = [
    (([0, 0.3, 0], [0, 1, 1]), ([0.6, 0, 0], [1, 0, 1])),  # then {0,2}|{1,3}
    (([0, 0.3, 0], [0, 1, 1]), ([0.4, 0, 0], [1, 1, 0])),  # then {0,3}|{1,2}
    (([0.2, 0, 0], [1, 0, 1]), ([0, 0.45, 0], [0, 1, 1])),
    (([0, 0.35, 0], [0.1, 1, 1]), ([0.55, 0, 0], [1, 0.05, 1])),
]


@pytest.mark.parametrize("first, second", CROSSINGS)
def test_a_crossing_quad_cut_keeps_the_pieces_of_the_first(first, second):
    parent = ParentMesh.from_arrays(UNIT_TET, [[0, 1, 2, 3]])
    s1 = cut_plane(CutState.empty(parent), *first)
    t1 = build_topology(s1)
    assert t1.num_replicas == 2
    t2 = build_topology(cut_plane(s1, *second), previous=t1)
    assert t2.num_replicas == 4
    # the first cut's pieces are exactly the half-spaces of its plane ...
    r0 = int(np.flatnonzero(t1.real_of_vertex[0] == t1.cells[:, 0])[0])
    p, n = first
    side = -1.0 if (UNIT_TET[0] - p) @ np.asarray(n, float) > 0 else 1.0
    exact = clipped_volume(UNIT_TET, p, side * np.asarray(n, float))
    np.testing.assert_allclose(t1.material_volume[r0], exact, rtol=1e-12)
    # ... and stay so: each old piece's material is the sum of its new pieces'
    assert replica_conservation_error(t2, t1) <= 1e-12
    np.testing.assert_allclose(t2.material_volume[t2.cell_old == r0].sum(), exact, rtol=1e-12)
    assert material_surface(t2).is_closed()


def test_octahedron_centre_is_stored_at_the_first_quad_and_kept():
    parent = ParentMesh.from_arrays(UNIT_TET, [[0, 1, 2, 3]])
    s0 = CutState.empty(parent)
    assert s0.centre.shape == (1, 4) and np.isnan(s0.centre).all()
    s1 = cut_plane(s0, [0, 0.3, 0], [0, 1, 1])
    # the centroid of the quad's four points, in barycentric coordinates
    quad = np.array([[0.7, 0, 0.3, 0], [0.7, 0, 0, 0.3], [0, 0.7, 0.3, 0], [0, 0.7, 0, 0.3]])
    np.testing.assert_allclose(s1.centre[0], quad.mean(axis=0), rtol=1e-12)
    s2 = cut_plane(s1, [0.6, 0, 0], [1, 0, 1])
    assert np.array_equal(s2.centre, s1.centre)


def test_sliver_fractions_are_positive_and_at_most_one():
    parent = ParentMesh.from_arrays(UNIT_TET, [[0, 1, 2, 3]])
    s = sculpt(CutState.empty(parent), [1.0, -1e-300, -1e-300, 1.0])  # remove corners 0, 3
    s = cut_level_set(s, [1.0, 0.0, 1.0, -1e-300])  # a crossing quad cut
    t = build_topology(s)
    assert np.all(t.volume_fraction > 0) and np.all(t.volume_fraction <= 1)
    # corner slivers of fractions eps = 1e-10 along two edges: about 1e-20
    assert np.all(t.volume_fraction < 1e-18)


def _sculpted_box():
    parent = ParentMesh.from_arrays(*box_tetrahedra(3))
    s = CutState.empty(parent)
    s = cut_plane(s, [0.0, 0.0, 1.0], [0.0, -1.0, -1.0])
    s = cut_plane(
        s,
        [0.0, 0.3333333333333333, 0.3333333333333333],
        [-0.3333333333333334, 0.3333333333333334, 0.3333333333333334],
    )
    c = np.array([-0.12278423040423146, 0.9006686247561422, 0.3121271515008064])
    r = 1.1978674353425258
    s = sculpt(s, lambda x: np.linalg.norm(x - c, axis=1) - r)
    return cut_plane(
        s,
        [1.0, 0.3333333333333333, 0.0],
        [-0.4444444444444445, -0.11111111111111112, -0.22222222222222227],
    )


def test_sculpted_corner_material_is_held_by_real_nodes():
    t = build_topology(_sculpted_box())
    tab = t.parent.tables
    # every node holding corner material of a replica is real
    corner_sub = (t.cell_material[:, None] >> np.arange(tab.k)) & 1 == 1
    assert t.node_is_real[t.cells[corner_sub]].all()
    # so the surface has no virtual node and every fragment has a real node
    s = material_surface(t)
    vn = s.vertex_node[s.vertex_node >= 0]
    assert t.node_is_real[vn].all()
    has_real = np.zeros(t.num_fragments, dtype=bool)
    has_real[t.fragment[t.node_is_real[t.cells].any(axis=1)]] = True
    assert has_real.all()
    # the first real node of each vertex is still real_of_vertex
    rv = t.real_of_vertex[t.real_of_vertex >= 0]
    assert t.node_is_real[rv].all()
    assert np.array_equal(t.node_parent[rv], np.flatnonzero(t.real_of_vertex >= 0))


# Pinches of the material surface (two planes snapping to one embedded node):
# tests/core/test_surface_manifold.py.


@pytest.mark.parametrize(
    "point, normal",
    [([0.5013, 0.5, 0.5], [1.0, 0.2, 0.1]), ([0.4, 0.4, 0.6], [1.0, 1.0, 1.0])],
)
def test_one_complete_plane_gives_a_vertex_and_edge_manifold_surface(point, normal):
    parent = ParentMesh.from_arrays(*box_tetrahedra(4))
    surf = material_surface(build_topology(cut_plane(CutState.empty(parent), point, normal)))
    assert len(surf.pinched_vertices()) == 0 and len(surf.nonmanifold_edges()) == 0
