"""Property tests of the virtual node core over many random and degenerate cuts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vnode_dolfinx.core import (
    CutState,
    ParentMesh,
    build_topology,
    cut_blade,
    cut_level_set,
    cut_plane,
    material_surface,
    sculpt,
    swept_blade,
)
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles, sheet_triangles
from vnode_dolfinx.study.fuzz import step_failures

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _unstructured(k: int, h: float) -> ParentMesh:
    from vnode_dolfinx.core.meshgen import gmsh_box, gmsh_rectangle

    x, cells = gmsh_box(h) if k == 4 else gmsh_rectangle(h)
    return ParentMesh.from_arrays(x, cells, reorient=True)


MESHES = {
    "tet-structured": lambda: ParentMesh.from_arrays(*box_tetrahedra(5)),
    "tet-unstructured": lambda: _unstructured(4, 0.22),
    "tri-structured": lambda: ParentMesh.from_arrays(*rectangle_triangles(8)),
    "tri-unstructured": lambda: _unstructured(3, 0.12),
}
_cache: dict[str, ParentMesh] = {}


def mesh(name: str) -> ParentMesh:
    if name not in _cache:
        _cache[name] = MESHES[name]()
    return _cache[name]


def check_valid(topo, closed_manifold: bool = True):
    """Volumes add up, the surface is closed, oriented, 2-manifold and encloses each
    fragment's material volume."""
    parent = topo.parent
    total = parent.volume.sum()
    assert np.all(topo.volume_fraction > 0)
    assert np.all(topo.volume_fraction <= 1 + 1e-12)
    assert np.all(np.isfinite(topo.volume_fraction))
    # each parent cell's replicas hold exactly its material
    per_cell = np.bincount(
        topo.cell_parent, weights=topo.volume_fraction, minlength=parent.num_cells
    )
    kept = per_cell > 0
    if not topo.state.void.any():
        np.testing.assert_allclose(per_cell, 1.0, rtol=1e-12)
        np.testing.assert_allclose(topo.material_volume.sum(), total, rtol=1e-12)
    del kept
    s = material_surface(topo)
    assert np.isfinite(s.rest_positions).all()
    assert s.is_closed()
    if closed_manifold:
        assert len(s.nonmanifold_edges()) == 0
    fv = topo.fragment_volumes()
    for frag in range(topo.num_fragments):
        faces = s.faces[s.face_fragment == frag]
        np.testing.assert_allclose(
            s.enclosed_measure(faces=faces), fv[frag], rtol=1e-9, atol=1e-12 * total
        )
    # virtual nodes never appear on the surface
    vn = s.vertex_node[s.vertex_node >= 0]
    assert topo.node_is_real[vn].all()
    return s


def _plane(name, normal, offset):
    parent = mesh(name)
    n = np.asarray(normal[: parent.gdim], dtype=float)
    if np.linalg.norm(n) < 1e-3:
        n = np.eye(parent.gdim)[0]
    centre = np.full(parent.gdim, 0.5) + offset * n / np.linalg.norm(n)
    return parent, centre, n


unit = st.floats(-1, 1, allow_nan=False)
normals = st.tuples(unit, unit, unit)


@pytest.mark.parametrize("name", list(MESHES))
@SETTINGS
@given(normal=normals, offset=st.floats(-0.3, 0.3))
def test_one_plane_gives_two_fragments(name, normal, offset):
    parent, p, n = _plane(name, normal, offset)
    topo = build_topology(cut_plane(CutState.empty(parent), p, n))
    assert topo.num_fragments == 2
    s = check_valid(topo)
    if parent.k == 4:
        for frag in range(2):
            assert s.euler_characteristic(s.faces[s.face_fragment == frag]) == 2


@pytest.mark.parametrize("name", ["tet-structured", "tet-unstructured", "tri-structured"])
@SETTINGS
@given(a=st.floats(-0.2, 0.2), b=st.floats(-0.2, 0.2))
def test_two_crossing_planes_give_four_fragments(name, a, b):
    parent = mesh(name)
    g = parent.gdim
    n1 = np.eye(g)[0] + a * np.eye(g)[1]
    n2 = np.eye(g)[1] + b * np.eye(g)[0]
    c = np.full(g, 0.5) + 0.013
    state = cut_plane(cut_plane(CutState.empty(parent), c, n1), c, n2)
    topo = build_topology(state)
    assert topo.num_fragments == 4
    check_valid(topo)


