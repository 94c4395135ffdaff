"""Broad phase: candidate pairs of a moving triangle surface from swept bounding boxes.

Every primitive (a vertex, an edge, a triangle) moving linearly from ``x0`` to ``x1``
is bounded by the axis-aligned box of its points at both times (exact: minima and
maxima of the inputs, then widened by ``inflation``). Two primitives can only touch
during the step if their boxes overlap (closed test), so the pairs of overlapping
boxes are conservative candidates for the narrow phase (:mod:`.ccd`).

Overlapping boxes are found by a uniform grid of columns plus a sweep, vectorised
over all boxes (``O(N log N)`` in the number of entries ``N``, plus the pairs):

1. the sweep axis is the one along which the scene is thinnest; the other two axes
   carry a grid of square columns whose width is a small multiple of the mean box
   extent, so a box covers a few columns;
2. coordinates are quantised to integers by a monotone map (``floor((x - origin) *
   scale)``: ``q(a) < q(b)`` implies ``a < b``), 29 bits across and up to 31 along the
   sweep;
3. every box is entered in each column it covers; one ``np.sort`` of packed ``int64``
   words ``column | z(lo) | corner bits | box`` orders the entries by column, then
   by the lower sweep end, and carries the box along (no ``argsort``);
4. within a column, one ``searchsorted`` gives each entry the range of later entries
   whose lower sweep end is at most its upper one; the ranges are expanded into pairs
   in chunks that stay in cache;
5. each pair's two cross axes and its corner rule (a pair is kept only in the one
   column that holds the lower corner of the two boxes' intersection, so no pair is
   reported twice and no ``unique`` is needed) are tested at once, by one integer
   subtraction per axis of words with guard bits (see :func:`_pairs`); pairs sharing
   a vertex are dropped; quantised ties (boxes touching within the resolution) are
   settled by the exact floating-point test.

Boxes covering more than 16 columns (rare) are paired on a coarser grid of their own
size (recursively), or tested against all boxes directly when there are few.
The result equals the brute-force ``O(n m)`` test (:func:`brute_force_overlaps`),
which the tests check on random meshes and on lattices of touching boxes. All indices
are local (``int64``).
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

#: Cell width as a multiple of the mean box extent (largest grid axis).
_CELL_FACTOR = 2.0
#: Boxes covering more cells than this are paired by direct tests instead.
_MAX_CELLS = 16
#: Up to this many large boxes are tested against all boxes directly.
_DIRECT_MAX = 256
#: Largest number of (entry, entry) pairs expanded at once (bounds memory).
_PAIR_CHUNK = 1 << 16
#: Bits of the quantised cross-axis coordinates (at most 29: the fields of _pairs).
_QBITS = 29
#: Fewest bits of the quantised sweep coordinate before the columns are coarsened.
_MIN_Z_BITS = 16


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


class _Entries(NamedTuple):
    """Column entries of one set of boxes, sorted by column, then lower sweep end.

    Attributes:
        key: ``column << B | z(lo)`` of every entry (``z`` the quantised sweep
            coordinate), non-decreasing, shape ``(n,)``.
        lim: ``column << B | z(hi)``: a later entry ``j`` of the same column can
            overlap this one along the sweep axis only if ``key[j] <= lim``, ``(n,)``.
        pw: Per cross axis ``a``, the entry's quantised bounds and corner bit packed
            for it as the first of a pair: ``(G + q(hi)) << 32 | (M - q(lo) + G) << 2
            | (2 + corner)``, ``uint64``, shape ``(2, n)`` (see :func:`_pairs`).
        qw: The same as the second of a pair: ``q(lo) << 32 | (M - q(hi)) << 2 |
            (1 - corner)``.
        verts: Vertex indices of the entry's primitive, shape ``(k, n)``, or ``None``.
        box: Box of every entry, shape ``(n,)``.
    """

    key: npt.NDArray[np.int64]
    lim: npt.NDArray[np.int64]
    pw: npt.NDArray[np.uint64]
    qw: npt.NDArray[np.uint64]
    verts: npt.NDArray[np.int64] | None
    box: npt.NDArray[np.int64]


def _quantise(x, origin, span, bits):
    """Monotone ``bits``-bit integer image ``floor((x - origin) * scale)`` of ``x``.

    Non-decreasing in ``x`` (every rounding is), so ``q(a) < q(b)`` implies
    ``a < b``: a quantised test that fails fails exactly, and only ties
    (``q(a) == q(b)``) need the exact test.

    Args:
        x: Coordinates, shape ``(k, n)``.
        origin: Lowest coordinate per row, shape ``(k,)``.
        span: Coordinate range per row, shape ``(k,)``.
        bits: Bits of the result.

    Returns:
        ``int64`` array of shape ``(k, n)`` with values in ``[0, 2^bits)``.
    """
    top = float((1 << bits) - 1)
    with np.errstate(divide="ignore", over="ignore"):
        scale = np.where(span > 0.0, top / span, 0.0)
    scale[~np.isfinite(scale)] = 0.0
    v = np.floor((x - origin[:, None]) * scale[:, None])
    return np.clip(v, 0.0, top).astype(np.int64)


def _pack_cross(lo, hi, origin, span):
    """Quantised cross-axis bounds of boxes, packed for :class:`_Entries`.

    Returns:
        ``(pw, qw)`` without the corner fields, each ``uint64`` of shape ``(2, n)``.
    """
    ql = _quantise(lo, origin, span, _QBITS).astype(np.uint64)
    qh = _quantise(hi, origin, span, _QBITS).astype(np.uint64)
    g, m = np.uint64(1 << _QBITS), np.uint64((1 << _QBITS) - 1)
    pw = ((qh + g) << np.uint64(32)) | ((m - ql + g) << np.uint64(2))
    qw = (ql << np.uint64(32)) | ((m - qh) << np.uint64(2))
    return pw, qw


def _entries(ids, c_lo, c_hi, dims, bits, z, cross, verts):
    """Entries of boxes ``ids`` in every column they cover, as :class:`_Entries`.

    One ``np.sort`` of packed ``int64`` words ``((column << B | z(lo)) << 2 |
    corner) << L | i`` (``i`` the box's position in ``ids``) orders them.

    Args:
        ids: Boxes to enter, shape ``(n,)``.
        c_lo: Lowest column of every box along each cross axis, shape ``(2, N)``.
        c_hi: Highest column of every box along each cross axis, shape ``(2, N)``.
        dims: Number of columns along each cross axis, shape ``(2,)``.
        bits: ``(B, L)``: bits of the quantised sweep coordinate and of ``i``.
        z: Quantised sweep coordinates ``z(lo), z(hi)`` of every box, ``(2, N)``.
        cross: Packed cross-axis bounds ``(pw, qw)`` of every box, each ``(2, N)``.
        verts: Vertex indices ``(k, N)`` or ``None``.
    """
    b, l = bits
    first = c_lo[:, ids]
    extra = c_hi[:, ids] - first  # columns covered beyond the first, per axis
    column = first[0] + int(dims[0]) * first[1]
    base = ((((column << b) | z[0, ids]) << 2) << l) | np.arange(ids.size)
    parts = []
    sel0 = np.arange(ids.size)
    for off0 in range(int(extra[0].max(initial=-1)) + 1):
        sel = sel0
        for off1 in range(int(extra[1, sel0].max(initial=-1)) + 1):
            corner = int(off0 == 0) | int(off1 == 0) << 1
            parts.append(base[sel] + ((((off0 + int(dims[0]) * off1) << b << 2) | corner) << l))
            sel = sel[extra[1, sel] > off1]
        sel0 = sel0[extra[0, sel0] > off0]
    packed = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    packed.sort()
    box = ids[packed & ((1 << l) - 1)]
    key = packed >> (l + 2)
    pw, qw = cross[0][:, box], cross[1][:, box]
    for a in (0, 1):
        corner = ((packed >> (l + a)) & 1).astype(np.uint64)
        pw[a] |= corner + np.uint64(2)
        qw[a] |= np.uint64(1) - corner
    return _Entries(
        key=key,
        lim=((key >> b) << b) | z[1, box],
        pw=pw,
        qw=qw,
        verts=None if verts is None else verts[:, box],
        box=box,
    )


def _pairs(first, last, p, q, zmask, exact, shared):
    """Box pairs of entries ``i`` of ``p`` and ``j`` in ``[first[i], last[i])`` of ``q``.

    Kept are pairs in the one column that holds the lower corner of the two boxes'
    intersection, whose boxes overlap (quantised tests, ties settled by ``exact``)
    and, with ``shared``, whose primitives share no vertex.

    The test of one cross axis is one subtraction: with ``G = 2^29`` and ``M = G -
    1``, ``pw_i - qw_j`` has the fields ``G + q(hi_i) - q(lo_j)`` (bits 32-61), ``G +
    q(hi_j) - q(lo_i)`` (bits 2-31) and ``1 + corner_i + corner_j`` (bits 0-1), each
    positive and below twice its guard ``G`` (or 2), so no borrow crosses them: the
    quantised intervals meet and one of the corner bits is set iff all three fields
    have their guard bit set.

    Returns:
        ``(bi, bj)``: lists of box indices of ``p`` and of ``q``, pair by pair.
    """
    count = np.maximum(last - first, 0)
    out_i, out_j = [], []
    if not count.size:
        return out_i, out_j
    csum = np.cumsum(count)
    n_chunks = int(csum[-1]) // _PAIR_CHUNK + 1
    cuts = np.searchsorted(csum, np.arange(1, n_chunks) * _PAIR_CHUNK)
    cuts = np.unique(np.concatenate(([0], cuts, [count.size])))
    g = np.uint64(1 << _QBITS)
    gg = np.uint64((1 << (32 + _QBITS)) | (1 << (2 + _QBITS)) | 2)  # the guard bits
    field, low, high = np.uint64((1 << 30) - 1), np.uint64(2), np.uint64(32)
    p0, p1, q0, q1 = p.pw[0], p.pw[1], q.qw[0], q.qw[1]
    for s, t in itertools.pairwise(cuts):
        c = count[s:t]
        i = np.repeat(np.arange(s, t), c)
        j = np.arange(i.size) + np.repeat(first[s:t] - (np.cumsum(c) - c), c)
        # Overlapping boxes share the column max(c_lo_p, c_lo_q) (floor is monotone); a
        # shared column is that one iff along each axis it is the lowest of p or of q:
        # so every pair is reported exactly once.
        d = p0[i] - q0[j]
        d &= p1[i] - q1[j]
        d &= gg
        sel = np.flatnonzero(d == gg)
        i, j = i[sel], j[sel]
        if shared:
            keep = np.ones(i.size, dtype=bool)
            for va in p.verts:
                vi = va[i]
                for vb in q.verts:
                    keep &= vi != vb[j]
            i, j = i[keep], j[keep]
        # ties of a quantised test (touching within the resolution): settled exactly
        tie = (q.key[j] & zmask) == (p.lim[i] & zmask)
        tie |= (p.key[i] & zmask) == (q.lim[j] & zmask)
        for d in (p0[i] - q0[j], p1[i] - q1[j]):
            tie |= ((d >> low) & field) == g
            tie |= ((d >> high) & field) == g
        bi, bj = p.box[i], q.box[j]
        if tie.any():
            t = np.flatnonzero(tie)
            keep = np.ones(i.size, dtype=bool)
            keep[t] = exact(bi[t], bj[t])
            bi, bj = bi[keep], bj[keep]
        out_i.append(bi)
        out_j.append(bj)
    return out_i, out_j


def _big_pairs(la, ha, lb, hb):
    """Overlaps of a few large boxes A with boxes B, all ``(3, n)``; pairs ``(i, j)``."""
    if la.shape[1] <= _DIRECT_MAX:
        return brute_force_overlaps(la.T, ha.T, lb.T, hb.T)
    # a grid sized for the large boxes; smaller boxes of B cover a column or two there
    # (boxes large even at this scale recurse on a strictly smaller set)
    h = _CELL_FACTOR * float((ha - la).max(axis=0).mean())
    return _overlaps(la, ha, lb, hb, cell_size=h)


def _shared(i, j, verts_a, verts_b):
    """Pairs ``(i, j)`` whose primitives share a vertex; ``verts_*`` are ``(k, n)``."""
    shared = np.zeros(i.size, dtype=bool)
    for va in verts_a:
        a = va[i]
        for vb in verts_b:
            shared |= a == vb[j]
    return shared


def _overlaps(la, ha, lb, hb, cell_size=None, verts_a=None, verts_b=None):
    """Overlapping box pairs by columns plus a sweep; see :func:`aabb_overlaps`.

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
    span = np.maximum(ha.max(axis=1), hb.max(axis=1)) - origin
    # sweep along the axis where the scene is thinnest; columns across the other two
    sw = int(np.argmin(span))
    ax = [k for k in range(3) if k != sw]
    extent = float(span[ax].max())
    n_all = n_a + (0 if self_mode else n_b)
    if cell_size is None:
        ext = np.maximum(ha[ax[0]] - la[ax[0]], ha[ax[1]] - la[ax[1]]).sum()
        if not self_mode:
            ext += np.maximum(hb[ax[0]] - lb[ax[0]], hb[ax[1]] - lb[ax[1]]).sum()
        h = _CELL_FACTOR * float(ext) / n_all
        h = max(h, extent / n_all**0.5 / 4.0)  # (near) point boxes
    else:
        h = float(cell_size)
    h = max(h, extent / 2.0**18, np.finfo(np.float64).tiny)
    og = origin[ax][:, None]
    while True:  # columns coarse enough for the packed sort keys (at most a few rounds)
        dims = np.floor(span[ax] / h).astype(np.int64) + 1
        ca_lo = np.floor((la[ax] - og) / h).astype(np.int64)
        ca_hi = np.floor((ha[ax] - og) / h).astype(np.int64)
        if self_mode:
            cb_lo, cb_hi = ca_lo, ca_hi
        else:
            cb_lo = np.floor((lb[ax] - og) / h).astype(np.int64)
            cb_hi = np.floor((hb[ax] - og) / h).astype(np.int64)
        big_a = (ca_hi[0] - ca_lo[0] + 1) * (ca_hi[1] - ca_lo[1] + 1) > _MAX_CELLS
        big_b = big_a if self_mode else (cb_hi[0] - cb_lo[0] + 1) * (cb_hi[1] - cb_lo[1] + 1)
        big_b = big_a if self_mode else big_b > _MAX_CELLS
        l_bits = max(n_a, n_b).bit_length()
        z_bits = 61 - int(dims[0] * dims[1] - 1).bit_length() - l_bits
        if z_bits >= _MIN_Z_BITS or dims[0] * dims[1] == 1:
            break
        h *= 2.0
    if z_bits < 1:
        raise ValueError(f"aabb_overlaps: too many boxes ({n_all}) for the packed sort keys")
    z_bits = min(z_bits, 31)
    small_a = np.flatnonzero(~big_a)
    lo_z, sp_z = origin[sw : sw + 1], span[sw : sw + 1]

    bits = (z_bits, l_bits)
    cross = (origin[ax], span[ax])

    def entries(ids, c_lo, c_hi, lo, hi, verts):
        z = _quantise(np.stack((lo[sw], hi[sw])), lo_z.repeat(2), sp_z.repeat(2), z_bits)
        return _entries(ids, c_lo, c_hi, dims, bits, z, _pack_cross(lo[ax], hi[ax], *cross), verts)

    ent_a = entries(small_a, ca_lo, ca_hi, la, ha, verts_a)
    rows = []

    def exact(i, j):  # the closed test of brute_force_overlaps, on rows lo, hi
        if not rows:
            rows.append(np.concatenate((la.T, ha.T), axis=1))
            rows.append(rows[0] if self_mode else np.concatenate((lb.T, hb.T), axis=1))
        a, b = rows[0][i], rows[1][j]
        return ((a[:, :3] <= b[:, 3:]) & (b[:, :3] <= a[:, 3:])).all(axis=1)

    zmask = (1 << z_bits) - 1
    shared = verts_a is not None
    if self_mode:
        # entry i pairs with the later entries of its column that can overlap it
        last = np.searchsorted(ent_a.key, ent_a.lim, side="right")
        first = np.arange(1, last.size + 1)
        bi, bj = _pairs(first, last, ent_a, ent_a, zmask, exact, shared)
    else:
        ent_b = entries(np.flatnonzero(~big_b), cb_lo, cb_hi, lb, hb, verts_b)
        # every pair once, from the entry earlier in the column (A first at equal keys)
        first = np.searchsorted(ent_b.key, ent_a.key, side="left")
        last = np.searchsorted(ent_b.key, ent_a.lim, side="right")
        bi, bj = _pairs(first, last, ent_a, ent_b, zmask, exact, shared)
        first = np.searchsorted(ent_a.key, ent_b.key, side="right")
        last = np.searchsorted(ent_a.key, ent_b.lim, side="right")
        bj2, bi2 = _pairs(first, last, ent_b, ent_a, zmask, lambda j, i: exact(i, j), shared)
        bi += bi2
        bj += bj2

    # boxes covering many columns: paired with every box by a coarser grid at their
    # own scale (or directly when few), so bimodal box sizes never go quadratic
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
        if shared:
            p = p[~_shared(p[:, 0], p[:, 1], verts_a, verts_b)]
        bi.append(p[:, 0])
        bj.append(p[:, 1])
    if not bi:
        return empty
    i, j = np.concatenate(bi), np.concatenate(bj)
    if self_mode:
        i, j = np.minimum(i, j), np.maximum(i, j)
    return np.stack((i, j), axis=1)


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
