"""Grain control: regions seeded and grown over the mesh, each with its own grain
direction, blended into a heterogeneous anisotropy (paper section 7).

:func:`grain_regions` grows the regions from their seed cells over face adjacency
(breadth first, all seeds at once; a cell reached by several regions in the same
ring joins the one of the smallest seed index), sets ``G_c = g g^T`` with ``g`` the
unit direction of the cell's region, and smooths ``G`` by a few passes of
volume-weighted averaging over face neighbours. Inside a region ``G`` stays ``g g^T``;
near a region boundary it blends the directions of both sides. :class:`Fracture`
uses ``G`` (``grain=field.tensor``) in the bias term ``beta2 G``; its principal
direction is :attr:`GrainField.direction`.

Grain directions are normals of the planes the material prefers to split along. They
are given in rest space; in a deformed body they map like normals, ``F^{-T} g``
(:func:`world_grain`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..core.mesh import ParentMesh
from .criterion import face_adjacency, smooth_stress

__all__ = ["GrainField", "grain_regions", "world_grain", "seed_cells"]


@dataclass(frozen=True)
class GrainField:
    """Grain regions and the blended grain tensor (parent cell numbering).

    Attributes:
        region: ``(num_cells,)`` index of the seed whose region holds the cell; -1
            for cells no seed reaches (a mesh component without a seed).
        tensor: ``(num_cells, d, d)`` blended ``g g^T`` (zero where ``region`` is -1).
        direction: ``(num_cells, d)`` unit principal direction of ``tensor`` (zero
            where ``region`` is -1).
        strength: ``(num_cells,)`` largest eigenvalue of ``tensor``: 1 inside a
            region, lower where directions blend.
    """

    region: npt.NDArray[np.int64]
    tensor: npt.NDArray[np.float64]
    direction: npt.NDArray[np.float64]
    strength: npt.NDArray[np.float64]


def seed_cells(
    parent: ParentMesh, seeds: npt.ArrayLike, name: str = "seeds"
) -> npt.NDArray[np.int64]:
    """Cells of seeds given as cell ids ``(k,)`` (integers) or positions ``(k, gdim)``
    (the cell whose centroid is nearest; ties by the smaller cell id).

    Raises:
        ValueError: naming ``name`` for a wrong shape or a cell id out of range.
    """
    s = np.asarray(seeds)
    nc, gdim = parent.num_cells, parent.gdim
    if s.ndim == 1 and s.size and np.issubdtype(s.dtype, np.integer):
        bad = (s < 0) | (s >= nc)
        if bad.any():
            raise ValueError(f"{name}: cell {int(s[bad][0])} is outside [0, {nc})")
        return s.astype(np.int64)
    s = np.asarray(s, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != gdim or len(s) == 0:
        raise ValueError(
            f"{name}: must be cell ids (k,) or positions (k, {gdim}) with k >= 1, "
            f"got shape {s.shape}"
        )
    if not np.isfinite(s).all():
        raise ValueError(f"{name}: positions must be finite")
    cen = parent.x[parent.cells].mean(axis=1)
    d2 = ((cen[None, :, :] - s[:, None, :]) ** 2).sum(axis=2)  # (k, nc)
    return np.argmin(d2, axis=1).astype(np.int64)


def _grow(parent: ParentMesh, cells: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Multi-source breadth-first growth over face adjacency; ties by seed index."""
    nc = parent.num_cells
    A = face_adjacency(parent).tocsr()
    big = np.iinfo(np.int64).max
    region = np.full(nc, big, dtype=np.int64)
    np.minimum.at(region, cells, np.arange(len(cells)))  # a cell seeded twice: smaller index
    region[region == big] = -1
    frontier = np.unique(cells)
    while len(frontier):
        sub = A[:, frontier].tocoo()
        rows, lab = sub.row, region[frontier[sub.col]]
        free = region[rows] < 0
        rows, lab = rows[free], lab[free]
        if len(rows) == 0:
            break
        best = np.full(nc, big)
        np.minimum.at(best, rows, lab)
        frontier = np.flatnonzero(best < big)
        region[frontier] = best[frontier]
    return region


def grain_regions(
    parent: ParentMesh, seeds: npt.ArrayLike, directions: npt.ArrayLike, *, passes: int = 2
) -> GrainField:
    """Grain regions grown from seeds, blended by smoothing.

    Args:
        parent: the parent mesh.
        seeds: ``(k,)`` seed cell ids, or ``(k, gdim)`` positions (nearest centroid).
        directions: ``(k, gdim)`` grain direction of each region (any length > 0).
        passes: smoothing passes of ``g g^T`` (0: sharp region boundaries).

    Returns:
        A :class:`GrainField`.

    Raises:
        ValueError: naming ``seeds``, ``directions`` or ``passes``, before any work.
    """
    cells = seed_cells(parent, seeds)
    k, gdim = len(cells), parent.gdim
    g = np.asarray(directions, dtype=np.float64)
    if g.shape != (k, gdim):
        raise ValueError(f"directions: must have shape ({k}, {gdim}) (one per seed), got {g.shape}")
    ln = np.linalg.norm(g, axis=1)
    bad = ~np.isfinite(ln) | (ln <= 1e-300)
    if bad.any():
        raise ValueError(
            f"directions: direction {int(np.flatnonzero(bad)[0])} has zero length or is not finite"
        )
    if int(passes) != passes or passes < 0:
        raise ValueError(f"passes: must be a non-negative integer, got {passes!r}")
    g = g / ln[:, None]
    region = _grow(parent, cells)
    G = np.zeros((parent.num_cells, gdim, gdim))
    has = region >= 0
    gc = g[region[has]]
    G[has] = gc[:, :, None] * gc[:, None, :]
    if passes:
        G = smooth_stress(parent, G, int(passes))
    val, vec = np.linalg.eigh(G)
    direction = vec[:, :, -1] * (val[:, -1] > 1e-12)[:, None]
    # orient like the region's own direction (eigenvectors have no sign)
    ref = np.where(has[:, None], g[np.maximum(region, 0)], 0.0)
    sgn = np.where(np.einsum("ij,ij->i", direction, ref) < 0, -1.0, 1.0)
    return GrainField(
        region=region,
        tensor=G,
        direction=direction * sgn[:, None],
        strength=np.maximum(val[:, -1], 0.0),
    )


def world_grain(G: npt.NDArray[np.float64], F: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Grain tensors mapped to the deformed body: ``F^{-T} G F^{-1}``, rescaled to the
    trace of ``G`` (for ``G = g g^T``: ``n n^T`` with ``n = F^{-T} g / |F^{-T} g|``).

    Args:
        G: ``(m, d, d)`` rest-space grain tensors.
        F: ``(m, d, d)`` deformation gradients.
    """
    Finv = np.linalg.inv(F)
    W = np.swapaxes(Finv, 1, 2) @ G @ Finv
    tr0 = np.trace(G, axis1=1, axis2=2)
    tr1 = np.trace(W, axis1=1, axis2=2)
    return W * (tr0 / np.where(tr1 > 0, tr1, 1.0))[:, None, None]
