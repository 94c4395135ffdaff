"""Accuracy of the dynamics on cut bodies: embedded cuts against conforming meshes.

Two cases, each run with an embedded cut (virtual node algorithm on a background
mesh that ignores the cut) and with a conforming mesh of the same cut, and compared
with a reference:

- :class:`CantileverCase`: the first modal frequencies of a cantilever with a partial
  through-crack (an edge crack across part of its depth), from the generalised
  eigenproblem ``K x = omega^2 M x`` on the body's assembled stiffness and lumped mass
  (:func:`modal_frequencies`; SLEPc shift-and-invert, MUMPS LU). References: the
  conforming ladder Richardson extrapolated (:func:`.convergence.richardson`) and an
  Euler-Bernoulli beam with the crack as a rotational spring
  (:func:`cracked_beam_frequencies`).
- :class:`PulseCase`: a compressive stress pulse in a bar with a full cut across it
  (the cut face is free): arrival time and amplitude of the reflected (tensile) pulse
  at a sensor, against the 1D solution (:func:`run_pulse`), for the paper's Newmark,
  implicit Newmark and backward Euler and both mass rules.

The geometry: the cantilever lies along ``y`` in ``[0, D] x [0, L]``, clamped at
``y = 0``, the crack runs from the side ``x = 0`` at height ``y_c`` to ``x = a``
(the SENT geometry of :mod:`.plates`, so its meshes and its two crack
representations are reused); the bar lies along ``x`` in ``[0, L] x [0, b]``, loaded
on ``x = 0``, cut along ``x = x_c``. Meshes are made on rank 0 and distributed by the
body, so results do not depend on the number of ranks. Wall times are the whole
computation (mesh, cut, assembly, solve) after a warm-up run, maximum over ranks.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._lazy import optional
from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.bridge.boundary import traction_load
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core.meshgen import structured_simplices
from vnode_dolfinx.dynamics import (
    BackwardEuler,
    ImplicitNewmark,
    Mechanics,
    PaperNewmark,
    element_critical_step,
    fixed_grip,
    lanczos_critical_step,
)
from vnode_dolfinx.dynamics.mass import MASS_RULES
from vnode_dolfinx.physics import LinearElastic

from .plate_cases import SifCase, check_case, edge_crack
from .plate_conforming import split_crack_nodes
from .plate_embedded import NO_CUT, crack_cuts
from .plate_meshes import plate_mesh

__all__ = [
    "INTEGRATORS",
    "METHODS",
    "CantileverCase",
    "ModalResult",
    "PulseCase",
    "PulseMechanics",
    "PulseResult",
    "cantilever_body",
    "check_cantilever",
    "check_pulse",
    "cracked_beam_frequencies",
    "crack_compliance",
    "modal_frequencies",
    "pulse_body",
    "run_modal",
    "run_pulse",
    "sensor_cells",
    "senb_bending_factor",
]

METHODS = ("embedded", "conforming")
#: integrator name -> (class, order it claims)
INTEGRATORS = {
    "paper-newmark": (PaperNewmark, 2),
    "newmark": (ImplicitNewmark, 2),
    "backward-euler": (BackwardEuler, 1),
}

Array = npt.NDArray[np.float64]


def _check_choice(name: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")


def _check_positive(**values) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be positive and finite, got {v!r}")


# ======================================================================= cantilever
@dataclass(frozen=True)
class CantileverCase:
    """A cantilever with a partial through-crack (plane stress, unit thickness).

    Attributes:
        length: beam length ``L`` [m] (along ``y``; clamped at ``y = 0``).
        depth: beam depth ``D`` [m] (along ``x``).
        crack_at: height ``y_c`` of the crack [m] (distance from the clamp).
        crack_depth: crack length ``a`` [m] from the side ``x = 0``, ``0 < a < D``.
        E, nu, density: Young's modulus [Pa], Poisson's ratio, density [kg/m^3].
        n: cells across the depth (mesh size ``h = D / n``).
        method: ``"embedded"`` or ``"conforming"``.
        mesh: ``"structured"`` or ``"unstructured"`` (gmsh).
        mass_rule: ``"paper"`` or ``"fraction"`` (embedded; the same on a conforming
            mesh, which has no cut cells).
        modes: how many frequencies.
        seed: gmsh random seed.
    """

    length: float = 2.0
    depth: float = 0.2
    crack_at: float = 0.5
    crack_depth: float = 0.08
    E: float = 1.0
    nu: float = 0.3
    density: float = 1.0
    n: int = 5
    method: str = "embedded"
    mesh: str = "structured"
    mass_rule: str = "fraction"
    modes: int = 3
    seed: int = 0

    @property
    def h(self) -> float:
        return self.depth / self.n

    def sif_case(self) -> SifCase:
        """The same geometry as a :class:`~vnode_dolfinx.study.plates.SifCase` (plate
        ``D x L``, edge crack at mouth height ``y_c``): its meshes and cuts."""
        plate = edge_crack(self.depth, self.length, self.crack_depth, 0.0, self.crack_at)
        return SifCase(
            plate=plate,
            E=self.E,
            nu=self.nu,
            plane_stress=True,
            h=self.h,
            mesh=self.mesh,
            method=self.method,
            seed=self.seed,
        )


def check_cantilever(case: CantileverCase) -> None:
    """ValueError naming the bad attribute of ``case`` (call on every rank)."""
    _check_positive(length=case.length, depth=case.depth, E=case.E, density=case.density, n=case.n)
    if not (0 < case.crack_depth < case.depth):
        raise ValueError(
            f"crack depth must lie in (0, depth = {case.depth:g}), got {case.crack_depth!r}"
        )
    if not (0 < case.crack_at < case.length):
        raise ValueError(
            f"crack position must lie in (0, length = {case.length:g}), got {case.crack_at!r}"
        )
    if not (-1 < case.nu < 0.5):
        raise ValueError(f"nu must lie in (-1, 0.5), got {case.nu!r}")
    if int(case.modes) != case.modes or not 1 <= case.modes <= 20:
        raise ValueError(f"modes must be an integer in [1, 20], got {case.modes!r}")
    _check_choice("method", case.method, METHODS)
    _check_choice("mass rule", case.mass_rule, MASS_RULES)
    check_case(case.sif_case())


def cantilever_body(case: CantileverCase, comm: MPI.Comm = MPI.COMM_WORLD) -> CutBody:
    """The cracked cantilever as a cut body (collective): a conforming mesh with the
    crack nodes split, or the background mesh cut by the crack (tips on mesh edges)."""
    x = cells = cuts = None
    sc = case.sif_case()
    with collective_errors(comm, (ValueError,)):
        if comm.rank == 0:
            x, cells = plate_mesh(sc)
            if case.method == "conforming":
                x, cells, _ = split_crack_nodes(x, cells, sc.plate)
            else:
                sel, pts, nrm, _ = crack_cuts(x, cells, sc.plate, "mesh")
                if len(sel) == 0:
                    raise ValueError(NO_CUT)
                cuts = (sel, pts, nrm)
    if case.method == "embedded":
        cuts = comm.bcast(cuts, root=0)
    return CutBody.from_arrays(comm, x, cells, cuts=cuts)


def _diagonal_matrix(K: PETSc.Mat, diag: Array) -> PETSc.Mat:
    """A diagonal PETSc matrix with the layout of ``K`` and owned diagonal ``diag``."""
    M = PETSc.Mat().createAIJ(K.getSizes(), nnz=(1, 0), comm=K.getComm())
    M.setUp()
    d = M.createVecs()[0]
    d.array[:] = diag
    M.setDiagonal(d)
    M.assemble()
    d.destroy()
    return M


def modal_frequencies(sys: Mechanics, k: int = 3, tol: float = 1e-12) -> Array:
    """The ``k`` lowest frequencies ``omega / 2 pi`` [Hz] of ``K x = omega^2 M x``
    (collective).

    ``K`` is the tangent at rest (grip rows and columns eliminated, unit diagonal),
    ``M`` the lumped mass of the system's mass rule. SLEPc Krylov-Schur with
    shift-and-invert at 0 (MUMPS LU); the held dofs' spurious eigenvalues ``1 / m_i``
    lie far above the lowest modes.

    Returns:
        ``(k,)`` increasing, equal on all ranks.

    Raises:
        RuntimeError: on every rank when fewer than ``k`` eigenpairs converge.
    """
    SLEPc = optional("slepc4py.SLEPc", needed_for="modal frequencies", install="slepc4py")
    sys.internal_force(sys.arr(sys.u), tangent=True)
    K = sys.K
    mass = np.repeat(sys.mass[: sys.n_owned], sys.gdim)
    M = _diagonal_matrix(K, mass)
    eps = SLEPc.EPS().create(sys.comm)
    eps.setOperators(K, M)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setDimensions(k, max(2 * k + 1, 16))
    eps.setTolerances(tol, 500)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    eps.setTarget(0.0)
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    st.setShift(0.0)
    ksp = st.getKSP()
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    pc.setFactorSolverType("mumps")
    eps.solve()
    nconv = eps.getConverged()
    lam = np.sort([eps.getEigenvalue(i).real for i in range(nconv)])
    eps.destroy()
    M.destroy()
    if len(lam) < k:
        raise RuntimeError(f"modal_frequencies: {len(lam)} of {k} eigenpairs converged")
    return np.sqrt(np.maximum(lam[:k], 0.0)) / (2 * np.pi)


@dataclass
class ModalResult:
    """What :func:`run_modal` returns (equal on all ranks)."""

    case: CantileverCase
    frequencies: list
    num_dofs: int
    cut_cells: int
    virtual_nodes: int
    wall_time: float
    timings: dict

    def as_dict(self) -> dict:
        return {
            "case": asdict(self.case),
            "frequencies": self.frequencies,
            "num_dofs": self.num_dofs,
            "cut_cells": self.cut_cells,
            "virtual_nodes": self.virtual_nodes,
            "wall_time": self.wall_time,
            "timings": self.timings,
        }


def run_modal(case: CantileverCase, comm: MPI.Comm = MPI.COMM_WORLD) -> ModalResult:
    """First ``case.modes`` frequencies of the cracked cantilever (collective).

    Raises:
        ValueError: on every rank for a bad case, before anything is built.
    """
    with collective_errors(comm, (ValueError,)):
        check_cantilever(case)
    comm.barrier()
    t0 = time.perf_counter()
    body = cantilever_body(case, comm)
    t1 = time.perf_counter()
    material = LinearElastic(E=case.E, nu=case.nu, density=case.density, plane_stress=True)
    clamp = fixed_grip(lambda X: X[:, 1] < 1e-9 * case.length)
    sys = Mechanics(body, material, mass_rule=case.mass_rule, grips=[clamp], pc="lu")
    t2 = time.perf_counter()
    f = modal_frequencies(sys, case.modes)
    t3 = time.perf_counter()
    summ = body.summary()
    timings = {"mesh_and_cut": t1 - t0, "assembly": t2 - t1, "eigensolve": t3 - t2}
    timings = {k: comm.allreduce(v, op=MPI.MAX) for k, v in timings.items()}
    return ModalResult(
        case=case,
        frequencies=[float(v) for v in f],
        num_dofs=int(sys.num_dofs),
        cut_cells=int(summ["cut_cells"]),
        virtual_nodes=int(summ["virtual_nodes"]),
        wall_time=comm.allreduce(t3 - t0, op=MPI.MAX),
        timings=timings,
    )


# ---------------------------------------------------------------- cracked-beam formula
def senb_bending_factor(s: npt.ArrayLike) -> Array:
    """Geometry factor ``F(a/D)`` of K_I of an edge crack in a strip under pure bending,
    ``K_I = sigma_b sqrt(pi a) F(a/D)``, ``sigma_b = 6 M / D^2`` (Tada, Paris, Irwin,
    The Stress Analysis of Cracks Handbook, 3rd ed. 2000, p. 2.13; 0.5 % for any a/D)."""
    s = np.asarray(s, dtype=np.float64)
    q = 0.5 * np.pi * s
    return np.sqrt(np.tan(q) / q) * (0.923 + 0.199 * (1.0 - np.sin(q)) ** 4) / np.cos(q)


def crack_compliance(depth: float, a: float, E: float, nu: float = 0.0, plane_stress=True) -> float:
    """Rotational compliance ``c`` [rad / (N m)] (per unit thickness) of an edge crack
    of depth ``a`` in a beam of depth ``D``: the energy release rate ``G = K_I^2 / E'``
    integrated over the crack depth, ``dc/da = 2 G / M^2``, gives
    ``c = 72 pi / (E' D^2) int_0^{a/D} s F(s)^2 ds`` (Dimarogonas, Eng. Fract. Mech. 55
    (1996) 831; Ostachowicz and Krawczuk, J. Sound Vib. 150 (1991) 191), with
    ``E' = E`` in plane stress, ``E / (1 - nu^2)`` in plane strain."""
    Ep = E if plane_stress else E / (1.0 - nu * nu)
    s = np.linspace(0.0, a / depth, 2001)[1:]
    g = s * senb_bending_factor(s) ** 2
    gs, ss = np.r_[0.0, g], np.r_[0.0, s]  # trapezoid rule from s = 0 (g(0) = 0)
    integral = float(np.sum(0.5 * (gs[1:] + gs[:-1]) * np.diff(ss)))
    return float(72.0 * np.pi / (Ep * depth**2) * integral)


