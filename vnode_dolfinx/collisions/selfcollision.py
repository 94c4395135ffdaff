"""Self-collision of a moving triangle surface (Bridson, Fedkiw, Anderson 2002).

:func:`resolve` takes a surface that is collision free at ``x0`` and candidate end
positions ``x1`` (linear trajectories over a step ``dt``) and returns end positions
whose trajectories are collision free, in three stages:

1. **Proximity repulsions** at ``x0``: vertex-face and edge-edge pairs closer than
   ``thickness`` get an inelastic impulse that stops their approach, plus a repulsion
   that separates them at ``repulsion * (thickness - distance) / dt``; Coulomb friction
   (``friction``) reduces the tangential relative velocity.
2. **CCD impulses**, iterated: the colliding pairs of the linear trajectories
   (broad phase plus :mod:`.ccd`, no false negatives) get impulses along the normal
   at the time of impact, sized so that the pair ends at least ``separation`` apart.
   All pairs of a pass are applied together (Jacobi), each impulse divided by the
   largest number of pairs any of its vertices is in.
3. **Rigid impact zones** (the fail-safe): vertices of pairs still colliding are
   merged into zones (with the zones they touch) until nothing collides. A zone moves
   with the rigid velocity ``v = v_cm + w x (x0 - x_cm)`` that has the zone's linear
   and angular momentum, ``x1 = x0 + dt v``. Its trajectory is an invertible affine map
   of the zone at ``x0`` whose singular values are ``>= 1`` (``I + s [w]x``), so a zone
   never collides with itself and distances inside it never shrink: the loop ends, at
   the latest when one zone holds every colliding vertex. Should ``max_zone_passes``
   run out first, the whole surface stays at ``x0`` (``info.frozen``): collision free
   because ``x0`` is, at the price of the step's motion (not momentum conserving).

Every impulse acts on the four points of a pair with weights ``w`` summing to zero
(``1, -b0, -b1, -b2`` or ``1 - s, s, -(1 - t), -t``), so linear momentum is conserved
exactly; zones conserve linear and angular momentum exactly (to round-off).

``ignore`` leaves faces out (interfering triangles after fracture, paper section 6.2):
the remaining surface must be collision free at ``x0``. Vertex masses must be finite
and positive. Pure NumPy: for the embedded surface of a simulation see
:mod:`.self_scene`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .broadphase import candidates, check_faces, check_positions
from .continuous import surface_ccd

__all__ = [
    "Contacts",
    "SelfCollisionInfo",
    "apply_impulses",
    "closest_edge_edge",
    "closest_point_triangle",
    "edge_edge_contacts",
    "provably_apart",
    "proximity_contacts",
    "resolve",
    "rigid_zone_velocities",
    "vertex_face_contacts",
]


class Contacts(NamedTuple):
    """Pairs of surface primitives as four weighted points.

    Attributes:
        idx: Vertex indices of each pair, shape ``(k, 4)``: ``v, f0, f1, f2`` or
            ``ea0, ea1, eb0, eb1``.
        w: Weights, shape ``(k, 4)``, summing to zero per row: the separation vector is
            ``sum_j w[:, j] x[idx[:, j]]`` (from the face / edge b to the vertex / edge a).
        n: Unit normals, shape ``(k, 3)``, oriented along the separation.
        gap: Signed distance along ``n`` at the positions used, shape ``(k,)``.
    """

    idx: npt.NDArray[np.int64]
    w: npt.NDArray[np.float64]
    n: npt.NDArray[np.float64]
    gap: npt.NDArray[np.float64]


class SelfCollisionInfo(NamedTuple):
    """What :func:`resolve` did.

    Attributes:
        proximity: Number of proximity pairs that got a repulsion.
        impulse_passes: CCD impulse passes run.
        ccd_pairs: Colliding pairs found over all impulse passes.
        zones: Number of rigid impact zones at the end.
        zone_vertices: Vertices in impact zones.
        zone_passes: Impact zone passes run.
        collision_free: The returned trajectories are collision free (CCD found none,
            or the surface was frozen).
        frozen: the impact zones ran out of passes, so the surface stays at ``x0``
            (velocities zero): collision free because ``x0`` is (the fail-safe).
    """

    proximity: int
    impulse_passes: int
    ccd_pairs: int
    zones: int
    zone_vertices: int
    zone_passes: int
    collision_free: bool
    frozen: bool = False


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _unit(v, fallback):
    n = np.linalg.norm(v, axis=1)
    ok = n > 0.0
    out = np.where(ok[:, None], v / np.where(ok, n, 1.0)[:, None], fallback)
    return out, n


def _segment_param(p, a, b):
    """Parameter of the point of segment ``ab`` closest to ``p``, clamped, ``(n,)``."""
    d = b - a
    dd = _dot(d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dd > 0.0, _dot(p - a, d) / dd, 0.0)
    return np.clip(t, 0.0, 1.0)


def closest_point_triangle(
    p: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike, c: npt.ArrayLike
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Closest points of triangles to points.

    Args:
        p: Points, shape ``(n, 3)``.
        a, b, c: Triangle corners, each ``(n, 3)``.

    Returns:
        ``(bary, dist)``: barycentric weights ``(n, 3)`` of the closest point on each
        closed triangle and the distance ``(n,)``.
    """
    p, a, b, c = (np.asarray(t, dtype=np.float64).reshape(-1, 3) for t in (p, a, b, c))
    n = p.shape[0]
    v0, v1, v2 = b - a, c - a, p - a
    d00, d01, d11 = _dot(v0, v0), _dot(v0, v1), _dot(v1, v1)
    d20, d21 = _dot(v2, v0), _dot(v2, v1)
    den = d00 * d11 - d01 * d01
    safe = np.where(den > 0.0, den, 1.0)
    bv = np.where(den > 0.0, (d11 * d20 - d01 * d21) / safe, -1.0)
    bw = np.where(den > 0.0, (d00 * d21 - d01 * d20) / safe, -1.0)
    bu = 1.0 - bv - bw
    inside = (den > 0.0) & (bu >= 0.0) & (bv >= 0.0) & (bw >= 0.0)
    best = np.full(n, np.inf)
    bary = np.zeros((n, 3))
    q = a * bu[:, None] + b * bv[:, None] + c * bw[:, None]
    dist_in = np.linalg.norm(p - q, axis=1)
    best[inside] = dist_in[inside]
    bary[inside] = np.stack((bu, bv, bw), axis=1)[inside]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        e0, e1 = (a, b, c)[i], (a, b, c)[j]
        t = _segment_param(p, e0, e1)
        d = np.linalg.norm(p - (e0 + t[:, None] * (e1 - e0)), axis=1)
        better = d < best
        best[better] = d[better]
        bary[better] = 0.0
        bary[better, i] = 1.0 - t[better]
        bary[better, j] += t[better]
    return bary, best


