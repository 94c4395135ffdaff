"""Continuous collision detection (CCD) for point-triangle and edge-edge pairs.

Both kinds of query reduce to one question about a function of three parameters,

- vertex-face: ``F(t, u, v) = p(t) - [f0(t) + u (f1(t) - f0(t)) + v (f2(t) - f0(t))]``
  on ``t in [0, 1]``, ``u, v >= 0``, ``u + v <= 1``;
- edge-edge: ``F(t, u, v) = [ea0(t) + u (ea1(t) - ea0(t))] - [eb0(t) + v (eb1(t) - eb0(t))]``
  on ``[0, 1]^3``;

with every point moving linearly, ``x(t) = x_t0 + t (x_t1 - x_t0)``. A collision is a
zero of ``F`` in the (closed) domain: contact exactly at ``t = 0`` or ``t = 1``, or
exactly on an edge or a vertex of the face, counts.

Method (an inclusion-based root finder in the manner of Tight-Inclusion CCD, Wang et
al. 2021, vectorised over all queries at once; details in ``docs/collisions.md``):

- ``F = A(t) + u B(t) + v C(t)`` is *multilinear* in ``(t, u, v)``, so over an
  axis-aligned box its exact range per coordinate is spanned by its eight corner
  values. Each corner value is computed in ``float64`` with a rigorous forward error
  bound ``err = 1.01 gamma_7 18 M`` per coordinate (``gamma_7 = 7u/(1-7u)``,
  ``u = 2^-53``, ``M`` the largest magnitude of that coordinate over the eight input
  points): every monomial passes through at most 7 roundings and the absolute-value
  form of the expression is at most ``18 M`` (Higham, ch. 3). Box bounds are floats
  that enter as exact inputs, and bisection at any float midpoint covers a box exactly.
- A fourth component ``n . F``, with the box's own direction ``n = B x C`` (triangle
  normal or common normal of the edges) at mid time, is bounded the same way
  (``gamma_10``); it refutes near-coplanar boxes that no coordinate can.
- A box is discarded only if some component's corner values, widened by
  ``err + min_distance``, exclude zero (NaN comparisons keep it); for vertex-face also
  if it lies outside the triangle ``u + v <= 1`` (rounding can only keep boxes).
- Surviving boxes are bisected along the parameter contributing most to the range of
  the component closest to excluding zero. A box is *terminal* when all coordinate
  ranges are below ``max(tolerance, 64 err)`` or all widths below their parameter
  tolerances; it makes the query a hit and its lower time bound is a candidate time of
  impact ``T``. Boxes are processed depth first, a bounded number per query per round;
  once ``T`` is known, boxes starting at or after it are dropped and the rest clipped
  to end at ``T``, so only an earlier contact is searched for (this keeps sliding and
  resting contacts, whose zero sets are curves or surfaces, cheap).
- A query needing more than ``max_checks`` box evaluations is reported as a hit at its
  earliest undecided time (conservative; counted in :func:`ccd_stats`).

Guarantees: no false negatives (a query with a zero of ``F`` in the closed domain is
always a hit) whatever the rounding; the reported ``toi`` is a lower bound of the
earliest time of contact. A hit may be a false positive only if the primitives come
within about ``max(tolerance, 64 err) + min_distance`` (max-norm of ``F``) of each
other, or if the budget was exhausted. On the 7,279 sample queries of the Wang et al.
benchmark (``../shared/data/ccd-sample-queries``, 435 collisions) there are 0 false
negatives and 85 (vertex-face) + 125 (edge-edge) false positives at ``tolerance =
1e-6``, all of them within about ``1e-11`` of contact (ipctk's Tight-Inclusion: 85 +
135).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = ["CCDResult", "CCDStats", "ccd_stats", "check_queries", "edge_edge", "vertex_face"]

#: Unit roundoff of float64.
_U = 2.0**-53
#: ``gamma_7 * 18`` with a 1 % safety margin on the computation of the bound itself.
_ERR_FACTOR = 1.01 * 18.0 * (7.0 * _U / (1.0 - 7.0 * _U))
#: ``gamma_10 * 18`` (1 % margin): bound for ``F`` projected on a direction ``n``,
#: multiplied by ``sum_k |n_k| M_k``.
_ERR_FACTOR_N = 1.01 * 18.0 * (10.0 * _U / (1.0 - 10.0 * _U))
#: Smallest normal float64, added to every error bound (covers underflow).
_TINY = float(np.finfo(np.float64).tiny)
#: Largest coordinate magnitude accepted (no overflow anywhere in the bounds).
_MAX_COORD = 1e150
#: Smallest box width ever bisected (far above rounding resolution in [0, 1]).
_MIN_WIDTH = 2.0**-40


class CCDResult(NamedTuple):
    """Result of a batch of CCD queries.

    Attributes:
        hit: ``True`` where the query (conservatively) collides, shape ``(n,)``.
        toi: Time of impact in ``[0, 1]`` where ``hit``, ``inf`` elsewhere, shape
            ``(n,)``. It never exceeds the earliest true time of contact.
    """

    hit: npt.NDArray[np.bool_]
    toi: npt.NDArray[np.float64]


class CCDStats(NamedTuple):
    """Work counters of the last CCD batch (for benchmarks and diagnostics).

    Attributes:
        checks: Number of box evaluations per query, shape ``(n,)``.
        budget_exhausted: Queries reported as hits because ``max_checks`` was reached,
            shape ``(n,)``.
        rounds: Number of vectorised rounds of the whole batch.
    """

    checks: npt.NDArray[np.int64]
    budget_exhausted: npt.NDArray[np.bool_]
    rounds: int


_last_stats: CCDStats | None = None


def ccd_stats() -> CCDStats | None:
    """Work counters of the most recent call of :func:`vertex_face` or :func:`edge_edge`.

    Returns:
        The counters, or ``None`` before the first call.
    """
    return _last_stats


def check_queries(
    x0: npt.ArrayLike, x1: npt.ArrayLike, tolerance: float, min_distance: float, name: str
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Check a batch of CCD queries (as :func:`vertex_face` and :func:`edge_edge` take).

    Args:
        x0, x1: ``(n, 4, 3)`` the four points of each query at the start and end of
            the step.
        tolerance: Root-finding tolerance (finite, >= 0).
        min_distance: Separation counted as contact (finite, >= 0).
        name: The calling function, for the messages.

    Returns:
        ``(x0, x1)`` as float64 arrays.

    Raises:
        ValueError: naming ``name`` and the first bad query (NaN, infinite or too
            large coordinates), or a wrong shape or parameter.
    """
    a = np.asarray(x0, dtype=np.float64)
    b = np.asarray(x1, dtype=np.float64)
    for arr, label in ((a, "x0"), (b, "x1")):
        if arr.ndim != 3 or arr.shape[1:] != (4, 3):
            raise ValueError(
                f"{name}: {label} must have shape (n, 4, 3) (four points of each query), "
                f"got shape {arr.shape}"
            )
    if a.shape != b.shape:
        raise ValueError(f"{name}: x0 and x1 must have the same shape, got {a.shape} and {b.shape}")
    for arr, label in ((a, "x0"), (b, "x1")):
        bad = ~np.isfinite(arr).all(axis=(1, 2))
        if bad.any():
            idx = np.flatnonzero(bad)
            raise ValueError(
                f"{name}: {label} has NaN or infinite coordinates in {idx.size} queries "
                f"(first: query {int(idx[0])})"
            )
        big = (np.abs(arr) > _MAX_COORD).any(axis=(1, 2))
        if big.any():
            idx = np.flatnonzero(big)
            raise ValueError(
                f"{name}: {label} has coordinates above {_MAX_COORD:g} in magnitude in "
                f"{idx.size} queries (first: query {int(idx[0])}); rescale the positions"
            )
    if not (np.isfinite(tolerance) and tolerance >= 0.0):
        raise ValueError(f"{name}: tolerance must be finite and >= 0, got {tolerance}")
    if not (np.isfinite(min_distance) and min_distance >= 0.0):
        raise ValueError(f"{name}: min_distance must be finite and >= 0, got {min_distance}")
    return a, b


