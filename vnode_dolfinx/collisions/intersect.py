"""Exact triangle-triangle intersection test of a whole surface.

:func:`surface_self_intersections` returns every pair of faces of a triangle surface
that intersect (closed triangles: touching counts), except contact that the shared
vertices of a pair already imply:

- no shared vertex: the closed triangles have a common point;
- one shared vertex ``s``: they have a common point other than ``s``;
- one shared edge: they overlap beyond the edge (coplanar and folded onto each other);
- three shared vertices: always reported (a duplicated face).

The decisions are exact for the given ``float64`` coordinates. They use only the signs
of two predicates, ``orient3d`` (sign of ``det[a - d, b - d, c - d]``) and ``orient2d``
on a coordinate projection, evaluated in floating point with Shewchuk's static error
bound; the (few) signs the bound cannot certify are
recomputed exactly in integer arithmetic (every float is an integer times a power of
two; one power per query, Python integers in object arrays). Non-coplanar triangles
meet iff an edge of one meets the other (the six segment-triangle tests); coplanar
ones are tested in a projection onto the coordinate plane where the triangle's
projection is largest (an affine bijection of their plane).

Candidate pairs come from the broad phase (:func:`.broadphase.aabb_overlaps` on the
face boxes), so the cost is ``O(n log n)`` plus the overlapping pairs.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .broadphase import aabb_overlaps, check_faces, check_positions, swept_aabbs

__all__ = [
    "orient2d",
    "orient3d",
    "segment_triangle",
    "surface_self_intersections",
    "triangle_pairs_intersect",
]

_EPS = 2.0**-53
#: Shewchuk's ``o3derrboundA`` and ``ccwerrboundA`` (with a 1 % margin).
_O3D_BOUND = 1.01 * (7.0 + 56.0 * _EPS) * _EPS
_O2D_BOUND = 1.01 * (3.0 + 16.0 * _EPS) * _EPS
_TINY = float(np.finfo(np.float64).tiny)


def _exact_integers(points: npt.NDArray[np.float64]) -> npt.NDArray[np.object_]:
    """Exact integer images of float rows: ``points (k, m, d)`` times ``2^-E_k`` (one
    power of two per row ``k``, so signs of polynomials that are homogeneous in the
    points are unchanged), as Python integers in an object array."""
    mant, ex = np.frexp(points)
    whole = (mant * 2.0**53).astype(np.int64)  # exact: |mant| < 1
    ex = ex.astype(np.int64) - 53
    big = np.iinfo(np.int64).max
    lowest = np.where(whole == 0, big, ex).min(axis=(1, 2))
    lowest[lowest == big] = 0
    shift = np.where(whole == 0, 0, ex - lowest[:, None, None])
    return np.left_shift(whole.astype(object), shift.astype(object))


def _sign(values: npt.NDArray[np.object_]) -> npt.NDArray[np.int8]:
    return ((values > 0).astype(np.int8) - (values < 0).astype(np.int8)).astype(np.int8)


def _exact_orient3d(a, b, c, d) -> npt.NDArray[np.int8]:
    """Exact signs of ``det[a - d, b - d, c - d]`` for rows ``(k, 3)`` (integer arithmetic)."""
    ints = _exact_integers(np.stack((a, b, c, d), axis=1))
    u, v, w = (ints[:, j] - ints[:, 3] for j in range(3))
    det = (
        u[:, 0] * (v[:, 1] * w[:, 2] - v[:, 2] * w[:, 1])
        + u[:, 1] * (v[:, 2] * w[:, 0] - v[:, 0] * w[:, 2])
        + u[:, 2] * (v[:, 0] * w[:, 1] - v[:, 1] * w[:, 0])
    )
    return _sign(det)


def _exact_orient2d(a, b, c) -> npt.NDArray[np.int8]:
    """Exact signs of ``(b - a) x (c - a)`` for rows ``(k, 2)``."""
    ints = _exact_integers(np.stack((a, b, c), axis=1))
    u, v = ints[:, 1] - ints[:, 0], ints[:, 2] - ints[:, 0]
    return _sign(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


def orient3d(
    a: npt.ArrayLike, b: npt.ArrayLike, c: npt.ArrayLike, d: npt.ArrayLike
) -> npt.NDArray[np.int8]:
    """Exact sign of ``det[a - d, b - d, c - d]`` for batches of points.

    Positive when ``d`` lies below the plane of ``a, b, c`` (seen from where ``a, b, c``
    turn counter-clockwise), zero when the four points are coplanar.

    Args:
        a, b, c, d: Points, each of shape ``(n, 3)``.

    Returns:
        Signs ``-1, 0, 1``, shape ``(n,)``.
    """
    a, b, c, d = (np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in (a, b, c, d))
    u, v, w = a - d, b - d, c - d
    m1 = v[:, 1] * w[:, 2]
    m2 = v[:, 2] * w[:, 1]
    m3 = v[:, 2] * w[:, 0]
    m4 = v[:, 0] * w[:, 2]
    m5 = v[:, 0] * w[:, 1]
    m6 = v[:, 1] * w[:, 0]
    det = u[:, 0] * (m1 - m2) + u[:, 1] * (m3 - m4) + u[:, 2] * (m5 - m6)
    perm = (
        np.abs(u[:, 0]) * (np.abs(m1) + np.abs(m2))
        + np.abs(u[:, 1]) * (np.abs(m3) + np.abs(m4))
        + np.abs(u[:, 2]) * (np.abs(m5) + np.abs(m6))
    )
    bound = _O3D_BOUND * perm + _TINY
    sign = np.sign(det).astype(np.int8)
    unsure = ~(np.abs(det) > bound)
    sign[unsure & (perm == 0.0)] = 0  # some difference vanished exactly: det is 0
    i = np.flatnonzero(unsure & (perm != 0.0))
    if i.size:
        sign[i] = _exact_orient3d(a[i], b[i], c[i], d[i])
    return sign


def orient2d(a: npt.ArrayLike, b: npt.ArrayLike, c: npt.ArrayLike) -> npt.NDArray[np.int8]:
    """Exact sign of ``(b - a) x (c - a)`` for batches of 2D points.

    Args:
        a, b, c: Points, each of shape ``(n, 2)``.

    Returns:
        Signs ``-1, 0, 1`` (``1``: counter-clockwise), shape ``(n,)``.
    """
    a, b, c = (np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in (a, b, c))
    left = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
    right = (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    det = left - right
    bound = _O2D_BOUND * (np.abs(left) + np.abs(right)) + _TINY
    sign = np.sign(det).astype(np.int8)
    unsure = ~(np.abs(det) > bound)
    zero = unsure & (left == 0.0) & (right == 0.0)
    sign[zero] = 0
    i = np.flatnonzero(unsure & ~zero)
    if i.size:
        sign[i] = _exact_orient2d(a[i], b[i], c[i])
    return sign


def _drop_axis(a, b, c):
    """Coordinate axis to drop for each triangle: largest normal component ``(n,)``."""
    nrm = np.cross(b - a, c - a)
    return np.argmax(np.abs(nrm), axis=1)


def _project(p, axis):
    """Drop coordinate ``axis[i]`` of point ``p[i]``: ``(n, 3) -> (n, 2)``."""
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    return np.take_along_axis(p, keep, axis=1)


def _segments_2d(p, q, a, b):
    """Closed 2D segments ``pq`` and ``ab`` intersect, each ``(n, 2)``; ``(n,)`` bool."""
    d1, d2 = orient2d(p, q, a), orient2d(p, q, b)
    d3, d4 = orient2d(a, b, p), orient2d(a, b, q)
    hit = (d1.astype(np.int16) * d2 <= 0) & (d3.astype(np.int16) * d4 <= 0)
    col = (d1 == 0) & (d2 == 0)
    if col.any():  # collinear: overlap of the intervals on both axes
        lo1, hi1 = np.minimum(p, q), np.maximum(p, q)
        lo2, hi2 = np.minimum(a, b), np.maximum(a, b)
        over = np.all((lo1 <= hi2) & (lo2 <= hi1), axis=1)
        hit[col] = over[col]
    return hit


def _point_in_triangle_2d(p, a, b, c):
    """Closed 2D point-in-triangle for non-degenerate triangles, ``(n,)`` bool."""
    s1, s2, s3 = orient2d(a, b, p), orient2d(b, c, p), orient2d(c, a, p)
    return ~(((s1 > 0) | (s2 > 0) | (s3 > 0)) & ((s1 < 0) | (s2 < 0) | (s3 < 0)))


def _segment_triangle_coplanar(p, q, a, b, c):
    axis = _drop_axis(a, b, c)
    p2, q2, a2, b2, c2 = (_project(t, axis) for t in (p, q, a, b, c))
    ok = orient2d(a2, b2, c2) != 0  # degenerate triangles are skipped
    hit = _point_in_triangle_2d(p2, a2, b2, c2) | _point_in_triangle_2d(q2, a2, b2, c2)
    for e0, e1 in ((a2, b2), (b2, c2), (c2, a2)):
        hit |= _segments_2d(p2, q2, e0, e1)
    return hit & ok


def segment_triangle(
    p: npt.ArrayLike, q: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike, c: npt.ArrayLike
) -> npt.NDArray[np.bool_]:
    """Exact test: the closed segment ``pq`` meets the closed triangle ``abc``.

    Args:
        p, q: Segment ends, each of shape ``(n, 3)``.
        a, b, c: Triangle corners, each of shape ``(n, 3)``.

    Returns:
        ``(n,)`` bool (exactly degenerate triangles never intersect).
    """
    p, q, a, b, c = (np.asarray(t, dtype=np.float64).reshape(-1, 3) for t in (p, q, a, b, c))
    sp, sq = orient3d(a, b, c, p), orient3d(a, b, c, q)
    hit = np.zeros(p.shape[0], dtype=bool)
    cross = (sp.astype(np.int16) * sq <= 0) & ~((sp == 0) & (sq == 0))
    i = np.flatnonzero(cross)
    if i.size:
        o1 = orient3d(p[i], q[i], a[i], b[i])
        o2 = orient3d(p[i], q[i], b[i], c[i])
        o3 = orient3d(p[i], q[i], c[i], a[i])
        pos = (o1 > 0) | (o2 > 0) | (o3 > 0)
        neg = (o1 < 0) | (o2 < 0) | (o3 < 0)
        zero = (o1 == 0) & (o2 == 0) & (o3 == 0)  # only for degenerate triangles
        hit[i] = ~(pos & neg) & ~zero
    j = np.flatnonzero((sp == 0) & (sq == 0))
    if j.size:
        hit[j] = _segment_triangle_coplanar(p[j], q[j], a[j], b[j], c[j])
    return hit


def _in_cone(s, c, d, a):
    """Coplanar direction ``a - s`` lies in the closed cone of ``c - s, d - s`` at ``s``."""
    axis = _drop_axis(s, c, d)
    s2, c2, d2, a2 = (_project(t, axis) for t in (s, c, d, a))
    o = orient2d(s2, c2, d2).astype(np.int16)
    return (o != 0) & (orient2d(s2, c2, a2) * o >= 0) & (orient2d(s2, a2, d2) * o >= 0)


def triangle_pairs_intersect(
    faces: npt.ArrayLike, x: npt.ArrayLike, pairs: npt.ArrayLike
) -> npt.NDArray[np.bool_]:
    """Exact intersection test of given face pairs (shared vertices handled, see module).

    Args:
        faces: Triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        pairs: Face pairs ``(f, g)``, shape ``(k, 2)``.

    Returns:
        ``(k,)`` bool: the pair intersects beyond what its shared vertices imply.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    x = np.asarray(x, dtype=np.float64)
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    fa, fb = f[pr[:, 0]], f[pr[:, 1]]
    same = fa[:, :, None] == fb[:, None, :]  # (k, 3, 3)
    n_shared = same.any(axis=2).sum(axis=1)
    out = np.zeros(pr.shape[0], dtype=bool)
    out[n_shared == 3] = True

    # -- no shared vertex: the six segment-triangle tests
    i = np.flatnonzero(n_shared == 0)
    if i.size:
        ta, tb = x[fa[i]], x[fb[i]]
        hit = np.zeros(i.size, dtype=bool)
        for t1, t2 in ((ta, tb), (tb, ta)):
            for k in range(3):
                todo = np.flatnonzero(~hit)
                if not todo.size:
                    break
                p, q = t1[todo, k], t1[todo, (k + 1) % 3]
                hit[todo] = segment_triangle(p, q, t2[todo, 0], t2[todo, 1], t2[todo, 2])
        out[i] = hit

    # -- one shared vertex s: T1 = (s, a, b), T2 = (s, c, d)
    i = np.flatnonzero(n_shared == 1)
    if i.size:
        sa = same[i].any(axis=2)  # (m, 3) vertex of fa shared
        sb = same[i].any(axis=1)
        ka = np.argmax(sa, axis=1)
        kb = np.argmax(sb, axis=1)
        s = x[fa[i, ka]]
        a, b = x[fa[i, (ka + 1) % 3]], x[fa[i, (ka + 2) % 3]]
        c, d = x[fb[i, (kb + 1) % 3]], x[fb[i, (kb + 2) % 3]]
        hit = segment_triangle(a, b, s, c, d) | segment_triangle(c, d, s, a, b)
        for pt, (t0, t1, t2) in ((a, (s, c, d)), (b, (s, c, d)), (c, (s, a, b)), (d, (s, a, b))):
            todo = np.flatnonzero(~hit)
            if not todo.size:
                break
            cop = orient3d(t0[todo], t1[todo], t2[todo], pt[todo]) == 0
            cand = todo[cop]
            if cand.size:
                hit[cand] = _in_cone(t0[cand], t1[cand], t2[cand], pt[cand])
        out[i] = hit

    # -- one shared edge (s, t): T1 = (s, t, a), T2 = (s, t, b)
    i = np.flatnonzero(n_shared == 2)
    if i.size:
        sa = same[i].any(axis=2)
        sb = same[i].any(axis=1)
        ka = np.argmin(sa, axis=1)  # the vertex of fa not shared
        kb = np.argmin(sb, axis=1)
        s, t = x[fa[i, (ka + 1) % 3]], x[fa[i, (ka + 2) % 3]]
        a, b = x[fa[i, ka]], x[fb[i, kb]]
        cop = orient3d(s, t, a, b) == 0
        hit = np.zeros(i.size, dtype=bool)
        j = np.flatnonzero(cop)
        if j.size:
            axis = _drop_axis(s[j], t[j], a[j])
            s2, t2, a2, b2 = (_project(v[j], axis) for v in (s, t, a, b))
            oa = orient2d(s2, t2, a2).astype(np.int16)
            ob = orient2d(s2, t2, b2)
            hit[j] = oa * ob > 0
        out[i] = hit
    return out