def _beam_matrix(beta: float, L: float, xc: float, k: float) -> Array:
    """The 6 x 6 characteristic matrix of the cracked cantilever at wave number
    ``beta``: ``w_1 = A (cos - cosh) + B (sin - sinh)`` on ``[0, x_c]`` (clamped),
    ``w_2 = C cos + S sin + Ch cosh + Sh sinh`` of ``beta (x - x_c)`` on ``[x_c, L]``;
    rows: continuity of ``w, w'', w'''``, the jump ``w_2' - w_1' = k w_1''``
    (``k = c EI beta``, lengths scaled by ``beta``), and ``w_2'' = w_2''' = 0`` at
    ``L``."""
    z = beta * xc
    c, s, ch, sh = np.cos(z), np.sin(z), np.cosh(z), np.sinh(z)
    # derivatives (in units of beta^j) of w_1 basis at x_c
    a0 = [c - ch, -s - sh, -c - ch, s - sh]
    b0 = [s - sh, c - ch, -s - sh, -c - ch]
    # w_2 basis and derivatives at x_c (local coordinate 0)
    e = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [-1, 0, 1, 0], [0, -1, 0, 1]], dtype=float)
    z2 = beta * (L - xc)
    c2, s2, ch2, sh2 = np.cos(z2), np.sin(z2), np.cosh(z2), np.sinh(z2)
    d2 = [-c2, -s2, ch2, sh2]  # second derivatives at L
    d3 = [s2, -c2, sh2, ch2]  # third derivatives at L
    A = np.zeros((6, 6))
    for row, j in enumerate((0, 2, 3)):  # w, w'', w''' continuous
        A[row, :2] = [-a0[j], -b0[j]]
        A[row, 2:] = e[j]
    A[3, :2] = [-(a0[1] + k * a0[2]), -(b0[1] + k * b0[2])]  # slope jump
    A[3, 2:] = e[1]
    A[4, 2:] = d2
    A[5, 2:] = d3
    return A