def _coefficients(
    x0: npt.NDArray[np.float64], x1: npt.NDArray[np.float64], vertex_face: bool
) -> npt.NDArray[np.float64]:
    """Coefficients of ``F(t, u, v) = A(t) + u B(t) + v C(t)`` with linear ``A, B, C``.

    Args:
        x0: Positions at ``t = 0``, shape ``(n, 4, 3)``.
        x1: Positions at ``t = 1``, shape ``(n, 4, 3)``.
        vertex_face: Vertex-face (``True``) or edge-edge (``False``) ordering.

    Returns:
        Array ``K`` of shape ``(2, 3, 3, n)`` (component-major, queries last):
        ``K[0, i, k]`` is coordinate ``k`` of ``A, B, C`` (``i = 0, 1, 2``) at ``t = 0``
        and ``K[1]`` the increments ``X(1) - X(0)``, so ``X(t) = K[0] + t K[1]``.
    """
    # vertex-face: F = (p - f0) + u (f0 - f1) + v (f0 - f2)
    # edge-edge:   F = (ea0 - eb0) + u (ea1 - ea0) + v (eb0 - eb1)
    pairs = ((0, 1), (1, 2), (1, 3)) if vertex_face else ((0, 2), (1, 0), (2, 3))
    p0 = np.moveaxis(x0, 0, -1)  # (4, 3, n)
    p1 = np.moveaxis(x1, 0, -1)
    k = np.empty((2, 3, 3, x0.shape[0]))
    for i, (a, b) in enumerate(pairs):
        k[0, i] = p0[a] - p0[b]
        k[1, i] = (p1[a] - p1[b]) - k[0, i]
    return k


