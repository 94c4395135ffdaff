"""Broad phase: candidate pairs of a moving triangle surface from swept bounding boxes.

Every primitive (a vertex, an edge, a triangle) moving linearly from ``x0`` to ``x1``
is bounded by the axis-aligned box of its points at both times (exact: minima and
maxima of the inputs, then widened by ``inflation``). Two primitives can only touch
during the step if their boxes overlap (closed test), so the pairs of overlapping
boxes are conservative candidates for the narrow phase (:mod:`.ccd`).

Overlapping boxes are found by a uniform grid of columns plus a sweep, vectorised
over all boxes (``O(N log N)`` in the number of entries ``N``):

1. the sweep axis is the one along which the scene is thinnest; the other two axes
   carry a grid of square columns whose width is a small multiple of the mean box
   extent, so a box covers a few columns;
2. every box is entered in each column it covers, with its rank along the sweep axis
   (``np.repeat`` over the column counts); one ``np.sort`` of packed ``int64`` keys
   orders the entries by column, then by the sweep coordinate;
3. within a column, ``searchsorted`` gives each box the range of boxes whose lower
   sweep coordinate lies within its own sweep interval: exactly the pairs that overlap
   along the sweep axis; those ranges are expanded into pairs;
4. a pair is kept only in the one column that holds the lower corner of the two
   boxes' intersection (two bits per entry), so no pair is reported twice and no
   ``unique`` is needed; then the exact closed test on the two column axes.

Boxes covering more than 16 columns (rare) are paired on a coarser grid of their own
size (recursively), or tested against all boxes directly when there are few.
The result equals the brute-force ``O(n m)`` test (:func:`brute_force_overlaps`),
which the tests check on random meshes. All indices are local (``int64``).
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = [
    "Candidates",
    "aabb_overlaps",
    "brute_force_candidates",
    "brute_force_overlaps",
    "candidates",
    "surface_edges",
    "swept_aabbs",
]

#: Grid axes: 2 (columns across the sweep axis; measured fastest) or 3 (cells, the
#: sweep running inside each cell).
_GRID_AXES = 2
#: Cell width as a multiple of the mean box extent (largest grid axis).
_CELL_FACTOR = 1.5
#: Boxes covering more cells than this are paired by direct tests instead.
_MAX_CELLS = 16
#: Up to this many large boxes are tested against all boxes directly.
_DIRECT_MAX = 256
#: Largest number of (entry, entry) pairs expanded at once (bounds memory).
_PAIR_CHUNK = 1 << 18


class Candidates(NamedTuple):
    """Candidate pairs of a triangle surface.

    Attributes:
        vf: Vertex-face pairs ``(vertex, face)``, shape ``(k, 2)``, vertex not in face.
        ee: Edge-edge pairs ``(edge_a, edge_b)`` with ``edge_a < edge_b`` and no shared
            vertex, shape ``(l, 2)``; indices into ``edges``.
        edges: The surface edges, shape ``(num_edges, 2)``, each sorted.
    """

    vf: npt.NDArray[np.int64]
    ee: npt.NDArray[np.int64]
    edges: npt.NDArray[np.int64]


def _check_positions(x0: npt.ArrayLike, x1: npt.ArrayLike | None, name: str):
    a = np.asarray(x0, dtype=np.float64)
    b = a if x1 is None else np.asarray(x1, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name}: x0 must have shape (num_vertices, 3), got {a.shape}")
    if b.shape != a.shape:
        raise ValueError(f"{name}: x1 must have the shape of x0 {a.shape}, got {b.shape}")
    for arr, label in ((a, "x0"), (b, "x1")):
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            raise ValueError(
                f"{name}: {label} has NaN or infinite coordinates at {int(bad.sum())} "
                f"vertices (first: vertex {int(np.flatnonzero(bad)[0])})"
            )
    return a, b


def _check_faces(faces: npt.ArrayLike, num_vertices: int, name: str) -> npt.NDArray[np.int64]:
    f = np.asarray(faces)
    if f.size == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"{name}: faces must have shape (num_faces, 3), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"{name}: faces must be integers, got dtype {f.dtype}")
    f = f.astype(np.int64)
    bad = ((f < 0) | (f >= num_vertices)).any(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{name}: face {i} {f[i].tolist()} has a vertex index outside [0, {num_vertices})"
        )
    degenerate = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    if degenerate.any():
        i = int(np.flatnonzero(degenerate)[0])
        raise ValueError(f"{name}: face {i} {f[i].tolist()} repeats a vertex")
    return f


def surface_edges(faces: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Unique edges of a triangle surface.

    Args:
        faces: Triangles, shape ``(num_faces, 3)``.

    Returns:
        Edges, shape ``(num_edges, 2)``, each sorted (``e[:, 0] < e[:, 1]``), rows in
        lexicographic order.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e = np.concatenate((f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]))
    e.sort(axis=1)
    return np.unique(e, axis=0) if e.size else np.zeros((0, 2), dtype=np.int64)


def swept_aabbs(
    x0: npt.ArrayLike,
    x1: npt.ArrayLike | None = None,
    elements: npt.ArrayLike | None = None,
    inflation: float = 0.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Axis-aligned boxes of primitives swept from ``x0`` to ``x1``.

    Args:
        x0: Vertex positions at ``t = 0``, shape ``(num_vertices, 3)``.
        x1: Vertex positions at ``t = 1``, same shape; ``None`` for static boxes.
        elements: Vertex indices of each primitive, shape ``(m, k)`` (``k = 2`` for
            edges, ``3`` for triangles); ``None`` for the vertices themselves.
        inflation: Distance added on every side (e.g. a minimum separation).

    Returns:
        ``(lo, hi)``, each of shape ``(m, 3)`` (``m = num_vertices`` without
        ``elements``).
    """
    a = np.asarray(x0, dtype=np.float64)
    b = a if x1 is None else np.asarray(x1, dtype=np.float64)
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    if elements is not None:
        el = np.asarray(elements, dtype=np.int64)
        if el.ndim != 2:
            raise ValueError(f"swept_aabbs: elements must have shape (m, k), got {el.shape}")
        lo_e = lo[el[:, 0]].copy()
        hi_e = hi[el[:, 0]].copy()
        for j in range(1, el.shape[1]):
            np.minimum(lo_e, lo[el[:, j]], out=lo_e)
            np.maximum(hi_e, hi[el[:, j]], out=hi_e)
        lo, hi = lo_e, hi_e
    if inflation:
        if not (np.isfinite(inflation) and inflation >= 0.0):
            raise ValueError(f"swept_aabbs: inflation must be finite and >= 0, got {inflation}")
        lo = np.nextafter(lo - inflation, -np.inf)  # outwards, rounding included
        hi = np.nextafter(hi + inflation, np.inf)
    return lo, hi