@pytest.mark.parametrize("name", ["tet-structured", "tri-structured"])
def test_blade_that_stops_inside_keeps_one_fragment(name):
    parent = mesh(name)
    if parent.gdim == 3:
        e0 = np.array([[-0.1, 0.503, -0.1], [-0.1, 0.503, 1.1]])
        blade = swept_blade(np.stack([e0, e0 + [0.65, 0, 0]]))
    else:
        blade = swept_blade(np.array([[-0.1, 0.503], [0.55, 0.511]]))
    topo = build_topology(cut_blade(CutState.empty(parent), blade))
    assert topo.num_virtual > 0
    assert topo.num_fragments == 1
    check_valid(topo, closed_manifold=False)


def test_order_relabelling_and_rigid_motion_invariance():
    parent = mesh("tet-unstructured")
    p1, n1 = np.array([0.5, 0.47, 0.5]), np.array([1.0, 0.2, 0.1])
    p2, n2 = np.array([0.43, 0.5, 0.5]), np.array([0.1, 1.0, -0.3])
    ab = build_topology(cut_plane(cut_plane(CutState.empty(parent), p1, n1), p2, n2))
    ba = build_topology(cut_plane(cut_plane(CutState.empty(parent), p2, n2), p1, n1))
    assert ab.summary() == ba.summary()
    # relabel vertices and cells
    rng = np.random.default_rng(3)
    pv = rng.permutation(parent.num_vertices)
    pc = rng.permutation(parent.num_cells)
    inv = np.argsort(pv)
    x2 = parent.x[pv]
    cells2 = inv[parent.cells[pc]]
    rel = ParentMesh.from_arrays(x2, cells2)
    r = build_topology(cut_plane(cut_plane(CutState.empty(rel), p1, n1), p2, n2))
    assert r.summary() == ab.summary()
    np.testing.assert_allclose(
        np.sort(r.fragment_volumes()), np.sort(ab.fragment_volumes()), rtol=1e-12
    )
    # rigid motion of the mesh and the planes
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    t = np.array([3.0, -1.0, 2.0])
    moved = ParentMesh.from_arrays(parent.x @ q.T + t, parent.cells)
    m = build_topology(
        cut_plane(cut_plane(CutState.empty(moved), q @ p1 + t, q @ n1), q @ p2 + t, q @ n2)
    )
    assert m.summary() == ab.summary()
    np.testing.assert_allclose(
        np.sort(m.fragment_volumes()), np.sort(ab.fragment_volumes()), rtol=1e-9
    )


def test_cutting_twice_changes_nothing_and_incremental_equals_all_at_once():
    parent = mesh("tet-structured")
    p, n = np.array([0.5, 0.51, 0.5]), np.array([0.3, 1.0, 0.2])
    s1 = cut_plane(CutState.empty(parent), p, n)
    assert cut_plane(s1, p, n).is_same(s1)
    p2, n2 = np.array([0.52, 0.5, 0.5]), np.array([1.0, -0.2, 0.1])
    s2 = cut_plane(s1, p2, n2)
    t1 = build_topology(s1)
    t2_inc = build_topology(s2, previous=t1)
    t2_all = build_topology(s2)
    assert np.array_equal(t2_inc.cells, t2_all.cells)
    assert np.array_equal(t2_inc.node_parent, t2_all.node_parent)
    # merging two independently made states is the same as cutting in sequence
    s_b = cut_plane(CutState.empty(parent), p2, n2)
    assert s1.merged(s_b).is_same(s2)


def _check_maps(new, old):
    # exact maps, a new replica's material inside its old one's, corners that agree
    failures = step_failures(new, old)
    assert not failures, failures


