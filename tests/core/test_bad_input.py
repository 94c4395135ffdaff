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
    cut_blade,
    cut_cells_with_planes,
    cut_elements,
    cut_level_set,
    cut_plane,
    material_surface,
    sculpt,
    swept_blade,
)
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles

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


N = np.array([1.0, 0.3, 0.2])


@pytest.mark.parametrize("scale", [1e-200, 1e-30, 1.0, 1e30, 1e200])
def test_plane_normals_of_any_finite_scale_cut_alike(state, scale):
    s0 = CutState.empty(state.parent)
    c = state.parent.x[state.parent.cells[[5]]].mean(axis=1)
    for cut in (
        lambda n: cut_plane(s0, [0.4, 0.5, 0.5], n),
        lambda n: cut_cells_with_planes(s0, [5], c, [n]),
    ):
        ref, scaled = cut(N), cut(N * scale)
        assert len(ref.cut_cells) > 0
        assert np.array_equal(scaled.mask, ref.mask)
        np.testing.assert_allclose(scaled.lam, ref.lam, rtol=1e-14)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda s: cut_cells_with_planes(s, [3.7], [[0.5] * 3], [N]), "cells .* 3.7"),
        (lambda s: cut_cells_with_planes(s, [True], [[0.5] * 3], [N]), "cells .* booleans"),
        (lambda s: cut_elements(s, [3.9], [1]), "cells .* 3.9"),
        (lambda s: cut_elements(s, [3], [1.5]), "cut_bits .* 1.5"),
        (lambda s: s.with_cuts([0], [True]), "bits .* booleans"),
        (lambda s: sculpt(s, lambda x: x[:, 0] - 0.5, indelible=[2.5]), "indelible .* 2.5"),
        (lambda s: cut_plane(s, [0.5] * 3, [np.inf, 0, 0]), "normal must be finite"),
        (lambda s: cut_plane(s, [0.5, np.nan, 0.5], N), "point must be finite"),
        (lambda s: cut_plane(s, [0.5] * 3, N + 1j), "normal must hold real numbers"),
        (
            lambda s: cut_level_set(s, np.zeros((s.parent.num_vertices // 2, 2))),
            r"one value per parent vertex, shape \(64,\), got shape \(32, 2\)",
        ),
        (lambda s: cut_level_set(s, s.parent.x[:, 0] - 0.5 + 1j), "phi must hold real numbers"),
        (lambda s: cut_level_set(s, lambda x: x[:, :2]), "one value per parent vertex"),
        (lambda s: cut_cells_with_planes(s, [5], [[0.5] * 3], [N, N]), "must have shape"),
    ],
)
def test_non_integer_ids_and_malformed_values_raise(state, call, match):
    snap = _snapshot(state)
    with pytest.raises(CutError, match=match):
        call(state)
    _unchanged(state, snap)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda s: cut_blade(s, np.zeros((3, 3))), "blade must be a Blade"),
        (lambda s: cut_blade(s, None), "blade must be a Blade"),
        (lambda s: build_topology(s, previous="x"), "previous must be a SimTopology"),
        (lambda s: material_surface(s), "needs a SimTopology"),
        (lambda s: cut_plane("state", [0.5] * 3, N), "state must be a CutState"),
        (lambda s: build_topology(None), "state must be a CutState"),
    ],
)
def test_wrong_types_raise_type_errors_naming_the_argument(state, call, match):
    with pytest.raises(TypeError, match=match):
        call(state)


@pytest.mark.parametrize("tol", [-1.0, np.nan, np.inf, "1e-12"])
def test_bad_degenerate_tolerance_is_rejected(tol):
    with pytest.raises(MeshError, match="degenerate_tol must be a finite number >= 0"):
        ParentMesh.from_arrays(TET, [[0, 1, 2, 3]], degenerate_tol=tol)


def test_boolean_cells_are_rejected():
    with pytest.raises(MeshError, match="integer vertex ids"):
        ParentMesh.from_arrays(TET, np.ones((1, 4), dtype=bool))


@pytest.mark.parametrize(
    "vertices, faces, what",
    [
        ([[0.5, 0.5, 0.5]] * 3, [[0, 1, 2]], "area"),  # one point
        ([[0, 0, 0.5], [1, 1, 0.5], [2, 2, 0.5]], [[0, 1, 2]], "area"),  # collinear
        ([[0, 0, 0.5], [1, 0, 0.5], [1, 1, 0.5]], np.zeros((0, 3), int), "area"),  # no face
        ([[0.5, 0.5], [0.5, 0.5]], [[0, 1]], "length"),
    ],
)
@pytest.mark.parametrize("scale", [1e-30, 1.0, 1e30])
def test_a_blade_of_zero_measure_is_an_error_naming_the_blade(vertices, faces, what, scale):
    gdim = len(vertices[0])
    x, cells = box_tetrahedra(2) if gdim == 3 else rectangle_triangles(2)
    s0 = CutState.empty(ParentMesh.from_arrays(x * scale, cells))
    blade = Blade(np.asarray(vertices, float) * scale, np.asarray(faces))
    with pytest.raises(CutError, match=f"cut_blade: the blade .* has zero {what}"):
        cut_blade(s0, blade)


@pytest.mark.parametrize("scale", [1e-30, 1.0, 1e30])
def test_a_scalpel_that_paused_still_cuts(scale):
    """Degenerate faces (a pose repeated) are fine while the blade has area."""
    s0 = CutState.empty(ParentMesh.from_arrays(box_tetrahedra(2)[0] * scale, box_tetrahedra(2)[1]))
    e0 = np.array([[0.37, -0.1, 1.1], [0.37, 1.1, 1.1]])
    poses = np.stack([e0, e0, e0 - [0, 0, 1.2]]) * scale
    assert len(cut_blade(s0, swept_blade(poses)).cut_cells) > 0
