"""Quadrature over the embedded material of replica cells (pure NumPy, no dolfinx).

A replica of a cut parent cell holds only part of the parent's material: a union of
the sub-simplices of the universal decomposition (:mod:`.tables`). Integrating over
that material exactly is integrating over those sub-simplices, each with a rule on
the reference simplex. The functions here work on the core's arrays alone
(:class:`~.mesh.ParentMesh`, :class:`~.cutstate.CutState`,
:class:`~.algorithm.SimTopology`) and number cells by replica (sim cell).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.special import roots_jacobi

from .algorithm import SimTopology, sub_simplex_points
from .cutstate import CutState
from .mesh import ParentMesh

__all__ = ["material_simplices", "simplex_quadrature", "simplex_rule"]

Array = npt.NDArray[np.float64]


def simplex_rule(tdim: int, n: int = 3) -> tuple[Array, Array]:
    """A Stroud conical product rule on the reference simplex (positive weights,
    exact to degree ``2n - 1``).

    Args:
        tdim: 2 (triangle) or 3 (tetrahedron).
        n: points per direction.

    Returns:
        Barycentric coordinates ``(nq, tdim + 1)`` and weights ``(nq,)`` summing to
        ``1 / tdim!`` (the reference measure).

    Raises:
        ValueError: for a ``tdim`` other than 2 or 3.
    """
    xl, wl = np.polynomial.legendre.leggauss(n)
    gl, wgl = (xl + 1) / 2, wl / 2
    x1, w1 = roots_jacobi(n, 1, 0)
    j1, wj1 = (x1 + 1) / 2, w1 / 4
    if tdim == 2:
        U, V = np.meshgrid(j1, gl, indexing="ij")
        W = np.outer(wj1, wgl)
        xi, eta = U.ravel(), (V * (1 - U)).ravel()
        pts = np.column_stack([xi, eta])
        w = W.ravel()
    elif tdim == 3:
        x2, w2 = roots_jacobi(n, 2, 0)
        j2, wj2 = (x2 + 1) / 2, w2 / 8
        U, V, S = np.meshgrid(j2, j1, gl, indexing="ij")
        W = np.einsum("i,j,k->ijk", wj2, wj1, wgl)
        a = U.ravel()
        b = (V * (1 - U)).ravel()
        c = (S * (1 - U) * (1 - V)).ravel()
        pts = np.column_stack([a, b, c])
        w = W.ravel()
    else:
        raise ValueError(f"tdim must be 2 or 3, got {tdim!r}")
    bary = np.column_stack([1 - pts.sum(axis=1), pts])
    return bary, w


def material_simplices(
    parent: ParentMesh, state: CutState, topology: SimTopology, replicas: npt.ArrayLike
) -> tuple[Array, npt.NDArray[np.int64]]:
    """The material of replica cells as simplices: the whole parent cell when the
    replica holds all of it, else every material sub-simplex of the replica.

    Args:
        parent: the parent mesh.
        state: the cut state that ``topology`` was built from.
        topology: the simulation topology.
        replicas: ``(m,)`` replica (sim cell) ids of ``topology``.

    Returns:
        ``simplices (S, k, gdim)`` (rest corner positions; the uncut cells first, then
        the sub-simplices of the cut ones) and ``owner (S,)``, the position in
        ``replicas`` of the replica each simplex belongs to.
    """
    rep = np.asarray(replicas, dtype=np.int64)
    tab = parent.tables
    k = tab.k
    pcell = topology.cell_parent[rep]
    bits = topology.cell_material[rep]
    gdim = parent.gdim
    whole = bits == tab.full_sub
    cut = np.flatnonzero(~whole)
    iw = np.flatnonzero(whole)
    sx = parent.x[parent.cells[pcell[iw]]]  # (mw, k, gdim)
    if len(cut):
        pts = sub_simplex_points(parent, state, pcell[cut])  # (mc, npts, gdim)
        sub = pts[:, tab.sub_points, :]  # (mc, nsub, k, gdim)
        mask = ((bits[cut, None] >> np.arange(tab.n_sub)) & 1) > 0
    else:
        sub = np.zeros((0, tab.n_sub, k, gdim))
        mask = np.zeros((0, tab.n_sub), dtype=bool)
    simp = np.concatenate([sx, sub[mask]])
    own = np.concatenate([iw, np.repeat(cut, tab.n_sub)[mask.ravel()]])
    return simp, own


def simplex_quadrature(
    simplices: Array, owner: npt.NDArray[np.int64], m: int, n: int = 3
) -> tuple[Array, Array, npt.NDArray[np.int64], Array]:
    """The rule of :func:`simplex_rule` on every simplex, grouped by owner.

    Args:
        simplices: ``(S, k, gdim)`` corner positions (from :func:`material_simplices`).
        owner: ``(S,)`` owner of each simplex, in ``[0, m)``.
        m: number of owners.
        n: points per direction of the rule on each simplex.

    Returns:
        ``points (S * nq, gdim)``, ``weights (S * nq,)``, ``point_owner (S * nq,)`` and
        ``centroid (m, gdim)`` (the centroid of each owner's simplices; zero for an
        owner without any).
    """
    k, gdim = simplices.shape[1], simplices.shape[2]
    bary, wref = simplex_rule(k - 1, n)
    d = simplices[:, 1:, :] - simplices[:, :1, :]
    det = np.abs(np.linalg.det(d))
    qp = np.einsum("qk,skd->sqd", bary, simplices)
    w = det[:, None] * wref[None, :]
    vol = np.bincount(owner, weights=det, minlength=m)
    cen = (
        np.stack(
            [
                np.bincount(owner, weights=det * simplices[:, :, j].mean(axis=1), minlength=m)
                for j in range(gdim)
            ],
            axis=1,
        )
        / np.maximum(vol, 1e-300)[:, None]
    )
    nq = len(wref)
    return qp.reshape(-1, gdim), w.ravel(), np.repeat(owner, nq), cen