@pytest.mark.parametrize("name", list(MESHES))
def test_new_to_old_maps_are_exact(name):
    parent = mesh(name)
    g = parent.gdim
    s0 = CutState.empty(parent)
    t0 = build_topology(s0)
    s1 = cut_plane(s0, np.full(g, 0.5) + 0.01, np.eye(g)[0] + 0.1)
    t1 = build_topology(s1, previous=t0)
    s2 = cut_plane(s1, np.full(g, 0.5) - 0.02, np.eye(g)[1] + 0.2)
    t2 = build_topology(s2, previous=t1)
    for new, old in ((t1, t0), (t2, t1)):
        _check_maps(new, old)
        # a new node inherits from a node of the same fragment history: copy a field
        field = np.arange(old.num_nodes, dtype=float) * 1.5
        inherited = field[new.node_old]
        real_new = new.node_is_real
        # real nodes keep the state of the real node of their vertex
        np.testing.assert_array_equal(
            inherited[real_new], field[old.real_of_vertex[new.node_parent[real_new]]]
        )
    # virtual nodes that split from a real node take its state (paper section 3)
    split = ~t1.node_is_real
    assert t0.node_is_real[t1.node_old[split]].all()
    # nodes that split off an existing virtual node inherit from it
    v2 = np.flatnonzero(~t2.node_is_real)
    assert np.any(~t1.node_is_real[t2.node_old[v2]])


@pytest.mark.parametrize("lam", [1e-3, 1e-6, 1e-9, 1e-12])
@pytest.mark.parametrize("name", ["tet-structured", "tri-structured"])
def test_slivers_at_tiny_lambda_are_valid(name, lam):
    parent = mesh(name)
    state = CutState.empty(parent, eps=1e-14)
    g = parent.gdim
    h = 1.0 / 5 if parent.k == 4 else 1.0 / 8
    # a plane a fraction lam of an element away from a grid plane of vertices
    p = np.zeros(g)
    p[0] = 2 * h + lam * h
    topo = build_topology(cut_plane(state, p, np.eye(g)[0]))
    assert topo.num_fragments == 2
    check_valid(topo)
    fv = np.sort(topo.fragment_volumes())
    np.testing.assert_allclose(fv[0], 2 * h + lam * h, rtol=1e-9)


@pytest.mark.parametrize("name", ["tet-structured", "tri-structured", "tet-unstructured"])
def test_degenerate_planes_through_vertices_edges_and_faces(name):
    parent = mesh(name)
    g = parent.gdim
    h = 1.0 / 5 if parent.k == 4 else 1.0 / 8
    cases = [
        (np.full(g, 2 * h), np.eye(g)[0]),  # through a plane of vertices (faces)
        (np.full(g, 2 * h), np.ones(g)),  # through a diagonal: vertices and edges
        (np.full(g, 2 * h), np.eye(g)[0] + np.eye(g)[1]),
    ]
    for p, n in cases:
        topo = build_topology(cut_plane(CutState.empty(parent), p, n))
        assert topo.num_fragments == 2
        check_valid(topo)


def test_lambda_one_ulp_from_zero_and_one():
    parent = mesh("tet-structured")
    from vnode_dolfinx.core import cut_elements

    tiny = np.nextafter(0.0, 1.0)
    lam = np.full((1, 6), tiny)
    lam[0, 3:] = np.nextafter(1.0, 0.0)
    state = cut_elements(CutState.empty(parent), [7], [0b1], lam)
    assert np.nanmin(state.lam) >= state.eps and np.nanmax(state.lam) <= 1 - state.eps
    check_valid(build_topology(state))


def test_level_set_sphere_sculpting_volume_converges():
    errs = []
    for n in (6, 12):
        parent = ParentMesh.from_arrays(*box_tetrahedra(n))
        r = 0.37
        topo = build_topology(
            sculpt(CutState.empty(parent), lambda x: np.linalg.norm(x - 0.5, axis=1) - r)
        )
        assert topo.num_fragments == 1
        s = check_valid(topo)
        exact = 4.0 / 3.0 * np.pi * r**3
        vol = topo.material_volume.sum()
        np.testing.assert_allclose(s.enclosed_measure(), vol, rtol=1e-10)
        errs.append(abs(vol - exact) / exact)
    assert errs[1] < errs[0] / 2.5  # second order in h


def test_sculpting_keeps_indelible_nodes_and_removes_the_rest():
    parent = ParentMesh.from_arrays(*box_tetrahedra(6))
    phi = parent.x[:, 0] - 0.41  # keep x <= 0.41
    far = np.flatnonzero(np.isclose(parent.x, [1.0, 1.0, 1.0]).all(axis=1))
    state = sculpt(CutState.empty(parent), phi, indelible=far)
    topo = build_topology(state)
    assert topo.real_of_vertex[far[0]] >= 0
    assert topo.num_fragments == 2  # the slab and the indelible corner's chip
    assert topo.real_of_vertex[np.flatnonzero(parent.x[:, 0] > 0.6)].tolist().count(-1) > 0
    check_valid(topo)
    np.testing.assert_allclose(np.sort(topo.fragment_volumes())[-1], 0.41, rtol=1e-12)


