"""A conforming crack: a line of mesh edges opened by duplicating its nodes."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .plate_cases import CrackedPlate

__all__ = [
    "split_crack_nodes",
]

Array = npt.NDArray[np.float64]


def split_crack_nodes(
    x: Array, cells: npt.NDArray[np.int64], plate: CrackedPlate
) -> tuple[Array, npt.NDArray[np.int64], int]:
    """Open a crack that is a line of mesh edges: duplicate its nodes (not the tips).

    Cells on the negative side of the crack line (centroid) that touch a crack node
    take its copy.

    Args:
        x: ``(num_nodes, 2)``; cells: ``(num_cells, 3)`` with the crack as edges.
        plate: the cracked plate.

    Returns:
        ``x (num_nodes + m, 2)``, ``cells (num_cells, 3)`` and ``m`` (nodes split).

    Raises:
        ValueError: if the crack is not a line of mesh edges.
    """
    p0 = np.asarray(plate.p0, dtype=np.float64)
    d, n, L = plate.direction, plate.normal, plate.length
    phi = (x - p0) @ n
    s = (x - p0) @ d
    hmin = np.linalg.norm(x[cells[:, 1]] - x[cells[:, 0]], axis=1).min()
    tol = 1e-8 * hmin
    on = np.abs(phi) <= tol
    lo = -tol if plate.edge else tol
    crack = np.flatnonzero(on & (s >= lo) & (s <= L - tol))
    # the crack must be covered by mesh edges between crack nodes (and tips)
    ends = np.flatnonzero(on & (s >= -tol) & (s <= L + tol))
    e = np.sort(np.concatenate([cells[:, [0, 1]], cells[:, [0, 2]], cells[:, [1, 2]]]), axis=1)
    e = np.unique(e, axis=0)
    inl = np.isin(e, ends).all(axis=1)
    covered = np.abs(s[e[inl, 1]] - s[e[inl, 0]]).sum()
    if len(crack) == 0 or abs(covered - L) > 1e-6 * L:
        raise ValueError(
            f"the crack is not a line of mesh edges (edges cover {covered:.6g} of "
            f"its length {L:.6g})"
        )
    new_id = np.full(len(x), -1, dtype=np.int64)
    new_id[crack] = len(x) + np.arange(len(crack))
    cen = x[cells].mean(axis=1)
    below = ((cen - p0) @ n) < 0
    cells = cells.copy()
    touch = below[:, None] & (new_id[cells] >= 0)
    cells[touch] = new_id[cells[touch]]
    return np.concatenate([x, x[crack]]), cells, int(len(crack))