def closest_edge_edge(
    p0: npt.ArrayLike, p1: npt.ArrayLike, q0: npt.ArrayLike, q1: npt.ArrayLike
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Closest points of segment pairs ``p0 p1`` and ``q0 q1``.

    The minimum is either interior to both segments (the unclamped solution) or at an
    end of one of them: all five candidates are compared.

    Args:
        p0, p1, q0, q1: Segment ends, each ``(n, 3)``.

    Returns:
        ``(s, t, dist)``, each ``(n,)``: closest points ``p0 + s (p1 - p0)`` and
        ``q0 + t (q1 - q0)``, and their distance.
    """
    p0, p1, q0, q1 = (np.asarray(v, dtype=np.float64).reshape(-1, 3) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    den = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (b * f - c * e) / den
        t = (a * f - b * c) / den
    ok = (den > 1e-14 * a * e) & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)

    def dist(s, t):
        return np.linalg.norm(p0 + s[:, None] * d1 - q0 - t[:, None] * d2, axis=1)

    best_s = np.where(ok, s, 0.0)
    best_t = np.where(ok, t, 0.0)
    best = np.where(ok, dist(best_s, best_t), np.inf)
    one, zero = np.ones_like(a), np.zeros_like(a)
    cands = (
        (zero, _segment_param(p0, q0, q1)),
        (one, _segment_param(p1, q0, q1)),
        (_segment_param(q0, p0, p1), zero),
        (_segment_param(q1, p0, p1), one),
    )
    for cs, ct in cands:
        d = dist(cs, ct)
        better = d < best
        best[better], best_s[better], best_t[better] = d[better], cs[better], ct[better]
    return best_s, best_t, best


def vertex_face_contacts(
    vf: npt.NDArray[np.integer], faces: npt.NDArray[np.integer], x: npt.NDArray[np.float64]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Contacts of vertex-face pairs at positions ``x`` (closest points, no checks).

    Args:
        vf: ``(k, 2)`` pairs (vertex, face), surface numbering.
        faces: ``(num_faces, 3)`` triangles.
        x: ``(num_vertices, 3)`` positions.

    Returns:
        ``idx (k, 4)`` the vertices (the vertex, then the face's three), ``w (k, 4)``
        weights with ``sum_j w_j x[idx_j]`` the separation vector, ``n (k, 3)`` unit
        normals from the face to the vertex (the face normal's side when they touch),
        ``dist (k,)`` distances.
    """
    idx = np.concatenate((vf[:, :1], faces[vf[:, 1]]), axis=1)
    p, a, b, c = (x[idx[:, j]] for j in range(4))
    bary, _ = closest_point_triangle(p, a, b, c)
    w = np.concatenate((np.ones((len(vf), 1)), -bary), axis=1)
    sep = p - (bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c)
    tri_n, _ = _unit(np.cross(b - a, c - a), np.array([0.0, 0.0, 1.0]))
    s = np.sign(_dot(sep, tri_n))
    s[s == 0] = 1.0
    n, dist = _unit(sep, tri_n * s[:, None])
    return idx, w, n, dist


def edge_edge_contacts(
    ee: npt.NDArray[np.integer], edges: npt.NDArray[np.integer], x: npt.NDArray[np.float64]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Contacts of edge-edge pairs at positions ``x`` (closest points, no checks).

    Args:
        ee: ``(k, 2)`` pairs of edges (rows of ``edges``).
        edges: ``(num_edges, 2)`` vertex pairs.
        x: ``(num_vertices, 3)`` positions.

    Returns:
        ``idx (k, 4)`` the vertices of both edges, ``w (k, 4)`` weights with
        ``sum_j w_j x[idx_j]`` the separation vector (first edge minus second),
        ``n (k, 3)`` unit normals along it, ``dist (k,)`` distances.
    """
    idx = np.concatenate((edges[ee[:, 0]], edges[ee[:, 1]]), axis=1)
    p0, p1, q0, q1 = (x[idx[:, j]] for j in range(4))
    s, t, _ = closest_edge_edge(p0, p1, q0, q1)
    w = np.stack((1.0 - s, s, -(1.0 - t), -t), axis=1)
    sep = (p0 + s[:, None] * (p1 - p0)) - (q0 + t[:, None] * (q1 - q0))
    cr, _ = _unit(np.cross(p1 - p0, q1 - q0), np.array([0.0, 0.0, 1.0]))
    sg = np.sign(_dot(sep, cr))
    sg[sg == 0] = 1.0
    n, dist = _unit(sep, cr * sg[:, None])
    return idx, w, n, dist


def proximity_contacts(faces: npt.ArrayLike, x: npt.ArrayLike, thickness: float) -> Contacts:
    """Vertex-face and edge-edge pairs closer than ``thickness`` (Euclidean).

    Args:
        faces: Triangles, shape ``(num_faces, 3)``.
        x: Vertex positions, shape ``(num_vertices, 3)``.
        thickness: Proximity distance (> 0).

    Returns:
        The close pairs (vertex-face first, then edge-edge), with ``gap`` their distance.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    x = np.asarray(x, dtype=np.float64)
    cand = candidates(f, x, None, inflation=thickness)
    i1, w1, n1, d1 = vertex_face_contacts(cand.vf, f, x)
    i2, w2, n2, d2 = edge_edge_contacts(cand.ee, cand.edges, x)
    k1, k2 = d1 < thickness, d2 < thickness
    return Contacts(
        np.concatenate((i1[k1], i2[k2])),
        np.concatenate((w1[k1], w2[k2])),
        np.concatenate((n1[k1], n2[k2])),
        np.concatenate((d1[k1], d2[k2])),
    )


def _ccd_contacts(res, faces, x0, x1):
    """Contacts of the colliding pairs of a :class:`SurfaceCCDResult` at their toi.

    The normal is the triangle normal (edge cross product) at the time of impact,
    oriented along the separation at ``x0``; ``gap`` is the separation at ``x0``."""
    parts = []
    for kind, pairs, toi in (("vf", res.vf, res.vf_toi), ("ee", res.ee, res.ee_toi)):
        if not len(pairs):
            continue
        if kind == "vf":
            idx = np.concatenate((pairs[:, :1], faces[pairs[:, 1]]), axis=1)
        else:
            idx = np.concatenate((res.edges[pairs[:, 0]], res.edges[pairs[:, 1]]), axis=1)
        t = toi[:, None, None]
        xt_all = x0[idx] + t * (x1[idx] - x0[idx])  # (k, 4, 3) at the time of impact
        pt = [xt_all[:, j] for j in range(4)]
        if kind == "vf":
            bary, _ = closest_point_triangle(*pt)
            w = np.concatenate((np.ones((len(pairs), 1)), -bary), axis=1)
            geo, _ = _unit(np.cross(pt[2] - pt[1], pt[3] - pt[1]), np.zeros(3))
        else:
            s, tt, _ = closest_edge_edge(*pt)
            w = np.stack((1.0 - s, s, -(1.0 - tt), -tt), axis=1)
            geo, _ = _unit(np.cross(pt[1] - pt[0], pt[3] - pt[2]), np.zeros(3))
        sep_t = np.einsum("kj,kjd->kd", w, xt_all)
        sep0 = np.einsum("kj,kjd->kd", w, x0[idx])
        # degenerate normal (parallel edges, sliver): the separation at x0 or at toi
        bad = np.linalg.norm(geo, axis=1) == 0.0
        if bad.any():
            alt, _ = _unit(sep0, np.array([0.0, 0.0, 1.0]))
            alt2, nt = _unit(sep_t, alt)
            geo[bad] = np.where((nt[bad] > 0)[:, None], alt2[bad], alt[bad])
        g0 = _dot(sep0, geo)
        sg = np.sign(g0)
        # touching at x0 (g0 == 0): orient against the approach
        rel = np.einsum("kj,kjd->kd", w, x1[idx] - x0[idx])
        zero = sg == 0
        sg[zero] = -np.sign(_dot(rel[zero], geo[zero]))
        sg[sg == 0] = 1.0
        n = geo * sg[:, None]
        parts.append((idx, w, n, g0 * sg))
    if not parts:
        z = np.zeros((0, 4))
        return Contacts(z.astype(np.int64), z, np.zeros((0, 3)), np.zeros(0))
    return Contacts(*(np.concatenate(a) for a in zip(*parts)))


def apply_impulses(
    v: npt.NDArray[np.float64],
    mass: npt.NDArray[np.float64],
    contacts: Contacts,
    target: npt.NDArray[np.float64],
    friction: float = 0.0,
) -> int:
    """Raise the normal relative velocity of each pair to at least ``target`` (in place).

    With ``u = sum_j w_j v_j`` the relative velocity, a pair with ``u . n < target - s``
    (slack ``s = 1e-9 max(|target|, |u . n|)`` over the pairs, so that round-off decides
    nothing) gets the scalar impulse ``J = (target - u . n) / sum_j (w_j^2 / m_j)`` along ``n``
    (vertex ``j`` changes by ``w_j J n / m_j``), and friction ``min(mu |dv_n|, |u_t|)``
    against the tangential relative velocity. All pairs act at once, each divided by
    the largest number of active pairs at any of its vertices. Linear momentum is
    conserved exactly (the weights sum to zero).

    Args:
        v: Vertex velocities ``(num_vertices, 3)``, updated in place.
        mass: Vertex masses ``(num_vertices,)``.
        contacts: The pairs.
        target: Wanted normal relative velocity per pair ``(k,)``.
        friction: Coulomb coefficient.

    Returns:
        Number of pairs that got an impulse.
    """
    idx, w, n = contacts.idx, contacts.w, contacts.n
    if not len(idx):
        return 0
    rel = np.einsum("kj,kjd->kd", w, v[idx])
    vn = _dot(rel, n)
    # a pair short of its target by less than the slack complies: the Jacobi passes
    # bring deficits to zero geometrically, and a decision at exactly zero would hang
    # on round-off (which changes the Jacobi scaling of its neighbours: results that
    # depend on the number of ranks)
    slack = 1e-9 * max(float(np.abs(target).max()), float(np.abs(vn).max()))
    active = vn < target - slack
    if not active.any():
        return 0
    idx, w, n, rel, vn = idx[active], w[active], n[active], rel[active], vn[active]
    inv_m = 1.0 / mass[idx]  # (k, 4)
    k_eff = np.sum(w * w * inv_m, axis=1)
    dvn = target[active] - vn  # wanted change of the normal relative velocity
    imp = (dvn / k_eff)[:, None] * n  # (k, 3) impulse on the "a" side
    if friction > 0.0:
        vt = rel - vn[:, None] * n
        vt_n = np.linalg.norm(vt, axis=1)
        red = np.minimum(friction * dvn, vt_n)  # reduction of the tangential speed
        with np.errstate(divide="ignore", invalid="ignore"):
            tdir = np.where(vt_n[:, None] > 0, vt / vt_n[:, None], 0.0)
        imp -= (red / k_eff)[:, None] * tdir
    # Jacobi: scale by the largest number of pairs sharing a vertex of the pair; a vertex
    # takes part with a weight above 1e-6 (a closest point on an edge has a third weight
    # of exactly 0 or of round-off size, which must not change the count)
    count = np.bincount(idx[np.abs(w) > 1e-6], minlength=len(v))
    scale = 1.0 / np.maximum(count[idx].max(axis=1), 1)
    imp *= scale[:, None]
    dv = (w * inv_m)[:, :, None] * imp[:, None, :]  # (k, 4, 3)
    np.add.at(v, idx.ravel(), dv.reshape(-1, 3))
    return int(active.sum())


def rigid_zone_velocities(
    x: npt.NDArray[np.float64],
    v: npt.NDArray[np.float64],
    mass: npt.NDArray[np.float64],
    zone: npt.NDArray[np.int64],
) -> npt.NDArray[np.float64]:
    """Rigid velocities of impact zones with their linear and angular momentum.

    For each zone: ``M = sum m``, ``x_cm``, ``P = sum m v``, ``L = sum m r x v`` and
    ``I = sum m (|r|^2 1 - r r^T)`` with ``r = x - x_cm``; ``w = I^+ L`` (pseudo-inverse:
    collinear zones have no spin about their line) and ``v = P / M + w x r``. Then
    ``sum m v = P`` and ``sum m r x v = I w = L`` (``L`` lies in the range of ``I``).

    Args:
        x: Positions ``(num_vertices, 3)`` (at the start of the step).
        v: Velocities ``(num_vertices, 3)``.
        mass: Masses ``(num_vertices,)``.
        zone: Zone of each vertex ``(num_vertices,)``, ``-1`` outside every zone.

    Returns:
        New velocities ``(num_vertices, 3)`` (unchanged outside the zones).
    """
    out = np.array(v, dtype=np.float64, copy=True)
    sel = np.flatnonzero(zone >= 0)
    if not sel.size:
        return out
    z = zone[sel]
    nz = int(z.max()) + 1
    m = mass[sel]
    M = np.bincount(z, weights=m, minlength=nz)
    xc = np.stack([np.bincount(z, weights=m * x[sel, k], minlength=nz) for k in range(3)], 1)
    P = np.stack([np.bincount(z, weights=m * v[sel, k], minlength=nz) for k in range(3)], 1)
    good = M > 0
    xc[good] /= M[good, None]
    r = x[sel] - xc[z]
    L_i = m[:, None] * np.cross(r, v[sel])
    L = np.stack([np.bincount(z, weights=L_i[:, k], minlength=nz) for k in range(3)], 1)
    rr = np.einsum("i,i->i", _dot(r, r), m)
    inertia = np.zeros((nz, 3, 3))
    for a in range(3):
        for b in range(3):
            val = -m * r[:, a] * r[:, b] + (rr if a == b else 0.0)
            inertia[:, a, b] = np.bincount(z, weights=val, minlength=nz)
    omega = np.einsum("zab,zb->za", np.linalg.pinv(inertia, hermitian=True), L)
    vcm = np.zeros_like(P)
    vcm[good] = P[good] / M[good, None]
    out[sel] = vcm[z] + np.cross(omega[z], r)
    return out


def _check(faces, x0, x1, mass, dt, thickness, friction, repulsion, ignore):
    a, b = check_positions(x0, x1, "resolve")
    f = check_faces(faces, a.shape[0], "resolve")
    m = np.asarray(mass, dtype=np.float64)
    if m.shape != (a.shape[0],):
        raise ValueError(f"resolve: mass must have shape ({a.shape[0]},), got {m.shape}")
    bad = ~(np.isfinite(m) & (m > 0.0))
    used = np.zeros(a.shape[0], dtype=bool)
    used[f.ravel()] = True
    bad &= used
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"resolve: mass of vertex {i} is {m[i]}; masses must be finite and > 0")
    for name, val, pos in (
        ("dt", dt, True),
        ("thickness", thickness, False),
        ("friction", friction, False),
        ("repulsion", repulsion, False),
    ):
        if not (np.isfinite(val) and (val > 0.0 if pos else val >= 0.0)):
            raise ValueError(
                f"resolve: {name} must be finite and {'>' if pos else '>='} 0, got {val}"
            )
    active = np.ones(f.shape[0], dtype=bool)
    if ignore is not None:
        ig = np.asarray(ignore)
        if ig.dtype == bool:
            if ig.shape != (f.shape[0],):
                raise ValueError(
                    f"resolve: ignore mask must have shape ({f.shape[0]},), got {ig.shape}"
                )
            active &= ~ig
        elif ig.size:
            ig = ig.astype(np.int64).ravel()
            if ((ig < 0) | (ig >= f.shape[0])).any():
                raise ValueError("resolve: ignore has a face index out of range")
            active[ig] = False
    return f, a, b, m, active


def _corner_gaps(q, n, kind):
    """``(k,)`` smallest ``n . (first - second)`` over the corner pairs of queries ``q``."""
    if kind == "vf":
        d = q[:, :1] - q[:, 1:]  # p - f_k, (k, 3, 3)
    else:
        d = (q[:, :2, None] - q[:, None, 2:]).reshape(len(q), 4, 3)  # a_i - b_j
    return np.einsum("kjd,kd->kj", d, n).min(axis=1)


def _closest_direction(q, kind):
    """``(k, 3)`` unit direction from the second primitive's closest point to the first's
    for queries ``q (k, 4, 3)`` (``"vf"``: ``p, f0, f1, f2``; ``"ee"``: ``a0, a1, b0, b1``);
    the face normal or the common edge normal where they touch."""
    if kind == "vf":
        p, a, b, c = (q[:, j] for j in range(4))
        bary, _ = closest_point_triangle(p, a, b, c)
        sep = p - (bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c)
        fallback, _ = _unit(np.cross(b - a, c - a), np.array([0.0, 0.0, 1.0]))
    else:
        p0, p1, q0, q1 = (q[:, j] for j in range(4))
        s, t, _ = closest_edge_edge(p0, p1, q0, q1)
        sep = (p0 + s[:, None] * (p1 - p0)) - (q0 + t[:, None] * (q1 - q0))
        fallback, _ = _unit(np.cross(p1 - p0, q1 - q0), np.array([0.0, 0.0, 1.0]))
    n, _ = _unit(sep, fallback)
    return n


def provably_apart(
    q0: npt.NDArray[np.float64], q1: npt.NDArray[np.float64], kind: str, gap: float
) -> npt.NDArray[np.bool_]:
    """Which CCD queries provably stay apart (a ``keep`` filter of
    :func:`.continuous.surface_ccd` is its negation).

    Args:
        q0, q1: ``(k, 4, 3)`` query corners at ``t = 0`` and ``t = 1`` (``"vf"``:
            ``p, f0, f1, f2``; ``"ee"``: ``a0, a1, b0, b1``).
        kind: ``"vf"`` or ``"ee"``.
        gap: the distance they must keep.

    Returns:
        ``(k,)`` True for the queries that cannot come within ``gap``: along the
        closest-point direction at ``t = 0`` or at ``t = 1``, every corner value of the
        offset exceeds ``gap`` (the offset is multilinear, see :func:`resolve`'s CCD).
    """
    out = np.zeros(len(q0), dtype=bool)
    if not len(q0):
        return out
    for n in (_closest_direction(q0, kind), _closest_direction(q1, kind)):
        out |= (_corner_gaps(q0, n, kind) > gap) & (_corner_gaps(q1, n, kind) > gap)
    return out


def _ccd(faces, x0, x1, tol, max_checks):
    """:func:`.continuous.surface_ccd` with a small CCD budget (a query over budget is
    a conservative hit) and the queries provably apart dropped beforehand.

    The offset ``F(t, u, v)`` between the primitives is multilinear in ``(t, u, v)``,
    so along a fixed unit direction ``n`` it is smallest at a corner (a vertex against
    the face vertices, an edge end against the other edge's ends, at ``t = 0`` or
    ``1``); if every corner value ``n . F`` exceeds ``tol`` (far above rounding), ``F``
    has no zero. ``n`` is the closest-point direction at ``x0`` or at ``x1``. This
    spares the inclusion search the parallel, close, separating pairs of a fresh crack,
    which exhaust its budget."""
    return surface_ccd(
        faces,
        x0,
        x1,
        tol,
        max_checks=max_checks,
        keep=lambda q0, q1, kind: ~provably_apart(q0, q1, kind, tol),
    )


def resolve(
    faces: npt.ArrayLike,
    x0: npt.ArrayLike,
    x1: npt.ArrayLike,
    mass: npt.ArrayLike,
    dt: float = 1.0,
    *,
    thickness: float = 0.0,
    friction: float = 0.0,
    repulsion: float = 0.1,
    separation: float | None = None,
    ignore: npt.ArrayLike | None = None,
    tolerance: float | None = None,
    max_impulse_passes: int = 20,
    max_zone_passes: int = 200,
    max_checks: int = 2000,
    max_repulsion_passes: int = 100,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], SelfCollisionInfo]:
    """Collision-free end positions of a surface moving from ``x0`` towards ``x1``.

    Args:
        faces: Triangles, shape ``(num_faces, 3)``.
        x0: Collision-free start positions, shape ``(num_vertices, 3)``.
        x1: Candidate end positions, shape ``(num_vertices, 3)``.
        mass: Vertex masses, shape ``(num_vertices,)`` (finite, > 0 on the surface).
        dt: Step length (velocities are ``(x1 - x0) / dt``).
        thickness: Proximity distance of the repulsions (0: no repulsion stage).
        friction: Coulomb coefficient of repulsions and impulses.
        repulsion: Separation rate of close pairs, a fraction of the overlap per step.
        separation: Gap the CCD impulses aim for at the end of the step; default
            ``max(thickness / 2, 100 tolerance)``.
        ignore: Faces to leave out (bool ``(num_faces,)`` or indices).
        tolerance: CCD tolerance; default ``1e-6`` times the bounding-box diagonal.
        max_impulse_passes: CCD impulse passes before impact zones take over.
        max_zone_passes: Limit of impact zone passes (each one merges zones).
        max_repulsion_passes: Jacobi passes of the repulsion stage.
        max_checks: CCD box checks per query before it counts as a collision
            (conservative; degenerate sliding contacts can need very many).

    Returns:
        ``(x1_new, v_new, info)``: end positions ``(num_vertices, 3)``, velocities
        ``(x1_new - x0) / dt`` and a :class:`SelfCollisionInfo`.

    Raises:
        ValueError: On wrong shapes, NaN positions, bad faces, masses or parameters,
            before anything is computed.
    """
    f, a, b, m, active = _check(faces, x0, x1, mass, dt, thickness, friction, repulsion, ignore)
    fa = f[active]
    v = (b - a) / dt
    n_vert = a.shape[0]
    m_safe = np.where(np.isfinite(m) & (m > 0), m, 1.0)
    if not len(fa):
        return b.copy(), v, SelfCollisionInfo(0, 0, 0, 0, 0, 0, True)
    used = np.unique(fa)
    diag = float(np.linalg.norm(np.ptp(np.concatenate((a[used], b[used])), axis=0)))
    tol = 1e-6 * max(diag, 1e-300) if tolerance is None else float(tolerance)
    sep = max(0.5 * thickness, 100.0 * tol) if separation is None else float(separation)

    # 1. proximity repulsions at x0
    n_prox = 0
    if thickness > 0.0:
        con = proximity_contacts(fa, a, thickness)
        target = repulsion * (thickness - con.gap) / dt
        for k in range(max_repulsion_passes):  # Jacobi passes until every pair complies
            active = apply_impulses(v, m_safe, con, target, friction if k == 0 else 0.0)
            n_prox = max(n_prox, active)
            if not active:
                break

    # 2. CCD impulses
    passes = pairs = 0
    res = _ccd(fa, a, a + dt * v, tol, max_checks)
    while len(res.vf) + len(res.ee) and passes < max_impulse_passes:
        passes += 1
        pairs += len(res.vf) + len(res.ee)
        x1c = a + dt * v
        con = _ccd_contacts(res, fa, a, x1c)
        target = (sep - con.gap) / dt
        apply_impulses(v, m_safe, con, target, friction)
        res = _ccd(fa, a, a + dt * v, tol, max_checks)

    # 3. rigid impact zones until collision free
    zone = np.full(n_vert, -1, dtype=np.int64)
    zpasses = 0
    while len(res.vf) + len(res.ee) and zpasses < max_zone_passes:
        zpasses += 1
        con = _ccd_contacts(res, fa, a, a + dt * v)
        zone = _merge_zones(zone, con.idx, n_vert)
        v = rigid_zone_velocities(a, v, m_safe, zone)
        res = _ccd(fa, a, a + dt * v, tol, max_checks)
    free = not (len(res.vf) + len(res.ee))
    frozen = not free  # the fail-safe's fail-safe: nothing moves, x0 is collision free
    if frozen:
        v = np.zeros_like(v)
    in_zone = zone >= 0
    nz = int(np.unique(zone[in_zone]).size)
    x_new = a + dt * v
    info = SelfCollisionInfo(
        n_prox, passes, pairs, nz, int(in_zone.sum()), zpasses, free or frozen, frozen
    )
    return x_new, v, info


def _merge_zones(zone, idx, n_vert):
    """Zones after adding the vertices of pairs ``idx (k, 4)``: connected components of
    the pairs and the old zones; labels ``0..`` in order of the smallest vertex."""
    rows = [idx[:, 0].repeat(3)]
    cols = [idx[:, 1:].ravel()]
    old = np.flatnonzero(zone >= 0)
    if old.size:
        # link every old zone member to the first member of its zone
        order = np.lexsort((old, zone[old]))
        zs = zone[old][order]
        first = np.r_[True, zs[1:] != zs[:-1]]
        head = old[order][np.maximum.accumulate(np.where(first, np.arange(zs.size), 0))]
        rows.append(old[order])
        cols.append(head)
    r, c = np.concatenate(rows), np.concatenate(cols)
    g = sp.coo_matrix((np.ones(r.size), (r, c)), shape=(n_vert, n_vert))
    _, lab = connected_components(g, directed=False)
    member = np.zeros(n_vert, dtype=bool)
    member[idx.ravel()] = True
    member[old] = True
    out = np.full(n_vert, -1, dtype=np.int64)
    uniq, new = np.unique(lab[member], return_inverse=True)
    out[member] = np.ravel(new)
    return out