def _tolerances(
    coef: npt.NDArray[np.float64], vertex_face: bool, tolerance: float
) -> npt.NDArray[np.float64]:
    """Per-query parameter tolerances for ``t, u, v``, shape ``(3, n)``.

    The width of a box in parameter ``s`` below ``tolerance / (3 S_s)``, ``S_s`` the
    largest rate of change of ``F`` (max-norm) along ``s``, changes ``F`` by at most
    ``tolerance / 3``; a box below all three is terminal.
    """
    k0, dk = coef[0], coef[1]
    a, b, c = dk[0], dk[1], dk[2]
    corners = [a, a + b, a + c] if vertex_face else [a, a + b, a + c, a + b + c]
    s_t = np.max([np.abs(x).max(axis=0) for x in corners], axis=0)
    k1 = k0 + dk
    s_u = np.maximum(np.abs(k0[1]).max(axis=0), np.abs(k1[1]).max(axis=0))
    s_v = np.maximum(np.abs(k0[2]).max(axis=0), np.abs(k1[2]).max(axis=0))
    sens = np.stack((s_t, s_u, s_v))
    with np.errstate(divide="ignore", invalid="ignore"):
        tol = tolerance / (3.0 * sens)
    tol[sens == 0.0] = np.inf
    return np.maximum(tol, _MIN_WIDTH)