def brute_force_overlaps(
    lo_a: npt.ArrayLike,
    hi_a: npt.ArrayLike,
    lo_b: npt.ArrayLike | None = None,
    hi_b: npt.ArrayLike | None = None,
    chunk: int = 1024,
) -> npt.NDArray[np.int64]:
    """All pairs of overlapping boxes by testing every pair (reference, ``O(n m)``).

    Args:
        lo_a: Lower corners of boxes A, shape ``(n, 3)``.
        hi_a: Upper corners of boxes A, shape ``(n, 3)``.
        lo_b: Lower corners of boxes B, shape ``(m, 3)``; ``None`` to pair A with itself.
        hi_b: Upper corners of boxes B, shape ``(m, 3)``.
        chunk: Rows of A tested at once.

    Returns:
        Pairs ``(i, j)`` (``i`` in A, ``j`` in B; ``i < j`` within A when B is
        ``None``), shape ``(k, 2)``, in lexicographic order.
    """
    la, ha = np.asarray(lo_a, float), np.asarray(hi_a, float)
    self_mode = lo_b is None
    lb, hb = (la, ha) if self_mode else (np.asarray(lo_b, float), np.asarray(hi_b, float))
    out = []
    for s in range(0, la.shape[0], chunk):
        ov = np.all(
            (la[s : s + chunk, None] <= hb[None]) & (lb[None] <= ha[s : s + chunk, None]),
            axis=2,
        )
        i, j = np.nonzero(ov)
        i = i + s
        if self_mode:
            keep = i < j
            i, j = i[keep], j[keep]
        out.append(np.stack((i, j), axis=1))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    return np.concatenate(out).astype(np.int64)