def surface_self_intersections(
    faces: npt.ArrayLike,
    x: npt.ArrayLike,
    ignore: npt.ArrayLike | None = None,
) -> npt.NDArray[np.int64]:
    """All intersecting face pairs of a triangle surface (exact; see the module).

    Args:
        faces: Triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        ignore: Faces to leave out, bool ``(num_faces,)`` or indices; default none.

    Returns:
        Pairs ``(f, g)`` with ``f < g`` (face indices), shape ``(k, 2)``, lexicographic.

    Raises:
        ValueError: On wrong shapes, NaN positions or out-of-range face indices.
    """
    a, _ = check_positions(x, None, "surface_self_intersections")
    f = check_faces(faces, a.shape[0], "surface_self_intersections")
    active = np.ones(f.shape[0], dtype=bool)
    if ignore is not None:
        ig = np.asarray(ignore)
        if ig.dtype == bool:
            if ig.shape != (f.shape[0],):
                raise ValueError(
                    f"surface_self_intersections: ignore mask must have shape "
                    f"({f.shape[0]},), got {ig.shape}"
                )
            active &= ~ig
        elif ig.size:
            ig = ig.astype(np.int64).ravel()
            if ((ig < 0) | (ig >= f.shape[0])).any():
                raise ValueError("surface_self_intersections: ignore has a face index out of range")
            active[ig] = False
    ids = np.flatnonzero(active)
    if ids.size < 2:
        return np.zeros((0, 2), dtype=np.int64)
    lo, hi = swept_aabbs(a, None, f[ids])
    pairs = ids[aabb_overlaps(lo, hi)]
    if not pairs.size:
        return np.zeros((0, 2), dtype=np.int64)
    hit = triangle_pairs_intersect(f, a, pairs)
    out = pairs[hit]
    out = np.stack((out.min(axis=1), out.max(axis=1)), axis=1)
    return out[np.lexsort((out[:, 1], out[:, 0]))]
