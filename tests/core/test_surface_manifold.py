"""The material surface of separating cuts is a closed 2-manifold, also where cuts snap
to one embedded node and pinch the material at a point or along an edge: every fan of
triangles round a pinch gets its own vertex, at the same position with the same row
of ``W`` (issue: exact cut geometry under every cut sequence, the surface item)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from vnode_dolfinx.collisions.surface_map import SurfaceMap
from vnode_dolfinx.core import (
    CutState,
    ParentMesh,
    build_topology,
    cut_plane,
    material_surface,
    split_pinches,
)
from vnode_dolfinx.core.meshgen import box_tetrahedra

_meshes: dict[str, ParentMesh] = {}


def mesh(name: str) -> ParentMesh:
    """Small parent meshes, built once: ``box2``, ``box3`` (structured unit cubes) and
    ``gmsh`` (the campaign's unstructured box, 387 tetrahedra with gmsh 4.8)."""
    if name not in _meshes:
        if name == "gmsh":
            pytest.importorskip("gmsh")
            from vnode_dolfinx.core.meshgen import gmsh_box

            x, cells = gmsh_box(0.3, seed=1)
            _meshes[name] = ParentMesh.from_arrays(x, cells, reorient=True)
        else:
            _meshes[name] = ParentMesh.from_arrays(*box_tetrahedra(int(name[-1])))
    return _meshes[name]


def two_planes(parent: ParentMesh, planes) -> tuple:
    state = CutState.empty(parent)
    for point, normal in planes:
        state = cut_plane(state, point, normal)
    topo = build_topology(state)
    return topo, material_surface(topo)


def fans(faces: np.ndarray, v: int) -> int:
    """Brute force: edge-connected fans of the triangles round vertex ``v``."""
    fs = [set(f) for f in faces.tolist() if v in f]
    label = list(range(len(fs)))

    def find(i):
        while label[i] != i:
            i = label[i]
        return i

    for i in range(len(fs)):
        for j in range(i + 1, len(fs)):
            if (fs[i] & fs[j]) - {v}:
                label[find(i)] = find(j)
    return len({find(i) for i in range(len(fs))})


def check_closed_manifold(topo, s, brute_force: bool = False) -> None:
    """Closed, oriented, every edge in exactly two triangles, every vertex one fan, an
    even Euler characteristic of at most 2 per closed component, each fragment's
    enclosed volume its material volume, and split copies equal to their origin."""
    assert s.is_closed()
    _, use = s.edge_use()
    assert np.all(use == 2), f"edges used {np.unique(use)} times"
    assert len(s.pinched_vertices()) == 0 and len(s.nonmanifold_edges()) == 0
    if brute_force:
        assert all(fans(s.faces, int(v)) == 1 for v in np.unique(s.faces))
    n, label = s.components()
    for c in range(n):
        chi = s.euler_characteristic(s.faces[label == c])
        assert chi <= 2 and chi % 2 == 0, f"component {c}: Euler characteristic {chi}"
    fv = topo.fragment_volumes()
    total = topo.parent.volume.sum()
    for frag in range(topo.num_fragments):
        faces = s.faces[s.face_fragment == frag]
        np.testing.assert_allclose(
            s.enclosed_measure(faces=faces), fv[frag], rtol=1e-9, atol=1e-12 * total
        )
    # a copy is the same point: same row of W, same kind and node
    o = s.vertex_origin
    assert np.all(o <= np.arange(s.num_vertices)) and np.all(o[o] == o)
    assert (s.W[o] != s.W).nnz == 0
    assert np.array_equal(s.vertex_kind[o], s.vertex_kind)
    assert np.array_equal(s.vertex_node[o], s.vertex_node)


# repro_3 (on box2): both planes pass through the midpoint of a boundary edge; the second one
# snaps to the first one's node on the edge (0, 0, 1/2)-(1/2, 1/2, 1/2), whose two
# corner pieces are cut off in every cell round the edge: they touch at that node,
# and the piece between them surrounds it (its triangles there form two fans).
SNAP_AT_A_POINT = [
    ([0.0, 1.0, 0.75], [-1.68, -0.54, 1.33]),
    ([0.0, 1.0, 0.75], [-1.36, -1.2, 0.52]),
]
# On box3, both planes through the vertex 38: a corner cut and a quad cut of the same cell share the
# two embedded nodes of a facet, so the piece between them is a wedge with its edge
# on that facet; the wedges on both sides of the facet meet along it (four triangles).
SNAP_ALONG_AN_EDGE = [
    ([2 / 3, 1 / 3, 2 / 3], [-0.27, -0.9, -0.56]),
    ([2 / 3, 1 / 3, 2 / 3], [-0.57, -0.74, -1.36]),
]
# repro_3b, the same kind of edge on the campaign's gmsh mesh (gmsh 4.8).
SNAP_ALONG_AN_EDGE_GMSH = [
    (
        [0.04575317547305473, 0.1830127018922189, 0.13725952641916417],
        [-0.16985618561438942, 0.8435904683028892, -0.16985618561438945],
    ),
    (
        [0.0, 0.0, 0.2499999999999997],
        [-0.5797646301193803, 0.6173633106935738, -0.2057877702311909],
    ),
]


def test_two_planes_snapping_to_one_node_split_the_pinched_vertex():
    topo, s = two_planes(mesh("box2"), SNAP_AT_A_POINT)
    check_closed_manifold(topo, s, brute_force=True)
    copies = np.flatnonzero(s.vertex_origin != np.arange(s.num_vertices))
    assert len(copies) == 1  # the node both cuts snapped to, with its second fan
    v = s.vertex_origin[copies[0]]
    assert s.vertex_kind[v] == 1
    np.testing.assert_allclose(s.rest_positions[v], [0.0934684684684685, 0.0934684684684685, 0.5])
    # the two fans belong to one fragment, whose surface is now a sphere
    both = s.faces[np.isin(s.faces, [v, copies[0]]).any(axis=1)]
    frag = np.unique(s.face_fragment[np.isin(s.faces, [v, copies[0]]).any(axis=1)])
    assert len(both) and len(frag) == 1
    assert s.euler_characteristic(s.faces[s.face_fragment == frag[0]]) == 2
    # before the split (on vertex_origin) the vertex had two fans
    assert fans(s.vertex_origin[s.faces], int(v)) == 2


def test_collisions_see_the_copies_of_a_pinch_as_one_point():
    """The treatment docs/architecture.md ("Pinches") states: the copies follow the
    same sim nodes, so the gathered surface of self-collision (vertices keyed by
    their parents) has them as one vertex, and a correction of either copy reaches
    the same sim nodes."""
    topo, s = two_planes(mesh("box2"), SNAP_AT_A_POINT)
    smap = SurfaceMap(s.W, s.faces, np.arange(topo.num_nodes))
    g = smap.gather(topo.x)
    points = np.unique(s.vertex_origin)
    assert g.num_vertices == len(points) == s.num_vertices - 1
    np.testing.assert_allclose(
        np.sort(g.x, axis=0), np.sort(s.rest_positions[points], axis=0), atol=1e-15
    )
    copy = int(np.flatnonzero(s.vertex_origin != np.arange(s.num_vertices))[0])
    pushes = []
    for v in (int(s.vertex_origin[copy]), copy):
        dx = np.zeros((s.num_vertices, 3))
        dx[v] = 1.0
        pushes.append(smap.to_parents(dx, "least_norm"))
    np.testing.assert_allclose(pushes[0], pushes[1], atol=1e-12)


@pytest.mark.parametrize(
    "name, planes", [("box3", SNAP_ALONG_AN_EDGE), ("gmsh", SNAP_ALONG_AN_EDGE_GMSH)]
)
def test_two_planes_meeting_along_an_edge_give_an_edge_manifold_surface(name, planes):
    parent = mesh(name)
    topo, s = two_planes(parent, planes)
    check_closed_manifold(topo, s, brute_force=False)
    before = s.vertex_origin[s.faces]
    e = np.sort(np.concatenate([before[:, [0, 1]], before[:, [1, 2]], before[:, [2, 0]]]), axis=1)
    _, use = np.unique(e, axis=0, return_counts=True)
    if name == "box3" or pytest.importorskip("gmsh").__version__.startswith("4.8."):
        # the campaign's mesh is gmsh 4.8's; other versions mesh differently
        assert np.any(use == 4)  # the edge the split parted
    for frag in range(topo.num_fragments):
        assert s.euler_characteristic(s.faces[s.face_fragment == frag]) == 2


def tetrahedron(corners) -> np.ndarray:
    """``(4, 3)`` outward faces of a positively oriented tetrahedron on vertex ids
    ``corners``."""
    a, b, c, d = corners
    return np.array([[b, c, d], [a, d, c], [a, b, d], [a, c, b]])


def test_split_pinches_parts_solids_touching_at_a_point_or_along_an_edge():
    """Two solids touching along an edge: round it the outside is connected at both
    ends, so the triangles are paired across the material and each end splits."""
    x = np.array(
        [[0, 0, 0], [0, 0, 1], [1, 0.2, 0.5], [1, -0.2, 0.5], [-1, 0.2, 0.5], [-1, -0.2, 0.5]],
        dtype=float,
    )
    f1 = tetrahedron([0, 1, 3, 2])
    f2 = tetrahedron([0, 1, 4, 5])
    vol = [np.linalg.det(x[[1, 3, 2]] - x[0]), np.linalg.det(x[[1, 4, 5]] - x[0])]
    assert min(vol) > 0
    faces, source = split_pinches(np.concatenate([f1, f2]), x)
    assert np.array_equal(source, [0, 1, 2, 3, 4, 5, 0, 1])
    assert np.array_equal(faces[:4], f1)  # the first fan keeps its vertices
    assert not np.intersect1d(faces[:4], faces[4:]).size
    assert np.array_equal(source[faces], np.concatenate([f1, f2]))
    # at a point: the second solid gets its own copy of vertex 0 only
    x2 = np.vstack([x, [[-1, 0, -0.5]]])
    f3 = tetrahedron([0, 6, 5, 4])
    assert np.linalg.det(x2[[6, 5, 4]] - x2[0]) > 0
    faces, source = split_pinches(np.concatenate([f1, f3]), x2)
    assert np.array_equal(source, [0, 1, 2, 3, 4, 5, 6, 0])
    assert np.array_equal(source[faces], np.concatenate([f1, f3]))
    # an untouched surface comes back as it was
    faces, source = split_pinches(f1, x[:4])
    assert np.array_equal(faces, f1) and np.array_equal(source, np.arange(4))


coordinate = st.floats(-0.2, 0.2, allow_nan=False)
normal = st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3).filter(
    lambda n: max(abs(c) for c in n) > 1e-2
)
anchor = st.tuples(st.integers(0, 3), st.integers(0, 10**6), st.tuples(*[coordinate] * 3))