def _expand(first, count):
    """For ranges ``[first, first + count)``: (range index, position) of every member."""
    total = int(count.sum())
    owner = np.repeat(np.arange(first.size, dtype=np.int64), count)
    shift = np.repeat(first - (np.cumsum(count) - count), count)
    return owner, np.arange(total, dtype=np.int64) + shift


def _shared(i, j, verts_a, verts_b):
    """Pairs ``(i, j)`` whose primitives share a vertex; ``verts_*`` are ``(k, n)``."""
    shared = np.zeros(i.size, dtype=bool)
    for va in verts_a:
        a = va[i]
        for vb in verts_b:
            shared |= a == vb[j]
    return shared


def _cell_entries(ids, c_lo, c_hi, dims, rank, n_rank):
    """Sorted packed entries of boxes ``ids`` in every grid cell they cover.

    An entry is ``(cell * n_rank + rank) << d | corner``: the cell's linear index, the
    box's rank along the sweep axis, and ``d`` bits (one per grid axis) telling whether
    the cell is the box's lowest along that axis. Sorting the packed integers sorts the
    entries by cell, then by the sweep coordinate; the box is recovered from its rank.

    Args:
        ids: Boxes to enter, shape ``(n,)``.
        c_lo: Lowest cell of every box along each grid axis, shape ``(d, N)``.
        c_hi: Highest cell of every box along each grid axis, shape ``(d, N)``.
        dims: Grid dimensions, shape ``(d,)``.
        rank: Rank of every box along the sweep axis, shape ``(N,)``.
        n_rank: Number of ranks.
    """
    d = c_lo.shape[0]
    lo = c_lo[:, ids]
    span = c_hi[:, ids] - lo + 1  # (d, n)
    count = span.prod(axis=0)
    rep = np.repeat(np.arange(ids.size), count)
    k = np.arange(rep.size, dtype=np.int64) - np.repeat(np.cumsum(count) - count, count)
    cell = np.zeros(rep.size, dtype=np.int64)
    corner = np.zeros(rep.size, dtype=np.int64)
    stride = 1
    base = np.zeros(ids.size, dtype=np.int64)
    for a in range(d):
        base += stride * lo[a]
        if a < d - 1:
            s = span[a, rep]
            off = k % s
            k //= s
        else:
            off = k
        cell += stride * off
        corner |= (off == 0).astype(np.int64) << a
        stride *= int(dims[a])
    cell += base[rep]
    packed = ((cell * n_rank + rank[ids][rep]) << d) | corner
    packed.sort()
    return packed


def _pairs_in_ranges(first, last, box_p, cor_p, box_q, cor_q, full, test):
    """Expand entry ranges ``[first, last)`` into box pairs and filter them."""
    count = np.maximum(last - first, 0)
    out = []
    if count.size == 0:
        return out
    # chunks of about _PAIR_CHUNK entry pairs (bounds memory, stays in cache)
    csum = np.cumsum(count)
    n_chunks = int(csum[-1]) // _PAIR_CHUNK + 1
    cuts = np.searchsorted(csum, np.arange(1, n_chunks) * _PAIR_CHUNK)
    cuts = np.unique(np.concatenate(([0], cuts, [count.size])))
    for s, t in itertools.pairwise(cuts):
        owner, pos = _expand(first[s:t], count[s:t])
        ep = owner + s
        # Overlapping boxes share the cell max(c_lo_p, c_lo_q) (floor is monotone); a
        # shared cell is that one iff along each axis it is the lowest of p or of q:
        # so every pair is reported exactly once, in that cell.
        sel = np.flatnonzero((cor_p[ep] | cor_q[pos]) == full)
        out.append(test(box_p[ep[sel]], box_q[pos[sel]]))
    return out


