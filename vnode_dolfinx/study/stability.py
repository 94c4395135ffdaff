"""The numerical stability study of the dynamics (``vnode-study stability``).

Each case builds a small body, runs the integrators of :mod:`vnode_dolfinx.dynamics`
and checks one claim, giving a row ``(case, variant, figures, criterion, passed)``:

- ``slivers``: a plane cut at ``lambda`` = 1e-3, 1e-6, 1e-9 of the edges it crosses
  keeps the stable explicit step (Lanczos estimate of ``2 / omega_max``) at least 0.9
  of the uncut mesh's, and a run of the paper's scheme at 0.9 times the uncut critical
  step stays bounded on the cut mesh; backward Euler at 10 times the critical step
  needs at most 3 more Newton iterations (most in a step) and Krylov iterations (mean
  per linear solve, CG + GAMG) than on the uncut mesh; for both mass rules.
- ``stiff``: E from 1e3 to 1e12 Pa, nu 0.3 and 0.499, backward Euler (neo-Hookean) and
  trapezoidal Newmark (linear) at 100 times the explicit critical step: no blow-up,
  energy bounded by its initial value.
- ``inverted``: a body with a third of its elements inverted returns to its rest shape
  (every singular value of ``F`` within 1e-3 of 1) under backward Euler with damping.
- ``energy``: trapezoidal Newmark on linear elasticity conserves the energy to 1e-8
  relative over 1000 steps; backward Euler dissipates it monotonically.
- ``explicit-step``: the paper's scheme is stable at 0.9 times the estimated critical
  step and unstable at 1.1 times (uncut and cut meshes, both mass rules).
- ``fragmented``: a fully fragmented body (every element maximally severed: each
  replica holds one corner, so every vertex star is a free fragment) falls under
  gravity to the end of the run, exactly as free fall predicts.

Figures are printed with 4 significant digits; they and the verdicts do not depend on
the number of MPI ranks. Rank 0 writes ``stability.csv`` and ``stability.md``.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

import numpy as np

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.core import sources
from vnode_dolfinx.dynamics import (
    BackwardEuler,
    Gravity,
    ImplicitNewmark,
    Mechanics,
    PaperNewmark,
    fixed_grip,
    lanczos_critical_step,
)
from vnode_dolfinx.dynamics.integrators import element_critical_step, start_vector
from vnode_dolfinx.physics import (
    Corotated,
    FixedCorotated,
    LinearElastic,
    NeoHookean,
    RayleighDamping,
    signed_singular_values,
)

__all__ = ["CASES", "Row", "format_table", "run_study", "write_outputs"]


@dataclass
class Row:
    """One line of the study table."""

    case: str
    variant: str
    figures: dict
    criterion: str
    passed: bool
    seconds: float = 0.0

    def figures_text(self) -> str:
        return "; ".join(f"{k}={_fmt(v)}" for k, v in self.figures.items())


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


# ------------------------------------------------------------------ helpers
def _body(comm, n=(8, 4), upper=(2.0, 1.0)):

    x, cells = box_simplices(n, upper=upper)
    return CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )


def _perturb(sys, amplitude: float) -> None:
    """Rank-independent pseudo-random displacement of every free node."""

    u = sys.arr(sys.u)
    u[:] = amplitude * start_vector(sys)
    u[sys.held] = 0.0


def _explicit_run(sys, dt: float, steps: int, blowup: float = 1e6) -> tuple[float, int]:
    """Run the paper's scheme; returns ``(max E / E0, steps done)``; stops on blow-up."""

    integ = PaperNewmark()
    e0 = sys.energy().total
    worst = 1.0
    for k in range(steps):
        integ.step(sys, dt)
        e = sys.energy().total
        worst = max(worst, e / e0) if np.isfinite(e) else np.inf
        if not worst < blowup:
            return worst, k + 1
    return worst, steps