def cracked_beam_frequencies(case: CantileverCase, modes: int | None = None) -> dict:
    """Euler-Bernoulli frequencies [Hz] of the cantilever with the crack as a rotational
    spring of compliance :func:`crack_compliance` (plane stress, unit thickness), and
    of the uncracked beam.

    The beam neglects shear and rotary inertia: for ``L/D = 10`` it is above the 2D
    elastic solution by roughly 0.5 % in mode 1 and several per cent in mode 3, so it
    is context, not the reference.

    Returns:
        ``{"cracked": [...], "uncracked": [...], "compliance": c}``.
    """
    k_modes = case.modes if modes is None else int(modes)
    L, D = case.length, case.depth
    EI = case.E * D**3 / 12.0
    rhoA = case.density * D
    c = crack_compliance(D, case.crack_depth, case.E, case.nu, plane_stress=True)

    def roots(spring: float) -> list:
        betas = np.linspace(0.05, (k_modes + 2) * np.pi / L, 50 * (k_modes + 2))
        vals = np.array(
            [np.linalg.det(_beam_matrix(b, L, case.crack_at, spring * b)) for b in betas]
        )
        out = []
        for i in np.flatnonzero(np.sign(vals[1:]) != np.sign(vals[:-1])):
            lo, hi = betas[i], betas[i + 1]
            flo = vals[i]
            for _ in range(60):  # bisection
                mid = 0.5 * (lo + hi)
                fm = np.linalg.det(_beam_matrix(mid, L, case.crack_at, spring * mid))
                if np.sign(fm) == np.sign(flo):
                    lo, flo = mid, fm
                else:
                    hi = mid
            out.append(0.5 * (lo + hi))
            if len(out) == k_modes:
                break
        return [float(b * b * np.sqrt(EI / rhoA) / (2 * np.pi)) for b in out]

    return {"cracked": roots(c * EI), "uncracked": roots(0.0), "compliance": c}