def test_level_set_nodal_values_and_callable_agree():
    parent = mesh("tri-unstructured")
    f = lambda x: np.sin(4 * x[:, 0]) + x[:, 1] - 0.8  # noqa: E731
    a = cut_level_set(CutState.empty(parent), f)
    b = cut_level_set(CutState.empty(parent), f(parent.x))
    assert a.is_same(b)


def test_shell_cut_by_plane_and_blade():
    parent = ParentMesh.from_arrays(*sheet_triangles(10))
    topo = build_topology(cut_plane(CutState.empty(parent), [0.5, 0.503, 0], [0.1, 1, 0]))
    assert topo.num_fragments == 2
    s = material_surface(topo)
    np.testing.assert_allclose(s.area(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.sort(topo.fragment_volumes()).sum(), 1.0, rtol=1e-12)
    e0 = np.array([[-0.1, 0.503, -0.5], [-0.1, 0.503, 0.5]])
    blade = swept_blade(np.stack([e0, e0 + [0.55, 0, 0]]))
    topo = build_topology(cut_blade(CutState.empty(parent), blade))
    assert topo.num_fragments == 1 and topo.num_virtual > 0
    # the shell's material surface is its sub-triangles: same area, no cancellation
    np.testing.assert_allclose(material_surface(topo).area(), 1.0, rtol=1e-12)


@SETTINGS
@given(normal=normals, offset=st.floats(-0.3, 0.3))
def test_shell_plane_cuts_conserve_area_and_split_in_two(normal, offset):
    """Shells (triangles in 3D): the material surface is the material sub-triangles, so
    its area is the sheet's; one plane across the sheet makes two fragments."""
    parent = _cache.setdefault("shell", ParentMesh.from_arrays(*sheet_triangles(8)))
    n = np.array([normal[0], normal[1], normal[2]], dtype=float)
    n[:2] += 1e-3  # the plane must cross the sheet (not lie in it)
    n[2] *= 0.5
    p = np.array([0.5, 0.5, 0.0]) + offset * np.r_[n[:2] / np.linalg.norm(n[:2]), 0.0]
    topo = build_topology(cut_plane(CutState.empty(parent), p, n))
    assert topo.num_fragments == 2
    np.testing.assert_allclose(topo.material_volume.sum(), 1.0, rtol=1e-12)
    s = material_surface(topo)
    np.testing.assert_allclose(s.area(), 1.0, rtol=1e-12)
    vn = s.vertex_node[s.vertex_node >= 0]
    assert topo.node_is_real[vn].all()


@pytest.mark.parametrize("name", ["tri-structured", "tet-structured"])
def test_blade_through_vertices_edges_and_faces_cuts_like_a_plane(name):
    """A blade lying on vertices (a grid line or plane of vertices, or a diagonal
    through vertices) cuts like the plane it lies in: every vertex on the blade counts
    on one side, so no cell is left with three crossed edges."""
    parent = mesh(name)
    if parent.gdim == 2:
        cases = [
            (np.array([[-0.1, 0.2], [1.1, 0.8]]), [0.5, 0.5], [-0.5, 1.0]),
            (np.array([[0.5, -0.1], [0.5, 1.1]]), [0.5, 0.5], [1.0, 0.0]),
        ]
        blades = [swept_blade(c[0]) for c in cases]
    else:
        e0 = np.array([[0.4, -0.1, 1.1], [0.4, 1.1, 1.1]])
        cases = [(None, [0.4, 0.5, 0.5], [1.0, 0.0, 0.0])]
        blades = [swept_blade(np.stack([e0, e0 - [0, 0, 1.2]]))]
    for blade, (_, p, n) in zip(blades, cases):
        by_blade = build_topology(cut_blade(CutState.empty(parent), blade))
        by_plane = build_topology(cut_plane(CutState.empty(parent), p, n))
        assert by_blade.num_fragments == by_plane.num_fragments == 2
        np.testing.assert_allclose(
            np.sort(by_blade.fragment_volumes()), np.sort(by_plane.fragment_volumes()), atol=1e-9
        )
        check_valid(by_blade)


# ------------------------------------------------ random cut sequences (issue 15)
SEQ_MESHES = {
    "tet": lambda: ParentMesh.from_arrays(*box_tetrahedra(2)),
    "tri": lambda: ParentMesh.from_arrays(*rectangle_triangles(4)),
}
_seq_cache: dict[str, ParentMesh] = {}


def seq_mesh(name: str) -> ParentMesh:
    if name not in _seq_cache:
        _seq_cache[name] = SEQ_MESHES[name]()
    return _seq_cache[name]


def _anchor(parent: ParentMesh, kind: int, i: int, offset) -> np.ndarray:
    """A point of a plane: a vertex, an edge midpoint, a cell centroid or a free point."""
    if kind == 0:
        return parent.x[i % parent.num_vertices]
    if kind == 1:
        return parent.x[parent.edges[i % parent.num_edges]].mean(axis=0)
    if kind == 2:
        return parent.x[parent.cells[i % parent.num_cells]].mean(axis=0)
    return np.full(parent.gdim, 0.5) + np.asarray(offset[: parent.gdim])


small = st.floats(-0.3, 0.3, allow_nan=False)
cut_ops = st.one_of(
    st.tuples(
        st.just("plane"),
        st.integers(0, 3),
        st.integers(0, 10**6),
        st.tuples(small, small, small),
        normals,
    ),
    st.tuples(st.just("sphere"), st.tuples(small, small, small), st.floats(0.1, 0.6)),
    st.tuples(
        st.just("sculpt"),
        st.tuples(small, small, small),
        st.floats(0.3, 0.9),
        st.lists(st.integers(0, 10**6), max_size=3),
    ),
)
sequences = st.lists(cut_ops, min_size=1, max_size=4)


def _apply_op(state: CutState, op) -> tuple[CutState, bool]:
    """Apply one random cut; returns the new state and whether material was removed."""
    parent = state.parent
    g = parent.gdim
    if op[0] == "plane":
        _, kind, i, offset, normal = op
        n = np.asarray(normal[:g], dtype=float)
        if np.abs(n).max() < 1e-3:
            n = np.eye(g)[0]
        return cut_plane(state, _anchor(parent, kind, i, offset), n), False
    centre = np.full(g, 0.5) + np.asarray(op[1][:g])
    radius = op[2]

    def phi(x):
        return np.linalg.norm(x - centre, axis=1) - radius

    if op[0] == "sphere":
        return cut_level_set(state, phi), False
    keep = np.asarray(op[3], dtype=np.int64) % parent.num_vertices
    return sculpt(state, phi, indelible=keep), True


def check_step(new, old, removed: bool) -> None:
    """The guarantees of docs/cutting.md ("What is guaranteed") for one cut step: the
    checks of the fuzz campaign (:func:`vnode_dolfinx.study.fuzz.step_failures`), and
    where a fragment's Euler characteristic is odd, a reported pinch."""
    s = material_surface(new)
    failures = step_failures(new, old, removed, surface=s)
    assert not failures, failures
    if new.parent.k == 4:
        # complete cuts (planes, level sets, sculpting): a closed 2-manifold, pinches
        # split one vertex per fan, so every closed component has an even Euler
        # characteristic of at most 2
        _, use = s.edge_use()
        assert np.all(use == 2) and len(s.pinched_vertices()) == 0
        n, label = s.components()
        for c in range(n):
            chi = s.euler_characteristic(s.faces[label == c])
            assert chi <= 2 and chi % 2 == 0


def _run_sequence(name: str, ops) -> None:
    parent = seq_mesh(name)
    state = CutState.empty(parent)
    topo = build_topology(state)
    for op in ops:
        state, removed = _apply_op(state, op)
        new = build_topology(state, previous=topo)
        check_step(new, topo, removed)
        topo = new


@pytest.mark.parametrize("name, examples", [("tet", 200), ("tri", 100)])
def test_random_cut_sequences_conserve_every_replica(name, examples):
    @settings(max_examples=examples, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(ops=sequences)
    def run(ops):
        _run_sequence(name, ops)

    run()


@pytest.mark.parametrize("name", ["tet", "tri"])
@SETTINGS
@given(op=cut_ops.filter(lambda o: o[0] == "plane"))
def test_one_complete_plane_cut_is_vertex_and_edge_manifold(name, op):
    parent = seq_mesh(name)
    state, _ = _apply_op(CutState.empty(parent), op)
    s = material_surface(build_topology(state))
    assert len(s.pinched_vertices()) == 0 and len(s.nonmanifold_edges()) == 0