def _sliver_body(comm, lam: float, dim: int):
    if dim == 2:
        body = _body(comm, (8, 4), (2.0, 1.0))
        h = 0.25
        point, normal = (1.0 + lam * h, 0.0), (1.0, 0.0)
    else:
        body = _body(comm, (4, 2, 2), (2.0, 1.0, 1.0))
        h = 0.5
        point, normal = (1.0 + lam * h, 0.0, 0.0), (1.0, 0.0, 0.0)
    if lam > 0:
        body.cut_plane(point, normal)
    return body


def _implicit_sliver(body, rule, dt, steps, material):

    d = body.mesh.geometry.dim
    g = np.zeros(d)
    g[1] = -9.81
    grips = [fixed_grip(lambda X: X[:, 0] < 1e-9), fixed_grip(lambda X: X[:, 0] > 2 - 1e-9)]
    sys = Mechanics(body, material, mass_rule=rule, loads=[Gravity(g)], grips=grips, pc="gamg")
    integ = BackwardEuler(rtol=1e-8)
    newton, total_newton, total_krylov = 0, 0, 0
    for _ in range(steps):
        info = integ.step(sys, dt)
        newton = max(newton, info.newton_iterations)
        total_newton += info.newton_iterations
        total_krylov += info.krylov_iterations
    # Newton: most iterations of a step; Krylov: mean iterations per linear solve
    return newton, round(total_krylov / max(total_newton, 1), 1)


# ------------------------------------------------------------------ cases
def case_slivers(comm, quick: bool) -> list[Row]:

    rows = []
    lin = LinearElastic(E=1e6, nu=0.3, density=1000.0)
    neo = NeoHookean(E=1e6, nu=0.3, density=1000.0)
    dims = (2,) if quick else (2, 3)
    for dim in dims:
        ref = {}
        for rule in ("paper", "fraction"):
            body = _sliver_body(comm, 0.0, dim)
            s0 = Mechanics(body, lin, mass_rule=rule)
            dt0 = lanczos_critical_step(s0)
            dt_big = 10.0 * dt0
            ref[rule] = (
                dt0,
                element_critical_step(s0),
                _implicit_sliver(body, rule, dt_big, 3, neo),
            )
        for rule in ("paper", "fraction"):
            dt0, el0, (n0, k0) = ref[rule]
            for lam in (1e-3, 1e-6, 1e-9):
                t0 = time.perf_counter()
                body = _sliver_body(comm, lam, dim)
                s = Mechanics(body, lin, mass_rule=rule)
                dt = lanczos_critical_step(s)
                el = element_critical_step(s)
                _perturb(s, 1e-6)
                worst, _ = _explicit_run(s, 0.9 * dt0, 100 if quick else 300)
                n1, k1 = _implicit_sliver(body, rule, 10.0 * dt0, 3, neo)
                ok = dt >= 0.9 * dt0 and worst < 1.5 and n1 <= n0 + 3 and k1 <= k0 + 3
                rows.append(
                    Row(
                        "slivers",
                        f"{dim}D {rule} lambda={lam:g}",
                        {
                            "dt/dt_uncut": dt / dt0,
                            "element_dt/uncut": el / el0,
                            "maxE/E0@0.9dt_uncut": worst,
                            "newton": n1,
                            "newton_uncut": n0,
                            "krylov": k1,
                            "krylov_uncut": k0,
                        },
                        "dt >= 0.9 uncut; explicit bounded; iterations <= uncut + 3",
                        bool(ok),
                        time.perf_counter() - t0,
                    )
                )
    return rows


def _bending_velocity(sys, v0: float) -> None:
    X = sys.kin.X
    v = sys.arr(sys.v)
    L = X[:, 0].max() if len(X) else 1.0
    L = sys.comm.allreduce(float(L), op=MPI.MAX)
    v[:, 1] = v0 * (X[:, 0] / L) ** 2
    v[sys.held] = 0.0