def _box_ranges(
    coef: npt.NDArray[np.float64],
    box: npt.NDArray[np.float64],
    mag: npt.NDArray[np.float64],
    eps: npt.NDArray[np.float64],
    min_distance: float,
) -> tuple[npt.NDArray[np.float64], ...]:
    """Conservative range of ``F`` over boxes: its 3 coordinates and a 4th component.

    The 4th component is ``n . F`` for the box's own direction ``n = B x C`` at mid
    time (the triangle normal, or the common normal of the two edges), normalised.
    ``n . F`` is multilinear too, so the same corner bound applies, with its own
    error bound ``gamma_10 * 18 * sum_k |n_k| M_k`` (the value of ``n`` needs no
    accuracy: any direction gives a valid test).

    Args:
        coef: Coefficients of each box's query, shape ``(2, 3, 3, w)``.
        box: Boxes, shape ``(6, w)``: rows ``t_lo, t_hi, u_lo, u_hi, v_lo, v_hi``.
        mag: Largest coordinate magnitudes of each box's query, shape ``(3, w)``.
        eps: Error bound plus ``min_distance`` per coordinate, shape ``(3, w)``.
        min_distance: Minimum separation.

    Returns:
        ``(xt, lo, hi, e)``: ``A, B, C`` (and their projections) at the box's two times
        ``(2, 3, 4, w)``; lower and upper bounds of the computed corner values
        ``(4, w)``; and ``e`` ``(4, w)`` such that the exact range of each component
        over the box lies in ``[lo - e, hi + e]`` (``min_distance`` added).
    """
    w = box.shape[1]
    xt = np.empty((2, 3, 4, w))
    for j in range(2):  # t_lo, t_hi
        np.multiply(box[j], coef[1], out=xt[j, :, :3])
        xt[j, :, :3] += coef[0]
    bs = xt[0, 1, :3] + xt[1, 1, :3]
    cs = xt[0, 2, :3] + xt[1, 2, :3]
    nrm = np.empty((3, w))
    nrm[0] = bs[1] * cs[2] - bs[2] * cs[1]
    nrm[1] = bs[2] * cs[0] - bs[0] * cs[2]
    nrm[2] = bs[0] * cs[1] - bs[1] * cs[0]
    nn = np.sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2])
    nn[nn == 0.0] = np.inf
    nrm /= nn
    g = xt[:, :, 3]
    np.multiply(xt[:, :, 0], nrm[0], out=g)
    g += xt[:, :, 1] * nrm[1]
    g += xt[:, :, 2] * nrm[2]
    e = np.empty((4, w))
    e[:3] = eps
    np.abs(nrm, out=nrm)
    e[3] = (nrm * (_ERR_FACTOR_N * mag + min_distance)).sum(axis=0)
    e[3] += _TINY

    av, bv, cv = xt[:, 0], xt[:, 1], xt[:, 2]  # (2[t], 4, w)
    b_lo, b_hi = box[2] * bv, box[3] * bv
    c_lo, c_hi = box[4] * cv, box[5] * cv
    # corner values, in the order of the error bound: (A + u B) + v C
    lo = (av + np.minimum(b_lo, b_hi)) + np.minimum(c_lo, c_hi)
    hi = (av + np.maximum(b_lo, b_hi)) + np.maximum(c_lo, c_hi)
    return xt, np.minimum(lo[0], lo[1]), np.maximum(hi[0], hi[1]), e