def _big_pairs(la, ha, lb, hb):
    """Overlaps of a few large boxes A with boxes B, all ``(3, n)``; pairs ``(i, j)``."""
    if la.shape[1] <= _DIRECT_MAX:
        return brute_force_overlaps(la.T, ha.T, lb.T, hb.T)
    # a grid sized for the large boxes; smaller boxes of B cover a column or two there
    # (boxes large even at this scale recurse on a strictly smaller set)
    h = _CELL_FACTOR * float((ha - la).max(axis=0).mean())
    return _overlaps(la, ha, lb, hb, cell_size=h)


def _overlaps(la, ha, lb, hb, cell_size=None, verts_a=None, verts_b=None):
    """Overlapping box pairs by a grid plus a sweep; see :func:`aabb_overlaps`.

    Inputs are already checked and column-major, ``(3, n)``; ``lb`` is ``None`` to
    pair A with itself. With ``verts_a`` ``(ka, n)`` and ``verts_b`` ``(kb, m)``
    (vertex indices of the primitives) pairs sharing a vertex are dropped too.

    Returns:
        Pairs ``(i, j)``, shape ``(k, 2)`` (``i < j`` in self mode), in no particular
        but deterministic order.
    """
    self_mode = lb is None
    if self_mode:
        lb, hb, verts_b = la, ha, verts_a
    empty = np.zeros((0, 2), dtype=np.int64)
    n_a, n_b = la.shape[1], lb.shape[1]
    if n_a == 0 or n_b == 0:
        return empty
    origin = np.minimum(la.min(axis=1), lb.min(axis=1))
    top = np.maximum(ha.max(axis=1), hb.max(axis=1))
    # sweep along the axis where the scene is thinnest; the grid over _GRID_AXES axes
    sw = int(np.argmin(top - origin))
    ax = [k for k in range(3) if k != sw] + ([sw] if _GRID_AXES == 3 else [])
    other = [k for k in range(3) if k != sw]  # axes left to test after the sweep
    d = len(ax)
    full = (1 << d) - 1
    extent = float((top - origin)[ax].max())
    n_all = n_a + (0 if self_mode else n_b)
    if cell_size is None:
        ext = (ha[ax] - la[ax]).max(axis=0).sum()
        if not self_mode:
            ext += (hb[ax] - lb[ax]).max(axis=0).sum()
        h = _CELL_FACTOR * float(ext) / n_all
        h = max(h, extent / n_all ** (1.0 / d) / 4.0)  # (near) point boxes
    else:
        h = float(cell_size)
    h = max(h, extent / 2.0 ** (36 // d), np.finfo(np.float64).tiny)
    og = origin[ax][:, None]
    dims = np.floor((top[ax] - og[:, 0]) / h).astype(np.int64) + 1

    def cells(lo, hi):
        return (
            np.floor((lo[ax] - og) / h).astype(np.int64),
            np.floor((hi[ax] - og) / h).astype(np.int64),
        )

    ca_lo, ca_hi = cells(la, ha)
    cb_lo, cb_hi = (ca_lo, ca_hi) if self_mode else cells(lb, hb)
    big_a = (ca_hi - ca_lo + 1).prod(axis=0) > _MAX_CELLS
    big_b = big_a if self_mode else (cb_hi - cb_lo + 1).prod(axis=0) > _MAX_CELLS
    small_a = np.flatnonzero(~big_a)

    # ranks along the sweep axis over the union of A and B (A first)
    zlo = la[sw] if self_mode else np.concatenate((la[sw], lb[sw]))
    perm = np.argsort(zlo, kind="stable")
    n_rank = perm.size
    if float(np.prod(dims.astype(float))) * n_rank * 2.0**d >= 2.0**62:
        raise ValueError("aabb_overlaps: too many boxes for the packed hash keys")
    rank = np.empty(n_rank, dtype=np.int64)
    rank[perm] = np.arange(n_rank)
    zsorted = zlo[perm]

    def decode(ent, offset):
        r = ent >> d
        return perm[r % n_rank] - offset, r // n_rank, (ent & full).astype(np.uint8)

    ent_a = _cell_entries(small_a, ca_lo, ca_hi, dims, rank[:n_a], n_rank)
    box_a, cell_a, cor_a = decode(ent_a, 0)
    if self_mode:
        ent_b, box_b, cor_b = ent_a, box_a, cor_a
    else:
        ent_b = _cell_entries(np.flatnonzero(~big_b), cb_lo, cb_hi, dims, rank[n_a:], n_rank)
        box_b, cell_b, cor_b = decode(ent_b, n_a)

    def test(i, j):  # exact closed test on the other two axes (the sweep did its own)
        k = other[0]
        keep = (la[k, i] <= hb[k, j]) & (lb[k, j] <= ha[k, i])
        i, j = i[keep], j[keep]
        if verts_a is not None:
            keep = ~_shared(i, j, verts_a, verts_b)
            i, j = i[keep], j[keep]
        k = other[1]
        keep = (la[k, i] <= hb[k, j]) & (lb[k, j] <= ha[k, i])
        return np.stack((i[keep], j[keep]), axis=1)

    # Sweep 1: entry p of A pairs with the entries of B in its cell whose lower sweep
    # coordinate lies in [lo_p, hi_p] (in self mode: the later entries).
    r_hi = np.searchsorted(zsorted, ha[sw], side="right")[box_a]
    last = np.searchsorted(ent_b, (cell_a * n_rank + r_hi) << d, side="left")
    if self_mode:
        first = np.arange(1, ent_a.size + 1, dtype=np.int64)
    else:
        r_lo = np.searchsorted(zsorted, la[sw], side="left")[box_a]
        first = np.searchsorted(ent_b, (cell_a * n_rank + r_lo) << d, side="left")
    out = _pairs_in_ranges(first, last, box_a, cor_a, box_b, cor_b, full, test)
    if not self_mode:
        # Sweep 2: entry q of B pairs with the entries of A in its cell whose lower
        # sweep coordinate lies in (lo_q, hi_q] (equal lower ends were in sweep 1).
        r_lo = np.searchsorted(zsorted, lb[sw], side="right")[box_b]
        r_hi = np.searchsorted(zsorted, hb[sw], side="right")[box_b]
        first = np.searchsorted(ent_a, (cell_b * n_rank + r_lo) << d, side="left")
        last = np.searchsorted(ent_a, (cell_b * n_rank + r_hi) << d, side="left")
        out += _pairs_in_ranges(
            first, last, box_b, cor_b, box_a, cor_a, full, lambda q, p: test(p, q)
        )

    # boxes covering many cells: paired with every box by a coarser grid at their own
    # scale (or directly when few), so bimodal box sizes never go quadratic
    direct = []
    ids = np.flatnonzero(big_a)
    if ids.size:
        p = _big_pairs(la[:, ids], ha[:, ids], lb, hb)
        p[:, 0] = ids[p[:, 0]]
        if self_mode:  # each unordered pair once: big-small, or big-big with i < j
            p = p[(p[:, 0] != p[:, 1]) & (~big_a[p[:, 1]] | (p[:, 0] < p[:, 1]))]
        direct.append(p)
    ids = np.flatnonzero(big_b)
    if not self_mode and ids.size:
        p = _big_pairs(lb[:, ids], hb[:, ids], la[:, small_a], ha[:, small_a])
        direct.append(np.stack((small_a[p[:, 1]], ids[p[:, 0]]), axis=1))
    for p in direct:
        if verts_a is not None:
            p = p[~_shared(p[:, 0], p[:, 1], verts_a, verts_b)]
        out.append(p)
    if not out:
        return empty
    pairs = np.concatenate(out)
    if self_mode:
        pairs = np.stack((pairs.min(axis=1), pairs.max(axis=1)), axis=1)
    return pairs


def aabb_overlaps(
    lo_a: npt.ArrayLike,
    hi_a: npt.ArrayLike,
    lo_b: npt.ArrayLike | None = None,
    hi_b: npt.ArrayLike | None = None,
    cell_size: float | None = None,
) -> npt.NDArray[np.int64]:
    """All pairs of overlapping (closed) axis-aligned boxes, by spatial hashing.

    Boxes that would cover more than 16 columns (rare with the default cell size) are
    paired on a coarser grid of their own size, or directly when there are few.

    Args:
        lo_a: Lower corners of boxes A, shape ``(n, 3)``.
        hi_a: Upper corners of boxes A, shape ``(n, 3)``.
        lo_b: Lower corners of boxes B, shape ``(m, 3)``; ``None`` to pair A with itself.
        hi_b: Upper corners of boxes B, shape ``(m, 3)``.
        cell_size: Grid cell size; by default the mean largest box extent.

    Returns:
        Pairs ``(i, j)`` of overlapping boxes (``i`` in A, ``j`` in B; ``i < j`` within
        A when B is ``None``), shape ``(k, 2)``, in lexicographic order: the same set
        as :func:`brute_force_overlaps`.

    Raises:
        ValueError: If shapes are wrong, a box has ``lo > hi``, or a coordinate is not
            finite.
    """
    la, ha = np.asarray(lo_a, dtype=np.float64), np.asarray(hi_a, dtype=np.float64)
    self_mode = lo_b is None
    if self_mode:
        lb, hb = la, ha
    else:
        lb, hb = np.asarray(lo_b, dtype=np.float64), np.asarray(hi_b, dtype=np.float64)
    for lo, hi, label in ((la, ha, "A"), (lb, hb, "B")):
        if lo.ndim != 2 or lo.shape[1] != 3 or hi.shape != lo.shape:
            raise ValueError(
                f"aabb_overlaps: boxes {label} need lo and hi of shape (n, 3), got "
                f"{lo.shape} and {hi.shape}"
            )
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise ValueError(f"aabb_overlaps: boxes {label} have non-finite coordinates")
        bad = (lo > hi).any(axis=1)
        if bad.any():
            raise ValueError(
                f"aabb_overlaps: box {int(np.flatnonzero(bad)[0])} of {label} has lo > hi"
            )
    if cell_size is not None and not (np.isfinite(cell_size) and cell_size > 0.0):
        raise ValueError(f"aabb_overlaps: cell_size must be finite and > 0, got {cell_size}")
    col = np.ascontiguousarray
    if self_mode:
        pairs = _overlaps(col(la.T), col(ha.T), None, None, cell_size)
    else:
        pairs = _overlaps(col(la.T), col(ha.T), col(lb.T), col(hb.T), cell_size)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


def _filter_vf(pairs, faces):
    v, f = pairs[:, 0], pairs[:, 1]
    shared = (faces[f] == v[:, None]).any(axis=1)
    return pairs[~shared]


def _filter_ee(pairs, edges):
    ea, eb = edges[pairs[:, 0]], edges[pairs[:, 1]]
    shared = (ea[:, :, None] == eb[:, None, :]).any(axis=(1, 2))
    return pairs[~shared]


def candidates(
    faces: npt.ArrayLike,
    x0: npt.ArrayLike,
    x1: npt.ArrayLike | None = None,
    inflation: float = 0.0,
    edges: npt.ArrayLike | None = None,
    cell_size: float | None = None,
) -> Candidates:
    """Vertex-face and edge-edge candidate pairs of a moving triangle surface.

    Every pair whose swept boxes overlap is returned, except pairs that share a
    vertex (a vertex of the face itself, or edges with a common end).

    Args:
        faces: Triangles, shape ``(num_faces, 3)``.
        x0: Vertex positions at ``t = 0``, shape ``(num_vertices, 3)``.
        x1: Vertex positions at ``t = 1``, same shape; ``None`` for a static surface.
        inflation: Distance added to every box (for a minimum separation).
        edges: Surface edges ``(num_edges, 2)``; by default :func:`surface_edges`.
        cell_size: Hash cell size; see :func:`aabb_overlaps`.

    Returns:
        The candidates (all indices local to the given arrays).

    Raises:
        ValueError: On wrong shapes, NaN positions or out-of-range face indices.
    """
    a, b = _check_positions(x0, x1, "candidates")
    f = _check_faces(faces, a.shape[0], "candidates")
    if edges is None:
        e = surface_edges(f)
    else:
        e = np.asarray(edges)
        if e.size == 0:
            e = np.zeros((0, 2), dtype=np.int64)
        if e.ndim != 2 or e.shape[1] != 2 or not np.issubdtype(e.dtype, np.integer):
            raise ValueError(
                f"candidates: edges must be integers of shape (num_edges, 2), got {e.shape}"
            )
        e = e.astype(np.int64)
        bad = ((e < 0) | (e >= a.shape[0])).any(axis=1) | (e[:, 0] == e[:, 1])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"candidates: edge {i} {e[i].tolist()} is degenerate or out of range")
    if not (np.isfinite(inflation) and inflation >= 0.0):
        raise ValueError(f"candidates: inflation must be finite and >= 0, got {inflation}")
    if cell_size is not None and not (np.isfinite(cell_size) and cell_size > 0.0):
        raise ValueError(f"candidates: cell_size must be finite and > 0, got {cell_size}")
    # column-major boxes (3, n) of vertices, faces and edges
    lo = np.ascontiguousarray(np.minimum(a, b).T)
    hi = np.ascontiguousarray(np.maximum(a, b).T)
    if inflation:  # widened outwards, rounding included
        lo = np.nextafter(lo - inflation, -np.inf)
        hi = np.nextafter(hi + inflation, np.inf)

    def boxes(el):
        l, h = lo[:, el[:, 0]], hi[:, el[:, 0]]
        for k in range(1, el.shape[1]):
            np.minimum(l, lo[:, el[:, k]], out=l)
            np.maximum(h, hi[:, el[:, k]], out=h)
        return l, h

    used = np.zeros(a.shape[0], dtype=bool)
    used[f.ravel()] = True
    verts = np.flatnonzero(used)  # vertices on the surface only
    lo_f, hi_f = boxes(f)
    vf = _overlaps(lo[:, verts], hi[:, verts], lo_f, hi_f, cell_size, verts[None, :], f.T.copy())
    vf[:, 0] = verts[vf[:, 0]]
    lo_e, hi_e = boxes(e)
    ee = _overlaps(lo_e, hi_e, None, None, cell_size, e.T.copy())
    return Candidates(vf=vf, ee=ee, edges=e)


def brute_force_candidates(
    faces: npt.ArrayLike,
    x0: npt.ArrayLike,
    x1: npt.ArrayLike | None = None,
    inflation: float = 0.0,
) -> Candidates:
    """Reference for :func:`candidates` by testing every pair (``O(n^2)``; tests only).

    Args:
        faces: Triangles, shape ``(num_faces, 3)``.
        x0: Vertex positions at ``t = 0``, shape ``(num_vertices, 3)``.
        x1: Vertex positions at ``t = 1``; ``None`` for a static surface.
        inflation: Distance added to every box.

    Returns:
        The same candidates as :func:`candidates`.
    """
    a, b = _check_positions(x0, x1, "brute_force_candidates")
    f = _check_faces(faces, a.shape[0], "brute_force_candidates")
    e = surface_edges(f)
    lo_v, hi_v = swept_aabbs(a, b, None, inflation)
    lo_f, hi_f = swept_aabbs(a, b, f, inflation)
    lo_e, hi_e = swept_aabbs(a, b, e, inflation)
    verts = np.unique(f)
    vf = brute_force_overlaps(lo_v[verts], hi_v[verts], lo_f, hi_f)
    vf[:, 0] = verts[vf[:, 0]]
    vf = _filter_vf(vf, f)
    ee = _filter_ee(brute_force_overlaps(lo_e, hi_e), e)
    return Candidates(vf=vf, ee=ee, edges=e)
