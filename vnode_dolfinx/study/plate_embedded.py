"""An embedded crack: the cells of a background mesh the crack cuts, and the planes
that cut them with the virtual node algorithm (see :mod:`~vnode_dolfinx.study.plates`
for the tip placements).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .plate_cases import CrackedPlate

__all__ = [
    "NO_CUT",
    "crack_chords",
    "crack_cuts",
    "cut_crack",
]

Array = npt.NDArray[np.float64]


# Mesh vertices within this times the plate size of the crack line lie on it (and on
# its negative side, as the core puts an exact vertex), whatever the round-off.
_ON_LINE = 1e-8


def crack_chords(
    x: Array,
    cells: npt.NDArray[np.int64],
    p0: Array,
    d: Array,
    n: Array,
    *,
    snap: float = 0.0,
) -> tuple[Array, Array, npt.NDArray[np.bool_]]:
    """Where the crack line crosses each triangle.

    Corners with ``(x - p0) . n > 0`` are on the positive side (as the core's cuts
    decide it), so a line through a vertex is handled like the core handles it.

    Args:
        x: ``(num_nodes, 2)``; cells: ``(num_cells, 3)``.
        p0: ``(2,)`` a point of the line; d, n: ``(2,)`` its unit direction and normal.
        snap: corners within this distance of the line count as on it (negative).

    Returns:
        ``s_min, s_max (num_cells,)``: the chord of the line in the cell, as distances
        from ``p0`` along ``d`` (NaN where the line misses the cell), and
        ``crossed (num_cells,)``.
    """
    phi = _snapped((x - p0) @ n, snap)
    s = (x - p0) @ d
    le = np.array([(0, 1), (0, 2), (1, 2)])
    pa, pb = phi[cells[:, le[:, 0]]], phi[cells[:, le[:, 1]]]
    sa, sb = s[cells[:, le[:, 0]]], s[cells[:, le[:, 1]]]
    cross = (pa > 0) != (pb > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(cross, pa / (pa - pb), np.nan)
    se = sa + t * (sb - sa)
    crossed = cross.any(axis=1)
    with np.errstate(invalid="ignore"):
        s_min = np.where(crossed, np.nanmin(np.where(cross, se, np.inf), axis=1), np.nan)
        s_max = np.where(crossed, np.nanmax(np.where(cross, se, -np.inf), axis=1), np.nan)
    return s_min, s_max, crossed


def _snapped(phi: Array, snap: float) -> Array:
    """``phi`` with the values within ``snap`` of 0 set to 0."""
    return np.where(np.abs(phi) <= snap, 0.0, phi) if snap > 0 else phi


def _on_line_tol(plate: CrackedPlate) -> float:
    """Vertices this close to the crack line are on it (see :func:`crack_cuts`)."""
    return _ON_LINE * max(plate.width, plate.height)


def _select_cells(x, cells, plate: CrackedPlate, placement: str, h_cell: Array):
    p0 = np.asarray(plate.p0, dtype=np.float64)
    d, n = plate.direction, plate.normal
    L = plate.length
    s_min, s_max, crossed = crack_chords(x, cells, p0, d, n, snap=_on_line_tol(plate))
    chord = np.where(crossed, s_max - s_min, 0.0)
    tol = 1e-9 * h_cell
    lo = -np.inf if plate.edge else 0.0
    # A cell the line only touches at a vertex (zero chord) is cut too when that vertex
    # lies on the crack before a tip: the core puts the vertex on the negative side,
    # and the positive cells around it must be cut for the crack to open there (else
    # the faces stay joined at that vertex). At a tip such cells are left alone.
    touch = crossed & (chord <= tol) & (s_min > lo + tol) & (s_max < L - tol)
    ok = (crossed & (chord > tol)) | touch
    if placement == "snap":
        mid = 0.5 * (s_min + s_max)
        sel = ok & (mid >= lo) & (mid <= L)
    else:
        sel = ok & (s_min >= lo - tol) & (s_max <= L + tol)
    return np.flatnonzero(sel), s_min, s_max


def _vertex_planes(
    x: Array, cells: npt.NDArray[np.int64], phi: Array, p0: Array, n: Array
) -> tuple[Array, Array]:
    """``points, normals (m, 2)``: the planes that cut ``cells (m, 3)``.

    The crack line, except in a cell with one corner V on it (``phi`` snapped to 0,
    the others off it): there the plane passes through ``x[V]`` itself, so the core
    (which tests ``(x - point) . normal > 0``) puts V on the negative side whatever
    the round-off, and, if the line crosses the opposite edge, through the crack line's
    crossing point of that edge, which the neighbour across it uses too.
    """
    m = len(cells)
    pts = np.tile(p0, (m, 1))
    nrm = np.tile(n, (m, 1))
    ph = phi[cells]
    on = ph == 0.0
    one = np.flatnonzero(on.sum(axis=1) == 1)
    if len(one) == 0:
        return pts, nrm
    k = np.argmax(on[one], axis=1)
    v = cells[one, k]
    pts[one] = x[v]
    # the opposite edge (corners k+1, k+2): crossed when its corners' sides differ
    a = cells[one, (k + 1) % 3]
    b = cells[one, (k + 2) % 3]
    pa, pb = phi[a], phi[b]
    crossed = np.flatnonzero((pa > 0) != (pb > 0))
    if len(crossed):
        i = one[crossed]
        t = pa[crossed] / (pa[crossed] - pb[crossed])
        c = x[a[crossed]] + t[:, None] * (x[b[crossed]] - x[a[crossed]])
        dv = c - x[v[crossed]]
        nv = np.column_stack([-dv[:, 1], dv[:, 0]])
        nv *= np.sign(nv @ n)[:, None]
        nrm[i] = nv / np.linalg.norm(nv, axis=1)[:, None]
    return pts, nrm


def crack_cuts(
    x: Array, cells: npt.NDArray[np.int64], plate: CrackedPlate, placement: str = "mesh"
) -> tuple[npt.NDArray[np.int64], Array, Array, list[Array]]:
    """The cell cuts of an embedded crack and its discrete tips (rank-local).

    Every cell whose chord of the crack line lies within the crack (or, with
    ``placement="snap"``, whose chord midpoint does) is cut by the crack line.
    A vertex within ``1e-8 max(W, H)`` of the line is on it, on the negative side (the
    core's rule for an exact vertex), so that a crack through vertices and one moved
    off them by round-off give the same discrete crack; the cells that touch the line
    only at such a vertex before a tip are cut too (else the faces stay joined there).

    Args:
        x: ``(num_nodes, 2)``; cells: ``(num_cells, 3)`` (the whole background mesh,
            or a rank's part of it).
        plate: the cracked plate.
        placement: ``"mesh"``/``"inside"`` (cells completely on the crack) or
            ``"snap"``.

    Returns:
        ``sel (m,)`` the cells to cut (rows of ``cells``), ``points (m, 2)`` and
        ``normals (m, 2)`` of their planes, and the discrete tips: ``(2,)`` points where
        the crack leaves its last cut cell, in the order of :meth:`CrackedPlate.tips`
        (empty when no cell is cut).
    """
    p0 = np.asarray(plate.p0, dtype=np.float64)
    phi = _snapped((x - p0) @ plate.normal, _on_line_tol(plate))
    # only cells with corners on both sides of the crack line can be cut
    pos = (phi > 0)[cells]
    cand = np.flatnonzero(pos.any(axis=1) & ~pos.all(axis=1))
    cx = x[cells[cand]]
    hc = np.linalg.norm(cx - cx.mean(axis=1, keepdims=True), axis=2).max(axis=1)
    sub, s_min, s_max = _select_cells(x, cells[cand], plate, placement, hc)
    sel = cand[sub]
    s_min, s_max = s_min[sub], s_max[sub]
    pts, nrm = _vertex_planes(x, cells[sel], phi, p0, plate.normal)
    if len(sel) == 0:
        return sel, pts, nrm, []
    d = plate.direction
    tips = [p0 + max(float(s_max.max()), 0.0) * d]
    if not plate.edge:
        tips = [p0 + float(s_min.min()) * d] + tips
    return sel, pts, nrm, tips


NO_CUT = "the crack cuts no cell: it is shorter than the mesh resolves; refine the mesh"


def cut_crack(body, plate: CrackedPlate, placement: str = "mesh") -> list[Array]:
    """Cut the crack into an uncut body with the virtual node algorithm (collective).

    The cells of :func:`crack_cuts`, chosen on each rank's part of the parent (owned
    and ghost cells; decisions depend only on geometry, so ranks agree), are gathered
    by global id and cut with
    :meth:`~vnode_dolfinx.bridge.cutbody.CutBody.cut_cells`, which rebuilds the body.
    (:func:`run_sif` instead passes the cuts to the body's constructor, which saves one
    simulation mesh.)

    Args:
        body: an uncut :class:`~vnode_dolfinx.bridge.cutbody.CutBody` of the plate.
        plate: the cracked plate.
        placement: ``"mesh"``/``"inside"`` or ``"snap"``.

    Returns:
        The discrete tips (see :func:`crack_cuts`), equal on every rank.
    """
    comm = body.comm
    lp = body.local
    sel, _, _, _ = crack_cuts(lp.parent.x, lp.parent.cells, plate, placement)
    sel = sel[lp.owned[sel]]
    gid = np.concatenate(comm.allgather(lp.cell_gid[sel]))
    order = np.argsort(gid)
    gid = gid[order]
    if len(gid) == 0:  # gathered from every rank: every rank raises
        raise ValueError(NO_CUT)
    # the tips from the gathered cells' own geometry (the same on every rank)
    cx = np.concatenate(comm.allgather(lp.parent.x[lp.parent.cells[sel]]))[order]
    x = cx.reshape(-1, 2)
    cells = np.arange(len(x)).reshape(-1, 3)
    _, pts, nrm, tips = crack_cuts(x, cells, plate, placement)
    body.cut_cells(gid, pts, nrm)
    return tips