def _split_dimension(
    xt: npt.NDArray[np.float64],
    idx: npt.NDArray[np.intp],
    box: npt.NDArray[np.float64],
    lo: npt.NDArray[np.float64],
    hi: npt.NDArray[np.float64],
    e: npt.NDArray[np.float64],
    ratio: npt.NDArray[np.float64],
    tolerance: float,
) -> npt.NDArray[np.intp]:
    """Parameter (0: t, 1: u, 2: v) to bisect in each box, shape ``(w,)``.

    Greedy: among the components of ``F`` whose range still exceeds ``tolerance``,
    take the one closest to excluding zero (largest ``|centre| / (half range + e)``)
    and bisect the parameter that contributes most to its range. Parameters already
    below their tolerance are never chosen; if none is left for that component, the
    parameter widest relative to its tolerance is bisected.

    Args:
        xt: ``A, B, C`` at the two times of all evaluated boxes, ``(2, 3, 4, W)``.
        idx: Columns of ``xt`` of the boxes to split, shape ``(w,)``.
        box: The boxes to split, shape ``(6, w)``.
        lo: Their lower bounds of the components, shape ``(4, w)``.
        hi: Their upper bounds of the components, shape ``(4, w)``.
        e: Their error bounds of the components, shape ``(4, w)``.
        ratio: Their parameter widths over tolerances, shape ``(3, w)``.
        tolerance: Spatial tolerance.
    """
    w = box.shape[1]
    half = 0.5 * (hi - lo)
    gap = np.abs(0.5 * (hi + lo)) / (half + e)
    gap[2.0 * half <= tolerance] = -1.0
    x = xt[:, :, np.argmax(gap, axis=0), idx]  # (2[t], 3[ABC], w) of the chosen component
    c = np.empty((3, w))
    c[0] = np.abs(x[1, 0] - x[0, 0])
    c[0] += box[3] * np.abs(x[1, 1] - x[0, 1])
    c[0] += box[5] * np.abs(x[1, 2] - x[0, 2])
    np.maximum(np.abs(x[0, 1]), np.abs(x[1, 1]), out=c[1])
    c[1] *= box[3] - box[2]
    np.maximum(np.abs(x[0, 2]), np.abs(x[1, 2]), out=c[2])
    c[2] *= box[5] - box[4]
    c[ratio <= 1.0] = 0.0
    dim = np.argmax(c, axis=0)
    cols = np.arange(w)
    none = c[dim, cols] <= 0.0
    if none.any():
        dim[none] = np.argmax(ratio[:, none], axis=0)
    return dim