def point(parent: ParentMesh, a) -> np.ndarray:
    """A vertex, an edge midpoint (where snapping pinches), a centroid or a free point."""
    kind, i, offset = a
    if kind == 0:
        return parent.x[i % parent.num_vertices]
    if kind == 1:
        return parent.x[parent.edges[i % parent.num_edges]].mean(axis=0)
    if kind == 2:
        return parent.x[parent.cells[i % parent.num_cells]].mean(axis=0)
    return np.full(3, 0.5) + np.asarray(offset)


def run_pair(name, a1, n1, a2, same, n2) -> None:
    parent = mesh(name)
    p1 = point(parent, a1)
    p2 = p1 if same else point(parent, a2)
    topo, s = two_planes(parent, [(p1, n1), (p2, n2)])
    check_closed_manifold(topo, s)


pairs = dict(a1=anchor, n1=normal, a2=anchor, same=st.booleans(), n2=normal)


@pytest.mark.parametrize("name", ["box2", "box3"])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**pairs)
@example(
    a1=(3, 0, (-0.5, 0.5, 0.25)),
    n1=(-1.68, -0.54, 1.33),
    a2=(0, 0, (0, 0, 0)),
    same=True,
    n2=(-1.36, -1.2, 0.52),
)
@example(
    a1=(0, 38, (0, 0, 0)),
    n1=(-0.27, -0.9, -0.56),
    a2=(0, 0, (0, 0, 0)),
    same=True,
    n2=(-0.57, -0.74, -1.36),
)
def test_two_complete_plane_cuts_give_a_closed_manifold_surface(name, a1, n1, a2, same, n2):
    run_pair(name, a1, n1, a2, same, n2)


@pytest.mark.slow
@pytest.mark.parametrize("name, examples", [("box2", 50), ("box3", 40), ("gmsh", 20)])
def test_many_pairs_of_complete_plane_cuts_give_closed_manifold_surfaces(name, examples):
    @settings(
        max_examples=examples,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(**pairs)
    def run(a1, n1, a2, same, n2):
        run_pair(name, a1, n1, a2, same, n2)

    run()
