"""Broad phase: candidate pairs of a moving triangle surface from swept bounding boxes.

Every primitive (a vertex, an edge, a triangle) moving linearly from ``x0`` to ``x1``
is bounded by the axis-aligned box of its points at both times (exact: minima and
maxima of the inputs, then widened by ``inflation``). Two primitives can only touch
during the step if their boxes overlap (closed test), so the pairs of overlapping
boxes are conservative candidates for the narrow phase (:mod:`.ccd`).

Overlapping boxes are found by a uniform grid of columns plus a sweep, vectorised
over all boxes (``O(N log N)`` in the number of entries ``N``, plus the pairs):

1. every coordinate becomes its exact rank among all coordinates of its axis (one
   ``argsort`` per axis; for :func:`candidates` of the vertices' boxes only, the
   boxes of edges and faces are then minima and maxima of ranks), so every later
   test is an exact integer test: no quantisation, no ties, no float tests;
2. the sweep axis is the one along which the scene is thinnest; the other two axes
   carry a grid of square columns 3x the mean box extent wide, so a box covers a few
   columns;
3. every box is entered in each column it covers; one ``np.sort`` of packed ``int64``
   words ``column | rank(lo) | corner bits | box`` orders the entries by column, then
   by the lower sweep end, and carries the box along;
4. within a column, one ``searchsorted`` gives each entry the range of later entries
   whose lower sweep end is at most its upper one; the ranges are walked by offset,
   over the entries sorted by range length (each step one vectorised test of all
   entries whose range is still that long, no index arrays of all pairs; the first
   steps of self pairs by slices);
5. each pair's two cross axes and its corner rule (a pair is kept only in the one
   column that holds the lower corner of the two boxes' intersection, so no pair is
   reported twice and no ``unique`` is needed) are tested by one integer subtraction
   of one ``uint64`` word per entry: ranks relative to the entry's column, clamped
   to it, in 15-bit fields with guard bits (see :func:`_words`; two words of global
   ranks when a column spans more than ``2^14`` ranks); then pairs sharing a vertex
   are dropped.

Boxes covering more than 16 columns (rare) are paired on a coarser grid of their own
size (recursively), or tested against all boxes directly when there are few.
The result equals the brute-force ``O(n m)`` test (:func:`brute_force_overlaps`),
which the tests check on random meshes and on lattices of touching boxes. All indices
are local (``int64``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = [
    "Candidates",
    "aabb_overlaps",
    "brute_force_candidates",
    "brute_force_overlaps",
    "candidates",
    "check_faces",
    "check_positions",
    "surface_edges",
    "swept_aabbs",
]

#: Cell width as a multiple of the mean box extent (largest grid axis).
_CELL_FACTOR = 3.0
#: Boxes covering more cells than this are paired by direct tests instead.
_MAX_CELLS = 16
#: Self pairs are tested by slices while this share of the ranges is still as long.
_DENSE = 0.6
#: Use the one-word pair test where the columns allow it (see :func:`_words`).
_ONE_WORD = True
#: Bits of the packed sort keys of :func:`_entries` (columns are coarsened to fit).
_KEY_BITS = 62
#: Boxes sampled (per set) for the mean box extent.
_SAMPLE = 1 << 13
#: Up to this many large boxes are tested against all boxes directly.
_DIRECT_MAX = 256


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


def check_positions(
    x0: npt.ArrayLike, x1: npt.ArrayLike | None, name: str
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Check the vertex positions of a (moving) surface.

    Args:
        x0: ``(num_vertices, 3)`` positions at the start of the step.
        x1: The same shape at the end of the step, or None (a static surface).
        name: The calling function, for the messages.

    Returns:
        ``(x0, x1)`` as float64 arrays (``x1`` is ``x0`` if it was None).

    Raises:
        ValueError: naming ``name`` and the first vertex with a NaN or infinite
            coordinate, or the wrong shape.
    """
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


def check_faces(faces: npt.ArrayLike, num_vertices: int, name: str) -> npt.NDArray[np.int64]:
    """Check the triangles of a surface.

    Args:
        faces: ``(num_faces, 3)`` vertex indices (an empty array for no faces).
        num_vertices: Number of vertices the indices refer to.
        name: The calling function, for the messages.

    Returns:
        ``(num_faces, 3)`` int64 faces.

    Raises:
        ValueError: naming ``name`` and the first face with an index outside
            ``[0, num_vertices)`` or a repeated vertex, or the wrong shape or dtype.
    """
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