# ============================================================================ pulse
@dataclass(frozen=True)
class PulseCase:
    """A stress pulse in a bar reflected at a full cut (plane stress, ``nu = 0``, so
    the motion is 1D with wave speed ``c = sqrt(E / rho)``).

    A compressive traction ``p(t) = sigma0 sin^2(pi t / T)`` for ``t < T`` on ``x = 0``
    sends a pulse along the bar; the cut at ``x = x_c`` is a free face, so the pulse
    comes back as tension of the same amplitude: at the sensor ``x_s`` the stress is
    ``-p(t - x_s / c) + p(t - (2 x_c - x_s) / c)``, the reflected peak ``+sigma0`` at
    ``t_r = T / 2 + (2 x_c - x_s) / c``.

    Attributes:
        length: bar length [m]; height: bar height [m].
        cut_at: ``x_c`` [m]; sensor_at: ``x_s`` [m].
        duration: pulse duration ``T`` [s]; sigma0: pulse amplitude [Pa].
        E, density: [Pa], [kg/m^3].
        n: cells along the length (``h = length / n``; ``max(2, round(height / h))``
            rows).
        method: ``"embedded"`` (a uniform grid cut along ``x = x_c``) or
            ``"conforming"`` (two grids meeting at ``x = x_c``, nodes not shared).
        mass_rule: ``"paper"`` or ``"fraction"``.
        integrator: ``"paper-newmark"``, ``"newmark"`` or ``"backward-euler"``.
        cfl: the step is ``cfl`` times the element critical step of the body.
    """

    length: float = 1.0
    height: float = 0.04
    cut_at: float = 0.7037
    sensor_at: float = 0.3
    duration: float = 0.2
    sigma0: float = 1e-3
    E: float = 1.0
    density: float = 1.0
    n: int = 50
    method: str = "embedded"
    mass_rule: str = "fraction"
    integrator: str = "paper-newmark"
    cfl: float = 0.5

    @property
    def h(self) -> float:
        return self.length / self.n

    @property
    def wave_speed(self) -> float:
        return float(np.sqrt(self.E / self.density))

    @property
    def arrival(self) -> float:
        """Analytic time of the reflected peak at ``x_s`` [s]."""
        return self.arrival_at(self.sensor_at)

    def arrival_at(self, x: float) -> float:
        """Analytic time of the reflected peak at ``x`` [s]."""
        return 0.5 * self.duration + (2 * self.cut_at - x) / self.wave_speed

    @property
    def end_time(self) -> float:
        """The run ends when the reflected pulse has passed the sensor."""
        return self.arrival + 0.75 * self.duration


