"""Cut sources: planes, level sets, blades (including a swept scalpel), explicit cuts
and sculpting. All work in rest (material) space and return a new
:class:`~vnode_dolfinx.core.cutstate.CutState`; cuts accumulate, and a cut that
crosses an edge that already has an embedded node reuses it (paper section 7,
"snapping").

Conventions: a level set ``phi`` is negative-or-zero on one side and positive on the
other; a vertex with ``phi == 0`` counts as negative, so a plane through a vertex
puts an embedded node at the clamped distance ``eps`` from it (a harmless sliver).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from .cutstate import CutError, CutState, integer_ids, real_values

__all__ = [
    "Blade",
    "cut_plane",
    "cut_level_set",
    "cut_blade",
    "cut_cells_with_planes",
    "cut_elements",
    "sculpt",
    "swept_blade",
    "Scalpel",
    "nodal_values",
    "check_state",
    "unit_normals",
]

LevelSet = Callable[[npt.NDArray[np.float64]], npt.ArrayLike] | npt.ArrayLike


def nodal_values(state: CutState, phi: LevelSet, name: str = "phi") -> npt.NDArray[np.float64]:
    """Evaluate a level set at the parent vertices.

    Args:
        phi: a callable ``x (n, gdim) -> (n,)`` or nodal values ``(num_vertices,)``.

    Raises:
        CutError: wrong shape, complex or non-finite values (naming the first bad
            node).
    """
    check_state(state)
    x = state.parent.x
    vals = real_values(phi(x) if callable(phi) else phi, name)
    n = x.shape[0]
    if vals.shape not in ((n,), (n, 1)):
        raise CutError(
            f"{name} must have one value per parent vertex, shape ({n},), got shape {vals.shape}"
        )
    vals = vals.reshape(n)
    bad = ~np.isfinite(vals)
    if bad.any():
        raise CutError(f"{name} is not finite at node {int(np.flatnonzero(bad)[0])}")
    return vals


def check_state(state) -> None:
    """Raise a TypeError unless ``state`` is a :class:`CutState`."""
    if not isinstance(state, CutState):
        raise TypeError(f"state must be a CutState, got {type(state).__name__}")


def unit_normals(normals: npt.ArrayLike, gdim: int) -> npt.NDArray[np.float64]:
    """``(m, gdim)`` unit vectors of ``(m, gdim)`` finite non-zero normals of any scale
    (scaled by their largest component first, so ``1e-200`` or ``1e200`` neither
    underflows nor overflows); rows that are zero or not finite are NaN."""
    n = real_values(normals, "normal").reshape(-1, gdim)
    with np.errstate(invalid="ignore", divide="ignore"):
        big = np.abs(n).max(axis=1, keepdims=True)
        u = n / big
        u = u / np.linalg.norm(u, axis=1, keepdims=True)
    bad = ~np.isfinite(n).all(axis=1) | (big[:, 0] == 0)
    u[bad] = np.nan
    return u


def _edge_crossings(state: CutState, phi: npt.NDArray[np.float64]):
    """Edges whose ends lie on opposite sides and the fraction of the zero crossing."""
    e = state.parent.edges
    pa, pb = phi[e[:, 0]], phi[e[:, 1]]
    cross = (pa > 0) != (pb > 0)
    ids = np.flatnonzero(cross)
    lam = pa[ids] / (pa[ids] - pb[ids])
    eps = state.eps
    return ids, np.clip(lam, eps, 1.0 - eps)


def cut_level_set(state: CutState, phi: LevelSet, *, on_conflict: str = "skip") -> CutState:
    """Cut along the zero set of a level set (marching triangles / tetrahedra, one
    embedded node per edge).

    Args:
        state: the current cut state.
        phi: callable or nodal values (see :func:`nodal_values`).
        on_conflict: what to do in a cell where this cut and earlier cuts form a
            combination that is not allowed: ``"skip"`` (default: the cell keeps its
            earlier cuts) or ``"raise"``.

    Returns:
        The new state.
    """
    phi_v = nodal_values(state, phi)
    parent = state.parent
    tab = parent.tables
    side = ((phi_v[parent.cells] > 0) * (1 << np.arange(tab.k))).sum(axis=1)
    bits = tab.sign_cut[side]
    cells = np.flatnonzero(bits)
    ids, lam = _edge_crossings(state, phi_v)
    return state.with_cuts(cells, bits[cells], ids, lam, on_conflict=on_conflict)


def cut_plane(state: CutState, point: npt.ArrayLike, normal: npt.ArrayLike, **kwargs) -> CutState:
    """Cut along an infinite plane (a line in 2D) through ``point`` with ``normal``."""
    check_state(state)
    p = real_values(point, "point")
    n = real_values(normal, "normal")
    gdim = state.parent.gdim
    if p.shape != (gdim,) or n.shape != (gdim,):
        raise CutError(f"point and normal must have shape ({gdim},), got {p.shape} and {n.shape}")
    if not np.isfinite(p).all():
        raise CutError(f"the plane point must be finite, got {p.tolist()}")
    u = unit_normals(n, gdim)[0]
    if np.isnan(u).any():
        raise CutError(f"the plane normal must be finite and non-zero, got {n.tolist()}")
    return cut_level_set(state, (state.parent.x - p) @ u, **kwargs)


# -------------------------------------------------------------------- blades
@dataclass(frozen=True)
class Blade:
    """A finite piecewise linear blade in rest space.

    Attributes:
        vertices: ``(nv, gdim)``.
        faces: ``(nf, gdim)`` triangles in 3D, segments in 2D.
    """

    vertices: npt.NDArray[np.float64]
    faces: npt.NDArray[np.int64]

    def __post_init__(self):
        v = real_values(self.vertices, "blade vertices")
        f = integer_ids(self.faces, "blade faces")
        if v.ndim != 2 or v.shape[1] not in (2, 3):
            raise CutError(f"blade vertices must have shape (n, 2|3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != v.shape[1]:
            raise CutError(
                f"blade faces must have shape (m, {v.shape[1]}) for blade vertices of "
                f"shape {v.shape}, got {f.shape}"
            )
        if not np.isfinite(v).all():
            raise CutError("blade vertices must be finite")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise CutError("blade faces index vertices out of range")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)


def swept_blade(edge_poses: npt.ArrayLike) -> Blade:
    """The surface swept by a scalpel's cutting edge through a sequence of poses.

    Args:
        edge_poses: ``(n_poses, 2, 3)`` the two ends of the cutting edge at each pose
            (3D; the ruled surface between consecutive poses is split into two
            triangles per step), or ``(n_poses, 2)`` the tip of a 2D scalpel at each
            pose (the path becomes a polyline).

    Returns:
        The blade.
    """
    p = real_values(edge_poses, "edge_poses")
    if not np.isfinite(p).all():
        raise CutError("edge_poses must be finite")
    if p.ndim == 2 and p.shape[1] == 2:
        n = len(p)
        if n < 2:
            raise CutError("a 2D scalpel path needs at least two poses")
        return Blade(p, np.column_stack([np.arange(n - 1), np.arange(1, n)]))
    if p.ndim != 3 or p.shape[1:] != (2, 3) or len(p) < 2:
        raise CutError(f"edge_poses must have shape (n_poses >= 2, 2, 3), got {p.shape}")
    n = len(p)
    v = p.reshape(-1, 3)  # pose i: vertices 2i (end 0), 2i+1 (end 1)
    i = np.arange(n - 1)
    f = np.concatenate(
        [
            np.column_stack([2 * i, 2 * i + 2, 2 * i + 1]),
            np.column_stack([2 * i + 1, 2 * i + 2, 2 * i + 3]),
        ]
    )
    return Blade(v, f)


#: Hits closer than this fraction to an edge end count as a vertex on the blade.
_VERTEX_TOL = 1e-9
#: Intersection tests are inclusive up to this relative round-off.
_HIT_TOL = 1e-12


def _scalpel_edge(edge: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """A scalpel pose as finite real numbers, else a CutError naming ``edge``."""
    e = real_values(edge, "edge")
    if not np.isfinite(e).all():
        raise CutError(f"edge must be finite, got {e.tolist()}")
    return e


class Scalpel:
    """A scalpel whose cutting edge moves through a sequence of poses.

    Cuts accumulate, so the blade to cut with after each move is the whole surface
    swept since the first pose: cells at the seam between two moves, crossed partly
    by each, are then cut once the union crosses them completely (cutting again
    where the surface already cut changes nothing).

    Args:
        edge: ``(2, 3)`` the ends of the cutting edge at the first pose (3D), or
            ``(2,)`` the tip of a 2D scalpel.
    """

    def __init__(self, edge: npt.ArrayLike):
        e = _scalpel_edge(edge)
        if e.shape not in ((2, 3), (2,)):
            raise CutError(f"a scalpel edge has shape (2, 3) (3D) or (2,) (2D), got {e.shape}")
        self.poses = [e]

    def move_to(self, edge: npt.ArrayLike) -> Blade:
        """Move the cutting edge to a new pose; returns the surface swept so far."""
        e = _scalpel_edge(edge)
        if e.shape != self.poses[0].shape:
            raise CutError(f"edge: pose has shape {e.shape}, expected {self.poses[0].shape}")
        self.poses.append(e)
        return swept_blade(np.stack(self.poses))


def _segment_triangle(p, d, v0, v1, v2):
    """Inclusive segment/triangle intersection, vectorized: fraction t along p + t d
    of the hit, NaN where there is none."""
    e1, e2 = v1 - v0, v2 - v0
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    ok = np.abs(a) > 1e-14 * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        f = 1.0 / a
        s = p - v0
        u = f * np.einsum("ij,ij->i", s, h)
        q = np.cross(s, e1)
        v = f * np.einsum("ij,ij->i", d, q)
        t = f * np.einsum("ij,ij->i", e2, q)
        e = _HIT_TOL
        hit = ok & (u >= -e) & (v >= -e) & (u + v <= 1 + e) & (t >= -e) & (t <= 1 + e)
    return np.where(hit, np.clip(t, 0.0, 1.0), np.nan)


def _segment_segment(p, d, a, b):
    """Inclusive 2D segment/segment intersection: fraction along p + t d, or NaN."""
    e = b - a
    den = d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]
    s = a - p
    ok = np.abs(den) > 1e-14 * np.linalg.norm(d, axis=1) * np.linalg.norm(e, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (s[:, 0] * e[:, 1] - s[:, 1] * e[:, 0]) / den
        u = (s[:, 0] * d[:, 1] - s[:, 1] * d[:, 0]) / den
        e = _HIT_TOL
        hit = ok & (t >= -e) & (t <= 1 + e) & (u >= -e) & (u <= 1 + e)
    return np.where(hit, np.clip(t, 0.0, 1.0), np.nan)


def _blade_measures(blade: Blade) -> npt.NDArray[np.float64]:
    """``(num_faces,)`` the length (2D segments) or area (3D triangles) of each face."""
    bv = blade.vertices[blade.faces]
    if blade.vertices.shape[1] == 2:
        return np.linalg.norm(bv[:, 1] - bv[:, 0], axis=1)
    return 0.5 * np.linalg.norm(np.cross(bv[:, 1] - bv[:, 0], bv[:, 2] - bv[:, 0]), axis=1)


def _check_blade_measure(blade: Blade) -> None:
    """Raise a CutError for a blade of zero total length (2D) or area (3D): it can cut
    nothing (measured on the blade scaled to unit extent, below ``1e-12``)."""
    what = "length" if blade.vertices.shape[1] == 2 else "area"
    v = blade.vertices
    extent = float(np.ptp(v, axis=0).max()) if len(v) else 0.0
    total = 0.0
    if extent > 0.0:
        unit = Blade((v - v.min(axis=0)) / extent, blade.faces)
        total = float(_blade_measures(unit).sum())
    if total <= 1e-12:
        raise CutError(
            f"cut_blade: the blade ({len(v)} vertices, {len(blade.faces)} faces) has zero "
            f"{what}: every face is degenerate, so it cuts nothing (move the scalpel "
            "before cutting)"
        )


def cut_blade(state: CutState, blade: Blade, *, on_conflict: str = "skip") -> CutState:
    """Cut with a finite blade: only the cells the blade crosses completely are cut,
    so partial cuts and crack fronts inside the mesh exist (paper figure 4).

    A cell is cut when the set of its edges that the blade crosses is exactly the
    edge set of one cut type (a corner or, for tetrahedra, a quad); cells where the
    blade ends are left uncut and the crack front runs along their faces. To advance
    a scalpel in steps, cut with the whole surface swept so far (:class:`Scalpel`),
    not just the last increment. A vertex lying on the blade counts as being on the
    blade's negative side (against the normal of the blade face it touches, faces
    oriented consistently as :func:`swept_blade` makes them), as ``phi == 0`` does for
    level sets, so blades through vertices, edges or faces still cut cleanly.

    Args:
        state: the current cut state.
        blade: the blade (triangles in 3D, segments in 2D; see :func:`swept_blade`).
        on_conflict: ``"skip"`` (default) or ``"raise"``, as in :func:`cut_level_set`.
    """
    check_state(state)
    if not isinstance(blade, Blade):
        raise TypeError(f"blade must be a Blade (see swept_blade), got {type(blade).__name__}")
    parent = state.parent
    if blade.vertices.shape[1] != parent.gdim:
        raise CutError(f"blade is {blade.vertices.shape[1]}D but the mesh is {parent.gdim}D")
    _check_blade_measure(blade)
    x, edges = parent.x, parent.edges
    pa, pb = x[edges[:, 0]], x[edges[:, 1]]
    mid = 0.5 * (pa + pb)
    half = 0.5 * np.linalg.norm(pb - pa, axis=1).max()
    tree = cKDTree(mid)
    bv = blade.vertices[blade.faces]  # (nf, p, gdim)
    centre = bv.mean(axis=1)
    radius = np.linalg.norm(bv - centre[:, None, :], axis=2).max(axis=1) + half
    cand = tree.query_ball_point(centre, radius * (1 + 1e-9))
    lam = np.full(parent.num_edges, np.nan)
    for f, ids in enumerate(cand):
        if not ids:
            continue
        ids = np.asarray(ids, dtype=np.int64)
        ids = ids[np.isnan(lam[ids])]
        if not len(ids):
            continue
        p, d = pa[ids], pb[ids] - pa[ids]
        if parent.gdim == 3:
            v = np.broadcast_to(bv[f], (len(ids), 3, 3))
            t = _segment_triangle(p, d, v[:, 0], v[:, 1], v[:, 2])
            normal = np.cross(bv[f, 1] - bv[f, 0], bv[f, 2] - bv[f, 0])
        else:
            v = np.broadcast_to(bv[f], (len(ids), 2, 2))
            t = _segment_segment(p, d, v[:, 0], v[:, 1])
            seg = bv[f, 1] - bv[f, 0]
            normal = np.array([-seg[1], seg[0]])
        # A hit at an end of the edge means a vertex lies on the blade: that vertex
        # counts as being on the negative side (as phi == 0 does for level sets), so
        # the edge is crossed only if its other end is on the positive side.
        at_a = t <= _VERTEX_TOL
        at_b = t >= 1.0 - _VERTEX_TOL
        side_b = (pb[ids] - bv[f, 0]) @ normal > 0
        side_a = (pa[ids] - bv[f, 0]) @ normal > 0
        t = np.where((at_a & ~side_b) | (at_b & ~side_a), np.nan, t)
        hit = ~np.isnan(t)
        lam[ids[hit]] = t[hit]
    crossed = ~np.isnan(lam)
    tab = parent.tables
    n_le = len(tab.local_edges)
    cbits = (crossed[parent.cell_edges] * (1 << np.arange(n_le))).sum(axis=1)
    lookup = np.zeros(1 << n_le, dtype=np.int64)
    for b in range(tab.n_cut_types):
        lookup[tab.cut_edges[b]] = 1 << b
    bits = lookup[cbits]
    cells = np.flatnonzero(bits)
    ids = np.flatnonzero(crossed)
    return state.with_cuts(
        cells,
        bits[cells],
        ids,
        np.clip(lam[ids], state.eps, 1 - state.eps),
        on_conflict=on_conflict,
    )


# ------------------------------------------------------------ explicit cuts
def cut_cells_with_planes(
    state: CutState,
    cells: npt.ArrayLike,
    points: npt.ArrayLike,
    normals: npt.ArrayLike,
    *,
    on_conflict: str = "raise",
) -> CutState:
    """Cut given cells, each by its own plane (what fracture uses).

    Each cell gets the cut type that separates its corners on the two sides of its
    plane; edges that already have an embedded node keep it (snapping to the cracks of
    neighbours), the others get the plane's crossing. A cell whose corners all lie on
    one side is an error.

    Args:
        cells: ``(m,)`` cell ids.
        points: ``(m, gdim)`` a point of each plane.
        normals: ``(m, gdim)`` plane normals (any non-zero length).
    """
    check_state(state)
    parent = state.parent
    tab = parent.tables
    cells_a = integer_ids(cells, "cells").ravel()
    m = len(cells_a)
    pts = real_values(points, "points")
    nrm = real_values(normals, "normals")
    if pts.shape != (m, parent.gdim) or nrm.shape != (m, parent.gdim):
        raise CutError(
            f"points and normals must have shape ({m}, {parent.gdim}), got {pts.shape} "
            f"and {nrm.shape}"
        )
    if ((cells_a < 0) | (cells_a >= parent.num_cells)).any():
        raise CutError(
            f"cell id {int(cells_a[(cells_a < 0) | (cells_a >= parent.num_cells)][0])}"
            f" out of range [0, {parent.num_cells})"
        )
    unit = unit_normals(nrm, parent.gdim)
    bad = np.isnan(unit).any(axis=1) | ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise CutError(
            f"cell {int(cells_a[bad][0])}: plane point and normal must be finite and the "
            "normal non-zero"
        )
    cv = parent.cells[cells_a]
    phi = np.einsum("mkd,md->mk", parent.x[cv] - pts[:, None, :], unit)
    side = ((phi > 0) * (1 << np.arange(tab.k))).sum(axis=1)
    bits = tab.sign_cut[side]
    if (bits == 0).any():
        c = int(cells_a[np.flatnonzero(bits == 0)[0]])
        raise CutError(f"cell {c}: its plane does not separate its corners")
    le = tab.local_edges
    pa, pb = phi[:, le[:, 0]], phi[:, le[:, 1]]
    cross = (pa > 0) != (pb > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = pa / (pa - pb)  # from local vertex le[:, 0]
    ga, gb = cv[:, le[:, 0]], cv[:, le[:, 1]]
    t = np.where(ga < gb, t, 1.0 - t)
    eids = parent.cell_edges[cells_a][cross]
    lam = np.clip(t[cross], state.eps, 1 - state.eps)
    return state.with_cuts(cells_a, bits, eids, lam, on_conflict=on_conflict)


def cut_elements(
    state: CutState, cells: npt.ArrayLike, cut_bits: npt.ArrayLike, lam: npt.ArrayLike | None = None
) -> CutState:
    """Add explicit cuts to cells.

    Args:
        cells: ``(m,)`` cell ids.
        cut_bits: ``(m,)`` bitmask of cut types to add (see
            :mod:`vnode_dolfinx.core.tables`).
        lam: ``(m, n_local_edges)`` fractions along each local edge, from local
            vertex ``local_edges[i, 0]`` to ``local_edges[i, 1]``; NaN where the edge
            already has an embedded node (that node is reused anyway).

    Raises:
        CutError: for a combination that is not allowed, a missing embedded node or a
            fraction outside (0, 1), naming the cell or edge; the state is unchanged.
    """
    check_state(state)
    parent = state.parent
    tab = parent.tables
    cells_a = integer_ids(cells, "cells").ravel()
    bits_a = integer_ids(cut_bits, "cut_bits").ravel()
    if cells_a.shape != bits_a.shape:
        raise CutError("cells and cut_bits must have equal length")
    if ((cells_a < 0) | (cells_a >= parent.num_cells)).any():
        bad = cells_a[(cells_a < 0) | (cells_a >= parent.num_cells)][0]
        raise CutError(f"cell id {int(bad)} out of range [0, {parent.num_cells})")
    if lam is None:
        return state.with_cuts(cells_a, bits_a)
    n_le = len(tab.local_edges)
    la = real_values(lam, "lam")
    if la.shape != (len(cells_a), n_le):
        raise CutError(f"lam must have shape ({len(cells_a)}, {n_le}), got {la.shape}")
    given = ~np.isnan(la)
    bad = given & ~((la > 0) & (la < 1))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise CutError(
            f"cell {int(cells_a[i])}: fraction {float(la[i, j])!r} on local "
            f"edge {int(j)} is not in (0, 1)"
        )
    la = np.clip(la, state.eps, 1.0 - state.eps)
    cv = parent.cells[cells_a]
    ga, gb = cv[:, tab.local_edges[:, 0]], cv[:, tab.local_edges[:, 1]]
    t = np.where(ga < gb, la, 1.0 - la)
    return state.with_cuts(cells_a, bits_a, parent.cell_edges[cells_a][given], t[given])


# ----------------------------------------------------------------- sculpting
def sculpt(state: CutState, phi: LevelSet, *, indelible: npt.ArrayLike | None = None) -> CutState:
    """Keep the material where ``phi <= 0`` and remove the rest (paper section 8).

    Args:
        state: the current cut state.
        phi: the level set (callable or nodal values).
        indelible: ``(m,)`` parent vertex ids (or a ``(num_vertices,)`` bool mask)
            whose material is never removed: ``phi`` is limited to ``<= 0`` there.

    Returns:
        The new state; removed material is recorded as void regions.
    """
    phi_v = nodal_values(state, phi).copy()
    parent = state.parent
    if indelible is not None:
        ind = np.asarray(indelible)
        if ind.dtype == bool:
            if ind.shape != (parent.num_vertices,):
                raise CutError("an indelible mask needs one flag per parent vertex")
            ind = np.flatnonzero(ind)
        ind = integer_ids(ind, "indelible").ravel()
        if ((ind < 0) | (ind >= parent.num_vertices)).any():
            bad = ind[(ind < 0) | (ind >= parent.num_vertices)][0]
            raise CutError(f"indelible node {int(bad)} out of range")
        phi_v[ind] = np.minimum(phi_v[ind], 0.0)
    cut = cut_level_set(state, phi_v)
    tab = parent.tables
    k = tab.k
    pos = phi_v[parent.cells] > 0  # (nc, k)
    npos = pos.sum(axis=1)
    # A cell with every corner positive loses every region that is left: its corners
    # not yet void. Only cells with both signs need their regions looked at.
    full = (1 << k) - 1
    outside = np.flatnonzero(npos == k)
    out_bits = full & ~cut.void[outside]
    mixed = np.flatnonzero((npos > 0) & (npos < k))
    roc = tab.region_of_corner[cut.mask[mixed], cut.void[mixed]]  # (m, k)
    p = pos[mixed]
    corner_bit = 1 << np.arange(k)
    mixed_bits = np.zeros(len(mixed), dtype=np.int64)
    for r in range(k):
        in_r = roc == r
        all_pos = (p | ~in_r).all(axis=1) & in_r.any(axis=1)
        mixed_bits |= np.where(all_pos, (in_r * corner_bit).sum(axis=1), 0)
    cand = np.concatenate([outside, mixed])
    void_bits = np.concatenate([out_bits, mixed_bits])
    sel = void_bits != 0
    o = np.argsort(cand[sel], kind="stable")
    cells_v, bits_v = cand[sel][o], void_bits[sel][o]
    return cut.with_cuts(cells_v, np.zeros(len(cells_v), dtype=np.int64), void=bits_v)