def _ordinals(values: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.int64], np.ndarray]:
    """Exact integer image of coordinates: ``r(a) < r(b)`` iff ``a < b`` (and equal iff equal).

    Args:
        values: Coordinates, shape ``(m,)``.

    Returns:
        ``(ranks, table)``: the dense rank of every value, ``int64`` of shape ``(m,)``,
        and the distinct values in increasing order (``table[ranks] == values``).
    """
    order = np.argsort(values)
    s = values[order]
    new = np.empty(s.size, dtype=bool)
    new[:1] = True
    np.not_equal(s[1:], s[:-1], out=new[1:])
    ranks = np.empty(s.size, dtype=np.int64)
    ranks[order] = np.cumsum(new) - 1
    return ranks, s[new]


def _cols(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``a[:, idx]`` (``np.take`` along axis 1: several times faster than fancy indexing)."""
    return np.take(a, idx, axis=1)


class _Boxes(NamedTuple):
    """Boxes as exact ranks of their coordinates (see :func:`_ordinals`).

    Attributes:
        lo: Ranks of the lower corners per axis, shape ``(3, n)``.
        hi: Ranks of the upper corners per axis, shape ``(3, n)``.
        verts: Vertex indices of each box's primitive, shape ``(k, n)``, or ``None``.
    """

    lo: npt.NDArray[np.int64]
    hi: npt.NDArray[np.int64]
    verts: npt.NDArray[np.int64] | None

    def take(self, ids):
        verts = None if self.verts is None else _cols(self.verts, ids)
        return _Boxes(_cols(self.lo, ids), _cols(self.hi, ids), verts)


class _Entries(NamedTuple):
    """Column entries of one set of boxes, sorted by column, then lower sweep end.

    Attributes:
        key: ``column << B | r(lo)`` of every entry (``r`` the sweep-axis rank),
            non-decreasing, shape ``(n,)``.
        lim: ``column << B | r(hi)``: a later entry ``j`` of the same column overlaps
            this one along the sweep axis iff ``key[j] <= lim``, shape ``(n,)``.
        pw: The entry's cross-axis ranks and corner bits packed for it as the first
            of a pair, ``uint64`` of shape ``(w, n)`` (one or two words, see
            :func:`_words`).
        qw: The same as the second of a pair.
        verts: Vertex indices of the primitive of every box (not entry), shape ``(k,
            N)``, or ``None``.
        box: Box of every entry, shape ``(n,)``.
    """

    key: npt.NDArray[np.int64]
    lim: npt.NDArray[np.int64]
    pw: npt.NDArray[np.uint64]
    qw: npt.NDArray[np.uint64]
    verts: npt.NDArray[np.int64] | None
    box: npt.NDArray[np.int64]


#: Guard of the rank fields of the two-word test (global ranks stay below it).
_G2 = 1 << 29
#: Guard of the rank fields of the one-word test (column-local ranks stay below it).
_G1 = 1 << 14


def _words(lo, hi, corner, starts, col):
    """The pair-test words of entries, as ``(pw, qw)`` of :class:`_Entries`.

    One word (``starts`` given): along each cross axis the ranks are taken relative
    to the first rank of the entry's column and clamped to ``[0, G - 1]`` (``G =
    2^14``). That map is monotone, and for boxes covering the column it is exact
    wherever the test needs it (a lower end is never above the column's last rank,
    which is below ``G`` from its first, and an upper end never below its first), so
    the test stays exact. The word ``pw`` (first of a pair) holds ``G + r(hi_0)``,
    ``M - r(lo_0) + G``, ``G + r(hi_1)``, ``M - r(lo_1) + G`` in 15-bit fields from
    bit 49 down to bit 4 and ``2 + corner_1``, ``2 + corner_0`` in bits 2-3 and 0-1;
    ``qw`` (second) holds ``r(lo_0)``, ``M - r(hi_0)``, ``r(lo_1)``, ``M - r(hi_1)``,
    ``1 - corner_1``, ``1 - corner_0`` (``M = G - 1``). Two words (no ``starts``): one
    per axis of global ranks, ``(G + r(hi)) << 32 | (M - r(lo) + G) << 2 | (2 +
    corner)`` and ``r(lo) << 32 | (M - r(hi)) << 2 | (1 - corner)``, ``G = 2^29``.

    Args:
        lo: Cross-axis ranks of the entries' lower ends, shape ``(2, n)``.
        hi: The same of the upper ends.
        corner: ``corner_0 | corner_1 << 1`` (whether the column is the box's first
            along each axis), shape ``(n,)``.
        starts: Per axis the first rank of every column (indexed by ``col``), or
            ``None``.
        col: Per axis the entries' column indices into ``starts``, ``(2, n)``.

    Returns:
        ``(pw, qw)``, ``uint64`` of shape ``(w, n)``, ``w`` the number of words.
    """
    u = np.uint64
    if starts is None:
        lo, hi = lo.astype(u), hi.astype(u)
        c = np.stack((corner & 1, corner >> 1)).astype(u)
        g, m = u(_G2), u(_G2 - 1)
        pw = ((hi + g) << u(32)) | ((m - lo + g) << u(2)) | (c + u(2))
        qw = (lo << u(32)) | ((m - hi) << u(2)) | (u(1) - c)
        return pw, qw
    g, m = _G1, _G1 - 1
    # corner bits: 2 + corner_0 | (2 + corner_1) << 2 and 1 - corner_0 | (1 - corner_1) << 2
    spread = corner + (corner & 2)  # corner_0 | corner_1 << 2
    pw = spread + 0b1010
    qw = 0b0101 - spread
    for a in (0, 1):  # int64 arithmetic in place; the words are reinterpreted at the end
        r0 = np.take(starts[a], col[a])
        l = lo[a] - r0
        np.maximum(l, 0, out=l)
        h = hi[a] - r0
        np.minimum(h, m, out=h)
        shift = 34 - 30 * a  # fields of axis 0 at bits 34-63, of axis 1 at bits 4-33
        r0 = np.subtract(m, h, out=r0)
        h += g
        h <<= 15
        h -= l
        h += m + g
        h <<= shift
        pw |= h
        l <<= 15
        l |= r0
        l <<= shift
        qw |= l
    return pw.view(u)[None], qw.view(u)[None]


def _entries(ids, c_lo, c_hi, dims, bits, z_lo, z_hi, cross, starts, verts):
    """Entries of boxes ``ids`` in every column they cover, as :class:`_Entries`.

    One ``np.sort`` of packed ``int64`` words ``((column << B | r(lo)) << 2 |
    corner) << L | i`` (``i`` the box's position in ``ids``) orders them.

    Args:
        ids: Boxes to enter, shape ``(n,)``.
        c_lo: Lowest column of every box along each cross axis, shape ``(2, N)``.
        c_hi: Highest column of every box along each cross axis, shape ``(2, N)``.
        dims: Number of columns along each cross axis, shape ``(2,)``.
        bits: ``(B, L)``: bits of the sweep ranks and of ``i``.
        z_lo: Sweep-axis ranks of the lower ends of boxes ``ids``, shape ``(n,)``.
        z_hi: The same of the upper ends.
        cross: Cross-axis ranks ``(lo, hi)`` of boxes ``ids``, each ``(2, n)``.
        starts: ``(s_0, s_1, flat)``: per cross axis the first rank of every column,
            by column (``s_a`` of shape ``(dims_a + 1,)``) or, with ``flat``, by flat
            index ``column_0 + dims_0 * column_1``; ``None`` for the two-word test
            (see :func:`_words`).
        verts: Vertex indices ``(k, N)`` or ``None``.
    """
    b, l = bits
    d0 = int(dims[0])
    first = _cols(c_lo, ids)
    extra = _cols(c_hi, ids) - first  # columns covered beyond the first, per axis
    column = first[0] + d0 * first[1]
    base = ((((column << b) | z_lo) << 2) << l) | np.arange(ids.size)
    parts = []
    sel0 = np.arange(ids.size)
    for off0 in range(int(extra[0].max(initial=-1)) + 1):
        sel = sel0
        for off1 in range(int(extra[1, sel0].max(initial=-1)) + 1):
            corner = int(off0 == 0) | int(off1 == 0) << 1
            parts.append(base[sel] + ((((off0 + d0 * off1) << b << 2) | corner) << l))
            sel = sel[extra[1, sel] > off1]
        sel0 = sel0[extra[0, sel0] > off0]
    packed = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    packed.sort()
    pos = packed & ((1 << l) - 1)
    key = packed >> (l + 2)
    corner = (packed >> l) & 3
    col = None
    if starts is not None:
        c = key >> b
        col = (c, c) if starts[2] else (c % d0, c // d0)
    pw, qw = _words(_cols(cross[0], pos), _cols(cross[1], pos), corner, starts, col)
    return _Entries(
        key=key,
        lim=((key >> b) << b) | np.take(z_hi, pos),
        pw=pw,
        qw=qw,
        verts=verts,
        box=np.take(ids, pos),
    )


def _pairs(first, count, p, q, shared):
    """Box pairs of entries ``i`` of ``p`` and ``first[i] <= j < first[i] + count[i]`` of ``q``.

    Kept are pairs in the one column that holds the lower corner of the two boxes'
    intersection, whose boxes overlap along both cross axes and, with ``shared``,
    whose primitives share no vertex.

    Both cross axes and the corner rule cost one subtraction per word (see
    :func:`_words`): ``pw_i - qw_j`` has the fields ``G + r(hi_i) - r(lo_j)``, ``G +
    r(hi_j) - r(lo_i)`` per axis and ``1 + corner_i + corner_j``, each positive and
    below twice its guard ``G`` (or 2), so no borrow crosses them: the intervals meet
    and one of the corner bits is set along each axis iff every field has its guard
    bit set. Ranks are exact, so the test is.

    The ranges are walked by offset ``k``: entries sorted by decreasing ``count``,
    step ``k`` tests the prefix of entries with ``count > k`` against ``first + k``
    at once (no index arrays of all pairs). For self pairs (``first = i + 1``) the
    first steps, while at least ``_DENSE`` of the ranges are that long, test slices
    ``i`` against ``i + 1 + k`` of all entries instead (no gathers).

    Returns:
        ``(bi, bj)``: box indices of ``p`` and of ``q``, pair by pair, shape ``(k,)``.
    """
    count = np.maximum(count, 0)
    c_max = int(count.max(initial=0))
    if c_max == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    at_least = np.cumsum(np.bincount(count, minlength=c_max + 1)[::-1])[::-1]  # #count >= k
    if p.pw.shape[0] == 1:
        guard = np.uint64((1 << 63) | (1 << 48) | (1 << 33) | (1 << 18) | (1 << 3) | (1 << 1))
    else:
        guard = np.uint64((_G2 << 32) | (_G2 << 2) | 2)
    dense_i, dense_j = [], []
    k0 = 0
    if p is q and first.size and first[0] == 1:  # self mode, first = i + 1: partners are
        # slices while most ranges are still long (no gathers); the rest by the prefix
        n = count.size
        while k0 < c_max and at_least[k0 + 1] >= _DENSE * n:
            m = n - 1 - k0
            d = p.pw[0][:m] - q.qw[0][k0 + 1 :]
            for w in range(1, p.pw.shape[0]):
                d &= p.pw[w][:m] - q.qw[w][k0 + 1 :]
            d &= guard
            hit = d == guard
            hit &= count[:m] > k0
            i = np.flatnonzero(hit)
            dense_i.append(i)
            dense_j.append(i + (k0 + 1))
            k0 += 1
    if c_max < 1 << 16:
        order = np.argsort((c_max - count).astype(np.uint16), kind="stable")
    else:
        order = np.argsort(-count, kind="stable")
    order = order[: at_least[k0 + 1]] if k0 < c_max else order[:0]
    f = first[order] + k0
    p0, p1 = np.take(p.pw[0], order), None
    q0, q1 = q.qw[0], None
    if p.pw.shape[0] == 2:
        p1, q1 = np.take(p.pw[1], order), q.qw[1]
    out_i, out_j = [], []
    for k in range(k0, c_max):
        m = int(at_least[k + 1])
        j = f[:m]
        d = p0[:m] - q0[j]
        if p1 is not None:
            d &= p1[:m] - q1[j]
        d &= guard
        s = np.flatnonzero(d == guard)
        out_i.append(s)
        out_j.append(j[s])
        j += 1  # in place: the next offset
    if out_i:
        dense_i.append(np.take(order, np.concatenate(out_i)))
        dense_j += out_j
    bi = np.take(p.box, np.concatenate(dense_i))
    bj = np.take(q.box, np.concatenate(dense_j))
    if shared:
        keep = np.ones(bi.size, dtype=bool)
        vj = [np.take(v, bj) for v in q.verts]
        for v in p.verts:
            vi = np.take(v, bi)
            for w in vj:
                keep &= vi != w
        bi, bj = bi[keep], bj[keep]
    return bi, bj


def _direct(a, b):
    """Overlapping pairs ``(i, j)`` of :class:`_Boxes` ``a`` and ``b`` by testing all."""
    out = []
    chunk = max(1, (1 << 22) // max(b.lo.shape[1], 1))
    for s in range(0, a.lo.shape[1], chunk):
        la, ha = a.lo[:, s : s + chunk, None], a.hi[:, s : s + chunk, None]
        ov = ((la <= b.hi[:, None]) & (b.lo[:, None] <= ha)).all(axis=0)
        i, j = np.nonzero(ov)
        out.append(np.stack((i + s, j), axis=1))
    return np.concatenate(out) if out else np.zeros((0, 2), dtype=np.int64)


def _big_pairs(a, b, tables):
    """Overlaps of a few large boxes ``a`` with boxes ``b`` (:class:`_Boxes`); ``(i, j)``."""
    if a.lo.shape[1] <= _DIRECT_MAX:
        return _direct(a, b)
    # a grid sized for the large boxes; smaller boxes of B cover a column or two there
    # (boxes large even at this scale recurse on a strictly smaller set)
    ext = [tables[k][a.hi[k]] - tables[k][a.lo[k]] for k in range(3)]
    h = _CELL_FACTOR * float(np.max(ext, axis=0).mean())
    return _overlaps(_Boxes(a.lo, a.hi, None), _Boxes(b.lo, b.hi, None), tables, cell_size=h)


def _shared(i, j, verts_a, verts_b):
    """Pairs ``(i, j)`` whose primitives share a vertex; ``verts_*`` are ``(k, n)``."""
    shared = np.zeros(i.size, dtype=bool)
    for va in verts_a:
        a = va[i]
        for vb in verts_b:
            shared |= a == vb[j]
    return shared


def _overlaps(a, b, tables, cell_size=None):
    """Overlapping box pairs by columns plus a sweep; see :func:`aabb_overlaps`.

    Args:
        a: Boxes A (:class:`_Boxes`); with ``verts``, pairs sharing a vertex are
            dropped.
        b: Boxes B, or ``None`` to pair A with itself.
        tables: Per axis the coordinate of every rank, as from :func:`_ordinals`.
        cell_size: Column width, or ``None`` for the default.

    Returns:
        Pairs ``(i, j)``, shape ``(k, 2)`` (``i < j`` in self mode), in no particular
        but deterministic order.
    """
    self_mode = b is None
    if self_mode:
        b = a
    empty = np.zeros((0, 2), dtype=np.int64)
    n_a, n_b = a.lo.shape[1], b.lo.shape[1]
    if n_a == 0 or n_b == 0:
        return empty
    r_lo = np.minimum(a.lo.min(axis=1), b.lo.min(axis=1))
    r_hi = np.maximum(a.hi.max(axis=1), b.hi.max(axis=1))
    # the grid works on coordinates times gs (halved if a range overflows; any monotone
    # map gives exact columns, only the ranks decide the tests)
    origin = np.array([tables[k][r_lo[k]] for k in range(3)])
    top = np.array([tables[k][r_hi[k]] for k in range(3)])
    gs = 1.0 if (np.abs(np.concatenate((origin, top))) < 2.0**1022).all() else 0.5
    origin *= gs
    span = top * gs - origin
    # sweep along the axis where the scene is thinnest; columns across the other two
    sw = int(np.argmin(span))
    ax = [k for k in range(3) if k != sw]
    extent = float(span[ax].max())
    n_all = n_a + (0 if self_mode else n_b)
    if cell_size is None:  # from the mean largest cross extent of (a sample of) the boxes
        ext, num = 0.0, 0
        for s in (a,) if self_mode else (a, b):
            step = max(1, s.lo.shape[1] // _SAMPLE)
            e = [gs * tables[k][s.hi[k, ::step]] - gs * tables[k][s.lo[k, ::step]] for k in ax]
            ext += float(np.maximum(*e).mean()) * s.lo.shape[1]
            num += s.lo.shape[1]
        h = _CELL_FACTOR * ext / num
        h = max(h, extent / n_all**0.5 / 4.0)  # (near) point boxes
    else:
        h = float(cell_size)
    h = max(h, extent / 2.0**18, np.finfo(np.float64).tiny)
    z_bits = max(int(r_hi[sw]).bit_length(), 1)
    l_bits = max(n_a, n_b).bit_length()
    while True:  # columns coarse enough for the packed sort keys (at most a few rounds)
        dims = np.floor(span[ax] / h).astype(np.int64) + 1
        if int(dims[0] * dims[1] - 1).bit_length() + z_bits + 2 + l_bits <= _KEY_BITS:
            break
        if dims[0] * dims[1] == 1:
            raise ValueError(f"aabb_overlaps: too many boxes ({n_all}) for the packed sort keys")
        h *= 2.0
    # the column of every rank (monotone, like the ranks), then of every box
    col = [np.floor((gs * tables[k] - origin[k]) / h).astype(np.int32) for k in ax]

    def columns(s):
        lo = np.stack([np.take(c, s.lo[k]) for c, k in zip(col, ax)]).astype(np.int64)
        hi = np.stack([np.take(c, s.hi[k]) for c, k in zip(col, ax)]).astype(np.int64)
        return lo, hi

    ca_lo, ca_hi = columns(a)
    cb_lo, cb_hi = (ca_lo, ca_hi) if self_mode else columns(b)
    big_a = (ca_hi[0] - ca_lo[0] + 1) * (ca_hi[1] - ca_lo[1] + 1) > _MAX_CELLS
    if self_mode:
        big_b = big_a
    else:
        big_b = (cb_hi[0] - cb_lo[0] + 1) * (cb_hi[1] - cb_lo[1] + 1) > _MAX_CELLS
    bits = (z_bits, l_bits)

    # one-word tests when no column spans more ranks than the local fields hold
    starts = [np.searchsorted(c, np.arange(d + 1)) for c, d in zip(col, dims)]
    if max(int(np.diff(st).max()) for st in starts) >= _G1 or not _ONE_WORD:
        starts = None
    elif dims[0] * dims[1] <= max(1 << 20, 4 * n_all):  # by flat column index, no divisions
        starts = (np.tile(starts[0][:-1], dims[1]), np.repeat(starts[1][:-1], dims[0]), True)
    else:
        starts = (starts[0], starts[1], False)

    def entries(ids, c_lo, c_hi, s):
        cross = (_cols(s.lo[ax], ids), _cols(s.hi[ax], ids))
        z_lo, z_hi = np.take(s.lo[sw], ids), np.take(s.hi[sw], ids)
        return _entries(ids, c_lo, c_hi, dims, bits, z_lo, z_hi, cross, starts, s.verts)

    small_a = np.flatnonzero(~big_a)
    ent_a = entries(small_a, ca_lo, ca_hi, a)
    shared = a.verts is not None
    if self_mode:
        # entry i pairs with the later entries of its column that overlap it
        last = np.searchsorted(ent_a.key, ent_a.lim, side="right")
        first = np.arange(1, last.size + 1)
        bi, bj = _pairs(first, last - first, ent_a, ent_a, shared)
        bi, bj = [bi], [bj]
    else:
        ent_b = entries(np.flatnonzero(~big_b), cb_lo, cb_hi, b)
        # every pair once, from the entry earlier in the column (A first at equal keys)
        first = np.searchsorted(ent_b.key, ent_a.key, side="left")
        last = np.searchsorted(ent_b.key, ent_a.lim, side="right")
        bi1, bj1 = _pairs(first, last - first, ent_a, ent_b, shared)
        first = np.searchsorted(ent_a.key, ent_b.key, side="right")
        last = np.searchsorted(ent_a.key, ent_b.lim, side="right")
        bj2, bi2 = _pairs(first, last - first, ent_b, ent_a, shared)
        bi, bj = [bi1, bi2], [bj1, bj2]

    # boxes covering many columns: paired with every box by a coarser grid at their
    # own scale (or directly when few), so bimodal box sizes never go quadratic
    direct = []
    ids = np.flatnonzero(big_a)
    if ids.size:
        p = _big_pairs(a.take(ids), b, tables)
        p[:, 0] = ids[p[:, 0]]
        if self_mode:  # each unordered pair once: big-small, or big-big with i < j
            p = p[(p[:, 0] != p[:, 1]) & (~big_a[p[:, 1]] | (p[:, 0] < p[:, 1]))]
        direct.append(p)
    ids = np.flatnonzero(big_b)
    if not self_mode and ids.size:
        p = _big_pairs(b.take(ids), a.take(small_a), tables)
        direct.append(np.stack((small_a[p[:, 1]], ids[p[:, 0]]), axis=1))
    for p in direct:
        if shared:
            p = p[~_shared(p[:, 0], p[:, 1], a.verts, b.verts)]
        bi.append(p[:, 0])
        bj.append(p[:, 1])
    i, j = np.concatenate(bi), np.concatenate(bj)
    if self_mode:
        i, j = np.minimum(i, j), np.maximum(i, j)
    return np.stack((i, j), axis=1)


def _ranked(boxes):
    """Rank the coordinates of boxes ``[(lo, hi), ...]`` (each ``(n, 3)``) jointly.

    Returns:
        ``(sets, tables)``: one :class:`_Boxes` per input (no vertices) and the
        per-axis tables of :func:`_ordinals`.
    """
    sizes = [lo.shape[0] for lo, _ in boxes]
    cuts = np.cumsum([0] + [2 * s for s in sizes])
    ranks, tables = [], []
    for k in range(3):
        r, t = _ordinals(np.concatenate([c[:, k] for lo, hi in boxes for c in (lo, hi)]))
        ranks.append(r)
        tables.append(t)
    ranks = np.stack(ranks)
    sets = []
    for s, c in zip(sizes, cuts[:-1]):
        sets.append(_Boxes(ranks[:, c : c + s], ranks[:, c + s : c + 2 * s], None))
    return sets, tables


def aabb_overlaps(
    lo_a: npt.ArrayLike,
    hi_a: npt.ArrayLike,
    lo_b: npt.ArrayLike | None = None,
    hi_b: npt.ArrayLike | None = None,
    cell_size: float | None = None,
) -> npt.NDArray[np.int64]:
    """All pairs of overlapping (closed) axis-aligned boxes, by columns plus a sweep.

    Boxes that would cover more than 16 columns (rare with the default cell size) are
    paired on a coarser grid of their own size, or directly when there are few.

    Args:
        lo_a: Lower corners of boxes A, shape ``(n, 3)``.
        hi_a: Upper corners of boxes A, shape ``(n, 3)``.
        lo_b: Lower corners of boxes B, shape ``(m, 3)``; ``None`` to pair A with itself.
        hi_b: Upper corners of boxes B, shape ``(m, 3)``.
        cell_size: Column width; by default 3x the mean largest box extent across.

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
    if self_mode:
        (a,), tables = _ranked([(la, ha)])
        pairs = _overlaps(a, None, tables, cell_size)
    else:
        (a, b), tables = _ranked([(la, ha), (lb, hb)])
        pairs = _overlaps(a, b, tables, cell_size)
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
        cell_size: Column width; see :func:`aabb_overlaps`.

    Returns:
        The candidates (all indices local to the given arrays).

    Raises:
        ValueError: On wrong shapes, NaN positions or out-of-range face indices.
    """
    a, b = check_positions(x0, x1, "candidates")
    f = check_faces(faces, a.shape[0], "candidates")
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
    # boxes of the vertices, widened outwards (rounding included); then every
    # coordinate becomes its exact rank among all of them, per axis, and the boxes of
    # faces and edges are minima and maxima of their vertices' ranks
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    if inflation:
        lo = np.nextafter(lo - inflation, -np.inf)
        hi = np.nextafter(hi + inflation, np.inf)
    (v_all,), tables = _ranked([(lo, hi)])

    def boxes(el, verts):
        l, h = _cols(v_all.lo, el[0]), _cols(v_all.hi, el[0])
        for k in range(1, el.shape[0]):
            np.minimum(l, _cols(v_all.lo, el[k]), out=l)
            np.maximum(h, _cols(v_all.hi, el[k]), out=h)
        return _Boxes(l, h, verts)

    used = np.zeros(a.shape[0], dtype=bool)
    used[f.ravel()] = True
    verts = np.flatnonzero(used)  # vertices on the surface only
    f_t, e_t = f.T.copy(), e.T.copy()
    small = np.int32 if a.shape[0] < 1 << 31 else np.int64  # vertex ids, compact
    v_t = verts[None]
    vf = _overlaps(boxes(v_t, v_t.astype(small)), boxes(f_t, f_t.astype(small)), tables, cell_size)
    vf[:, 0] = verts[vf[:, 0]]
    ee = _overlaps(boxes(e_t, e_t.astype(small)), None, tables, cell_size)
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
    a, b = check_positions(x0, x1, "brute_force_candidates")
    f = check_faces(faces, a.shape[0], "brute_force_candidates")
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