def case_stiff(comm, quick: bool) -> list[Row]:

    rows = []
    moduli = (1e3, 1e12) if quick else (1e3, 1e6, 1e9, 1e12)
    steps = 5 if quick else 10
    for E in moduli:
        for nu in (0.3, 0.499):
            for name, Mat, Integ in (
                ("backward-euler, neo-Hookean", NeoHookean, BackwardEuler),
                ("newmark, linear", LinearElastic, ImplicitNewmark),
            ):
                t0 = time.perf_counter()
                body = _body(comm, (8, 4), (2.0, 1.0))
                mat = Mat(E=E, nu=nu, density=1000.0)
                sys = Mechanics(body, mat, grips=[fixed_grip(lambda X: X[:, 0] < 1e-9)], pc="lu")
                dt = 100.0 * element_critical_step(sys)
                cs = float(np.sqrt(mat.mu / mat.density))
                _bending_velocity(sys, 0.02 * cs)
                e0 = sys.energy().total
                integ = Integ()
                worst, ok, newton = 1.0, True, 0
                try:
                    for _ in range(steps):
                        info = integ.step(sys, dt)
                        newton = max(newton, info.newton_iterations)
                        e = sys.energy().total
                        worst = max(worst, e / e0)
                except (RuntimeError, ValueError):
                    ok = False
                ok = ok and np.isfinite(worst) and worst <= 1.0 + 1e-6
                rows.append(
                    Row(
                        "stiff",
                        f"E={E:g} nu={nu:g} {name}",
                        {"maxE/E0": worst, "dt/dt_crit": 100.0, "max_newton": newton},
                        "no blow-up; E <= E0 (1 + 1e-6)",
                        bool(ok),
                        time.perf_counter() - t0,
                    )
                )
    return rows


def case_inverted(comm, quick: bool) -> list[Row]:

    rows = []
    models = (
        ("neo-Hookean", NeoHookean),
        ("fixed corotated", FixedCorotated),
        ("corotated", Corotated),
    )
    for name, Mat in models:
        t0 = time.perf_counter()
        body = _body(comm, (6, 6), (1.0, 1.0))
        mat = Mat(E=1e5, nu=0.3, density=1000.0)
        sys = Mechanics(body, mat, pc="lu")
        X = sys.kin.X
        # fold y -> -0.8 y for x < 0.4: the cells of the left third are inverted, and
        # half of the next column too (30 of 72 cells). Not an exact mirror: F = diag(1,
        # -1) is where the SVD's rotations are undetermined and P jumps (docs/materials.md)
        phi = np.where(X[:, 0] < 0.4, -0.8, 1.0)
        u = sys.arr(sys.u)
        u[:, 1] = (phi - 1.0) * X[:, 1]
        F = sys.deformation_gradient()
        n_own = sys.kin.num_owned_cells
        inv0 = comm.allreduce(int((np.linalg.det(F[:n_own]) < 0).sum()), op=MPI.SUM)
        ncell = comm.allreduce(n_own, op=MPI.SUM)
        dt = 20.0 * element_critical_step(sys)
        # mass-proportional damping, critical for the slowest modes of this body
        sys.damping = RayleighDamping(alpha=1.0 / dt)
        # the definiteness-projected tangent is not the exact Jacobian of an inverted
        # cell, so Newton converges linearly there: a looser tolerance, more iterations
        integ = BackwardEuler(rtol=1e-8, max_iterations=40)
        steps, err = 0, np.inf
        while steps < 200:
            steps += 1
            integ.step(sys, dt)
            s = signed_singular_values(sys.deformation_gradient()[:n_own])
            err = comm.allreduce(float(np.abs(s - 1.0).max()) if n_own else 0.0, op=MPI.MAX)
            if err < 1e-3:
                break
        F = sys.deformation_gradient()
        inv1 = comm.allreduce(int((np.linalg.det(F[:n_own]) <= 0).sum()), op=MPI.SUM)
        ok = err < 1e-3 and inv1 == 0 and 3 * inv0 >= ncell
        rows.append(
            Row(
                "inverted",
                name,
                {
                    "inverted_before": inv0,
                    "cells": ncell,
                    "inverted_after": inv1,
                    "max|s-1|": err,
                    "steps": steps,
                },
                ">= 1/3 inverted before; max |s - 1| < 1e-3 and none inverted after",
                bool(ok),
                time.perf_counter() - t0,
            )
        )
    return rows


