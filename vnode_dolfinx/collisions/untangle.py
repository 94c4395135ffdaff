"""Interfering surfaces after fracture: detection, perturbation and untangling.

The virtual node algorithm cracks material in place, so right after a cut the two new
faces of a crack coincide (distinct vertices at equal positions): there is no
collision-free state to start the self-collision loop from (paper, section 6.2).
This module provides what the paper uses then:

- :func:`interfering_faces`: faces in an intersecting pair (exact test,
  :mod:`.intersect`), optionally also faces closer than a margin to a primitive
  they do not share a vertex with; these are ignored by the collision loop.
- :func:`perturb`: moves the vertices of the given faces inwards along their vertex
  normals by a small amount (each piece shrinks, coincident crack faces separate); the
  result is checked with the exact test, so it is collision free exactly when
  reported so.
- :func:`untangle_displacements` and :func:`untangle`: penalty displacements in the
  manner of O'Brien and Hodgins 1999 (pushing the vertices of each intersecting face
  out of the other face's side, up to a thickness, with the opposite push on the
  other face), iterated until the surface no longer interferes (Baraff et al. 2003
  untangle until the intersection disappears). Each push acts on four points with
  weights summing to zero, so the displacements have no mass-weighted net motion for
  equal masses.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .broadphase import aabb_overlaps, candidates, check_faces, check_positions, swept_aabbs
from .intersect import surface_self_intersections, triangle_pairs_intersect
from .selfcollision import closest_point_triangle, edge_edge_contacts, vertex_face_contacts

__all__ = [
    "SeparateInfo",
    "UntangleInfo",
    "cone_directions",
    "facing_pairs",
    "interfering_faces",
    "perturb",
    "retreat_directions",
    "ring_directions",
    "separate",
    "untangle",
    "untangle_displacements",
    "vertex_normals",
]


class UntangleInfo(NamedTuple):
    """What :func:`untangle` did.

    Attributes:
        iterations: Penalty iterations run.
        pairs_before: Intersecting face pairs at the start.
        pairs_after: Intersecting face pairs at the end (0: untangled).
    """

    iterations: int
    pairs_before: int
    pairs_after: int


def _incidence(faces, n_vert):
    nf = faces.shape[0]
    return sp.csr_matrix(
        (np.ones(3 * nf), (faces.ravel(), np.repeat(np.arange(nf), 3))), shape=(n_vert, nf)
    )


def interfering_faces(
    faces: npt.ArrayLike, x: npt.ArrayLike, margin: float = 0.0
) -> npt.NDArray[np.bool_]:
    """Faces that intersect another face, or come closer than ``margin`` to a primitive.

    Args:
        faces: Triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        margin: Also flag the faces of vertex-face and edge-edge pairs (not sharing a
            vertex) closer than this (Euclidean); 0: intersections only.

    Returns:
        ``(num_faces,)`` bool.
    """
    a, _ = check_positions(x, None, "interfering_faces")
    f = check_faces(faces, a.shape[0], "interfering_faces")
    out = np.zeros(f.shape[0], dtype=bool)
    pairs = surface_self_intersections(f, a)
    out[pairs.ravel()] = True
    if margin > 0.0 and f.shape[0]:
        cand = candidates(f, a, None, inflation=margin)
        _, _, _, dv = vertex_face_contacts(cand.vf, f, a)
        _, _, _, de = edge_edge_contacts(cand.ee, cand.edges, a)
        close_vf = cand.vf[dv < margin]
        out[close_vf[:, 1]] = True
        verts = np.zeros(a.shape[0])
        verts[close_vf[:, 0]] = 1.0
        close_e = cand.edges[cand.ee[de < margin].ravel()]
        verts[close_e.ravel()] = 1.0
        inc = _incidence(f, a.shape[0])
        if close_e.size:  # faces holding a close edge: both of its ends are theirs
            both = np.asarray(inc[close_e[:, 0]].multiply(inc[close_e[:, 1]]).sum(axis=0)).ravel()
            out |= both > 0
        vf_faces = np.asarray(inc[close_vf[:, 0]].sum(axis=0)).ravel() if len(close_vf) else 0
        out |= np.asarray(vf_faces) > 0
    return out


def facing_pairs(
    faces: npt.ArrayLike,
    x: npt.ArrayLike,
    margin: float,
    mask: npt.ArrayLike | None = None,
) -> npt.NDArray[np.int64]:
    """Face pairs facing each other within ``margin``: the two sides of a fresh crack.

    Pairs ``(f, g)`` of masked faces that share no vertex, whose boxes inflated by
    ``margin`` overlap, and whose unit normals are nearly opposite (``n_f . n_g < -0.5``).

    Args:
        faces: Outward-oriented triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        margin: Distance (> 0).
        mask: Faces to consider, bool ``(num_faces,)``; default all.

    Returns:
        Pairs ``(k, 2)``, ``f < g``.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    a = np.asarray(x, dtype=np.float64)
    ids = np.arange(len(f)) if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
    if ids.size < 2:
        return np.zeros((0, 2), dtype=np.int64)
    lo, hi = swept_aabbs(a, None, f[ids], inflation=margin)
    pr = ids[aabb_overlaps(lo, hi)]
    shared = (f[pr[:, 0]][:, :, None] == f[pr[:, 1]][:, None, :]).any(axis=(1, 2))
    pr = pr[~shared]
    tri = a[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nn = np.linalg.norm(n, axis=1)
    n = n / np.where(nn > 0, nn, 1.0)[:, None]
    facing = np.einsum("ij,ij->i", n[pr[:, 0]], n[pr[:, 1]]) < -0.5
    return pr[facing]


def _unit_normals(f, x):
    n = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])
    nn = np.linalg.norm(n, axis=1)
    return n / np.where(nn > 0, nn, 1.0)[:, None]