def check_pulse(case: PulseCase) -> None:
    """ValueError naming the bad attribute of ``case`` (call on every rank)."""
    _check_positive(
        length=case.length,
        height=case.height,
        duration=case.duration,
        sigma0=case.sigma0,
        E=case.E,
        density=case.density,
        n=case.n,
        cfl=case.cfl,
    )
    _check_choice("method", case.method, METHODS)
    _check_choice("mass rule", case.mass_rule, MASS_RULES)
    _check_choice("integrator", case.integrator, tuple(INTEGRATORS))
    c = case.wave_speed
    if not (0 < case.sensor_at < case.cut_at < case.length):
        raise ValueError(
            f"need 0 < sensor ({case.sensor_at!r}) < cut ({case.cut_at!r}) < length "
            f"({case.length!r})"
        )
    if c * case.duration > 2 * (case.cut_at - case.sensor_at):
        raise ValueError(
            f"the pulse (length c T = {c * case.duration:g}) overlaps its reflection at the "
            f"sensor: need c T <= 2 (cut - sensor) = {2 * (case.cut_at - case.sensor_at):g}"
        )
    if c * case.duration > case.sensor_at:
        raise ValueError(
            f"the sensor at {case.sensor_at:g} lies within the pulse length "
            f"c T = {c * case.duration:g} of the loaded end"
        )
    if case.method == "embedded":
        r = case.cut_at / case.h
        frac = r - np.floor(r)
        if min(frac, 1 - frac) < 1e-6:
            raise ValueError(
                f"the embedded cut at x = {case.cut_at:g} passes through a grid line of the "
                f"n = {case.n} mesh: move --cut-at off the multiples of h = {case.h:g}"
            )


def _rows(case: PulseCase) -> int:
    return max(2, int(round(case.height / case.h)))


