"""A penny-shaped crack embedded in a structured tetrahedral mesh of a cube.

The cube ``[0, L]^3`` is a tensor grid split into Kuhn tetrahedra, uniform (spacing
``h``) in a central box around the crack and growing geometrically outwards; the
crack plane ``z = L/2`` runs through the middle of a layer of cells. The crack, a
disc of radius ``a`` about the cube centre, is embedded with the virtual node
algorithm (:func:`cut_penny`): every tetrahedron of that layer with a vertex that
projects into the disc is cut by the plane
(:func:`~vnode_dolfinx.core.cut_cells_with_planes`). Every vertex inside the disc then
gets a virtual copy, so the crack opens over the whole disc and closes at the first
vertices outside it; the discrete front is a staircase along cell faces within one
cell outside the circle (the 3D analogue of a 2D tip placed on an element edge).

Under a remote tension ``sigma`` on the faces ``z = 0, L`` (the cube floats free;
rigid modes are the solver's null space), K is extracted at ``stations`` points of
the front by the 3D domain interaction integral of
:func:`~vnode_dolfinx.study.sif.front_interaction_integral`, and compared with
``K_I = 2 sigma sqrt(a / pi)`` (infinite solid).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

import dolfinx

from vnode_dolfinx._lazy import optional
from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import Traction, solve_quasistatic
from vnode_dolfinx.core import CutError, cut_cells_with_planes
from vnode_dolfinx.core.meshgen import graded_axis, structured_simplices

from .sif import (
    circular_front_J,
    circular_front_sif,
    front_interaction_integral,
    penny_K,
    penny_shear_K,
)

__all__ = [
    "PennyCase",
    "PennyResult",
    "conforming_penny_mesh",
    "cut_penny",
    "penny_reference",
    "remote_stress",
    "remote_tractions",
    "split_penny_nodes",
    "effective_radius",
    "penny_mesh",
    "run_penny",
]

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PennyCase:
    """A penny crack in a cube.

    Attributes:
        side: cube side ``L`` [m].
        a: crack radius [m].
        E, nu: elastic constants.
        sigma: remote tension normal to the crack [Pa].
        h: cell size in the central box [m].
        grading: growth ratio of the cells outside the central box.
        stations: number of front points where K is reported.
        radius: domain radius (default ``a / 2``).
        inner: ``q`` is 1 inside ``inner * radius``.
        rtol: relative tolerance of CG + GAMG.
        rule: which crossed cells are cut (see :func:`cut_penny`): ``"any"`` (default:
            a vertex projects into the disc, so every vertex inside opens),
            ``"section"`` or ``"all"``.
        tilt: angle [deg] between the remote tension and the crack normal: the
            uniform stress ``sigma m m^T``, ``m = (sin tilt, 0, cos tilt)``, is applied
            as tractions on all six faces (an inclined penny crack, mixed mode:
            ``sigma_n = sigma cos^2``, ``tau = sigma sin cos`` along ``x``).
        method: ``"embedded"`` (virtual node algorithm on the Kuhn grid) or
            ``"conforming"`` (a gmsh mesh with the disc as an internal surface, its
            nodes inside the circle duplicated; :func:`conforming_penny_mesh`).
        h_front: conforming only: cell size at the front (default ``h``), growing
            by ``grading - 1`` per unit distance up to ``h_far``.
        h_far: conforming only: the largest cell size (default ``L / 8``).
        seed: gmsh random seed.
        split: with ``tilt > 0``, solve the symmetric (normal) and the shear parts of
            the remote stress apart (two right-hand sides on the same body): K_I from
            the symmetric part's G-theta J, K_II and K_III from the shear part's
            interaction integral scaled to its J. Otherwise one solve, all three
            modes from the interaction integral scaled to the total J.
    """

    side: float = 1.0
    a: float = 0.15
    E: float = 1.0
    nu: float = 0.3
    sigma: float = 1.0
    h: float = 1.0 / 40
    grading: float = 1.3
    stations: int = 8
    radius: float | None = None
    inner: float = 0.3
    rtol: float = 1e-11
    rule: str = "any"
    tilt: float = 0.0
    method: str = "embedded"
    h_front: float | None = None
    h_far: float | None = None
    seed: int = 0
    split: bool = True

    def as_dict(self) -> dict:
        return asdict(self)


def _check(case: PennyCase) -> None:
    L, a, h = case.side, case.a, case.h
    if not (np.isfinite(L) and L > 0):
        raise ValueError(f"cube side must be positive, got {L!r}")
    if not (np.isfinite(case.E) and case.E > 0):
        raise ValueError(f"Young's modulus E must be positive, got {case.E!r}")
    if not (-1.0 < case.nu < 0.5):
        raise ValueError(f"Poisson's ratio nu must lie in (-1, 0.5), got {case.nu!r}")
    if not (np.isfinite(a) and a > 0):
        raise ValueError(f"the penny crack radius must be positive, got {a!r}")
    if a >= 0.5 * L * (1 - 1e-9):
        raise ValueError(
            f"the penny crack (radius {a:g}) reaches the boundary of the cube of side {L:g}"
        )
    if not (np.isfinite(h) and 0 < h <= a / 2):
        raise ValueError(f"mesh size h must lie in (0, a/2 = {a / 2:g}], got {h!r}")
    if not (case.grading >= 1.0):
        raise ValueError(f"grading must be >= 1, got {case.grading!r}")
    if case.stations < 1:
        raise ValueError(f"stations must be >= 1, got {case.stations!r}")
    if case.method not in ("embedded", "conforming"):
        raise ValueError(f"method must be 'embedded' or 'conforming', got {case.method!r}")
    if not (np.isfinite(case.tilt) and 0.0 <= case.tilt <= 90.0):
        raise ValueError(f"tilt must lie in [0, 90] degrees, got {case.tilt!r}")
    if case.rule not in ("any", "section", "all"):
        raise ValueError(f"rule must be 'any', 'section' or 'all', got {case.rule!r}")


def penny_mesh(case: PennyCase) -> tuple[Array, npt.NDArray[np.int64]]:
    """The graded Kuhn mesh of the cube (rank-local).

    Returns:
        ``x (num_nodes, 3)`` and positively oriented ``cells (num_cells, 4)``.
    """
    L, a, h = case.side, case.a, case.h
    c = 0.5 * L
    w = a + max(case.radius or 0.5 * a, 2 * h) + 2 * h  # central box half-width
    w = min(w, 0.5 * L)
    n_in = max(1, int(round(w / h - 0.5)))
    hz = w / (n_in + 0.5)  # the plane z = c is in the middle of a layer
    xy = graded_axis(L, c - w, c + w, h, case.grading)
    z = graded_axis(L, c - (n_in + 0.5) * hz, c + (n_in + 0.5) * hz, hz, case.grading)
    return structured_simplices([xy, xy, z])


def conforming_penny_mesh(case: PennyCase) -> tuple[Array, npt.NDArray[np.int64]]:
    """A gmsh tetrahedral mesh of the cube with the crack disc as an internal surface
    (on the calling rank; not yet split, see :func:`split_penny_nodes`).

    The cell size is ``h_front`` (default ``h``) within ``radius + 2 h`` of the front
    circle and on the disc, growing by ``grading - 1`` per unit distance up to
    ``h_far`` (default ``L / 8``).

    Returns:
        ``x (num_nodes, 3)`` and positively oriented ``cells (num_cells, 4)``.
    """
    gmsh = optional(
        "gmsh",
        needed_for="conforming penny crack meshes",
        install="pip install gmsh (Debian: python3-gmsh)",
    )
    L, a = case.side, case.a
    c = 0.5 * L
    hf = case.h_front or case.h
    hfar = case.h_far or L / 8
    R = case.radius or 0.5 * a
    started = gmsh.isInitialized() if hasattr(gmsh, "isInitialized") else False
    if not started:
        gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("vnode_penny")
        occ = gmsh.model.occ
        box = occ.addBox(0, 0, 0, L, L, L)
        disk = occ.addDisk(c, c, c, a, a)
        occ.fragment([(3, box)], [(2, disk)])
        occ.synchronize()
        circles = [t for d, t in gmsh.model.getEntities(1) if _is_front(gmsh, t, c, a)]
        fld = gmsh.model.mesh.field
        dist = fld.add("Distance")
        fld.setNumbers(dist, "CurvesList", circles)
        fld.setNumber(dist, "NumPointsPerCurve", max(64, int(8 * np.pi * a / hf)))
        ramp = fld.add("Threshold")
        fld.setNumber(ramp, "InField", dist)
        fld.setNumber(ramp, "SizeMin", hf)
        fld.setNumber(ramp, "SizeMax", hfar)
        d0 = R + 2 * hf
        fld.setNumber(ramp, "DistMin", d0)
        fld.setNumber(ramp, "DistMax", d0 + (hfar - hf) / max(case.grading - 1.0, 1e-3))
        fld.setAsBackgroundMesh(ramp)
        for opt in ("MeshSizeFromPoints", "MeshSizeFromCurvature", "MeshSizeExtendFromBoundary"):
            gmsh.option.setNumber(f"Mesh.{opt}", 0)
        gmsh.option.setNumber("Mesh.CharacteristicLengthMin", hf)
        gmsh.option.setNumber("Mesh.CharacteristicLengthMax", hfar)
        gmsh.option.setNumber("Mesh.RandomSeed", case.seed)
        gmsh.model.mesh.generate(3)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        x = coords.reshape(-1, 3)
        _, enodes = gmsh.model.mesh.getElementsByType(4)
        order = np.argsort(tags)
        cells = order[np.searchsorted(tags[order], enodes)].reshape(-1, 4)
        used = np.unique(cells)
        remap = np.full(len(x), -1)
        remap[used] = np.arange(len(used))
        gmsh.model.remove()
    finally:
        if not started:
            gmsh.finalize()
    x = np.ascontiguousarray(x[used])
    cells = remap[cells].astype(np.int64)
    d = x[cells[:, 1:]] - x[cells[:, :1]]
    neg = np.linalg.det(d) < 0
    cells[neg, 1], cells[neg, 2] = cells[neg, 2].copy(), cells[neg, 1].copy()
    return x, cells


def _is_front(gmsh, tag: int, c: float, a: float) -> bool:
    """Whether the gmsh curve ``tag`` is the crack front circle (its bounding box)."""
    b = np.array(gmsh.model.getBoundingBox(1, tag))
    want = np.array([c - a, c - a, c, c + a, c + a, c])
    return bool(np.abs(b - want).max() < 1e-3 * a)


def split_penny_nodes(
    x: Array, cells: npt.NDArray[np.int64], centre: Array, a: float
) -> tuple[Array, npt.NDArray[np.int64], int]:
    """Open a disc crack that is a surface of mesh faces: duplicate its nodes strictly
    inside the circle (the front nodes stay shared); cells below the plane (centroid)
    take the copies.

    Args:
        x: ``(num_nodes, 3)``; cells: ``(num_cells, 4)``, the disc ``z = centre[2]``,
            ``|(x, y) - centre| <= a`` a union of their faces.
        centre: ``(3,)``; a: the radius.

    Returns:
        ``x (num_nodes + m, 3)``, ``cells (num_cells, 4)`` and ``m`` (nodes split).

    Raises:
        ValueError: if no face of the mesh lies on the disc, or a cell crosses it.
    """
    hmin = np.linalg.norm(x[cells[:, 1]] - x[cells[:, 0]], axis=1).min()
    tol = 1e-6 * hmin
    z = x[:, 2] - centre[2]
    rho = np.linalg.norm(x[:, :2] - centre[:2], axis=1)
    inside = (np.abs(z) <= tol) & (rho < a - tol)
    zc = z[cells]
    rc = np.linalg.norm(x[cells].mean(axis=1)[:, :2] - centre[:2], axis=1)
    cross = (zc.max(axis=1) > tol) & (zc.min(axis=1) < -tol) & (rc < a)
    if not inside.any() or cross.any():
        raise ValueError(
            f"the penny crack is not a surface of mesh faces ({int(inside.sum())} nodes on "
            f"the disc, {int(cross.sum())} cells crossing it)"
        )
    ids = np.flatnonzero(inside)
    new_id = np.full(len(x), -1, dtype=np.int64)
    new_id[ids] = len(x) + np.arange(len(ids))
    below = x[cells].mean(axis=1)[:, 2] < centre[2]
    cells = cells.copy()
    touch = below[:, None] & (new_id[cells] >= 0)
    cells[touch] = new_id[cells[touch]]
    return np.concatenate([x, x[ids]]), cells, int(len(ids))


def penny_reference(case: PennyCase, angles_deg: npt.ArrayLike) -> dict:
    """The infinite-solid K along the front of a penny crack under the remote uniaxial
    tension ``sigma`` at ``tilt`` from its normal: ``K_I = 2 sigma_n sqrt(a / pi)``
    (Sneddon 1946), ``K_II, K_III`` of the shear ``tau`` (Kassir and Sih 1966; see
    :func:`~vnode_dolfinx.study.sif.penny_shear_K`), ``sigma_n = sigma cos^2 tilt``,
    ``tau = sigma sin tilt cos tilt``.

    Args:
        case: the case; angles_deg: ``(n,)`` front angles from ``+x`` [deg].

    Returns:
        ``{"K_I": (n,), "K_II": (n,), "K_III": (n,)}``.
    """
    b = np.deg2rad(case.tilt)
    phi = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    KI = np.full(len(phi), penny_K(case.sigma * np.cos(b) ** 2, case.a))
    KII, KIII = penny_shear_K(case.sigma * np.sin(b) * np.cos(b), case.a, case.nu, phi)
    return {"K_I": KI, "K_II": KII, "K_III": KIII}


def cut_penny(body, centre: Array, a: float, rule: str = "any") -> int:
    """Cut a disc of radius ``a`` in the plane ``z = centre[2]`` into the body and
    rebuild it (collective).

    Args:
        body: the uncut body (the plane must not pass through vertices).
        centre: ``(3,)`` centre of the disc.
        a: its radius.
        rule: which crossed cells are cut: ``"any"`` (default: a vertex projects into
            the disc, so every vertex inside gets a virtual copy and the crack opens
            over the whole disc), ``"section"`` (the centroid of the cell's section
            lies in the disc) or ``"all"`` (every vertex projects into it).

    Returns:
        The number of cut cells (global).
    """
    parent = body.local.parent
    x, cells = parent.x, parent.cells
    phi = x[:, 2] - centre[2]
    pos = phi[cells] > 0
    crossed = pos.any(axis=1) & ~pos.all(axis=1)
    ids = np.flatnonzero(crossed)
    # centroid of the section of each crossed tet by the plane (edge crossing points)
    le = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])
    cv = cells[ids]
    pa, pb = phi[cv[:, le[:, 0]]], phi[cv[:, le[:, 1]]]
    cr = (pa > 0) != (pb > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(cr, pa / (pa - pb), 0.0)
    xa, xb = x[cv[:, le[:, 0]]], x[cv[:, le[:, 1]]]
    pts = xa + t[..., None] * (xb - xa)
    sec = (pts * cr[..., None]).sum(axis=1) / cr.sum(axis=1)[:, None]
    rv = np.linalg.norm(x[cv][:, :, :2] - centre[:2], axis=2)  # (m, 4)
    if rule == "section":
        inside = np.linalg.norm(sec[:, :2] - centre[:2], axis=1) < a
    elif rule == "any":
        inside = rv.min(axis=1) < a
    elif rule == "all":
        inside = rv.max(axis=1) < a
    else:
        raise ValueError(f"rule must be 'section', 'any' or 'all', got {rule!r}")
    sel = ids[inside]
    with collective_errors(body.comm, (CutError,)):
        body.state = cut_cells_with_planes(
            body.state, sel, np.tile(centre, (len(sel), 1)), np.tile([0.0, 0.0, 1.0], (len(sel), 1))
        )
    body.rebuild()
    return int(body.comm.allreduce(int(body.local.owned[sel].sum()), op=MPI.SUM))


def _sections(x: Array, cells: npt.NDArray[np.int64], z0: float):
    """Sections of tetrahedra by the plane ``z = z0``: centroid ``(m, 3)`` and area
    ``(m,)`` (NaN / 0 where a cell is not crossed)."""
    phi = x[:, 2] - z0
    le = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])
    pa, pb = phi[cells[:, le[:, 0]]], phi[cells[:, le[:, 1]]]
    cr = (pa > 0) != (pb > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(cr, pa / (pa - pb), 0.0)
    xa, xb = x[cells[:, le[:, 0]]], x[cells[:, le[:, 1]]]
    pts = xa + t[..., None] * (xb - xa)  # (m, 6, 3)
    n = cr.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cen = (pts * cr[..., None]).sum(axis=1) / n[:, None]
    # area: fan of the crossing points ordered by angle about the centroid
    d = pts[:, :, :2] - cen[:, None, :2]
    ang = np.where(cr, np.arctan2(d[..., 1], d[..., 0]), np.inf)
    o = np.argsort(ang, axis=1)
    q = np.take_along_axis(d, o[..., None], axis=1)
    valid = np.take_along_axis(cr, o, axis=1)
    nxt = np.roll(q, -1, axis=1)
    # close each polygon: the last valid point connects to the first
    last = np.maximum(n - 1, 0)
    nxt[np.arange(len(q)), last] = q[:, 0]
    cross = q[..., 0] * nxt[..., 1] - q[..., 1] * nxt[..., 0]
    area = 0.5 * np.abs((cross * valid).sum(axis=1))
    return cen, np.where(n >= 3, area, 0.0)


def effective_radius(body, z0: float) -> tuple[float, int]:
    """Radius of the disc with the area of the discrete crack (collective).

    The crack opens only in cut cells whose two replicas differ in at least one node;
    cut cells whose nodes are all shared (at the front) do not open. The discrete crack
    is the union of the plane sections of the opening cells.

    Returns:
        ``(sqrt(area / pi), number of cut cells that do not open)``.
    """
    topo = body.topology
    parent = body.local.parent
    start = topo.cell_start
    two = np.flatnonzero(np.diff(start) == 2)
    opens = (topo.cells[start[two]] != topo.cells[start[two] + 1]).any(axis=1)
    own = body.local.owned[two]
    _, area = _sections(parent.x, parent.cells[two], z0)
    A = body.comm.allreduce(float(area[own & opens].sum()), op=MPI.SUM)
    closed = body.comm.allreduce(int((own & ~opens).sum()), op=MPI.SUM)
    return float(np.sqrt(A / np.pi)), closed


@dataclass
class PennyResult:
    """What :func:`run_penny` returns (equal on all ranks).

    Attributes:
        case: the case.
        stations: per front station: ``K_I`` (from the G-theta J, ``sqrt(E' J)``),
            ``J``, the mixed-mode ``K_I_mixed, K_II, K_III`` of
            :func:`~vnode_dolfinx.study.sif.circular_front_sif` scaled by one factor
            per station to the G-theta ``J`` (``..._raw``: unscaled), the references
            ``reference_K_I, reference_K_II, reference_K_III`` and the frozen-frame
            interaction integral ``K_I_interaction``, ``K_II_interaction``.
        num_dofs, num_cells, cut_cells: sizes (global).
        wall_time: whole computation [s] (max over ranks); timings: its stages.
    """

    case: PennyCase
    stations: list
    num_dofs: int
    num_cells: int
    cut_cells: int
    wall_time: float
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def errors(self) -> dict:
        """Errors of the mixed-mode K at the stations, relative to the reference's
        largest value of each mode (``K_II``, ``K_III`` vanish at some stations):
        ``{"K_I": (n,), "K_II": (n,), "K_III": (n,)}`` (modes with a zero reference
        are left out), and ``"K_I_J"``, the G-theta ``sqrt(E' J)`` against ``K_I``
        where the crack is in pure mode I."""
        out = {}
        for m, key in (("K_I", "K_I_mixed"), ("K_II", "K_II"), ("K_III", "K_III")):
            ref = np.array([s[f"reference_{m}"] for s in self.stations])
            scale = np.abs(ref).max()
            if scale > 0:
                for suffix in ("", "_raw"):
                    got = np.array([s[key + suffix] for s in self.stations])
                    out[m + suffix] = (got - ref) / scale
        if self.case.tilt == 0.0:
            ref = np.array([s["reference_K_I"] for s in self.stations])
            out["K_I_J"] = np.array([s["K_I"] for s in self.stations]) / ref - 1
        return out

    def as_dict(self) -> dict:
        ref = penny_K(self.case.sigma, self.case.a)
        KI = np.array([s["K_I"] for s in self.stations])
        KX = np.array([s["K_I_interaction"] for s in self.stations])
        err = self.errors()
        method = (
            "embedded (virtual node algorithm), structured graded Kuhn tets"
            if self.case.method == "embedded"
            else "conforming (gmsh, disc as an internal surface, nodes split)"
        )
        return {
            "case": self.case.as_dict(),
            "dim": 3,
            "method": method,
            "extraction": "K_I = sqrt(E' J), J by the domain G-theta integral with the "
            "exact radial crack extension, windowed per station; K_I_mixed, K_II, K_III: "
            "interaction integral with front-following auxiliary fields and the "
            "curvature terms (circular_front_sif); "
            "K_I_interaction: frozen-frame interaction integral",
            "reference_K_I": ref,
            "reference": "penny crack in an infinite solid, 2 sigma sqrt(a/pi) (Sneddon); "
            "inclined: sigma_n = sigma cos^2, shear K_II, K_III of Kassir and Sih (1966)",
            "K_I_mean": float(KI.mean()),
            "K_I_min": float(KI.min()),
            "K_I_max": float(KI.max()),
            "error_K_I_mean": float(KI.mean() / ref - 1),
            "error_K_I_min": float(KI.min() / ref - 1),
            "error_K_I_max": float(KI.max() / ref - 1),
            "K_I_interaction_mean": float(KX.mean()),
            "error_K_I_interaction_mean": float(KX.mean() / ref - 1),
            "errors": {k: [float(v) for v in e] for k, e in err.items()},
            "max_abs_error": {k: float(np.abs(e).max()) for k, e in err.items()},
            "stations": self.stations,
            "num_dofs": self.num_dofs,
            "num_cells": self.num_cells,
            "cut_cells": self.cut_cells,
            "wall_time": self.wall_time,
            "timings": self.timings,
            **self.info,
        }


def remote_stress(case: PennyCase, part: str = "all") -> Array:
    """The remote stress ``sigma m m^T`` (``m = (sin tilt, 0, cos tilt)``), ``(3, 3)``:
    ``part = "all"``, ``"symmetric"`` (the normal and in-plane components: mode I
    only) or ``"shear"`` (the ``xz`` components: modes II and III only)."""
    b = np.deg2rad(case.tilt)
    m = np.array([np.sin(b), 0.0, np.cos(b)])
    S = case.sigma * np.outer(m, m)
    if part == "symmetric":
        S[0, 2] = S[2, 0] = 0.0
    elif part == "shear":
        S = S * np.array([[0.0, 0, 1], [0, 0, 0], [1, 0, 0]])
    elif part != "all":
        raise ValueError(f"part must be 'all', 'symmetric' or 'shear', got {part!r}")
    return S


def remote_tractions(case: PennyCase, part: str = "all") -> list[Traction]:
    """Tractions of the remote stress (:func:`remote_stress`) on the cube faces:
    ``+-sigma`` on ``z = 0, L`` (``tilt = 0``), or ``S nu`` on all six faces (``nu``
    the outward normal)."""
    L = case.side
    if case.tilt == 0.0 and part == "all":
        return [
            Traction(lambda p: np.isclose(p[2], L), [0.0, 0.0, case.sigma]),
            Traction(lambda p: np.isclose(p[2], 0.0), [0.0, 0.0, -case.sigma]),
        ]
    S = remote_stress(case, part)
    out = []
    for axis in range(3):
        for side, sign in ((L, 1.0), (0.0, -1.0)):
            t = sign * S[:, axis]
            out.append(Traction(lambda p, axis=axis, side=side: np.isclose(p[axis], side), list(t)))
    return out


def run_penny(case: PennyCase, comm: MPI.Comm = MPI.COMM_WORLD) -> PennyResult:
    """Solve the penny crack and extract K along its front (collective).

    Raises:
        ValueError: on every rank, for bad input, before anything is built.
    """
    with collective_errors(comm, (ValueError,)):
        _check(case)
    comm.barrier()
    t0 = time.perf_counter()
    L, a = case.side, case.a
    centre = np.full(3, 0.5 * L)
    x = cells = None
    info = {"ranks": comm.size}
    if case.method == "embedded":
        if comm.rank == 0:
            x, cells = penny_mesh(case)
        tm = time.perf_counter()
        body = CutBody.from_arrays(comm, x, cells)
        ncut = cut_penny(body, centre, a, case.rule)
        a_eff, closed = effective_radius(body, centre[2])
        info.update(effective_radius=a_eff, closed_cut_cells=closed)
    else:
        split = 0
        with collective_errors(comm, (ValueError,)):
            if comm.rank == 0:
                x, cells = conforming_penny_mesh(case)
                x, cells, split = split_penny_nodes(x, cells, centre, a)
        tm = time.perf_counter()
        body = CutBody.from_arrays(comm, x, cells)
        ncut = 0
        info.update(split_nodes=int(comm.bcast(split, root=0)))
    t1 = time.perf_counter()
    split = case.split and case.tilt > 0.0
    parts = ("symmetric", "shear") if split else ("all",)
    sols = []
    for part in parts:
        sols.append(
            solve_quasistatic(
                body,
                case.E,
                case.nu,
                grips=[],
                tractions=remote_tractions(case, part),
                pc="gamg",
                rtol=case.rtol,
            )
        )
    res = sols[0]
    if split:
        res = sols[0]
        u_tot = dolfinx.fem.Function(res.u.function_space)
        u_tot.x.array[:] = sols[0].u.x.array + sols[1].u.x.array
    else:
        u_tot = res.u
    t2 = time.perf_counter()
    R = case.radius or 0.5 * a
    ez = np.array([0.0, 0.0, 1.0])

    def J_of(u):
        return circular_front_J(
            body, u, centre, ez, a, case.stations, case.E, case.nu, radius=R, inner=case.inner
        )

    def sif_of(u):
        return circular_front_sif(
            body, u, centre, ez, a, case.stations, case.E, case.nu, radius=R, inner=case.inner
        )

    jt = J_of(u_tot)
    Ep = case.E / (1 - case.nu**2)
    if split:
        # by linearity: K_I from the symmetric part's own J, K_II and K_III from the
        # shear part's interaction integral scaled to the shear part's J
        jA, jB = J_of(sols[0].u), J_of(sols[1].u)
        mA, mB = sif_of([sols[0].u, sols[1].u])
        scaled = []
        for ja, jb, mb in zip(jA, jB, mB):
            sb = float(np.sqrt(max(jb.J, 0.0) / mb.G_from_K))
            scaled.append(
                (
                    float(np.sign(ja.J) * np.sqrt(abs(ja.J) * Ep)),
                    sb * mb.K_II,
                    sb * mb.extra["K_III"],
                )
            )
        raw = [
            (ma.K_I + mb.K_I, ma.K_II + mb.K_II, ma.extra["K_III"] + mb.extra["K_III"])
            for ma, mb in zip(mA, mB)
        ]
    else:
        mixed = sif_of(u_tot)
        raw = [(mx.K_I, mx.K_II, mx.extra["K_III"]) for mx in mixed]
        scaled = []
        for j, r in zip(jt, raw):
            G = (r[0] ** 2 + r[1] ** 2) / Ep + r[2] ** 2 * (1 + case.nu) / case.E
            f = float(np.sqrt(max(j.J, 0.0) / G))
            scaled.append((f * r[0], f * r[1], f * r[2]))
    stations = [(t.tip, t.direction, ez) for t in jt]
    m = 2048
    ph = 2 * np.pi * np.arange(m) / m
    curve_n = np.column_stack([np.cos(ph), np.sin(ph), np.zeros(m)])
    kt = front_interaction_integral(
        body,
        u_tot,
        stations,
        case.E,
        case.nu,
        radius=R,
        curve=centre + a * curve_n,
        curve_normal=curve_n,
        curve_ds=np.full(m, 2 * np.pi * a / m),
        inner=case.inner,
    )
    t3 = time.perf_counter()
    angles = [float(np.rad2deg(np.arctan2(j.tip[1] - centre[1], j.tip[0] - centre[0]))) for j in jt]
    refs = penny_reference(case, angles)
    out = []
    for i, (j, k) in enumerate(zip(jt, kt)):
        rec = {
            "tip": [float(v) for v in j.tip],
            "angle_deg": angles[i],
            "K_I": j.K_I,
            "J": j.J,
            "K_I_mixed": scaled[i][0],
            "K_II": scaled[i][1],
            "K_III": scaled[i][2],
            "K_I_mixed_raw": raw[i][0],
            "K_II_raw": raw[i][1],
            "K_III_raw": raw[i][2],
            "reference_K_I": float(refs["K_I"][i]),
            "reference_K_II": float(refs["K_II"][i]),
            "reference_K_III": float(refs["K_III"][i]),
            "K_I_interaction": k.K_I,
            "K_II_interaction": k.K_II,
            "domain_radius": R,
            "domain_cells": j.cells,
        }
        out.append(rec)
    timings = {
        "mesh_generation": tm - t0,
        "mesh_and_crack": t1 - t0,
        "solve": t2 - t1,
        "sif": t3 - t2,
    }
    timings = {k: comm.allreduce(v, op=MPI.MAX) for k, v in timings.items()}
    ncells = int(comm.allreduce(body.mesh.topology.index_map(3).size_local, op=MPI.SUM))
    info["iterations"] = [r.iterations for r in sols]
    info["split_load"] = split
    return PennyResult(
        case=case,
        stations=out,
        num_dofs=res.num_dofs,
        num_cells=ncells,
        cut_cells=ncut,
        wall_time=comm.allreduce(t3 - t0, op=MPI.MAX),
        timings=timings,
        info=info,
    )
