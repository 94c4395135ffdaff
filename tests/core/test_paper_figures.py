"""The paper's figures as hand-built cases with exact node and replica counts."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.core import (
    CutError,
    CutState,
    ParentMesh,
    build_topology,
    cut_elements,
    material_surface,
)
from vnode_dolfinx.core.meshgen import rectangle_triangles
from vnode_dolfinx.core.tables import TET, TRI


def _edge(parent, a, b):
    a, b = min(a, b), max(a, b)
    return int(np.flatnonzero((parent.edges == [a, b]).all(axis=1))[0])


def _corner_cut(state, cell, corner_vertex, lam=0.5):
    """Cut off the corner at a global vertex of a cell, with fresh nodes at lam."""
    parent = state.parent
    cv = parent.cells[cell].tolist()
    j = cv.index(corner_vertex)
    eids = [_edge(parent, corner_vertex, v) for v in cv if v != corner_vertex]
    eids = [e for e in eids if np.isnan(state.lam[e])]
    return state.with_cuts([cell], [1 << j], eids, [lam] * len(eids))


def _check_surface(topo):
    s = material_surface(topo)
    assert s.is_closed()
    assert len(s.nonmanifold_edges()) == 0
    np.testing.assert_allclose(s.enclosed_measure(), topo.parent.volume.sum(), rtol=1e-12)
    return s


def test_figure5_two_triangles_one_virtual_node():
    # a=0, b=1, c=2, d=3; the crack cuts the right triangle off corner b and ends
    # on the shared edge bc: three triangles on edge bc, one virtual node.
    x = np.array([[0, 0], [1, 0], [0.5, 1], [1.5, 1.0]])
    parent = ParentMesh.from_arrays(x, [[0, 1, 2], [1, 3, 2]])
    topo = build_topology(_corner_cut(CutState.empty(parent), 1, 1))
    assert topo.num_virtual == 1
    assert topo.num_replicas == 3
    assert topo.num_fragments == 1
    on_bc = [r for r in range(3) if {1, 2} <= set(topo.node_parent[topo.cells[r]])]
    assert len(on_bc) == 3
    _check_surface(topo)


def _interior_vertex_with_ring(parent):
    vc = parent.vertex_cells
    deg = np.diff(vc.indptr)
    boundary = np.unique(parent.facets[parent.facet_cells[:, 1] < 0])
    interior = np.setdiff1d(np.flatnonzero(deg == 6), boundary)
    f = int(interior[len(interior) // 2])
    ring = sorted(set(parent.cells[vc[f].indices].ravel()) - {f})
    return f, ring


def _scoop(state, f, v):
    """Cut node v off node f in the two triangles of edge (f, v)."""
    parent = state.parent
    cells = parent.vertex_cells[f].indices
    for c in cells:
        if v in parent.cells[c]:
            state = _corner_cut(state, int(c), v)
    return state


def test_figure7_one_scoop():
    x, cells = rectangle_triangles(6)
    parent = ParentMesh.from_arrays(x, cells)
    f, ring = _interior_vertex_with_ring(parent)
    state = _scoop(CutState.empty(parent), f, ring[0])
    topo = build_topology(state)
    assert topo.num_virtual == 1
    assert topo.node_parent[~topo.node_is_real].tolist() == [f]
    assert topo.num_replicas == parent.num_cells + 2
    assert topo.num_fragments == 1
    _check_surface(topo)


def test_figure8_two_scoops_get_two_virtual_nodes():
    x, cells = rectangle_triangles(6)
    parent = ParentMesh.from_arrays(x, cells)
    f, ring = _interior_vertex_with_ring(parent)
    # two neighbours of f that share no triangle with each other
    nbr_cells = parent.cells[parent.vertex_cells[f].indices]
    v1 = ring[0]
    adjacent = set(nbr_cells[(nbr_cells == v1).any(axis=1)].ravel())
    v2 = next(v for v in ring if v not in adjacent)
    state = _scoop(_scoop(CutState.empty(parent), f, v1), f, v2)
    topo = build_topology(state)
    assert topo.num_virtual == 2
    assert topo.node_parent[~topo.node_is_real].tolist() == [f, f]
    assert topo.num_replicas == parent.num_cells + 4
    _check_surface(topo)


def test_figure9_maximally_severed_triangle():
    parent = ParentMesh.from_arrays([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]])
    state = CutState.empty(parent)
    state = cut_elements(state, [0], [0b011], np.full((1, 3), 0.5))
    topo = build_topology(state)
    assert topo.num_replicas == 3
    assert topo.num_fragments == 3
    assert topo.num_virtual == 6
    np.testing.assert_allclose(np.sort(topo.volume_fraction), [0.25, 0.25, 0.5])
    with pytest.raises(CutError, match="cell 0"):
        cut_elements(state, [0], [0b100])  # a third cut would leave a corner-less region
    _check_surface(topo)


@pytest.mark.parametrize("kind", ["tri", "tet"])
def test_complete_fragmentation_gives_one_fragment_per_node(kind):
    """Paper section 3: fully fragmented, every real node keeps its one ring with every
    neighbour replaced by a virtual node (figure 7 right, figure 9 right)."""
    if kind == "tri":
        x, cells = rectangle_triangles(4)
        bits = 0b011
    else:
        from vnode_dolfinx.core.meshgen import box_tetrahedra

        x, cells = box_tetrahedra(2)
        bits = 0b0111
    parent = ParentMesh.from_arrays(x, cells)
    tab = parent.tables
    state = cut_elements(
        CutState.empty(parent),
        np.arange(parent.num_cells),
        np.full(parent.num_cells, bits),
        np.full((parent.num_cells, len(tab.local_edges)), 0.5),
    )
    topo = build_topology(state)
    assert topo.num_fragments == parent.num_vertices
    assert topo.num_virtual == 2 * parent.num_edges
    assert topo.num_replicas == parent.k * parent.num_cells
    vols = topo.fragment_volumes()
    assert np.all(vols > 0)
    np.testing.assert_allclose(vols.sum(), parent.volume.sum(), rtol=1e-12)
    s = _check_surface(topo)
    n, _ = s.components()
    assert n == parent.num_vertices


def _single_tet():
    return ParentMesh.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 1, 2, 3]])


@pytest.mark.parametrize("bits", [0b0000111, 0b0010101], ids=["three-corners", "quad+2"])
def test_figure11_maximal_tetrahedron_configurations(bits):
    parent = _single_tet()
    state = cut_elements(CutState.empty(parent), [0], [bits], np.full((1, 6), 0.5))
    topo = build_topology(state)
    assert topo.num_replicas == 4
    assert topo.num_fragments == 4
    assert topo.num_virtual == 12
    np.testing.assert_allclose(topo.volume_fraction.sum(), 1.0, rtol=1e-13)
    assert TET.n_regions[bits, 0] == 4
    s = _check_surface(topo)
    for frag in range(4):
        faces = s.faces[s.face_fragment == frag]
        assert s.euler_characteristic(faces) == 2


@pytest.mark.parametrize("bits", [0b0001111, 0b0010011, 0b1110000])
def test_disallowed_tetrahedron_combinations_raise(bits):
    parent = _single_tet()
    state = CutState.empty(parent)
    with pytest.raises(CutError, match="cell 0.*not allowed"):
        cut_elements(state, [0], [bits], np.full((1, 6), 0.5))
    assert state.mask[0] == 0 and np.isnan(state.lam).all()


def _two_tets():
    x = [[0, 0, -1], [1, 0, 0], [0, 1, 0], [-1, -1, 0], [0, 0, 1]]
    return ParentMesh.from_arrays(x, [[0, 1, 2, 3], [4, 1, 3, 2]], reorient=True)


def test_figure12_centre_subtriangle_split():
    """Corner cuts at all three vertices of the shared face: both octahedra touch the
    face only through its centre sub-triangle, which does not connect them."""
    parent = _two_tets()
    state = CutState.empty(parent)
    for c in range(2):
        for v in (1, 2, 3):
            state = _corner_cut(state, c, v)
    topo = build_topology(state)
    octa = [r for r in range(topo.num_replicas) if topo.cell_material[r] & 0xFF0]
    assert len(octa) == 2

    def shared(r):
        return {
            int(n) for n, p in zip(topo.cells[r], topo.node_parent[topo.cells[r]]) if p in (1, 2, 3)
        }

    assert shared(octa[0]).isdisjoint(shared(octa[1]))
    assert topo.fragment[octa[0]] != topo.fragment[octa[1]]
    assert topo.num_fragments == 5  # two octahedra and the cores of 1, 2, 3
    _check_surface(topo)


def test_figure12_centre_subtriangle_connected():
    """Corner cuts at two of the shared face's vertices: the octahedra are connected
    through the core of the third, share its nodes and their centre sub-triangle."""
    parent = _two_tets()
    state = CutState.empty(parent)
    for c in range(2):
        for v in (1, 2):
            state = _corner_cut(state, c, v)
    topo = build_topology(state)
    octa = [r for r in range(topo.num_replicas) if topo.cell_material[r] & 0xFF0]
    assert len(octa) == 2
    assert topo.fragment[octa[0]] == topo.fragment[octa[1]]
    assert topo.num_fragments == 3
    s = _check_surface(topo)
    assert s.euler_characteristic() == 2 * 3


def test_tables_are_consistent():
    for tab in (TRI, TET):
        for mask in range(tab.n_masks):
            if not tab.allowed[mask, 0]:
                continue
            nr = tab.n_regions[mask, 0]
            subs = tab.region_sub[mask, 0, :nr]
            assert np.bitwise_or.reduce(subs) == tab.full_sub
            assert sum(bin(int(s)).count("1") for s in subs) == tab.n_sub
            assert (tab.region_of_corner[mask, 0] >= 0).all()