def pulse_body(case: PulseCase, comm: MPI.Comm = MPI.COMM_WORLD) -> CutBody:
    """The cut bar as a body (collective): a uniform grid cut along ``x = x_c`` with
    the virtual node algorithm, or two grids meeting at ``x_c`` (no shared nodes)."""
    x = cells = cuts = None
    ys = np.linspace(0.0, case.height, _rows(case) + 1)
    if comm.rank == 0:
        if case.method == "conforming":
            n0 = max(1, int(round(case.cut_at / case.h)))
            n1 = max(1, int(round((case.length - case.cut_at) / case.h)))
            x0, c0 = structured_simplices([np.linspace(0, case.cut_at, n0 + 1), ys])
            x1, c1 = structured_simplices([np.linspace(case.cut_at, case.length, n1 + 1), ys])
            x = np.concatenate([x0, x1])
            cells = np.concatenate([c0, c1 + len(x0)])
        else:
            x, cells = structured_simplices([np.linspace(0, case.length, case.n + 1), ys])
            phi = x[cells, 0] - case.cut_at
            sel = np.flatnonzero((phi.min(axis=1) < 0) & (phi.max(axis=1) > 0))
            m = len(sel)
            cuts = (sel, np.tile([case.cut_at, 0.0], (m, 1)), np.tile([1.0, 0.0], (m, 1)))
    if case.method == "embedded":
        cuts = comm.bcast(cuts, root=0)
    return CutBody.from_arrays(comm, x, cells, cuts=cuts)


@dataclass
class PulseResult:
    """What :func:`run_pulse` returns (equal on all ranks).

    Attributes:
        dt: the step [s]; dt_critical: the element estimate of the critical explicit
            step of the body [s]; dt_lanczos: the Lanczos estimate [s].
        sensor_position: the area-weighted mean ``x`` of the sensor cells [m] (the
            point whose stress their mean is, to second order; within ``h / 2`` of
            ``x_s``).
        arrival: measured time of the reflected peak [s]; arrival_reference: the
            analytic time at the sensor position [s]; arrival_error:
            ``(arrival - arrival_reference) / dt`` [steps].
        amplitude: measured reflected peak over ``sigma0``; amplitude_error: minus 1.
        incident: the incident peak over ``sigma0`` (compressive, sign removed).
    """

    case: PulseCase
    dt: float
    dt_critical: float
    dt_lanczos: float
    steps: int
    num_dofs: int
    sensor_position: float
    arrival: float
    arrival_reference: float
    arrival_error: float
    amplitude: float
    amplitude_error: float
    incident: float
    wall_time: float
    timings: dict

    def as_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "case"}
        return {"case": asdict(self.case), **d}


class PulseMechanics(Mechanics):
    """:class:`~vnode_dolfinx.dynamics.Mechanics` with a separable surface load
    ``f(t) = p(t) F_1``: ``F_1`` the nodal forces of a unit traction ``(1, 0)`` on the
    material boundary where ``where`` holds (assembled once per mesh by
    :func:`~vnode_dolfinx.bridge.boundary.traction_load`), ``p(t)`` a scalar function
    [Pa]. The same forces as a time-dependent ``Traction``, without reassembling
    them at every evaluation.

    Args:
        body, material: as for ``Mechanics``.
        pulse: ``p(t)`` [Pa].
        where: dolfinx locator of the loaded parent facets.
        **kwargs: the other arguments of ``Mechanics`` (no loads).
    """

    def __init__(self, body, material, *, pulse, where, **kwargs):
        self.pulse = pulse
        self.where = where
        self._unit = None
        super().__init__(body, material, **kwargs)

    def _finish_setup(self) -> None:
        unit = np.zeros(self.gdim)
        unit[0] = 1.0
        self._unit = self.arr(traction_load(self.body, self.V, unit, self.where)).copy()

    def external_force(self, t: float) -> Array:
        return float(self.pulse(t)) * self._unit


def _peak(t: Array, s: Array) -> tuple[float, float]:
    """Time and value of the maximum of the samples ``s (m,)`` at ``t (m,)``: the
    parabola through the largest sample and its neighbours."""
    i = int(np.argmax(s))
    if i == 0 or i == len(s) - 1:
        return float(t[i]), float(s[i])
    y0, y1, y2 = s[i - 1], s[i], s[i + 1]
    den = y0 - 2 * y1 + y2
    off = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    return float(t[i] + off * (t[i + 1] - t[i])), float(y1 - 0.25 * (y0 - y2) * off)


