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

from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import Traction, solve_quasistatic
from vnode_dolfinx.core import CutError, cut_cells_with_planes
from vnode_dolfinx.core.meshgen import graded_axis, structured_simplices

from .sif import circular_front_J, front_interaction_integral, penny_K

__all__ = [
    "PennyCase",
    "PennyResult",
    "cut_penny",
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
            ``J``, and the frozen-frame interaction integral ``K_I_interaction``,
            ``K_II_interaction``.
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

    def as_dict(self) -> dict:
        ref = penny_K(self.case.sigma, self.case.a)
        KI = np.array([s["K_I"] for s in self.stations])
        KX = np.array([s["K_I_interaction"] for s in self.stations])
        return {
            "case": self.case.as_dict(),
            "dim": 3,
            "method": "embedded (virtual node algorithm), structured graded Kuhn tets",
            "extraction": "K_I = sqrt(E' J), J by the domain G-theta integral with the "
            "exact radial crack extension, windowed per station; "
            "K_I_interaction: frozen-frame interaction integral",
            "reference_K_I": ref,
            "reference": "penny crack in an infinite solid, 2 sigma sqrt(a/pi)",
            "K_I_mean": float(KI.mean()),
            "K_I_min": float(KI.min()),
            "K_I_max": float(KI.max()),
            "error_K_I_mean": float(KI.mean() / ref - 1),
            "error_K_I_min": float(KI.min() / ref - 1),
            "error_K_I_max": float(KI.max() / ref - 1),
            "K_I_interaction_mean": float(KX.mean()),
            "error_K_I_interaction_mean": float(KX.mean() / ref - 1),
            "stations": self.stations,
            "num_dofs": self.num_dofs,
            "num_cells": self.num_cells,
            "cut_cells": self.cut_cells,
            "wall_time": self.wall_time,
            "timings": self.timings,
            **self.info,
        }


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
    if comm.rank == 0:
        x, cells = penny_mesh(case)
    body = CutBody.from_arrays(comm, x, cells)
    ncut = cut_penny(body, centre, a, case.rule)
    a_eff, closed = effective_radius(body, centre[2])
    t1 = time.perf_counter()
    tr = [
        Traction(lambda p: np.isclose(p[2], L), [0.0, 0.0, case.sigma]),
        Traction(lambda p: np.isclose(p[2], 0.0), [0.0, 0.0, -case.sigma]),
    ]
    res = solve_quasistatic(
        body, case.E, case.nu, grips=[], tractions=tr, pc="gamg", rtol=case.rtol
    )
    t2 = time.perf_counter()
    R = case.radius or 0.5 * a
    ez = np.array([0.0, 0.0, 1.0])
    jt = circular_front_J(
        body, res.u, centre, ez, a, case.stations, case.E, case.nu, radius=R, inner=case.inner
    )
    stations = [(t.tip, t.direction, ez) for t in jt]
    m = 2048
    ph = 2 * np.pi * np.arange(m) / m
    curve_n = np.column_stack([np.cos(ph), np.sin(ph), np.zeros(m)])
    kt = front_interaction_integral(
        body,
        res.u,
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
    out = []
    for j, k in zip(jt, kt):
        rec = {
            "tip": [float(v) for v in j.tip],
            "angle_deg": j.extra["angle_deg"],
            "K_I": j.K_I,
            "J": j.J,
            "K_I_interaction": k.K_I,
            "K_II_interaction": k.K_II,
            "domain_radius": R,
            "domain_cells": j.cells,
        }
        out.append(rec)
    timings = {"mesh_and_crack": t1 - t0, "solve": t2 - t1, "sif": t3 - t2}
    timings = {k: comm.allreduce(v, op=MPI.MAX) for k, v in timings.items()}
    ncells = int(comm.allreduce(body.mesh.topology.index_map(3).size_local, op=MPI.SUM))
    return PennyResult(
        case=case,
        stations=out,
        num_dofs=res.num_dofs,
        num_cells=ncells,
        cut_cells=ncut,
        wall_time=comm.allreduce(t3 - t0, op=MPI.MAX),
        timings=timings,
        info={
            "ranks": comm.size,
            "iterations": res.iterations,
            "effective_radius": a_eff,
            "closed_cut_cells": closed,
        },
    )
