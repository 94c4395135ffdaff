"""The vectorised sculpting path (issue: showcase scenes, sculpt_500k): cells whose
material was all removed are left out of the slot graph but still separate the one
rings of their vertices; sculpting's void regions equal a per-cell reference; the
closed-form centre determinants equal a batched LU."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.core import (
    CutState,
    ParentMesh,
    build_topology,
    cut_level_set,
    cut_plane,
    sculpt,
)
from vnode_dolfinx.core.algorithm import sub_simplex_barycentric, sub_simplex_fractions
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles

# Three tetrahedra round the edge (0, 3): A = (0,1,2,3) and C = (0,2,4,3) share a
# face, C and B = (0,4,5,3) share a face, A and B only the edge.
FAN_X = np.array(
    [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, np.sqrt(0.75), 0.0],
        [0.0, 0.0, 1.0],
        [-0.5, np.sqrt(0.75), 0.0],
        [-1.0, 0.0, 0.0],
    ]
)
FAN_CELLS = np.array([[0, 1, 2, 3], [0, 2, 4, 3], [0, 4, 5, 3]])


@pytest.mark.parametrize(("removed", "fragments"), [(0, 1), (1, 2), (2, 1)])
def test_a_removed_cell_still_separates_the_ring_of_its_vertices(removed, fragments):
    """Removing the middle cell leaves A and B joined by an edge only: vertices 0 and
    3 each get two real nodes and the fan falls in two; removing an end cell keeps
    one piece. The removed cell has no replica."""
    parent = ParentMesh.from_arrays(FAN_X, FAN_CELLS, reorient=True)
    state = CutState.empty(parent).with_cuts([removed], [0], void=[0b1111])
    topo = build_topology(state, previous=build_topology(CutState.empty(parent)))
    assert topo.num_fragments == fragments
    assert np.diff(topo.cell_start).tolist() == [int(c != removed) for c in range(3)]
    real = np.bincount(topo.node_parent[topo.node_is_real], minlength=6)
    assert real[[0, 3]].tolist() == ([2, 2] if removed == 1 else [1, 1])
    assert (topo.volume_fraction == 1.0).all()


def _reference_void(state: CutState, phi: np.ndarray) -> np.ndarray:
    """Per cell, in plain Python: the corners of every region whose corners all have
    ``phi > 0`` (what sculpting removes after its cut)."""
    parent, tab = state.parent, state.parent.tables
    out = state.void.copy()
    for c in range(parent.num_cells):
        roc = tab.region_of_corner[state.mask[c], state.void[c]]
        pos = phi[parent.cells[c]] > 0
        for r in set(roc.tolist()) - {-1}:
            corners = np.flatnonzero(roc == r)
            if pos[corners].all():
                out[c] |= int(sum(1 << int(j) for j in corners))
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_sculpt_removes_exactly_the_all_positive_regions(dim):
    """After a plane cut and a first sculpt, a second sculpt (a ball carved out, an
    indelible corner) removes what the per-cell reference removes, cells wholly
    outside included."""
    if dim == 3:
        x, cells = box_tetrahedra((5, 4, 4))
    else:
        x, cells = rectangle_triangles((9, 7))
    parent = ParentMesh.from_arrays(x, cells)
    s = cut_plane(CutState.empty(parent), [0.51] * dim, [1.0, 0.3, 0.2][:dim])
    s = sculpt(s, np.linalg.norm(x - 0.5, axis=1) - 0.45)
    phi = 0.27 - np.linalg.norm(x - [0.3] * dim, axis=1)
    keep = [int(np.argmin(np.linalg.norm(x - 0.3, axis=1)))]
    got = sculpt(s, phi, indelible=keep)
    limited = phi.copy()
    limited[keep] = np.minimum(limited[keep], 0.0)
    cut = cut_level_set(s, limited)
    assert np.array_equal(got.void, _reference_void(cut, limited))
    assert np.array_equal(got.mask, cut.mask)
    assert (got.void != s.void).any() and (got.void == (1 << dim + 1) - 1).any()


def test_removed_cells_are_not_relevant():
    """After sculpting a ball out of a block, the slot graph holds only the cells of
    the one rings of cut cells that keep material."""
    x, cells = box_tetrahedra(6)
    parent = ParentMesh.from_arrays(x, cells)
    s = sculpt(CutState.empty(parent), np.linalg.norm(x - 0.5, axis=1) - 0.35)
    topo = build_topology(s)
    tab = parent.tables
    cut = (s.mask != 0) | (s.void != 0)
    affected = np.zeros(parent.num_vertices, bool)
    affected[parent.cells[cut]] = True
    ring = affected[parent.cells].any(axis=1)
    alive = tab.n_regions[s.mask, s.void] > 0
    assert topo.stats["relevant_cells"] == int((ring & alive).sum()) < int(ring.sum())
    assert (np.diff(topo.cell_start)[~alive] == 0).all()


@pytest.mark.parametrize("dim", [2, 3])
def test_centre_fractions_equal_a_batched_determinant(dim):
    x, cells = box_tetrahedra(4) if dim == 3 else rectangle_triangles(6)
    parent = ParentMesh.from_arrays(x, cells)
    rng = np.random.default_rng(3)
    s = CutState.empty(parent)
    for _ in range(3):
        s = cut_plane(s, rng.random(dim), rng.normal(size=dim))
    c = s.cut_cells
    b = sub_simplex_barycentric(parent, s, c)
    k = parent.k
    ref = np.linalg.det(b[:, parent.tables.sub_points[k:], :])
    got = sub_simplex_fractions(parent, s, c)[:, k:]
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