def sensor_cells(pts: Array, case: PulseCase) -> tuple[npt.NDArray[np.int64], Array, float]:
    """The sensor of a pulse run: the cells whose centroid lies in the grid column
    ``[k h, (k + 1) h)`` that holds ``x_s``.

    Args:
        pts: ``(num_cells, 3, 2)`` rest corners of the (local, owned) cells.
        case: the pulse case.

    Returns:
        ``sel (k,)`` rows of ``pts``, their areas ``(k,)`` and the first moment
        ``sum area * centroid_x`` (rank-local; sum over ranks for the position).
    """
    cen = pts.mean(axis=1)
    col = np.floor(case.sensor_at / case.h)
    sel = np.flatnonzero(np.floor(cen[:, 0] / case.h) == col)
    p = pts[sel]
    area = 0.5 * np.abs(
        (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
        - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1])
    )
    return sel, area, float(area @ cen[sel, 0])


def run_pulse(case: PulseCase, comm: MPI.Comm = MPI.COMM_WORLD) -> PulseResult:
    """Run the pulse to :attr:`PulseCase.end_time` and measure its reflection
    (collective).

    The sensor reads ``sigma_xx`` averaged (by area) over the cells of the grid column
    that holds ``x_s`` (:func:`sensor_cells`), after every step; the analytic arrival
    is taken at the sensor's position (the cells' mean ``x``).

    Raises:
        ValueError: on every rank for a bad case, before anything is built.
    """
    with collective_errors(comm, (ValueError,)):
        check_pulse(case)
    comm.barrier()
    t0 = time.perf_counter()
    body = pulse_body(case, comm)
    material = LinearElastic(E=case.E, nu=0.0, density=case.density, plane_stress=True)
    T, s0 = case.duration, case.sigma0

    sys = PulseMechanics(
        body,
        material,
        pulse=lambda t: s0 * np.sin(np.pi * t / T) ** 2 if t < T else 0.0,
        where=lambda p: np.isclose(p[0], 0.0),
        mass_rule=case.mass_rule,
        pc="lu",
    )
    dt_crit = element_critical_step(sys)
    dt_lanczos = lanczos_critical_step(sys)
    steps = int(np.ceil(case.end_time / (case.cfl * dt_crit)))
    dt = case.end_time / steps
    cls, _ = INTEGRATORS[case.integrator]
    integ = cls(cfl=case.cfl) if cls is PaperNewmark else cls(rtol=1e-10)
    kin = sys.kin
    sensor, area, moment = sensor_cells(kin.X[kin.dofs[: kin.num_owned_cells]], case)
    total_area, moment = comm.allreduce(np.array([area.sum(), moment]), op=MPI.SUM)
    sensor_x = float(moment / total_area)
    t1 = time.perf_counter()
    ts = np.empty(steps)
    sig = np.empty(steps)
    for i in range(steps):
        integ.step(sys, dt)
        F = kin.F(sys.arr(sys.u))[sensor]
        sxx = material.cauchy_stress(F)[:, 0, 0] if len(sensor) else np.zeros(0)
        ts[i] = sys.t
        sig[i] = float(sxx @ area)
    sig = comm.allreduce(sig, op=MPI.SUM) / total_area
    t2 = time.perf_counter()
    c = case.wave_speed
    after = ts > case.sensor_at / c + T  # the incident pulse has passed the sensor
    t_r, a_r = _peak(ts[after], sig[after])
    _, a_i = _peak(ts[~after], -sig[~after])
    wall = comm.allreduce(t2 - t0, op=MPI.MAX)
    timings = {"setup": t1 - t0, "time_stepping": t2 - t1}
    timings = {k: comm.allreduce(v, op=MPI.MAX) for k, v in timings.items()}
    return PulseResult(
        case=case,
        dt=float(dt),
        dt_critical=float(dt_crit),
        dt_lanczos=float(dt_lanczos),
        steps=steps,
        num_dofs=int(sys.num_dofs),
        sensor_position=sensor_x,
        arrival=t_r,
        arrival_reference=case.arrival_at(sensor_x),
        arrival_error=float((t_r - case.arrival_at(sensor_x)) / dt),
        amplitude=a_r / s0,
        amplitude_error=float(a_r / s0 - 1.0),
        incident=a_i / s0,
        wall_time=wall,
        timings=timings,
    )