def _energy_system(comm):

    body = _body(comm, (6, 3), (2.0, 1.0))
    sys = Mechanics(
        body,
        LinearElastic(E=1e6, nu=0.3, density=1000.0),
        grips=[fixed_grip(lambda X: X[:, 0] < 1e-9)],
        pc="lu",
    )
    _bending_velocity(sys, 0.5)
    return sys


def case_energy(comm, quick: bool) -> list[Row]:

    rows = []
    t0 = time.perf_counter()
    steps = 200 if quick else 1000
    sys = _energy_system(comm)
    dt = 5.0 * element_critical_step(sys)
    integ = ImplicitNewmark(rtol=1e-12, atol=0.0)
    e0 = sys.energy().total
    drift = 0.0
    for _ in range(steps):
        integ.step(sys, dt)
        drift = max(drift, abs(sys.energy().total - e0) / e0)
    rows.append(
        Row(
            "energy",
            f"trapezoidal newmark, {steps} steps",
            {"max|E-E0|/E0": drift, "dt/dt_crit": 5.0},
            "relative drift <= 1e-8",
            bool(drift <= 1e-8),
            time.perf_counter() - t0,
        )
    )
    t0 = time.perf_counter()
    sys = _energy_system(comm)
    integ = BackwardEuler(rtol=1e-11, atol=0.0)
    energies = [sys.energy().total]
    for _ in range(steps // 5):
        integ.step(sys, dt)
        energies.append(sys.energy().total)
    e = np.array(energies)
    rise = float(np.max(np.diff(e)) / e[0])
    rows.append(
        Row(
            "energy",
            f"backward euler, {steps // 5} steps",
            {"max rise/E0": rise, "E_end/E0": e[-1] / e[0]},
            "E non-increasing (rise <= 1e-12 E0)",
            bool(rise <= 1e-12 and e[-1] < e[0]),
            time.perf_counter() - t0,
        )
    )
    return rows


def case_explicit_step(comm, quick: bool) -> list[Row]:

    rows = []
    mat = LinearElastic(E=1e6, nu=0.3, density=1000.0)
    variants = [
        ("uncut", "paper", 0.0),
        ("sliver 1e-6", "paper", 1e-6),
        ("sliver 1e-6", "fraction", 1e-6),
    ]
    if quick:
        variants = variants[:2]
    for label, rule, lam in variants:
        t0 = time.perf_counter()
        body = _sliver_body(comm, lam, 2)
        s = Mechanics(body, mat, mass_rule=rule)
        dt = lanczos_critical_step(s)
        el = element_critical_step(s)
        result = {}
        for f in (0.9, 1.1):
            s = Mechanics(body, mat, mass_rule=rule)
            _perturb(s, 1e-6)
            result[f] = _explicit_run(s, f * dt, 400)
        stable = result[0.9][0] < 1.5
        unstable = result[1.1][0] >= 1e6
        rows.append(
            Row(
                "explicit-step",
                f"{label}, {rule}",
                {
                    "dt_est": dt,
                    "element_bound/dt_est": el / dt,
                    "maxE/E0@0.9": result[0.9][0],
                    "blow-up step@1.1": result[1.1][1] if unstable else -1,
                },
                "bounded at 0.9 dt_est, blows up at 1.1 dt_est",
                bool(stable and unstable),
                time.perf_counter() - t0,
            )
        )
    return rows


def _fragment_all(body) -> None:
    """Maximally sever every parent element (lambda 0.5 on every edge)."""

    parent = body.local.parent
    k = parent.k
    bits = 0b011 if k == 3 else 0b0111  # two corners (triangle), three corners (tet)
    n = parent.num_cells
    lam = np.full((n, len(parent.tables.local_edges)), 0.5)
    body.state = sources.cut_elements(
        body.state, np.arange(n), np.full(n, bits, dtype=np.int64), lam
    )
    body.rebuild()


def case_fragmented(comm, quick: bool) -> list[Row]:

    rows = []
    g = 9.81
    for name, rule, Integ in (
        ("paper newmark", "paper", PaperNewmark),
        ("paper newmark", "fraction", PaperNewmark),
        ("backward euler", "paper", BackwardEuler),
    ):
        t0 = time.perf_counter()
        body = _body(comm, (6, 3), (2.0, 1.0))
        _fragment_all(body)
        summary = body.summary()
        nvert = 7 * 4
        sys = Mechanics(
            body,
            NeoHookean(E=1e6, nu=0.3, density=1000.0),
            mass_rule=rule,
            loads=[Gravity((0.0, -g))],
            pc="jacobi",
        )
        integ = Integ() if Integ is BackwardEuler else Integ(cfl=0.5)
        dt = PaperNewmark().suggested_dt(sys)
        steps = 20 if quick else 50
        ok = True
        try:
            for _ in range(steps):
                integ.step(sys, dt)
        except (RuntimeError, ValueError):
            ok = False
        uy = sys.arr(sys.u)[: sys.n_owned, 1]
        n = steps
        expect = (
            -0.5 * g * (n * dt) ** 2 if Integ is PaperNewmark else -0.5 * g * dt * dt * n * (n + 1)
        )
        err = comm.allreduce(
            float(np.abs(uy - expect).max()) if len(uy) else 0.0, op=MPI.MAX
        ) / abs(expect)
        ok = ok and summary["fragments"] == nvert and err < 1e-8
        rows.append(
            Row(
                "fragmented",
                f"{name}, {rule}",
                {
                    "fragments": summary["fragments"],
                    "replicas": summary["replicas"],
                    "steps": steps,
                    "free-fall error": err,
                },
                "runs to the end; every vertex star free; u = free fall",
                bool(ok),
                time.perf_counter() - t0,
            )
        )
    return rows


CASES: dict[str, Callable] = {
    "slivers": case_slivers,
    "stiff": case_stiff,
    "inverted": case_inverted,
    "energy": case_energy,
    "explicit-step": case_explicit_step,
    "fragmented": case_fragmented,
}


def run_study(
    comm: MPI.Comm | None = None,
    cases: Sequence[str] | None = None,
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> list[Row]:
    """Run the study (collective).

    Args:
        comm: communicator (default ``COMM_WORLD``).
        cases: names from :data:`CASES` (default all).
        quick: smaller variants (what the default test tier runs).
        progress: called with each case name before it runs (rank 0 printing).

    Returns:
        The rows, identical on all ranks (timings aside).
    """
    comm = MPI.COMM_WORLD if comm is None else comm
    names = list(CASES) if cases is None else list(cases)
    unknown = [c for c in names if c not in CASES]
    if unknown:
        raise ValueError(f"unknown stability cases {unknown}; choose from {list(CASES)}")
    rows: list[Row] = []
    for name in names:
        if progress is not None:
            progress(name)
        rows.extend(CASES[name](comm, quick))
    return rows


def format_table(rows: Sequence[Row], markdown: bool = True) -> str:
    """The rows as a markdown table (or plain aligned text)."""
    head = ["case", "variant", "figures", "criterion", "result"]
    body = [
        [r.case, r.variant, r.figures_text(), r.criterion, "PASS" if r.passed else "FAIL"]
        for r in rows
    ]
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    widths = [max(len(x) for x in col) for col in zip(head, *body)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head)] + [fmt.format(*b) for b in body])


def write_outputs(rows: Sequence[Row], out: Path, comm: MPI.Comm | None = None) -> None:
    """Write ``stability.csv`` and ``stability.md`` into ``out`` on rank 0."""
    comm = MPI.COMM_WORLD if comm is None else comm
    if comm.rank != 0:
        return
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "stability.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "variant", "figures", "criterion", "passed"])
        for r in rows:
            w.writerow([r.case, r.variant, r.figures_text(), r.criterion, int(r.passed)])
    npass = sum(r.passed for r in rows)
    text = [
        "# Stability study",
        "",
        f"{npass} of {len(rows)} cases pass on {comm.size} rank(s).",
        "",
        format_table(rows, markdown=True),
        "",
    ]
    (out / "stability.md").write_text("\n".join(text))