def vertex_normals(faces: npt.ArrayLike, x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Area-weighted unit vertex normals ``(num_vertices, 3)`` (zero where unused)."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    x = np.asarray(x, dtype=np.float64)
    fn = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])
    vn = np.zeros_like(x)
    for k in range(3):
        np.add.at(vn, f[:, k], fn)
    nrm = np.linalg.norm(vn, axis=1)
    ok = nrm > 0
    vn[ok] /= nrm[ok, None]
    return vn


#: A vertex retreats only where some direction enters every incident face by at least
#: this (``-d . n_f``, unit normals): below it the star has no interior direction.
CONE_MIN = 1e-2


def cone_directions(
    faces: npt.ArrayLike, x: npt.ArrayLike, iterations: int = 64
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Directions into the solid at each vertex: against every incident face at once.

    For vertex ``v`` with incident unit face normals ``n_f``, ``d = -c / |c|`` with ``c``
    the point of the convex hull of the ``n_f`` nearest the origin (``iterations``
    Frank-Wolfe steps with exact line search from the mean normal, vectorised over the
    vertices). At the exact nearest point, ``c . n_f >= |c|^2`` for every ``f``, so
    ``d . n_f <= -|c|``: a displacement along ``d`` moves every incident face
    backwards, whatever their areas and angles (an area-weighted vertex normal does not:
    at an acute crack-outer-face wedge it leans out of a small face). The returned
    ``value`` is ``min_f (-d . n_f)`` of the ``d`` found; ``value <= 0`` where no
    direction enters every face (a crack front, whose star holds both sides of the
    crack, or a saddle).

    Args:
        faces: Outward-oriented triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        iterations: Frank-Wolfe steps.

    Returns:
        ``(d, value)``: unit directions ``(num_vertices, 3)`` and ``(num_vertices,)``
        (zero direction and ``-inf`` value where unused).
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    x = np.asarray(x, dtype=np.float64)
    nv = len(x)
    d = np.zeros_like(x)
    value = np.full(nv, -np.inf)
    if not len(f):
        return d, value
    n = _unit_normals(f, x)
    vert = f.ravel()
    fid = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(vert, kind="stable")
    vert, fid = vert[order], fid[order]
    cnt = np.bincount(vert, minlength=nv)
    slot = np.arange(len(vert)) - np.concatenate(([0], np.cumsum(cnt)[:-1]))[vert]
    used = np.flatnonzero(cnt)
    row = np.full(nv, -1, dtype=np.int64)
    row[used] = np.arange(len(used))
    normals = np.zeros((len(used), int(cnt.max()), 3))
    has = np.zeros(normals.shape[:2], dtype=bool)
    normals[row[vert], slot] = n[fid]
    has[row[vert], slot] = True
    c = normals.sum(axis=1) / cnt[used, None]
    ar = np.arange(len(used))
    for _ in range(int(iterations)):
        g = np.where(has, np.einsum("vkd,vd->vk", normals, c), np.inf)
        step = normals[ar, g.argmin(axis=1)] - c
        den = np.einsum("vd,vd->v", step, step)
        t = -np.einsum("vd,vd->v", c, step) / np.where(den > 0.0, den, 1.0)
        c = c + np.clip(np.where(den > 0.0, t, 0.0), 0.0, 1.0)[:, None] * step
    cn = np.linalg.norm(c, axis=1)
    du = -c / np.where(cn > 0.0, cn, 1.0)[:, None]
    val = np.where(has, -np.einsum("vkd,vd->vk", normals, du), np.inf).min(axis=1)
    val[cn == 0.0] = -np.inf
    d[used], value[used] = du, val
    return d, value


def perturb(
    faces: npt.ArrayLike,
    x: npt.ArrayLike,
    amount: float,
    mask: npt.ArrayLike | None = None,
) -> tuple[npt.NDArray[np.float64], bool]:
    """Move the vertices of the masked faces inwards by ``amount`` along vertex normals.

    Args:
        faces: Outward-oriented triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        amount: Distance (> 0).
        mask: Faces whose vertices move, bool ``(num_faces,)``; default all.

    Returns:
        ``(x_new, free)``: new positions and whether the surface is free of
        intersections afterwards (exact test).
    """
    a, _ = check_positions(x, None, "perturb")
    f = check_faces(faces, a.shape[0], "perturb")
    if not (np.isfinite(amount) and amount > 0.0):
        raise ValueError(f"perturb: amount must be finite and > 0, got {amount}")
    sel = f if mask is None else f[np.asarray(mask, dtype=bool)]
    move = np.zeros(a.shape[0], dtype=bool)
    move[sel.ravel()] = True
    vn = vertex_normals(f, a)
    out = a.copy()
    out[move] -= amount * vn[move]
    return out, not len(surface_self_intersections(f, out))


def ring_directions(faces: npt.ArrayLike, x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Unit directions ``(num_vertices, 3)`` from each vertex towards its one ring: the
    normalised sum of the unit vectors along its edges (zero where unused).

    At a knife edge (a crack front: the star holds both sides of the crack, no
    direction enters all its faces) this points into the thin wedge of material
    behind the front, so two fronts that meet at one point from opposite sides part.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    x = np.asarray(x, dtype=np.float64)
    out = np.zeros_like(x)
    if not len(f):
        return out
    e = np.concatenate((f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]))
    e = np.unique(np.concatenate((e, e[:, ::-1])), axis=0)
    u = x[e[:, 1]] - x[e[:, 0]]
    un = np.linalg.norm(u, axis=1)
    np.add.at(out, e[:, 0], u / np.where(un > 0, un, 1.0)[:, None])
    n = np.linalg.norm(out, axis=1)
    return out / np.where(n > 0, n, 1.0)[:, None]


def retreat_directions(
    faces: npt.ArrayLike,
    x: npt.ArrayLike,
    mask: npt.ArrayLike | None = None,
) -> npt.NDArray[np.float64]:
    """Unit directions ``(num_vertices, 3)`` into each vertex's own material.

    A vertex on a boundary edge (an edge of one face only: the rim of a shell or of a
    cracked open surface) retreats in the plane of its faces, perpendicular to its
    boundary edges and towards the faces' interiors (the sum over its boundary edges
    ``(a, b)`` of face ``(a, b, c)`` of the unit component of ``c - a`` normal to
    ``b - a``), so a shell stays in its plane and coincident rims of two pieces part;
    the other vertices of a piece with a rim (an open, connected set of faces) stay;
    any other vertex retreats against the area-weighted normal of its *masked* faces
    (those that intersect: the crack faces at a crack's rim, not the outer faces
    there), or of all its faces where that sum vanishes (into a closed surface's
    volume: the two coincident sides of a crack part along the crack's normal). Without
    a mask, a closed-surface vertex retreats along :func:`cone_directions`, into every
    one of its faces at once, and stays where no direction enters them all by
    ``CONE_MIN`` (crack fronts, saddles). Zero where unused or degenerate.

    Args:
        faces: Outward-oriented triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        mask: Faces whose normals count, bool ``(num_faces,)``; default all.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    x = np.asarray(x, dtype=np.float64)
    if mask is None:
        out, value = cone_directions(f, x)
        out[~(value > CONE_MIN)] = 0.0
    else:
        out = -vertex_normals(f, x)
    if mask is not None:
        sel = np.asarray(mask, dtype=bool)
        own = -vertex_normals(f[sel], x)
        has = np.linalg.norm(own, axis=1) > 0
        out[has] = own[has]
    if not len(f):
        return out
    e = np.concatenate((f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]))
    third = np.concatenate((f[:, 2], f[:, 0], f[:, 1]))
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = np.ravel(inv)
    bnd = cnt[inv] == 1
    if not bnd.any():
        return out
    a, b, c = x[e[bnd, 0]], x[e[bnd, 1]], x[third[bnd]]
    t = b - a
    tt = np.einsum("ij,ij->i", t, t)
    w = (c - a) - (np.einsum("ij,ij->i", c - a, t) / np.where(tt > 0, tt, 1.0))[:, None] * t
    wn = np.linalg.norm(w, axis=1)
    w = w / np.where(wn > 0, wn, 1.0)[:, None]
    d = np.zeros_like(x)
    on_rim = np.zeros(len(x), dtype=bool)
    for k in (0, 1):
        np.add.at(d, e[bnd, k], w)
        on_rim[e[bnd, k]] = True
    dn = np.linalg.norm(d, axis=1)
    d = d / np.where(dn > 0, dn, 1.0)[:, None]
    # open pieces (a shell): only the rim moves, in plane; their other vertices stay
    inc = _incidence(f, len(x))
    _, lab = connected_components(inc.T @ inc, directed=False)
    open_piece = np.zeros(lab.max() + 1, dtype=bool)
    open_piece[lab[np.flatnonzero(bnd) % len(f)]] = True  # edge row r is of face r % nf
    in_open = np.zeros(len(x), dtype=bool)
    in_open[f[open_piece[lab]].ravel()] = True
    out[in_open] = 0.0
    out[on_rim] = d[on_rim]
    return out


class SeparateInfo(NamedTuple):
    """What :func:`separate` did.

    Attributes:
        rounds: Retreat rounds run (0: the surface was free of intersections).
        moved_faces: Faces whose vertices retreated (over all rounds).
        amount: Largest retreat of a vertex [m].
        pairs_before: Intersecting face pairs at the start.
        pairs_after: Intersecting face pairs at the end (0: separated).
    """

    rounds: int
    moved_faces: int
    amount: float
    pairs_before: int
    pairs_after: int


def separate(
    faces: npt.ArrayLike,
    x: npt.ArrayLike,
    amount: float,
    max_amount: float,
    max_rounds: int = 12,
    margin: float = 0.0,
    crack_normals: bool = False,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], SeparateInfo]:
    """Make a surface free of intersections by retreating only the faces that intersect.

    Round ``k`` (``k = 0, 1, ...``) moves the vertices of every face in an intersecting
    pair (exact test) by ``amount 2^k`` (at most ``max_amount``) along
    :func:`retreat_directions` of the surface at the start, from the positions of the
    previous round; the faces found stay flagged. With ``crack_normals`` the
    directions use the normals of the faces of *facing* pairs found so far (unit
    normals ``n_f . n_g < -0.5``: the two sides of a crack), so a vertex on a crack's
    rim retreats along the crack's normal, and a vertex shared by both faces of a
    facing pair (a crack front) stays put; by default (the measured better choice on
    acute cuts, see docs/collisions.md) closed-surface vertices retreat along
    :func:`cone_directions` (into every incident face at once; crack fronts stay). It
    stops when the exact test finds
    no pair (the result is intersection free exactly when ``info.pairs_after == 0``)
    or after ``max_rounds``. After the first round, the crack-front vertices (no
    cone, left in place) of faces still intersecting are moved one at a time to the
    best of a few trial positions (towards or away from their one ring, along or
    against a face normal, into either side's cone; kept only when the local exact test
    finds fewer pairs). Pairs the retreats leave get up to ``max_rounds`` passes
    of :func:`untangle_displacements` (thickness ``max_amount``: each face's vertices
    pushed out of the other face's side). The two coincident sides of a fresh crack part by about
    twice the amount. The result is the state, after any round, with the fewest
    intersecting pairs (later rounds and pushes can make more); a surface free of
    intersections and of pairs closer than
    ``margin`` is returned unchanged.
    Cost: one exact test per round plus the flagged faces.

    Args:
        faces: Outward-oriented triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        amount: First retreat (> 0) [m].
        max_amount: Cap of a round's retreat (>= ``amount``) [m].
        max_rounds: Limit of rounds.
        margin: The first round also moves the faces of vertex-face and edge-edge
            pairs closer than this (:func:`interfering_faces`: near-touching pairs
            make CCD conservative and slow); 0: intersecting faces only.
        crack_normals: retreat closed-surface vertices along the normals of their
            faces in facing pairs, and keep vertices shared by both faces of a facing
            pair (crack fronts) in place, instead of against the whole vertex normal.

    Returns:
        ``(x_new, moved, info)``: positions, the faces moved ``(num_faces,)`` bool and a
        :class:`SeparateInfo`.
    """
    a, _ = check_positions(x, None, "separate")
    f = check_faces(faces, a.shape[0], "separate")
    if not (np.isfinite(amount) and amount > 0.0 and np.isfinite(max_amount)):
        raise ValueError(f"separate: amount must be finite and > 0, got {amount}")
    if max_amount < amount:
        raise ValueError(f"separate: max_amount {max_amount} must be >= amount {amount}")
    out = a.copy()
    moved = np.zeros(len(f), dtype=bool)
    pairs = surface_self_intersections(f, out)
    before = len(pairs)
    flag = interfering_faces(f, out, margin) if margin > 0.0 else np.zeros(len(f), bool)
    flag[pairs.ravel()] = True
    if not flag.any():
        return out, moved, SeparateInfo(0, 0, 0.0, 0, 0)
    crack = np.zeros(len(f), dtype=bool)
    pinned = np.zeros(len(a), dtype=bool)
    n = _unit_normals(f, a)
    rounds = 0
    step = float(amount)
    best = None  # after the first round: the start may hold near pairs to part
    while flag.any() and rounds < int(max_rounds):
        rounds += 1
        moved |= flag
        near = facing_pairs(f, a, margin, flag) if margin > 0.0 else np.zeros((0, 2), np.int64)
        cand = np.concatenate((pairs, near))
        fp = cand[np.einsum("ij,ij->i", n[cand[:, 0]], n[cand[:, 1]]) < -0.5]
        crack[fp.ravel()] = True
        both = (f[fp[:, 0]][:, :, None] == f[fp[:, 1]][:, None, :]).any(axis=2)
        pinned[f[fp[:, 0]][both]] = True
        direction = retreat_directions(f, a, crack if crack_normals else None)
        if crack_normals:
            direction[pinned] = 0.0
        verts = np.unique(f[flag])
        out[verts] += min(step, max_amount) * direction[verts]
        step *= 2.0
        pairs = surface_self_intersections(f, out)
        if len(pairs) and rounds == 1 and not crack_normals:
            # crack fronts left in place that still touch: move them one at a time
            out, pairs = _front_search(f, a, out, pairs, amount)
            moved[pairs.ravel()] = True
        if best is None or len(pairs) < len(best[1]):
            best = (out.copy(), pairs)
        flag = np.zeros(len(f), dtype=bool)
        flag[pairs.ravel()] = True
    push = 0
    while len(pairs) and push < int(max_rounds):  # what retreats cannot part: pair pushes
        push += 1
        moved[pairs.ravel()] = True
        dx = untangle_displacements(f, out, pairs, max_amount)
        out += dx
        pairs = surface_self_intersections(f, out)
        if len(pairs) < len(best[1]):
            best = (out.copy(), pairs)
    rounds += push
    # the state with the fewest intersecting pairs seen (more rounds can make more)
    out, pairs = best
    shift = np.linalg.norm(out - a, axis=1)
    info = SeparateInfo(rounds, int(moved.sum()), float(shift.max()), before, len(pairs))
    return out, moved, info


def _local_pairs(f, x, star, lo, hi):
    """Intersecting pairs ``(k, 2)`` of the faces ``star`` with any face (exact)."""
    tri = x[f[star]]
    slo, shi = tri.min(axis=(0, 1)), tri.max(axis=(0, 1))
    near = np.flatnonzero(((lo <= shi) & (hi >= slo)).all(axis=1))
    pr = np.stack(np.meshgrid(star, near, indexing="ij"), axis=-1).reshape(-1, 2)
    pr = pr[pr[:, 0] != pr[:, 1]]
    pr = np.sort(pr, axis=1)
    return pr[triangle_pairs_intersect(f, x, pr)]


def _front_search(f, a, x, pairs, amount, sweeps=3):
    """Move, one at a time, the vertices without a cone (crack fronts) of faces still in
    intersecting ``pairs``, each to the best of a few trial positions.

    Trials for vertex ``v``, each by ``amount`` and ``2 amount``: towards and away from
    its one ring, along and against the normal ``m`` of its first face, and into the
    cone of its faces on either side of ``m`` (a crack front's star holds both sides of
    the crack: into one side's material). A trial is kept when it lowers the number of
    intersecting pairs of the faces of ``v`` (exact, against the faces whose boxes
    overlap theirs); never more pairs than before. Vertices in ascending order, so the
    result does not depend on anything but the surface. Cost: the vertices of the
    remaining pairs times 12 local exact tests.

    Returns:
        ``(x, pairs)``: new positions and the intersecting pairs of the whole surface.
    """
    n = _unit_normals(f, a)
    _, value = cone_directions(f, a)
    ring = ring_directions(f, a)
    inc = _incidence(f, len(a)).tocsr()
    x = x.copy()
    for _ in range(int(sweeps)):
        verts = np.unique(f[np.unique(pairs.ravel())])
        verts = verts[~(value[verts] > CONE_MIN)]
        if not verts.size:
            break
        changed = False
        # boxes of the faces, inflated by the trial moves (2 amount); a move updates
        # the boxes of the moved vertex's faces only
        tri = x[f]
        lo, hi = tri.min(axis=1) - 2.0 * amount, tri.max(axis=1) + 2.0 * amount
        for v in verts:
            star = inc.indices[inc.indptr[v] : inc.indptr[v + 1]]
            m = n[star[0]]
            trials = [ring[v], -ring[v], m, -m]
            for sgn in (1.0, -1.0):
                side = star[sgn * (n[star] @ m) > 0.0]
                if side.size:
                    d, val = cone_directions(f[side], a)
                    trials.append(d[v])
            best = len(_local_pairs(f, x, star, lo, hi))
            pick = None
            for d in trials:
                if not np.any(d):
                    continue
                for s in (amount, 2.0 * amount):
                    xt = x[v] + s * d
                    old = x[v].copy()
                    x[v] = xt
                    k = len(_local_pairs(f, x, star, lo, hi))
                    x[v] = old
                    if k < best:
                        best, pick = k, xt
            if pick is not None:
                x[v] = pick
                changed = True
                tri = x[f[star]]
                lo[star] = tri.min(axis=1) - 2.0 * amount
                hi[star] = tri.max(axis=1) + 2.0 * amount
        pairs = surface_self_intersections(f, x)
        if not changed or not len(pairs):
            break
    return x, pairs


def untangle_displacements(
    faces: npt.ArrayLike,
    x: npt.ArrayLike,
    pairs: npt.ArrayLike,
    thickness: float,
) -> npt.NDArray[np.float64]:
    """Penalty displacements that push intersecting faces apart.

    For each intersecting pair ``(f, g)`` and each vertex ``p`` of one face (not a
    vertex of the other), with ``n`` the other face's unit outward normal and ``d`` the
    signed distance of ``p`` from its plane: if ``d < thickness`` and ``p`` lies within
    ``2 thickness`` plus the face size of the face's closest point, ``p`` moves by
    ``+s n / 2`` and the closest point of the other face by ``-s n / 2`` (spread with
    its barycentric weights), ``s = min(thickness - d, 4 thickness)`` (small steps:
    iterate). Displacements of
    a vertex from several pushes are averaged.

    Args:
        faces: Outward-oriented triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        pairs: Intersecting face pairs, shape ``(k, 2)``.
        thickness: Target separation (> 0).

    Returns:
        Displacements ``(num_vertices, 3)``.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    x = np.asarray(x, dtype=np.float64)
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    dx = np.zeros_like(x)
    cnt = np.zeros(len(x))
    if not len(pr):
        return dx
    src = np.concatenate((pr[:, 0], pr[:, 1]))  # face whose vertices are pushed
    dst = np.concatenate((pr[:, 1], pr[:, 0]))  # face pushing them
    v = f[src].ravel()
    g = np.repeat(dst, 3)
    keep = ~(f[g] == v[:, None]).any(axis=1)
    v, g = v[keep], g[keep]
    tri = x[f[g]]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    size = np.linalg.norm(nrm, axis=1)
    ok = size > 0
    v, g, tri, nrm, size = v[ok], g[ok], tri[ok], nrm[ok] / size[ok, None], size[ok]
    d = np.einsum("ij,ij->i", x[v] - tri[:, 0], nrm)
    bary, dist = closest_point_triangle(x[v], tri[:, 0], tri[:, 1], tri[:, 2])
    reach = 2.0 * thickness + np.sqrt(size)
    push = (d < thickness) & (dist <= reach)
    v, g, bary, nrm = v[push], g[push], bary[push], nrm[push]
    amt = 0.5 * np.minimum(thickness - d[push], 4.0 * thickness)[:, None] * nrm
    np.add.at(dx, v, amt)
    np.add.at(cnt, v, 1.0)
    for k in range(3):
        np.add.at(dx, f[g, k], -bary[:, k : k + 1] * amt)
        np.add.at(cnt, f[g, k], bary[:, k])
    moved = cnt > 0
    dx[moved] /= np.maximum(cnt[moved], 1.0)[:, None]
    return dx


def untangle(
    faces: npt.ArrayLike,
    x: npt.ArrayLike,
    thickness: float,
    max_iterations: int = 50,
) -> tuple[npt.NDArray[np.float64], UntangleInfo]:
    """Iterate :func:`untangle_displacements` until no face pair intersects.

    Args:
        faces: Outward-oriented triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        thickness: Separation the pushes aim for (> 0).
        max_iterations: Iteration limit.

    Returns:
        ``(x_new, info)``.
    """
    a, _ = check_positions(x, None, "untangle")
    f = check_faces(faces, a.shape[0], "untangle")
    if not (np.isfinite(thickness) and thickness > 0.0):
        raise ValueError(f"untangle: thickness must be finite and > 0, got {thickness}")
    out = a.copy()
    pairs = surface_self_intersections(f, out)
    before = len(pairs)
    it = 0
    while len(pairs) and it < int(max_iterations):
        it += 1
        out += untangle_displacements(f, out, pairs, thickness)
        pairs = surface_self_intersections(f, out)
    return out, UntangleInfo(it, before, len(pairs))
