"""Quadrature over the embedded material of replica cells (core, no dolfinx)."""

from __future__ import annotations

from math import factorial

import numpy as np
import pytest

from vnode_dolfinx.core import CutState, ParentMesh, build_topology, cut_plane
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles
from vnode_dolfinx.core.quadrature import material_simplices, simplex_quadrature, simplex_rule


@pytest.mark.parametrize("tdim", [2, 3])
def test_simplex_rule_is_exact(tdim):
    bary, w = simplex_rule(tdim, 3)
    assert w.sum() == pytest.approx(1 / factorial(tdim))
    p = bary[:, 1:]
    if tdim == 2:
        assert (w * p[:, 0] ** 2 * p[:, 1] ** 3).sum() == pytest.approx(
            factorial(2) * factorial(3) / factorial(7)
        )
    else:
        assert (w * p[:, 0] ** 2 * p[:, 1] * p[:, 2] ** 2).sum() == pytest.approx(
            factorial(2) * factorial(2) / factorial(8)
        )


def test_simplex_rule_rejects_bad_dimension():
    with pytest.raises(ValueError, match="tdim must be 2 or 3"):
        simplex_rule(4)


@pytest.mark.parametrize("tdim", [2, 3])
def test_material_of_the_replicas_adds_up_to_the_parent(tdim):
    # a plane through the cells: each replica holds part of its parent; the material
    # volumes of all replicas add up to the parent's, and to the fractions
    x, cells = box_tetrahedra((3, 2, 2)) if tdim == 3 else rectangle_triangles((4, 3))
    parent = ParentMesh.from_arrays(x, cells, reorient=True)
    point, normal = np.full(tdim, 0.37), np.arange(1.0, tdim + 1)
    state = cut_plane(CutState.empty(parent), point, normal)
    topo = build_topology(state)
    reps = np.arange(len(topo.cell_parent))
    simp, own = material_simplices(parent, state, topo, reps)
    pts, w, owner, cen = simplex_quadrature(simp, own, len(reps))
    vol = np.bincount(owner, weights=w, minlength=len(reps))
    d = x[cells[:, 1:]] - x[cells[:, :1]]
    pvol = np.abs(np.linalg.det(d)) / factorial(tdim)
    assert vol.sum() == pytest.approx(pvol.sum())
    assert np.allclose(vol, topo.volume_fraction * pvol[topo.cell_parent])
    # a linear function is integrated exactly: its mean over a replica is at the centroid
    f = np.bincount(owner, weights=w * pts[:, 0], minlength=len(reps))
    assert np.allclose(f, vol * cen[:, 0])
