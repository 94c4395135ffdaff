"""The Kalthoff-Winkler experiment: a doubly notched plate hit between its notches.

Kalthoff and Winkler (1988) hit the edge of a maraging steel plate (18Ni300) between
two parallel edge notches with a projectile at 16.5 m/s; the loading at the notch tips
is mainly mode II and the cracks leave the tips at roughly 70 degrees to the notch
axis (Kalthoff, Int. J. Fracture 101, 2000), running away from the impacted strip.
Phase-field simulations reproduce angles of about 60 to 70 degrees (Borden, Verhoosel,
Scott, Hughes, Landis, "A phase-field description of dynamic brittle fracture",
Comput. Methods Appl. Mech. Engrg. 217-220, 2012, pp. 77-95; the half model and the
material used here are theirs).

The model here (``vnode-study fracture``, ``demos/demo_kalthoff_winkler.py``):

- the half plate ``[0, 100] x [0, 100] mm``, 2D plane strain, symmetry ``u_y = 0`` on
  ``y = 0``; the notch runs along ``y = 25 mm`` from the impacted edge ``x = 0`` to
  ``x = 50 mm``; the impact is a velocity grip ``u_x = 16.5 m/s * t`` on the edge
  ``x = 0, y < 25 mm`` (the projectile is not modelled);
- a gmsh triangle mesh of size ``h``, refined to ``h_tip`` around the notch tip;
- the notch is a pre-cut of the virtual node algorithm (the cells straddling
  ``y = 25 mm`` with their centroid before the notch end, cut by that line): a crack
  of zero width whose faces do not touch each other;
- linear elasticity, the paper's Newmark scheme (:class:`PaperNewmark`, explicit
  elastic forces) at ``cfl`` times the element critical step;
- stress-driven fracture (:class:`Fracture`, Rankine, one tensile threshold; second
  cuts of a cell need a million times more, so cracks do not branch inside a cell;
  no initiation away from the notch: ``initiation_budget=0``, every crack grows from
  the notch tip), every option passed explicitly.

Measured: the initial crack angle (:func:`crack_angle`: the direction of the line
through the notch tip that fits the crack nodes within ``angle_radius`` of it,
against the notch axis ``+x``), the crack's chord angle at the end, and the crack
speed (:func:`crack_speeds`: the tip's distance from the notch tip over time) against the Rayleigh
wave speed (:func:`rayleigh_speed`). Positions are rest positions (the plate moves
about 1 mm at the impacted edge in 80 us). Everything is collective and does not
depend on the number of ranks (the fracture decisions are the library's; see
docs/fracture.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from mpi4py import MPI

import numpy as np
import numpy.typing as npt
from scipy.optimize import brentq

from vnode_dolfinx._lazy import optional
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import cut_cells_with_planes
from vnode_dolfinx.dynamics import Grip, PaperNewmark, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import LinearElastic

__all__ = [
    "KalthoffResult",
    "KalthoffSetup",
    "crack_angle",
    "crack_speeds",
    "kalthoff_mesh",
    "plot_crack",
    "quick_setup",
    "rayleigh_speed",
    "run_kalthoff",
    "wave_speeds",
]

_GMSH = "pip install gmsh (Debian: apt-get install python3-gmsh)"
_MPL = "pip install matplotlib (Debian: apt-get install python3-matplotlib)"

EXPERIMENT_ANGLE = 70.0  # degrees, Kalthoff and Winkler 1988 (Kalthoff 2000)


@dataclass(frozen=True)
class KalthoffSetup:
    """The experiment and its model (SI units).

    Attributes:
        young, poisson, density: maraging steel 18Ni300 (190 GPa, 0.3, 8000 kg/m^3).
        impact_speed: velocity of the impacted edge [m/s].
        side: edge of the half plate [m] (100 mm).
        notch_length: [m] (50 mm); notch_offset: the notch's distance from the
            symmetry line [m] (25 mm: notches 50 mm apart).
        h: mesh size away from the notch tip [m]; h_tip: mesh size within
            ``tip_radius`` of the tip (None: ``h / 4``), growing to ``h`` at
            ``coarse_radius``.
        tensile_threshold: Rankine threshold of a first cut [Pa].
        passes: stress smoothing passes of :class:`Fracture`.
        propagation_bias: ``beta1`` of :class:`Fracture` [Pa].
        min_quality: ``min_quality`` of :class:`Fracture`.
        cfl: fraction of the critical step of :class:`PaperNewmark`.
        t_end: end time [s].
        angle_radius: the initial angle is measured on the crack nodes within this
            distance of the notch tip [m].
        seed: gmsh ``Mesh.RandomSeed``.
    """

    young: float = 190.0e9
    poisson: float = 0.3
    density: float = 8000.0
    impact_speed: float = 16.5
    side: float = 0.1
    notch_length: float = 0.05
    notch_offset: float = 0.025
    h: float = 0.004
    h_tip: float | None = None
    tip_radius: float = 0.004
    coarse_radius: float = 0.03
    tensile_threshold: float = 3.0e8
    passes: int = 1
    propagation_bias: float = 0.0
    min_quality: float = 0.5
    cfl: float = 0.5
    t_end: float = 80.0e-6
    angle_radius: float = 0.02
    seed: int = 0

    @property
    def tip_size(self) -> float:
        """The mesh size at the notch tip [m]."""
        return self.h / 4.0 if self.h_tip is None else self.h_tip


@dataclass
class KalthoffResult:
    """What one run measured (equal on all ranks).

    Attributes:
        setup: the :class:`KalthoffSetup`.
        ranks: number of MPI ranks.
        num_cells: parent triangles; steps: time steps; dt: mean step [s].
        seconds: wall time of the run [s].
        tip: ``(2,)`` the notch tip (the notch's embedded node farthest along x) [m].
        path: ``(m, 2)`` crack nodes (rest positions, not the notch's), in the order
            they appeared (within a step: by distance from the tip) [m].
        path_time: ``(m,)`` time at which each node appeared [s].
        history: ``(k, 2)`` time [s] and the crack's reach (distance of its farthest
            node from the notch tip: the tip position) [m] after every step that
            grew the crack.
        angle: initial crack angle [degrees] (:func:`crack_angle` within
            ``setup.angle_radius``), NaN without a crack.
        chord_angle: angle of the chord from the tip to the last crack node [deg].
        initiation_time: time of the first crack growth [s] (NaN: none).
        mean_speed, peak_speed: crack speeds [m/s] (:func:`crack_speeds` of
            ``history``; the peak over windows of 2 us).
        rayleigh: Rayleigh wave speed [m/s] (:func:`rayleigh_speed`).
        reached_edge: whether the crack reached the plate's edge.
        cut_cells: cut parent cells at the end (notch included).
        x, cells: the parent mesh ``(n, 2)``, ``(num_cells, 3)`` (for pictures).
    """

    setup: KalthoffSetup
    ranks: int
    num_cells: int
    steps: int
    dt: float
    seconds: float
    tip: npt.NDArray[np.float64]
    path: npt.NDArray[np.float64]
    path_time: npt.NDArray[np.float64]
    history: npt.NDArray[np.float64]
    angle: float
    chord_angle: float
    initiation_time: float
    mean_speed: float
    peak_speed: float
    rayleigh: float
    reached_edge: bool
    cut_cells: int
    x: npt.NDArray[np.float64] = field(repr=False)
    cells: npt.NDArray[np.int64] = field(repr=False)

    def summary(self) -> dict:
        """The scalar figures as a JSON-friendly dict."""
        return dict(
            h_mm=self.setup.h * 1e3,
            h_tip_mm=self.setup.tip_size * 1e3,
            cells=self.num_cells,
            ranks=self.ranks,
            steps=self.steps,
            dt_s=self.dt,
            seconds=self.seconds,
            angle_deg=self.angle,
            chord_angle_deg=self.chord_angle,
            initiation_us=self.initiation_time * 1e6,
            last_growth_us=float(self.history[-1, 0] * 1e6) if len(self.history) else np.nan,
            crack_length_mm=float(self.history[-1, 1] * 1e3) if len(self.history) else 0.0,
            crack_nodes=len(self.path),
            mean_speed=self.mean_speed,
            peak_speed=self.peak_speed,
            rayleigh_speed=self.rayleigh,
            reached_edge=self.reached_edge,
            cut_cells=self.cut_cells,
        )


# ----------------------------------------------------------------- wave speeds
def wave_speeds(E: float, nu: float, rho: float, plane_stress: bool = False):
    """Dilatational, shear and Rayleigh wave speeds of an isotropic solid [m/s].

    Args:
        E, nu, rho: Young's modulus [Pa], Poisson's ratio, density [kg/m^3].
        plane_stress: use the plane stress dilatational speed (``lambda* = 2 lambda
            mu / (lambda + 2 mu)``) instead of the plane strain (3D) one.

    Returns:
        ``(c_d, c_s, c_R)``.

    Raises:
        ValueError: for non-positive ``E`` or ``rho``, or ``nu`` outside (-1, 0.5).
    """
    if not (E > 0 and rho > 0 and -1.0 < nu < 0.5):
        raise ValueError(f"wave_speeds: need E > 0, rho > 0, -1 < nu < 0.5, got {E}, {nu}, {rho}")
    mu = E / (2.0 * (1.0 + nu))
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    if plane_stress:
        lam = 2.0 * lam * mu / (lam + 2.0 * mu)
    c_d = float(np.sqrt((lam + 2.0 * mu) / rho))
    c_s = float(np.sqrt(mu / rho))
    k2 = (c_s / c_d) ** 2

    def rayleigh(xi):  # Rayleigh's equation divided by xi^2 (no root at 0), xi = c / c_s
        x2 = xi * xi
        return ((2.0 - x2) ** 2 - 4.0 * np.sqrt(1.0 - x2) * np.sqrt(1.0 - k2 * x2)) / x2

    xi = brentq(rayleigh, 1e-6, 1.0, xtol=1e-14, rtol=1e-14)
    return c_d, c_s, float(xi * c_s)


def rayleigh_speed(E: float, nu: float, rho: float, plane_stress: bool = False) -> float:
    """The Rayleigh wave speed [m/s]: the root in ``(0, c_s)`` of
    ``(2 - xi^2)^2 = 4 sqrt(1 - xi^2) sqrt(1 - (c_s / c_d)^2 xi^2)``, ``xi = c / c_s``
    (see :func:`wave_speeds`). For maraging steel (190 GPa, 0.3, 8000 kg/m^3, plane
    strain): 2803 m/s."""
    return wave_speeds(E, nu, rho, plane_stress)[2]


# ------------------------------------------------------------------ measurements
def crack_angle(
    path: npt.ArrayLike, tip: npt.ArrayLike, axis: npt.ArrayLike = (1.0, 0.0), radius=np.inf
) -> float:
    """Angle between a crack's initial direction and an axis, in degrees [0, 180].

    The direction is that of the line through ``tip`` that best fits (least squares
    of the distances to the line) the points of ``path`` within ``radius`` of
    ``tip``, oriented towards their mean.

    Args:
        path: ``(m, 2)`` crack points.
        tip: ``(2,)`` where the crack starts.
        axis: ``(2,)`` the reference direction (the notch axis, pointing ahead).
        radius: only points with ``0 < |p - tip| <= radius`` count.

    Returns:
        The angle [degrees]; NaN when no point counts.

    Raises:
        ValueError: for an axis of zero length or arrays of the wrong shape.
    """
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    tip = np.asarray(tip, dtype=float).reshape(2)
    axis = np.asarray(axis, dtype=float).reshape(2)
    na = np.linalg.norm(axis)
    if na == 0:
        raise ValueError("crack_angle: axis has zero length")
    d = p - tip
    r = np.linalg.norm(d, axis=1)
    d = d[(r > 0) & (r <= radius)]
    if len(d) == 0:
        return float("nan")
    w, v = np.linalg.eigh(d.T @ d)
    u = v[:, np.argmax(w)]
    if u @ d.mean(axis=0) < 0:
        u = -u
    return float(np.degrees(np.arccos(np.clip(u @ axis / na, -1.0, 1.0))))


def crack_speeds(times: npt.ArrayLike, lengths: npt.ArrayLike, window: float) -> tuple:
    """Mean and peak crack speed from the crack length over time.

    Args:
        times: ``(k,)`` increasing times [s].
        lengths: ``(k,)`` crack lengths at those times [m].
        window: the peak speed is the largest ``(L_j - L_i) / (t_j - t_i)`` over
            pairs at least ``window`` apart in time [s] (a single step's jump is
            not a speed).

    Returns:
        ``(mean, peak)`` [m/s]: ``mean`` from the first to the last sample; NaN when
        fewer than two samples (``peak`` also when no pair is ``window`` apart).
    """
    t = np.asarray(times, dtype=float)
    L = np.asarray(lengths, dtype=float)
    if len(t) < 2 or t[-1] <= t[0]:
        return float("nan"), float("nan")
    mean = float((L[-1] - L[0]) / (t[-1] - t[0]))
    j = np.searchsorted(t, t + window)
    ok = j < len(t)
    if not ok.any():
        return mean, float("nan")
    i = np.flatnonzero(ok)
    peak = float(np.max((L[j[i]] - L[i]) / (t[j[i]] - t[i])))
    return mean, peak


# --------------------------------------------------------------------- the mesh
def kalthoff_mesh(setup: KalthoffSetup) -> tuple[npt.NDArray, npt.NDArray]:
    """The half plate's triangle mesh from gmsh, refined around the notch tip.

    Args:
        setup: sizes ``h``, ``tip_size``, ``tip_radius``, ``coarse_radius``, ``seed``.

    Returns:
        ``x (n, 2)`` [m] and ``cells (m, 3)`` (int64), on the calling rank.
    """
    gmsh = optional("gmsh", needed_for="kalthoff_mesh", install=_GMSH)
    started = gmsh.isInitialized() if hasattr(gmsh, "isInitialized") else False
    if not started:
        gmsh.initialize([])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("kalthoff_winkler")
        occ = gmsh.model.occ
        plate = occ.addRectangle(0.0, 0.0, 0.0, setup.side, setup.side)
        tip = occ.addPoint(setup.notch_length, setup.notch_offset, 0.0)
        occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [plate], 1)
        fld = gmsh.model.mesh.field
        dist = fld.add("Distance")
        fld.setNumbers(dist, "PointsList", [tip])
        size = fld.add("Threshold")
        fld.setNumber(size, "InField", dist)
        fld.setNumber(size, "SizeMin", setup.tip_size)
        fld.setNumber(size, "SizeMax", setup.h)
        fld.setNumber(size, "DistMin", setup.tip_radius)
        fld.setNumber(size, "DistMax", setup.coarse_radius)
        fld.setAsBackgroundMesh(size)
        for name in ("MeshSizeExtendFromBoundary", "MeshSizeFromPoints", "MeshSizeFromCurvature"):
            gmsh.option.setNumber(f"Mesh.{name}", 0)
        gmsh.option.setNumber("Mesh.RandomSeed", setup.seed)
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        _, enodes = gmsh.model.mesh.getElementsByType(2)
        gmsh.model.remove()
    finally:
        if not started:
            gmsh.finalize()
    x = coords.reshape(-1, 3)[:, :2]
    order = np.argsort(tags)
    cells = order[np.searchsorted(tags[order], enodes)].reshape(-1, 3)
    used = np.unique(cells)
    remap = np.full(len(x), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return np.ascontiguousarray(x[used]), remap[cells]


# ---------------------------------------------------------------------- the run
def _notch_source(setup: KalthoffSetup):
    y0, a = setup.notch_offset, setup.notch_length

    def notch(state):  # a core cut source: the cells straddling y = y0 before x = a
        xv = state.parent.x[state.parent.cells]
        layer = (xv[:, :, 1].min(axis=1) < y0) & (xv[:, :, 1].max(axis=1) > y0)
        cells = np.flatnonzero(layer & (xv[:, :, 0].mean(axis=1) < a))
        nrm = np.tile([0.0, 1.0], (len(cells), 1))
        return cut_cells_with_planes(state, cells, y0 * nrm, nrm)

    return notch


def _global_points(comm, p: np.ndarray, scale: float) -> np.ndarray:
    """The union over ranks of points ``(m, 2)``, deduplicated, sorted (all ranks)."""
    allp = np.concatenate(comm.allgather(np.asarray(p, dtype=float).reshape(-1, 2)))
    if len(allp) == 0:
        return allp
    _, idx = np.unique(np.round(allp / scale, 9), axis=0, return_index=True)
    return allp[np.sort(idx)]


class _CrackTracker:
    """A scene output: the crack's new nodes after every step that cut (collective)."""

    every = 1

    def __init__(self, body, notch_edges: np.ndarray, tip: np.ndarray, side: float):
        self.body, self.notch_edges, self.tip, self.side = body, notch_edges, tip, side
        self.seen = np.zeros(0, dtype=bool)
        self.points: list[np.ndarray] = []
        self.times: list[np.ndarray] = []
        self.history: list[tuple[float, float]] = []
        self.known = np.zeros((0, 2))
        self.cut_cells = -1

    def __call__(self, scene) -> None:
        s = self.body.summary()
        if s["cut_cells"] == self.cut_cells:
            return
        self.cut_cells = s["cut_cells"]
        e, p = self.body.state.embedded_positions()
        p = p[~self.notch_edges[e]]
        allp = _global_points(self.body.comm, p, self.side)
        if len(self.known):
            key = {tuple(q) for q in np.round(self.known / self.side, 9)}
            new = np.array([tuple(q) not in key for q in np.round(allp / self.side, 9)], bool)
            allp = allp[new]
        if len(allp) == 0:
            return
        allp = allp[np.argsort(np.linalg.norm(allp - self.tip, axis=1), kind="stable")]
        self.known = np.concatenate([self.known, allp])
        self.points.append(allp)
        self.times.append(np.full(len(allp), scene.system.t))
        reach = float(np.linalg.norm(self.known - self.tip, axis=1).max())
        self.history.append((scene.system.t, reach))

    def close(self) -> None:
        pass


def run_kalthoff(
    comm: MPI.Comm,
    setup: KalthoffSetup | None = None,
    progress: Callable[[float, int], None] | None = None,
) -> KalthoffResult:
    """Run the Kalthoff-Winkler experiment (collective).

    Args:
        comm: communicator.
        setup: the experiment and its model (default :class:`KalthoffSetup`).
        progress: called as ``progress(t, cut_cells)`` on every rank after each step
            that grew the crack (e.g. to print).

    Returns:
        The :class:`KalthoffResult`, equal on every rank. The run stops at
        ``setup.t_end`` or when a crack node comes within ``h`` of the plate's edge.
    """
    setup = KalthoffSetup() if setup is None else setup
    t0 = time.perf_counter()
    if comm.rank == 0:
        x, cells = kalthoff_mesh(setup)
    else:
        x, cells = None, None
    x, cells = comm.bcast((x, cells), root=0)
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    body.apply_cut(_notch_source(setup))
    lp = body.local.parent
    e0, p0 = body.state.embedded_positions()
    notch_edges = np.zeros(len(lp.edges), dtype=bool)
    notch_edges[e0] = True
    notch_nodes = _global_points(comm, p0, setup.side)
    tip = notch_nodes[np.argmax(notch_nodes[:, 0])]
    fracture = SceneFracture(
        Fracture(
            lp,
            (setup.tensile_threshold, 1e6 * setup.tensile_threshold),
            compressive_threshold=None,
            passes=setup.passes,
            beta0=1.0,
            beta1=setup.propagation_bias,
            bias_adjacency="crack",
            min_quality=setup.min_quality,
            initiation_budget=0,
        )
    )
    y0, eps = setup.notch_offset, 1e-9 * setup.side
    grips = [
        Grip(lambda X: (X[:, 0] < eps) & (X[:, 1] < y0), velocity=(setup.impact_speed, 0.0)),
        Grip(lambda X: X[:, 1] < eps, components=(1,)),  # symmetry plane y = 0
    ]
    tracker = _CrackTracker(body, notch_edges, tip, setup.side)
    scene = Scene(
        body,
        LinearElastic(E=setup.young, nu=setup.poisson, density=setup.density),
        PaperNewmark(cfl=setup.cfl),
        grips=grips,
        fracture=fracture,
        outputs=[tracker],
        progress=False,
    )
    sysm = scene.system
    reached = False
    grown = 0
    while sysm.t < setup.t_end * (1 - 1e-12) and not reached:
        scene.step()
        if len(tracker.history) > grown:
            grown = len(tracker.history)
            last = tracker.points[-1]
            lo = last.min(axis=0)
            hi = last.max(axis=0)
            reached = bool(hi.max() > setup.side - setup.h or lo[0] < setup.h)
            if progress is not None:
                progress(sysm.t, tracker.cut_cells)
    seconds = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    path = tracker.known
    ptime = np.concatenate(tracker.times) if tracker.times else np.zeros(0)
    hist = np.array(tracker.history, dtype=float).reshape(-1, 2)
    angle = crack_angle(path, tip, (1.0, 0.0), setup.angle_radius)
    chord = crack_angle(path[-1:], tip) if len(path) else float("nan")
    c_r = rayleigh_speed(setup.young, setup.poisson, setup.density)
    # the peak speed over windows of 2 us (tens of steps)
    mean, peak = crack_speeds(hist[:, 0], hist[:, 1], 2.0e-6)
    return KalthoffResult(
        setup=setup,
        ranks=comm.size,
        num_cells=len(cells),
        steps=sysm.step_count,
        dt=sysm.t / max(sysm.step_count, 1),
        seconds=float(seconds),
        tip=tip,
        path=path,
        path_time=ptime,
        history=hist,
        angle=angle,
        chord_angle=chord,
        initiation_time=float(hist[0, 0]) if len(hist) else float("nan"),
        mean_speed=mean,
        peak_speed=peak,
        rayleigh=c_r,
        reached_edge=reached,
        cut_cells=int(body.summary()["cut_cells"]),
        x=x,
        cells=cells,
    )


def quick_setup(**changes) -> KalthoffSetup:
    """A coarse, short variant (tests, ``--quick``): ``h`` = 8 mm, tip 4 mm, 40 us."""
    base = KalthoffSetup(h=0.008, h_tip=0.004, coarse_radius=0.02, t_end=40.0e-6)
    return replace(base, **changes)


# ------------------------------------------------------------------- the picture
def plot_crack(result: KalthoffResult, path: str | Path, title: str | None = None) -> Path:
    """A PNG of the mesh, the notch, the crack path and the experiment's 70 degrees.

    Args:
        result: a :class:`KalthoffResult`.
        path: the PNG file (written by the caller's rank: call on one rank).
        title: the figure title (default: the measured angle and speeds).

    Returns:
        ``Path(path)``.
    """
    Figure = optional("matplotlib.figure", needed_for="plot_crack", install=_MPL).Figure
    FigureCanvasAgg = optional("matplotlib.backends.backend_agg").FigureCanvasAgg
    s = result.setup
    mm = 1e3
    fig = Figure(figsize=(6.0, 6.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.triplot(result.x[:, 0] * mm, result.x[:, 1] * mm, result.cells, color="0.8", lw=0.3)
    tip = result.tip * mm
    ax.plot([0.0, tip[0]], [tip[1], tip[1]], "k-", lw=2.5, label="notch (pre-cut)")
    if len(result.path):
        p = np.concatenate([result.tip[None], result.path]) * mm
        ax.plot(p[:, 0], p[:, 1], "r.-", lw=1.5, ms=3, label="crack (embedded nodes)")
    for ang, style, lab in ((EXPERIMENT_ANGLE, "b--", "70 deg (experiment)"),):
        d = np.array([np.cos(np.radians(ang)), np.sin(np.radians(ang))])
        r = (s.side * mm - tip[1]) / d[1]
        ax.plot([tip[0], tip[0] + r * d[0]], [tip[1], tip[1] + r * d[1]], style, lw=1, label=lab)
    ax.annotate(
        "",
        xy=(0.0, 0.5 * s.notch_offset * mm),
        xytext=(-12.0, 0.5 * s.notch_offset * mm),
        arrowprops=dict(arrowstyle="->", lw=2),
    )
    ax.text(-13.0, 0.5 * s.notch_offset * mm + 3, f"{s.impact_speed} m/s", fontsize=8)
    ax.set_xlim(-15.0, s.side * mm + 2)
    ax.set_ylim(-2.0, s.side * mm + 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm] (symmetry at y = 0)")
    if title is None:
        title = (
            f"Kalthoff-Winkler, h = {s.h * mm:g} mm (tip {s.tip_size * mm:g} mm): "
            f"angle {result.angle:.1f} deg\nmean speed {result.mean_speed:.0f} m/s, "
            f"Rayleigh {result.rayleigh:.0f} m/s"
        )
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out)
    return out
