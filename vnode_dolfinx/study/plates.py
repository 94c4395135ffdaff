"""Cracked plates under remote tension: geometry, meshes, the two crack
representations, the solve and the stress intensity factors.

Two ways to put a straight crack into a rectangular plate ``[0, W] x [0, H]``:

- ``method="embedded"``: a background mesh that does not follow the crack, cut with
  the virtual node algorithm (:func:`crack_cuts`, given to the body's constructor, or
  :func:`cut_crack` on a live body): every cell the crack segment
  crosses completely is cut by the crack line, so the crack opens only there and the
  discrete tip is the point where the crack leaves the last cut cell.
  ``tip_placement`` decides where that point lies:

  - ``"mesh"`` (default): the background mesh is made so that each tip lies on an
    element edge (structured: a grid line through the tip, the crack crossing the
    middle of a row of cells; unstructured: one gmsh edge across the crack with the
    tip at its middle). The discrete crack then has exactly the given length.
  - ``"inside"``: a mesh that ignores the tips; only cells the crack crosses
    completely are cut, so the crack is shorter by up to one cell.
  - ``"snap"``: the same mesh; the cell holding the tip is cut when more than half
    of its chord lies on the crack, so the discrete tip is within half a chord.

  K is always extracted at the discrete tip; the JSON reports its position.
- ``SifCase.refine > 1`` grades either mesh towards the tips (cells of ``h / refine``
  there), the same for both methods.
- ``method="conforming"``: the crack is a line of the mesh (a grid line, or a line
  embedded in the gmsh surface) and its nodes, except the tips, are duplicated: cells
  on the negative side of the crack line take the copies.

Both go through the same :class:`~vnode_dolfinx.bridge.cutbody.CutBody`, the same
solver (:func:`~vnode_dolfinx.bridge.quasistatic.solve_quasistatic`, direct LU; the
plate floats free under balanced tractions, its rigid modes are the solver's null
space) and the same K extraction (:func:`~vnode_dolfinx.study.sif.interaction_integral`).

Arrays: ``x (num_nodes, 2)``, ``cells (num_cells, 3)``; meshes are built on rank 0
and distributed by the body, so results do not depend on the number of ranks.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import asdict, dataclass, field, replace

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._log import get_logger
from vnode_dolfinx.core.meshgen import sized_axis, structured_simplices

from .enrich import TipEnrichment, check_enrich, parse_enrich

__all__ = [
    "CrackedPlate",
    "SifCase",
    "check_case",
    "crack_chords",
    "crack_cuts",
    "cut_crack",
    "edge_crack",
    "gmsh_plate",
    "interior_crack",
    "plate_mesh",
    "reference_K",
    "run_sif",
    "split_crack_nodes",
]

_log = get_logger(__name__)
Array = npt.NDArray[np.float64]

METHODS = ("embedded", "conforming")
MESHES = ("structured", "unstructured")
PLACEMENTS = ("mesh", "inside", "snap")


# ------------------------------------------------------------------ geometry
@dataclass(frozen=True)
class CrackedPlate:
    """A rectangular plate ``[0, width] x [0, height]`` with one straight crack.

    Attributes:
        width, height: plate size [m].
        p0: ``(2,)`` the mouth (edge crack, on the boundary) or the first tip.
        p1: ``(2,)`` the (second) tip.
        edge: True for an edge crack (``p0`` on the boundary, one tip).
    """

    width: float
    height: float
    p0: tuple[float, float]
    p1: tuple[float, float]
    edge: bool

    @property
    def length(self) -> float:
        return float(np.hypot(self.p1[0] - self.p0[0], self.p1[1] - self.p0[1]))

    @property
    def direction(self) -> Array:
        """``(2,)`` unit vector from ``p0`` to ``p1``."""
        d = np.subtract(self.p1, self.p0).astype(np.float64)
        return d / np.linalg.norm(d)

    @property
    def normal(self) -> Array:
        """``(2,)`` unit normal of the crack line (``direction`` turned by +90 deg)."""
        d = self.direction
        return np.array([-d[1], d[0]])

    def tips(self) -> list[tuple[Array, Array]]:
        """``[(tip (2,), growth direction (2,)), ...]``: one tip for an edge crack,
        two for an interior crack (``p0`` first)."""
        d = self.direction
        out = [] if self.edge else [(np.asarray(self.p0, dtype=np.float64), -d)]
        return out + [(np.asarray(self.p1, dtype=np.float64), d)]

    def as_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "p0": list(self.p0),
            "p1": list(self.p1),
            "edge": self.edge,
            "length": self.length,
        }


def edge_crack(
    width: float, height: float, length: float, angle: float = 0.0, mouth: float | None = None
) -> CrackedPlate:
    """An edge crack from the left side ``x = 0``.

    Args:
        width, height: plate size.
        length: crack length ``a``.
        angle: angle of the crack to the x axis [degrees], in (-90, 90).
        mouth: height of the mouth on the left side (default ``height / 2``).
    """
    y0 = 0.5 * height if mouth is None else float(mouth)
    t = np.deg2rad(angle)
    p1 = (float(length * np.cos(t)), float(y0 + length * np.sin(t)))
    return CrackedPlate(float(width), float(height), (0.0, y0), p1, True)


def interior_crack(width: float, height: float, p0, p1) -> CrackedPlate:
    """An interior crack between two points (both tips inside the plate)."""
    p0 = tuple(float(v) for v in np.asarray(p0, dtype=np.float64).ravel())
    p1 = tuple(float(v) for v in np.asarray(p1, dtype=np.float64).ravel())
    return CrackedPlate(float(width), float(height), p0, p1, False)


def reference_K(plate: CrackedPlate, sigma: float) -> dict | None:
    """Handbook K_I (REFERENCE.md section 5) when the plate is a case it covers.

    A horizontal edge crack at mid-height is the single edge notch tension strip
    (Tada, and the Brown-Srawley polynomial for a/W <= 0.6); a horizontal interior
    crack centred in the plate is the centre crack (Tada/Feddersen). Both assume a
    long strip (the plates here use ``H >= 2W`` for them).

    Returns:
        ``{"K_I": ..., "formula": ..., "alt": {...}}`` or None.
    """
    from .sif import center_crack_F, sent_F

    W, H = plate.width, plate.height
    horiz = abs(plate.p1[1] - plate.p0[1]) <= 1e-12 * W
    mid = abs(plate.p0[1] - 0.5 * H) <= 1e-12 * H
    if plate.edge and horiz and mid:
        a = plate.length
        r = a / W
        out = {
            "K_I": float(sigma * np.sqrt(np.pi * a) * sent_F(r, "tada")),
            "formula": "SENT, Tada",
            "a_over_W": r,
        }
        if r <= 0.6:
            out["alt"] = {
                "K_I": float(sigma * np.sqrt(np.pi * a) * sent_F(r, "brown_srawley")),
                "formula": "SENT, Brown-Srawley",
            }
        return out
    centred = abs(plate.p0[0] + plate.p1[0] - W) <= 1e-12 * W
    if not plate.edge and horiz and mid and centred:
        a = 0.5 * plate.length
        return {
            "K_I": float(sigma * np.sqrt(np.pi * a) * center_crack_F(2 * a / W)),
            "formula": "centre crack, Tada/Feddersen",
            "two_a_over_W": 2 * a / W,
        }
    return None


# --------------------------------------------------------------------- case
@dataclass(frozen=True)
class SifCase:
    """Everything one K computation depends on.

    Attributes:
        plate: the cracked plate.
        E, nu: Young's modulus [Pa] and Poisson's ratio.
        sigma: remote tension on the top and bottom sides [Pa].
        plane_stress: plane stress instead of plane strain.
        h: background (or conforming) mesh size [m].
        mesh: ``"structured"`` or ``"unstructured"`` (gmsh).
        method: ``"embedded"`` or ``"conforming"``.
        tip_placement: ``"mesh"``, ``"inside"`` or ``"snap"`` (embedded only; see the
            module docstring).
        radius: outer radius of the integration disc (default: half the distance
            from the tip to the outer boundary or to the other tip).
        inner: ``q`` is 1 inside ``inner * radius``.
        seed: gmsh random seed.
        extra_tips: further tip positions along the crack line (as distances from
            ``p0``) at which the mesh must also place a tip (compliance check).
        refine: mesh grading towards the tips: the cell size is ``h / refine`` at a
            tip and grows by ``growth`` per cell up to ``h`` (1: a uniform mesh).
            The same grading for both methods and both mesh kinds.
        growth: growth factor of the graded cell size, > 1.
        enrich: crack-tip enrichment of the solve (:mod:`~vnode_dolfinx.study.enrich`):
            ``"none"``, ``"tip"`` (the nodes of the cells holding each tip) or a
            radius ``r_e`` [m] (also every node within ``r_e`` of a tip).
    """

    plate: CrackedPlate
    E: float = 1.0
    nu: float = 0.3
    sigma: float = 1.0
    plane_stress: bool = False
    h: float = 0.025
    mesh: str = "structured"
    method: str = "embedded"
    tip_placement: str = "mesh"
    radius: float | None = None
    inner: float = 0.3
    seed: int = 0
    extra_tips: tuple[float, ...] = ()
    refine: float = 1.0
    growth: float = 1.2
    enrich: str | float = "none"

    @property
    def tip_h(self) -> float:
        """Cell size at the tips, ``h / refine``."""
        return self.h / self.refine

    def as_dict(self) -> dict:
        d = asdict(self)
        d["plate"] = self.plate.as_dict()
        return d


def check_case(case: SifCase) -> None:
    """Validate a case before anything is built (rank-local, deterministic).

    Raises:
        ValueError: naming the bad input (crack outside the plate, tip on the
            boundary, zero length, non-positive modulus, ...).
    """
    p = case.plate
    W, H = p.width, p.height
    if not (np.isfinite(W) and np.isfinite(H) and W > 0 and H > 0):
        raise ValueError(f"plate width and height must be positive, got {W!r} x {H!r}")
    if not (np.isfinite(case.E) and case.E > 0):
        raise ValueError(f"Young's modulus E must be positive, got {case.E!r}")
    if not (-1.0 < case.nu < 0.5):
        raise ValueError(f"Poisson's ratio nu must lie in (-1, 0.5), got {case.nu!r}")
    if not np.isfinite(case.sigma):
        raise ValueError(f"the remote tension must be finite, got {case.sigma!r}")
    if not (np.isfinite(case.h) and 0 < case.h <= 0.5 * min(W, H)):
        raise ValueError(f"mesh size h must lie in (0, {0.5 * min(W, H):g}], got {case.h!r}")
    if not (np.isfinite(case.refine) and case.refine >= 1):
        raise ValueError(f"refine must be a number >= 1, got {case.refine!r}")
    if not (np.isfinite(case.growth) and 1 < case.growth <= 3):
        raise ValueError(f"growth must lie in (1, 3], got {case.growth!r}")
    if case.method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {case.method!r}")
    if case.mesh not in MESHES:
        raise ValueError(f"mesh must be one of {MESHES}, got {case.mesh!r}")
    if case.tip_placement not in PLACEMENTS:
        raise ValueError(f"tip_placement must be one of {PLACEMENTS}, got {case.tip_placement!r}")
    if not (0 <= case.inner < 1):
        raise ValueError(f"inner must lie in [0, 1), got {case.inner!r}")
    pts = np.array([p.p0, p.p1], dtype=np.float64)
    if not np.isfinite(pts).all():
        raise ValueError(f"crack end points must be finite, got {p.p0} and {p.p1}")
    tol = 1e-9 * max(W, H)
    if p.length <= tol:
        raise ValueError(f"the crack has zero length (end points {p.p0} and {p.p1})")

    def where(q):
        inside = (q[0] > tol) and (q[0] < W - tol) and (q[1] > tol) and (q[1] < H - tol)
        outside = (q[0] < -tol) or (q[0] > W + tol) or (q[1] < -tol) or (q[1] > H + tol)
        return "inside" if inside else ("outside" if outside else "boundary")

    box = f"the plate [0, {W:g}] x [0, {H:g}]"
    if p.edge:
        if abs(p.p0[0]) > tol or not (tol < p.p0[1] < H - tol):
            raise ValueError(
                f"an edge crack's mouth must lie inside the left side x = 0 of {box}, got {p.p0}"
            )
        if p.direction[0] <= 1e-12:
            raise ValueError("an edge crack must point into the plate (angle in (-90, 90) degrees)")
    tips = [p.p1] if p.edge else [p.p0, p.p1]
    for q in tips:
        w = where(q)
        if w == "outside":
            raise ValueError(f"crack tip {tuple(q)} lies outside {box}")
        if w == "boundary":
            raise ValueError(
                f"crack tip {tuple(q)} lies on the boundary of {box}; a tip "
                "must be inside the plate"
            )
    if case.method == "conforming" and case.mesh == "structured":
        d = p.direction
        if min(abs(d[0]), abs(d[1])) > 1e-12:
            raise ValueError(
                "a conforming structured mesh needs a crack along x or y; use "
                "mesh='unstructured' for an inclined crack"
            )
    if case.radius is not None and not (np.isfinite(case.radius) and case.radius > 0):
        raise ValueError(f"the domain radius must be positive, got {case.radius!r}")
    for r in tips:
        R = _auto_radius(p, np.asarray(r, dtype=np.float64))
        check_enrich(case.enrich, R, None if p.edge else 0.5 * p.length)
        if case.radius is not None and case.radius > 2 * R * (1 + 1e-12):
            raise ValueError(
                f"the domain radius {case.radius:g} at tip {tuple(r)} reaches "
                f"the plate boundary or the other tip (at most {2 * R:g})"
            )


def _auto_radius(p: CrackedPlate, tip: Array) -> float:
    """Half the distance from a tip to the outer boundary and to the other tip."""
    W, H = p.width, p.height
    d = min(tip[0], W - tip[0], tip[1], H - tip[1])
    if not p.edge:
        d = min(d, p.length)
    return 0.5 * d


# ---------------------------------------------------------------------- meshes
# A crack within this (relative) of 45 degrees runs along x: the main axis must not be
# decided by round-off (the two choices are different meshes, K differs by ~0.4 %).
_TIE = 1e-7
# Mesh vertices within this times the plate size of the crack line lie on it (and on
# its negative side, as the core puts an exact vertex), whatever the round-off.
_ON_LINE = 1e-8


def _main_axis(d: Array) -> int:
    """The axis (0: x, 1: y) a crack of direction ``d (2,)`` mostly runs along; x at
    45 degrees (to within ``_TIE``)."""
    return 0 if abs(d[0]) >= abs(d[1]) * (1.0 - _TIE) else 1


def _structured(case: SifCase) -> tuple[Array, npt.NDArray[np.int64]]:
    p, h = case.plate, case.h
    ht = case.tip_h
    d = p.direction
    ax = _main_axis(d)  # axis the crack mostly runs along
    L = (p.width, p.height)
    tips = [np.asarray(t[0]) for t in p.tips()]
    extra = [np.asarray(p.p0) + s * d for s in case.extra_tips]
    fixed_ax: list[float] = []
    fixed_o: list[float] = []
    if case.method == "conforming":
        fixed_ax = [q[ax] for q in tips + extra]
        fixed_o = [p.p0[1 - ax]]
    else:
        if case.tip_placement == "mesh":
            fixed_ax = [q[ax] for q in tips + extra]
        # the crack crosses the middle of a row (column) of cells at each tip
        fixed_o = [q[1 - ax] + s * 0.5 * ht for q in tips for s in (-1, 1)]
    # grading: towards the tips along the crack, towards the crack line across it
    focus_ax = [q[ax] for q in tips]
    focus_o = [q[1 - ax] for q in tips]
    g = [None, None]
    g[ax] = sized_axis(L[ax], fixed_ax, h, focus_ax, ht, case.growth)
    g[1 - ax] = sized_axis(L[1 - ax], fixed_o, h, focus_o, ht, case.growth)
    return structured_simplices(g)


def gmsh_plate(
    width: float,
    height: float,
    h: float,
    *,
    across=(),
    crack=None,
    seed: int = 0,
    focus=(),
    h_tip: float | None = None,
    growth: float = 1.2,
) -> tuple[Array, npt.NDArray[np.int64]]:
    """An unstructured triangle mesh of the plate made with gmsh (on the calling rank).

    Args:
        width, height: plate size.
        h: element size.
        across: ``[(tip (2,), normal (2,)), ...]``: at each, one mesh edge through
            ``tip`` along ``normal`` (length about ``h``, the tip at its middle), so that
            an embedded crack can end inside an edge that crosses it.
        crack: ``(p0, p1, edge, stations)`` to embed the crack as a line of the mesh
            (``p0`` on the left side when ``edge``; ``stations``, distances from
            ``p0``, become vertices of that line, which runs to the farthest of them).
        seed: ``Mesh.RandomSeed``.
        focus: ``[(2,), ...]`` points (the tips) towards which the mesh is graded when
            ``h_tip < h``: element size ``min(h, h_tip + (growth - 1) r)`` at distance
            ``r`` from the nearest focus (a gmsh threshold field).

    Returns:
        ``x (num_nodes, 2)`` and ``cells (num_cells, 3)``.
    """
    import gmsh

    started = gmsh.isInitialized() if hasattr(gmsh, "isInitialized") else False
    if not started:
        gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("vnode_plate")
        geo = gmsh.model.geo
        W, H = width, height
        corners = [
            geo.addPoint(0, 0, 0, h),
            geo.addPoint(W, 0, 0, h),
            geo.addPoint(W, H, 0, h),
            geo.addPoint(0, H, 0, h),
        ]
        crack_pts = []
        mouth = None
        if crack is not None:
            p0, p1, edge, stations = crack
            p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
            d = (p1 - p0) / np.linalg.norm(p1 - p0)
            ss = sorted({0.0, float(np.linalg.norm(p1 - p0)), *map(float, stations)})
            crack_pts = [geo.addPoint(*(p0 + s * d), 0, h) for s in ss]
            if edge:
                mouth = crack_pts[0]
        left = [corners[3], corners[0]] if mouth is None else [corners[3], mouth, corners[0]]
        loop_pts = corners[:4] + left[1:-1]
        lines = [
            geo.addLine(loop_pts[i], loop_pts[(i + 1) % len(loop_pts)])
            for i in range(len(loop_pts))
        ]
        surf = geo.addPlaneSurface([geo.addCurveLoop(lines)])
        crack_lines = [geo.addLine(a, b) for a, b in itertools.pairwise(crack_pts)]
        cross_lines = []
        for tip, nrm in across:
            tip, nrm = np.asarray(tip, float), np.asarray(nrm, float)
            room = min(tip[0], W - tip[0], tip[1], H - tip[1])
            half = min(0.5 * (h if h_tip is None else min(h, h_tip)), 0.8 * room)
            a = geo.addPoint(*(tip - half * nrm), 0, h)
            b = geo.addPoint(*(tip + half * nrm), 0, h)
            cross_lines.append(geo.addLine(a, b))
        geo.synchronize()
        for ln in cross_lines:
            gmsh.model.mesh.setTransfiniteCurve(ln, 2)
        if crack_lines or cross_lines:
            gmsh.model.mesh.embed(1, crack_lines + cross_lines, 2, surf)
        if len(focus) and h_tip is not None and h_tip < h:
            fld = gmsh.model.mesh.field
            ramps = []
            for q in focus:
                dist = fld.add("MathEval")
                qx, qy = float(q[0]), float(q[1])
                fld.setString(dist, "F", f"Sqrt((x - ({qx:.17g}))^2 + (y - ({qy:.17g}))^2)")
                ramp = fld.add("Threshold")
                fld.setNumber(ramp, "InField", dist)
                fld.setNumber(ramp, "SizeMin", h_tip)
                fld.setNumber(ramp, "SizeMax", h)
                fld.setNumber(ramp, "DistMin", 0.0)
                fld.setNumber(ramp, "DistMax", (h - h_tip) / (growth - 1.0))
                ramps.append(ramp)
            smallest = fld.add("Min")
            fld.setNumbers(smallest, "FieldsList", ramps)
            fld.setAsBackgroundMesh(smallest)
            for opt in (
                "MeshSizeFromPoints",
                "MeshSizeFromCurvature",
                "MeshSizeExtendFromBoundary",
            ):
                gmsh.option.setNumber(f"Mesh.{opt}", 0)
            gmsh.option.setNumber("Mesh.CharacteristicLengthMin", h_tip)
        else:
            gmsh.option.setNumber("Mesh.CharacteristicLengthMin", h)
        gmsh.option.setNumber("Mesh.CharacteristicLengthMax", h)
        gmsh.option.setNumber("Mesh.RandomSeed", seed)
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        x = coords.reshape(-1, 3)[:, :2]
        _, enodes = gmsh.model.mesh.getElementsByType(2)
        order = np.argsort(tags)
        cells = order[np.searchsorted(tags[order], enodes)].reshape(-1, 3)
        used = np.unique(cells)
        remap = np.full(len(x), -1)
        remap[used] = np.arange(len(used))
        gmsh.model.remove()
        return np.ascontiguousarray(x[used]), remap[cells].astype(np.int64)
    finally:
        if not started:
            gmsh.finalize()


def plate_mesh(case: SifCase) -> tuple[Array, npt.NDArray[np.int64]]:
    """The mesh of a case before any crack is put in (rank-local).

    Returns:
        ``x (num_nodes, 2)``, ``cells (num_cells, 3)``: the background mesh
        (embedded) or the mesh with the crack as a line of edges (conforming, nodes not
        yet split).
    """
    p = case.plate
    if case.mesh == "structured":
        return _structured(case)
    grading = {
        "focus": [t[0] for t in p.tips()],
        "h_tip": case.tip_h,
        "growth": case.growth,
        "seed": case.seed,
    }
    if case.method == "conforming":
        return gmsh_plate(
            p.width, p.height, case.h, crack=(p.p0, p.p1, p.edge, case.extra_tips), **grading
        )
    across = []
    if case.tip_placement == "mesh":
        pts = [t[0] for t in p.tips()] + [
            np.asarray(p.p0) + s * p.direction for s in case.extra_tips
        ]
        across = [(q, p.normal) for q in pts]
    return gmsh_plate(p.width, p.height, case.h, across=across, **grading)


# ---------------------------------------------------------------- the crack
def crack_chords(
    x: Array,
    cells: npt.NDArray[np.int64],
    p0: Array,
    d: Array,
    n: Array,
    *,
    snap: float = 0.0,
) -> tuple[Array, Array, npt.NDArray[np.bool_]]:
    """Where the crack line crosses each triangle.

    Corners with ``(x - p0) . n > 0`` are on the positive side (as the core's cuts
    decide it), so a line through a vertex is handled like the core handles it.

    Args:
        x: ``(num_nodes, 2)``; cells: ``(num_cells, 3)``.
        p0: ``(2,)`` a point of the line; d, n: ``(2,)`` its unit direction and normal.
        snap: corners within this distance of the line count as on it (negative).

    Returns:
        ``s_min, s_max (num_cells,)``: the chord of the line in the cell, as distances
        from ``p0`` along ``d`` (NaN where the line misses the cell), and
        ``crossed (num_cells,)``.
    """
    phi = _snapped((x - p0) @ n, snap)
    s = (x - p0) @ d
    le = np.array([(0, 1), (0, 2), (1, 2)])
    pa, pb = phi[cells[:, le[:, 0]]], phi[cells[:, le[:, 1]]]
    sa, sb = s[cells[:, le[:, 0]]], s[cells[:, le[:, 1]]]
    cross = (pa > 0) != (pb > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(cross, pa / (pa - pb), np.nan)
    se = sa + t * (sb - sa)
    crossed = cross.any(axis=1)
    with np.errstate(invalid="ignore"):
        s_min = np.where(crossed, np.nanmin(np.where(cross, se, np.inf), axis=1), np.nan)
        s_max = np.where(crossed, np.nanmax(np.where(cross, se, -np.inf), axis=1), np.nan)
    return s_min, s_max, crossed


def _snapped(phi: Array, snap: float) -> Array:
    """``phi`` with the values within ``snap`` of 0 set to 0."""
    return np.where(np.abs(phi) <= snap, 0.0, phi) if snap > 0 else phi


def _on_line_tol(plate: CrackedPlate) -> float:
    """Vertices this close to the crack line are on it (see :func:`crack_cuts`)."""
    return _ON_LINE * max(plate.width, plate.height)


def _select_cells(x, cells, plate: CrackedPlate, placement: str, h_cell: Array):
    p0 = np.asarray(plate.p0, dtype=np.float64)
    d, n = plate.direction, plate.normal
    L = plate.length
    s_min, s_max, crossed = crack_chords(x, cells, p0, d, n, snap=_on_line_tol(plate))
    chord = np.where(crossed, s_max - s_min, 0.0)
    tol = 1e-9 * h_cell
    lo = -np.inf if plate.edge else 0.0
    # A cell the line only touches at a vertex (zero chord) is cut too when that vertex
    # lies on the crack before a tip: the core puts the vertex on the negative side,
    # and the positive cells around it must be cut for the crack to open there (else
    # the faces stay joined at that vertex). At a tip such cells are left alone.
    touch = crossed & (chord <= tol) & (s_min > lo + tol) & (s_max < L - tol)
    ok = (crossed & (chord > tol)) | touch
    if placement == "snap":
        mid = 0.5 * (s_min + s_max)
        sel = ok & (mid >= lo) & (mid <= L)
    else:
        sel = ok & (s_min >= lo - tol) & (s_max <= L + tol)
    return np.flatnonzero(sel), s_min, s_max


def _vertex_planes(
    x: Array, cells: npt.NDArray[np.int64], phi: Array, p0: Array, n: Array
) -> tuple[Array, Array]:
    """``points, normals (m, 2)``: the planes that cut ``cells (m, 3)``.

    The crack line, except in a cell with one corner V on it (``phi`` snapped to 0,
    the others off it): there the plane passes through ``x[V]`` itself, so the core
    (which tests ``(x - point) . normal > 0``) puts V on the negative side whatever
    the round-off, and, if the line crosses the opposite edge, through the crack line's
    crossing point of that edge, which the neighbour across it uses too.
    """
    m = len(cells)
    pts = np.tile(p0, (m, 1))
    nrm = np.tile(n, (m, 1))
    ph = phi[cells]
    on = ph == 0.0
    one = np.flatnonzero(on.sum(axis=1) == 1)
    if len(one) == 0:
        return pts, nrm
    k = np.argmax(on[one], axis=1)
    v = cells[one, k]
    pts[one] = x[v]
    # the opposite edge (corners k+1, k+2): crossed when its corners' sides differ
    a = cells[one, (k + 1) % 3]
    b = cells[one, (k + 2) % 3]
    pa, pb = phi[a], phi[b]
    crossed = np.flatnonzero((pa > 0) != (pb > 0))
    if len(crossed):
        i = one[crossed]
        t = pa[crossed] / (pa[crossed] - pb[crossed])
        c = x[a[crossed]] + t[:, None] * (x[b[crossed]] - x[a[crossed]])
        dv = c - x[v[crossed]]
        nv = np.column_stack([-dv[:, 1], dv[:, 0]])
        nv *= np.sign(nv @ n)[:, None]
        nrm[i] = nv / np.linalg.norm(nv, axis=1)[:, None]
    return pts, nrm


def crack_cuts(
    x: Array, cells: npt.NDArray[np.int64], plate: CrackedPlate, placement: str = "mesh"
) -> tuple[npt.NDArray[np.int64], Array, Array, list[Array]]:
    """The cell cuts of an embedded crack and its discrete tips (rank-local).

    Every cell whose chord of the crack line lies within the crack (or, with
    ``placement="snap"``, whose chord midpoint does) is cut by the crack line.
    A vertex within ``1e-8 max(W, H)`` of the line is on it, on the negative side (the
    core's rule for an exact vertex), so that a crack through vertices and one moved
    off them by round-off give the same discrete crack; the cells that touch the line
    only at such a vertex before a tip are cut too (else the faces stay joined there).

    Args:
        x: ``(num_nodes, 2)``; cells: ``(num_cells, 3)`` (the whole background mesh,
            or a rank's part of it).
        plate: the cracked plate.
        placement: ``"mesh"``/``"inside"`` (cells completely on the crack) or
            ``"snap"``.

    Returns:
        ``sel (m,)`` the cells to cut (rows of ``cells``), ``points (m, 2)`` and
        ``normals (m, 2)`` of their planes, and the discrete tips: ``(2,)`` points where
        the crack leaves its last cut cell, in the order of :meth:`CrackedPlate.tips`
        (empty when no cell is cut).
    """
    p0 = np.asarray(plate.p0, dtype=np.float64)
    phi = _snapped((x - p0) @ plate.normal, _on_line_tol(plate))
    # only cells with corners on both sides of the crack line can be cut
    pos = (phi > 0)[cells]
    cand = np.flatnonzero(pos.any(axis=1) & ~pos.all(axis=1))
    cx = x[cells[cand]]
    hc = np.linalg.norm(cx - cx.mean(axis=1, keepdims=True), axis=2).max(axis=1)
    sub, s_min, s_max = _select_cells(x, cells[cand], plate, placement, hc)
    sel = cand[sub]
    s_min, s_max = s_min[sub], s_max[sub]
    pts, nrm = _vertex_planes(x, cells[sel], phi, p0, plate.normal)
    if len(sel) == 0:
        return sel, pts, nrm, []
    d = plate.direction
    tips = [p0 + max(float(s_max.max()), 0.0) * d]
    if not plate.edge:
        tips = [p0 + float(s_min.min()) * d] + tips
    return sel, pts, nrm, tips


_NO_CUT = "the crack cuts no cell: it is shorter than the mesh resolves; refine the mesh"


def cut_crack(body, plate: CrackedPlate, placement: str = "mesh") -> list[Array]:
    """Cut the crack into an uncut body with the virtual node algorithm (collective).

    The cells of :func:`crack_cuts`, chosen on each rank's part of the parent (owned
    and ghost cells; decisions depend only on geometry, so ranks agree), are gathered
    by global id and cut with
    :meth:`~vnode_dolfinx.bridge.cutbody.CutBody.cut_cells`, which rebuilds the body.
    (:func:`run_sif` instead passes the cuts to the body's constructor, which saves one
    simulation mesh.)

    Args:
        body: an uncut :class:`~vnode_dolfinx.bridge.cutbody.CutBody` of the plate.
        plate: the cracked plate.
        placement: ``"mesh"``/``"inside"`` or ``"snap"``.

    Returns:
        The discrete tips (see :func:`crack_cuts`), equal on every rank.
    """
    from vnode_dolfinx.bridge._mpi import raise_on_all

    comm = body.comm
    lp = body.local
    sel, _, _, _ = crack_cuts(lp.parent.x, lp.parent.cells, plate, placement)
    sel = sel[lp.owned[sel]]
    gid = np.concatenate(comm.allgather(lp.cell_gid[sel]))
    order = np.argsort(gid)
    gid = gid[order]
    if len(gid) == 0:
        raise_on_all(comm, ValueError(_NO_CUT))
    # the tips from the gathered cells' own geometry (the same on every rank)
    cx = np.concatenate(comm.allgather(lp.parent.x[lp.parent.cells[sel]]))[order]
    x = cx.reshape(-1, 2)
    cells = np.arange(len(x)).reshape(-1, 3)
    _, pts, nrm, tips = crack_cuts(x, cells, plate, placement)
    body.cut_cells(gid, pts, nrm)
    return tips


def split_crack_nodes(
    x: Array, cells: npt.NDArray[np.int64], plate: CrackedPlate
) -> tuple[Array, npt.NDArray[np.int64], int]:
    """Open a crack that is a line of mesh edges: duplicate its nodes (not the tips).

    Cells on the negative side of the crack line (centroid) that touch a crack node
    take its copy.

    Args:
        x: ``(num_nodes, 2)``; cells: ``(num_cells, 3)`` with the crack as edges.
        plate: the cracked plate.

    Returns:
        ``x (num_nodes + m, 2)``, ``cells (num_cells, 3)`` and ``m`` (nodes split).

    Raises:
        ValueError: if the crack is not a line of mesh edges.
    """
    p0 = np.asarray(plate.p0, dtype=np.float64)
    d, n, L = plate.direction, plate.normal, plate.length
    phi = (x - p0) @ n
    s = (x - p0) @ d
    hmin = np.linalg.norm(x[cells[:, 1]] - x[cells[:, 0]], axis=1).min()
    tol = 1e-8 * hmin
    on = np.abs(phi) <= tol
    lo = -tol if plate.edge else tol
    crack = np.flatnonzero(on & (s >= lo) & (s <= L - tol))
    # the crack must be covered by mesh edges between crack nodes (and tips)
    ends = np.flatnonzero(on & (s >= -tol) & (s <= L + tol))
    e = np.sort(np.concatenate([cells[:, [0, 1]], cells[:, [0, 2]], cells[:, [1, 2]]]), axis=1)
    e = np.unique(e, axis=0)
    inl = np.isin(e, ends).all(axis=1)
    covered = np.abs(s[e[inl, 1]] - s[e[inl, 0]]).sum()
    if len(crack) == 0 or abs(covered - L) > 1e-6 * L:
        raise ValueError(
            f"the crack is not a line of mesh edges (edges cover {covered:.6g} of "
            f"its length {L:.6g})"
        )
    new_id = np.full(len(x), -1, dtype=np.int64)
    new_id[crack] = len(x) + np.arange(len(crack))
    cen = x[cells].mean(axis=1)
    below = ((cen - p0) @ n) < 0
    cells = cells.copy()
    touch = below[:, None] & (new_id[cells] >= 0)
    cells[touch] = new_id[cells[touch]]
    return np.concatenate([x, x[crack]]), cells, int(len(crack))


# ----------------------------------------------------------------------- run
@dataclass
class SifResult:
    """What :func:`run_sif` returns (equal on all ranks)."""

    case: SifCase
    tips: list
    num_dofs: int
    num_cells: int
    energy: float
    wall_time: float
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "case": self.case.as_dict(),
            "tips": self.tips,
            "num_dofs": self.num_dofs,
            "num_cells": self.num_cells,
            "energy": self.energy,
            "wall_time": self.wall_time,
            "timings": self.timings,
            **self.info,
        }


def _build_body(comm: MPI.Comm, case: SifCase):
    """Mesh on rank 0, split nodes (conforming), distribute, cut (embedded)."""
    from vnode_dolfinx.bridge._mpi import raise_on_all
    from vnode_dolfinx.bridge.cutbody import CutBody

    x = cells = cuts = None
    err = None
    nsplit = 0
    tips = [t[0] for t in case.plate.tips()]
    t0 = time.perf_counter()
    if comm.rank == 0:
        try:
            x, cells = plate_mesh(case)
            if case.method == "conforming":
                x, cells, nsplit = split_crack_nodes(x, cells, case.plate)
            else:
                sel, pts, nrm, tips = crack_cuts(x, cells, case.plate, case.tip_placement)
                if len(sel) == 0:
                    raise ValueError(_NO_CUT)
                cuts = (sel, pts, nrm)
        except ValueError as e:
            err = e
    raise_on_all(comm, err)
    t_mesh = comm.bcast(time.perf_counter() - t0, root=0)
    if case.method == "embedded":
        # the cuts go into the body's constructor: one simulation mesh, already cut
        cuts, tips = comm.bcast((cuts, tips), root=0)
    body = CutBody.from_arrays(comm, x, cells, cuts=cuts)
    return body, tips, {"split_nodes": comm.bcast(nsplit, root=0), "mesh_generation": t_mesh}


def solve_plate(body, case: SifCase, tips=None):
    """Remote tension ``sigma`` on the top and bottom sides, direct solver.

    Args:
        body, case: the cut plate and its case.
        tips: ``[(tip (2,), direction (2,)), ...]`` the discrete tips, needed when
            ``case.enrich`` is not ``"none"``.

    Returns:
        The :class:`~vnode_dolfinx.bridge.quasistatic.QuasiStaticResult` and the
        :class:`~vnode_dolfinx.study.enrich.TipEnrichment` (or None).
    """
    from vnode_dolfinx.bridge.quasistatic import Traction, solve_quasistatic

    H = case.plate.height
    tr = [
        Traction(lambda p: np.isclose(p[1], H), [0.0, case.sigma]),
        Traction(lambda p: np.isclose(p[1], 0.0), [0.0, -case.sigma]),
    ]
    enr = []

    def augment(V, A, b, null_vecs):
        e = TipEnrichment(body, V, tips, case.enrich, case.E, case.nu, case.plane_stress)
        enr.append(e)
        return e.augment(V, A, b, null_vecs)

    res = solve_quasistatic(
        body,
        case.E,
        case.nu,
        grips=[],
        tractions=tr,
        plane_stress=case.plane_stress,
        pc="lu",
        augment=None if parse_enrich(case.enrich) == "none" else augment,
    )
    return res, (enr[0] if enr else None)


def run_sif(case: SifCase, comm: MPI.Comm = MPI.COMM_WORLD) -> SifResult:
    """K_I, K_II, J at every tip of a cracked plate (collective).

    Args:
        case: the problem and the method.
        comm: communicator.

    Returns:
        The result; ``wall_time`` is the whole computation (mesh, crack, solve, K;
        max over ranks), ``timings`` its stages.

    Raises:
        ValueError: on every rank, for bad input, before anything is built.
    """
    from vnode_dolfinx.bridge._mpi import raise_on_all

    from .sif import effective_modulus, interaction_integral

    err = None
    try:
        check_case(case)
    except ValueError as e:
        err = e
    raise_on_all(comm, err)
    timings = {}
    comm.barrier()
    t0 = time.perf_counter()
    body, tips, built = _build_body(comm, case)
    t1 = time.perf_counter()
    plate = case.plate
    want = plate.tips()
    discrete = [(q, dd) for q, (_, dd) in zip(tips, want)]
    res, enr = solve_plate(body, case, discrete)
    t2 = time.perf_counter()
    radii = [case.radius or _auto_radius(plate, q) for q, _ in want]
    kt = interaction_integral(
        body,
        res.u,
        discrete,
        case.E,
        case.nu,
        plane_stress=case.plane_stress,
        radius=radii,
        inner=case.inner,
        enrichment=enr,
    )
    t3 = time.perf_counter()
    timings = {
        "mesh_generation": built["mesh_generation"],
        "mesh_and_crack": t1 - t0,
        "solve": t2 - t1,
        "sif": t3 - t2,
        **{f"solver_{k}": v for k, v in res.timings.items()},
    }
    timings = {k: comm.allreduce(v, op=MPI.MAX) for k, v in timings.items()}
    wall = comm.allreduce(t3 - t0, op=MPI.MAX)
    ref = reference_K(plate, case.sigma)
    Ep = effective_modulus(case.E, case.nu, case.plane_stress)
    out_tips = []
    p0 = np.asarray(plate.p0, dtype=np.float64)
    for t, (q, _) in zip(kt, want):
        rec = t.as_dict()
        rec["requested_tip"] = [float(v) for v in q]
        rec["tip_offset"] = float(np.linalg.norm(t.tip - q))
        rec["crack_length"] = float(
            np.linalg.norm(np.asarray(tips[-1]) - (p0 if plate.edge else np.asarray(tips[0])))
        )
        rec["K_from_J"] = float(np.sqrt(max(t.J, 0.0) * Ep))
        if ref is not None:
            rec["reference_K_I"] = ref["K_I"]
            rec["reference"] = ref["formula"]
            rec["error_K_I"] = float(t.K_I / ref["K_I"] - 1.0)
            if "alt" in ref:
                rec["error_K_I_alt"] = float(t.K_I / ref["alt"]["K_I"] - 1.0)
        out_tips.append(rec)
    summ = body.summary()
    ncells = int(comm.allreduce(body.mesh.topology.index_map(2).size_local, op=MPI.SUM))
    info = {
        "ranks": comm.size,
        "split_nodes": built["split_nodes"],
        "cut_cells": summ["cut_cells"],
        "virtual_nodes": summ["virtual_nodes"],
        "iterations": res.iterations,
        "free_fragments": len(res.free_fragments),
        "unbalanced_load": res.unbalanced_load,
        "enrichment": {"enrich": "none"} if enr is None else enr.info,
    }
    return SifResult(
        case=case,
        tips=out_tips,
        num_dofs=res.num_dofs,
        num_cells=ncells,
        energy=res.energy,
        wall_time=wall,
        timings=timings,
        info=info,
    )


def compliance_G(
    case: SifCase, delta: float | None = None, comm: MPI.Comm = MPI.COMM_WORLD
) -> dict:
    """Energy release rate at the last tip by compliance: ``G = dU/da`` at fixed load
    (``U`` the strain energy per unit thickness), central difference over ``a +- delta``
    on one background mesh that places a tip at all three lengths (collective).

    Args:
        case: the case (its crack length is the centre of the difference).
        delta: crack length step (default: the mesh size).

    Returns:
        ``{"G": ..., "delta": ..., "energies": [U(a - delta), U(a + delta)]}``.
    """
    p = case.plate
    dl = case.h if delta is None else float(delta)
    L = p.length
    energies = []
    for s in (-dl, dl):
        p1 = tuple(float(v) for v in np.asarray(p.p0) + (L + s) * p.direction)
        plate = replace(p, p1=p1)
        c = replace(case, plate=plate, extra_tips=(L - dl, L, L + dl))
        check_case(c)
        body, disc, _ = _build_body(comm, c)
        tips = [(q, dd) for q, (_, dd) in zip(disc, c.plate.tips())]
        energies.append(solve_plate(body, c, tips)[0].energy)
    return {"G": (energies[1] - energies[0]) / (2 * dl), "delta": dl, "energies": energies}