def _solve(
    x0: npt.NDArray[np.float64],
    x1: npt.NDArray[np.float64],
    vertex_face: bool,
    tolerance: float,
    min_distance: float,
    max_checks: int,
    boxes_per_round: int,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.float64], CCDStats]:
    """Vectorised inclusion-based root finding over all queries (see module docstring).

    Arrays are component-major (queries or boxes along the last axis) so that every
    NumPy operation runs over one long contiguous axis.
    """
    n = x0.shape[0]
    coef = _coefficients(x0, x1, vertex_face)  # (2, 3, 3, n)
    mag = np.maximum(np.abs(x0).max(axis=1), np.abs(x1).max(axis=1)).T.copy()  # (3, n)
    err = _ERR_FACTOR * mag + _TINY
    eps = err + min_distance  # (3, n)
    # ranges below a few rounding errors cannot shrink further: stop there at least
    stop = np.maximum(tolerance, 64.0 * err.max(axis=0))  # (n,)
    tol = _tolerances(coef, vertex_face, tolerance)  # (3, n)

    best = np.full(n, np.inf)  # earliest lower time bound of a terminal box
    checks = np.zeros(n, dtype=np.int64)
    exhausted = np.zeros(n, dtype=bool)

    # Worklist, sorted by (query, t_lo, -depth): box rows t_lo, t_hi, u_lo, u_hi, v_lo, v_hi.
    q = np.arange(n)
    box = np.zeros((6, n))
    box[1::2] = 1.0
    depth = np.zeros(n, dtype=np.int64)
    rounds = 0
    while q.size:
        rounds += 1
        # -- earliest-first scheduling: at most boxes_per_round boxes per query.
        if q.size > boxes_per_round:
            rank = np.arange(q.size) - np.searchsorted(q, q, side="left")
            active = rank < boxes_per_round
            qa, ba, da = q[active], box[:, active], depth[active]
            idle = ~active
            wq, wb, wd = q[idle], box[:, idle], depth[idle]
        else:
            qa, ba, da = q, box, depth
            wq, wb, wd = q[:0], box[:, :0], depth[:0]

        # -- conservative range of F over each active box.
        checks += np.bincount(qa, minlength=n)
        xt, lo, hi, e = _box_ranges(coef[..., qa], ba, mag[:, qa], eps[:, qa], min_distance)
        # refute only on definite evidence (a NaN comparison keeps the box)
        keep = ~np.any((lo > e) | (hi < -e), axis=0)
        lo3, hi3, e3 = lo[:3], hi[:3], e[:3]
        inside = np.all((lo3 >= -e3) & (hi3 <= e3), axis=0)
        ratio = (ba[1::2] - ba[0::2]) / tol[:, qa]  # (3, w)
        small = np.all(ratio <= 1.0, axis=0) | (np.max(hi3 - lo3, axis=0) <= stop[qa])
        terminal = keep & (small | inside)

        # -- terminal boxes: the query is a hit; the earliest such box bounds the toi.
        if terminal.any():
            tq, tlo = qa[terminal], ba[0, terminal]
            order = np.lexsort((tlo, tq))
            tq, tlo = tq[order], tlo[order]
            first = np.ones(tq.size, dtype=bool)
            first[1:] = tq[1:] != tq[:-1]
            tq, tlo = tq[first], tlo[first]
            best[tq] = np.minimum(best[tq], tlo)

        # -- bisect the other surviving boxes.
        split = keep & ~terminal
        sq, sb, sd = qa[split], ba[:, split], da[split] + 1
        idx = np.flatnonzero(split)
        dim = _split_dimension(
            xt, idx, sb, lo[:, idx], hi[:, idx], e[:, idx], ratio[:, idx], tolerance
        )
        cols = np.arange(sq.size)
        # children [lo, mid] and [mid, hi] cover the box exactly whatever mid's rounding
        mid = 0.5 * (sb[2 * dim, cols] + sb[2 * dim + 1, cols])
        left = sb.copy()
        left[2 * dim + 1, cols] = mid
        sb[2 * dim, cols] = mid
        cq = np.concatenate((sq, sq, wq))
        cb = np.concatenate((left, sb, wb), axis=1)
        cd = np.concatenate((sd, sd, wd))
        # -- drop boxes that start no earlier than a known impact, and for vertex-face
        #    boxes outside the triangle u + v <= 1 (rounding can only keep boxes).
        bq = best[cq]
        ok = cb[0] < bq
        # only roots before the best impact so far matter: clip the boxes there
        np.minimum(cb[1], bq, out=cb[1])
        if vertex_face:
            ok &= cb[2] + cb[4] <= 1.0
        # -- budget: undecided queries over max_checks become conservative hits.
        over = ok & (checks[cq] >= max_checks)
        if over.any():
            np.minimum.at(best, cq[over], cb[0, over])
            exhausted[cq[over]] = True
            ok &= ~over
        cq, cb, cd = cq[ok], cb[:, ok], cd[ok]

        # depth first (a first impact prunes and clips the rest early), earliest first
        order = np.lexsort((cb[0], (cq << 8) - cd))  # depth < 256 (widths >= 2^-40)
        q, box, depth = cq[order], cb[:, order], cd[order]

    hit = np.isfinite(best)
    return hit, best, CCDStats(checks, exhausted, rounds)


def _run(
    x0: npt.ArrayLike,
    x1: npt.ArrayLike,
    vertex_face: bool,
    tolerance: float,
    min_distance: float,
    max_checks: int,
    boxes_per_round: int,
    chunk_size: int,
    name: str,
) -> CCDResult:
    global _last_stats
    a, b = check_queries(x0, x1, tolerance, min_distance, name)
    if int(max_checks) < 1:
        raise ValueError(f"{name}: max_checks must be >= 1, got {max_checks}")
    if int(boxes_per_round) < 1:
        raise ValueError(f"{name}: boxes_per_round must be >= 1, got {boxes_per_round}")
    n = a.shape[0]
    hit = np.zeros(n, dtype=bool)
    toi = np.full(n, np.inf)
    checks = np.zeros(n, dtype=np.int64)
    exhausted = np.zeros(n, dtype=bool)
    rounds = 0
    for s in range(0, n, max(int(chunk_size), 1)):
        sl = slice(s, s + int(chunk_size))
        h, t, st = _solve(
            a[sl],
            b[sl],
            vertex_face,
            float(tolerance),
            float(min_distance),
            int(max_checks),
            int(boxes_per_round),
        )
        hit[sl], toi[sl], checks[sl], exhausted[sl] = h, t, st.checks, st.budget_exhausted
        rounds += st.rounds
    _last_stats = CCDStats(checks, exhausted, rounds)
    return CCDResult(hit, toi)


