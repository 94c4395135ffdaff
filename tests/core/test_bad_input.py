"""Bad input gets a clear error naming the offending cell, edge or node, and leaves the
cut state exactly as it was."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.core import (
    Blade,
    CutError,
    CutState,
    MeshError,
    ParentMesh,
    build_topology,
    cut_cells_with_planes,
    cut_elements,
    cut_level_set,
    cut_plane,
    sculpt,
)
from vnode_dolfinx.core.meshgen import box_tetrahedra

TET = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]


@pytest.mark.parametrize(
    "x, cells, match",
    [
        (TET, [[0, 2, 1, 3]], "cell 0 is inverted"),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 0, 1]], [[0, 1, 2, 3]], "cell 0 is degenerate"),
        (TET, [[0, 1, 2, 4]], "cell 0 has vertex ids .* out of range"),
        (TET, [[0, 1, 2, -1]], "cell 0 has vertex ids .* out of range"),
        (
            [[0, 0, 0], [1, 0, 0], [0, np.nan, 0], [0, 0, 1]],
            [[0, 1, 2, 3]],
            "node 2 has a non-finite coordinate",
        ),
        (TET, [[0, 1, 2, 2]], "cell 0 repeats a vertex"),
        (TET, [[0, 1, 2, 3], [0, 1, 2, 3]], "appears more than once"),
        (TET, [[0.5, 1, 2, 3]], "integer"),
    ],
)
def test_bad_parent_meshes(x, cells, match):
    with pytest.raises(MeshError, match=match):
        ParentMesh.from_arrays(x, cells)


def test_non_manifold_facet_is_rejected():
    x = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1], [1, 1, 1]]
    cells = [[0, 1, 2, 3], [0, 2, 1, 4], [0, 1, 2, 5]]
    with pytest.raises(MeshError, match=r"non-manifold input: facet \[0, 1, 2\]"):
        ParentMesh.from_arrays(x, cells, reorient=True)


def test_reorient_fixes_inverted_cells():
    p = ParentMesh.from_arrays(TET, [[0, 2, 1, 3]], reorient=True)
    assert p.volume[0] > 0


@pytest.fixture(scope="module")
def state():
    s = CutState.empty(ParentMesh.from_arrays(*box_tetrahedra(3)))
    return cut_plane(s, [0.5, 0.5, 0.5], [1.0, 0.1, 0.0])


def _snapshot(s):
    return (s.lam.copy(), s.mask.copy(), s.void.copy())


def _unchanged(s, snap):
    np.testing.assert_array_equal(s.lam, snap[0])
    np.testing.assert_array_equal(s.mask, snap[1])
    np.testing.assert_array_equal(s.void, snap[2])


def test_state_arrays_are_read_only(state):
    with pytest.raises(ValueError):
        state.mask[0] = 1


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda s: cut_elements(s, [10**6], [1]), "cell id 1000000 out of range"),
        (lambda s: cut_elements(s, [-1], [1]), "cell id -1 out of range"),
        (lambda s: cut_elements(s, [0], [1], np.full((1, 6), 1.5)), "cell 0: fraction 1.5"),
        (lambda s: cut_elements(s, [0], [1], np.full((1, 6), -0.2)), "not in \\(0, 1\\)"),
        (lambda s: cut_elements(s, [0], [0b1111], np.full((1, 6), 0.5)), "cell 0: cut comb"),
        (lambda s: cut_elements(s, [0], [1 << 7]), "cut bitmask 128 out of range"),
        (lambda s: s.with_cuts([0], [1], [10**7], [0.5]), "edge id 10000000 out of range"),
        (lambda s: s.with_cuts([0], [1], [0], [np.nan]), "edge 0: interpolation fraction"),
        (lambda s: cut_level_set(s, np.zeros(3)), "one value per parent vertex"),
        (lambda s: cut_level_set(s, np.full(s.parent.num_vertices, np.nan)), "node 0"),
        (lambda s: cut_plane(s, [0, 0, 0], [0, 0, 0]), "normal must be finite and non-zero"),
        (lambda s: cut_cells_with_planes(s, [0], [[9, 9, 9]], [[1, 0, 0]]), "does not separate"),
        (
            lambda s: sculpt(s, np.ones(s.parent.num_vertices), indelible=[10**6]),
            "indelible node 1000000 out of range",
        ),
        (lambda s: CutState.empty(s.parent, eps=0.7), "eps must lie in"),
    ],
)
def test_bad_cuts_raise_and_leave_state_unchanged(state, call, match):
    snap = _snapshot(state)
    with pytest.raises(CutError, match=match):
        call(state)
    _unchanged(state, snap)


def test_missing_embedded_node_names_cell_and_edge():
    s = CutState.empty(ParentMesh.from_arrays(*box_tetrahedra(2)))
    with pytest.raises(
        CutError,
        match=r"cell 5: a cut needs an embedded node on edge \d+ "
        r"\(vertices \[\d+, \d+\]\)",
    ):
        cut_elements(s, [5], [1])


def test_conflicting_cut_combination_raise_or_skip():
    s = CutState.empty(ParentMesh.from_arrays(*box_tetrahedra(2)))
    s1 = cut_elements(s, [0], [0b0111], np.full((1, 6), 0.5))
    with pytest.raises(CutError, match="cell 0"):
        cut_elements(s1, [0], [0b1000])
    s2 = s1.with_cuts([0], [0b1000], on_conflict="skip")
    assert s2.is_same(s1)


def test_previous_topology_from_other_mesh_is_rejected():
    a = CutState.empty(ParentMesh.from_arrays(*box_tetrahedra(2)))
    b = CutState.empty(ParentMesh.from_arrays(*box_tetrahedra(2)))
    with pytest.raises(CutError, match="different parent mesh"):
        build_topology(a, previous=build_topology(b))


def test_previous_topology_with_more_cuts_is_rejected():
    s0 = CutState.empty(ParentMesh.from_arrays(*box_tetrahedra(2)))
    s1 = cut_plane(s0, [0.5, 0.5, 0.5], [1, 0.2, 0.1])
    with pytest.raises(CutError, match="cuts only accumulate"):
        build_topology(s0, previous=build_topology(s1))


def test_bad_blades():
    with pytest.raises(CutError, match="blade vertices must be finite"):
        Blade(np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    with pytest.raises(CutError, match="out of range"):
        Blade(np.zeros((3, 3)), np.array([[0, 1, 3]]))