_DOC = """{summary}

    {description}

    Args:
        x0: Positions at ``t = 0``, shape ``(n, 4, 3)``, points in the order
            ``{order}``.
        x1: Positions at ``t = 1``, shape ``(n, 4, 3)``, same order.
        tolerance: Spatial tolerance (same unit as the positions): a hit may be a false
            positive only if the {pair} come within about this distance (max-norm) of
            each other; also the accuracy of ``toi`` in distance travelled.
        min_distance: Report contact when the {pair} come within this distance
            (max-norm, so conservative for the Euclidean distance).
        max_checks: Box evaluations allowed per query before it is reported as a
            (conservative) hit at its earliest undecided time.
        boxes_per_round: Boxes per query evaluated in one vectorised round.
        chunk_size: Queries solved together (bounds the memory of the worklist).

    Returns:
        ``CCDResult(hit, toi)``, both of shape ``(n,)``; ``toi`` is ``inf`` where there
        is no hit, and otherwise a lower bound of the earliest time of contact within
        the time tolerance.

    Raises:
        ValueError: If the shapes are not ``(n, 4, 3)``, positions are NaN or infinite,
            or a parameter is negative.
    """


def _batch_ccd(is_vertex_face: bool, name: str, **doc: str):
    """The public batch function of one kind of query (one body, one docstring)."""

    def batch(
        x0: npt.ArrayLike,
        x1: npt.ArrayLike,
        tolerance: float = 1e-6,
        min_distance: float = 0.0,
        *,
        max_checks: int = 100_000,
        boxes_per_round: int = 8,
        chunk_size: int = 32_768,
    ) -> CCDResult:
        return _run(
            x0,
            x1,
            is_vertex_face,
            tolerance,
            min_distance,
            max_checks,
            boxes_per_round,
            chunk_size,
            name,
        )

    batch.__name__ = batch.__qualname__ = name
    batch.__doc__ = _DOC.format(**doc)
    return batch


vertex_face = _batch_ccd(
    True,
    "vertex_face",
    summary="Continuous collision detection of points against moving triangles.",
    description="""Each query is a point ``v`` and a triangle ``(f0, f1, f2)`` moving linearly from
    ``x0`` (``t = 0``) to ``x1`` (``t = 1``). The answer is conservative: every query
    where the point touches the closed triangle at some ``t`` in the closed interval
    ``[0, 1]`` is a hit (contact at ``t = 0``, at ``t = 1``, on an edge or a vertex of
    the face included), whatever the floating-point rounding.""",
    order="v, f0, f1, f2",
    pair="point and the triangle",
)

edge_edge = _batch_ccd(
    False,
    "edge_edge",
    summary="Continuous collision detection of moving edge pairs.",
    description="""Each query is an edge ``(ea0, ea1)`` and an edge ``(eb0, eb1)`` moving linearly
    from ``x0`` (``t = 0``) to ``x1`` (``t = 1``). The answer is conservative: every
    query where the closed segments touch at some ``t`` in ``[0, 1]`` is a hit
    (endpoints, parallel and collinear overlaps, and contact at ``t = 0`` or ``t = 1``
    included), whatever the floating-point rounding.""",
    order="ea0, ea1, eb0, eb1",
    pair="edges",
)
