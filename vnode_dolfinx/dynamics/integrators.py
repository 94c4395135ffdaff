"""Time integrators on a cut body: the paper's Newmark variant, implicit Newmark,
backward Euler, quasi-static equilibrium; critical time-step estimates.

The paper's scheme (Molino et al. 2004 section 5, after Bridson et al. 2003), with
``a(t, x, v) = M^{-1} (f_ext(t) - f_int(x) - C v)``:

1. ``v_{n+1/2} = v_n + dt/2 a(t_n, x_n, v_{n+1/2})`` (elastic forces explicit, damping
   implicit),
2. ``x~_{n+1} = x_n + dt v_{n+1/2}``,
3. collisions: a hook takes ``x~_{n+1}`` and ``v_n`` and returns the final ``x_{n+1}``
   and modified velocities ``v~_n``,
4. ``v_{n+1} = v~_n + dt/2 (a(t_n, x_n, v~_n) + a(t_{n+1}, x_{n+1}, v_{n+1}))``.

After each position or velocity update the embedded nodes are re-interpolated from
their parents (``x_surf = W x``, when the scene tracks the surface). Without damping
this is velocity Verlet, stable for ``dt < 2 / omega_max``. The lumped mass makes the
damping solve diagonal when ``beta = 0`` (CG + Jacobi otherwise).

Implicit integrators solve for ``u_{n+1}`` with Newton (tangent with the definiteness
fix, PETSc KSP, backtracking on the residual norm):

- :class:`ImplicitNewmark` (``beta = 1/4, gamma = 1/2``: the trapezoidal rule,
  energy conserving for linear problems),
- :class:`BackwardEuler` (dissipative, L-stable),
- :class:`QuasiStatic` (``f_int(u) = f_ext``; rigid modes of free fragments as the
  PETSc null space).

Plasticity: ``Fp`` is held fixed within a step and updated by the return mapping once
the new positions are known.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass, field

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt

import dolfinx.fem

from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.bridge.nullspace import dof_fragments, fragment_rigid_modes, free_fragments

from .system import Mechanics, check_dt

__all__ = [
    "BackwardEuler",
    "ImplicitNewmark",
    "Integrator",
    "PaperNewmark",
    "QuasiStatic",
    "StepInfo",
    "element_critical_step",
    "element_eigenvalue",
    "lanczos_critical_step",
    "start_vector",
]

CollisionHook = Callable[
    [Mechanics, npt.NDArray[np.float64], npt.NDArray[np.float64]],
    "tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]] | None",
]


def _extra_damping(sys) -> bool:
    """True when the system has a damping matrix beyond Rayleigh's (shell bending
    damping: ``sys.extra_damping_force(v)`` and ``sys.system_matrix(..., cC=...)``)."""
    return bool(getattr(sys, "has_extra_damping", False))


def _matrix(sys, cK: float, cM: float, cC: float):
    """``cK K + cM M (+ cC C_extra)``; a volume system may write it into a matrix it
    keeps (:meth:`Mechanics.system_matrix` with ``reuse``); release it with
    :func:`_release`."""
    if _extra_damping(sys):
        return sys.system_matrix(cK, cM, cC=cC)
    if isinstance(sys, Mechanics) and type(sys).system_matrix is Mechanics.system_matrix:
        return sys.system_matrix(cK, cM, reuse=True)
    return sys.system_matrix(cK, cM)


def _release(sys, A) -> None:
    """Destroy ``A`` unless the system keeps it."""
    owns = getattr(sys, "owns_matrix", None)
    if owns is None or not owns(A):
        A.destroy()


@dataclass
class StepInfo:
    """What one step did (global values, equal on all ranks).

    Attributes:
        dt: the step taken [s].
        newton_iterations: Newton iterations (0 for explicit steps).
        krylov_iterations: Krylov iterations summed over the step.
        residual: final residual norm (implicit) [N].
        yielded: cells that flowed plastically.
    """

    dt: float
    newton_iterations: int = 0
    krylov_iterations: int = 0
    residual: float = 0.0
    yielded: int = 0
    extra: dict = field(default_factory=dict)


class Integrator(abc.ABC):
    """A time integrator: :meth:`step` advances a :class:`Mechanics` by ``dt``."""

    name = "integrator"

    def prepare(self, sys: Mechanics) -> None:  # noqa: B027 - optional hook
        """Called after construction and after every topology change."""

    @abc.abstractmethod
    def _step(self, sys: Mechanics, dt: float) -> StepInfo: ...

    def step(self, sys: Mechanics, dt: float) -> StepInfo:
        """Advance by ``dt`` (collective). ValueError on every rank, before anything
        changes, for a non-positive ``dt`` or a NaN/inf in the state."""
        with collective_errors(sys.comm, (ValueError,)):
            dt = check_dt(dt)
        sys.check_state()
        info = self._step(sys, dt)
        sys.t += dt
        sys.step_count += 1
        return info

    def suggested_dt(self, sys: Mechanics) -> float:
        """A step this integrator is comfortable with (inf: no stability limit)."""
        return np.inf

    def checkpoint_state(self, sys: Mechanics) -> dict:
        """The history a restart needs (collective): ``{name: array}``, significant on
        rank 0 and independent of the number of ranks. None here."""
        return {}

    def restore_state(self, sys: Mechanics, state: dict) -> None:  # noqa: B027
        """Put back :meth:`checkpoint_state` (the same dict on every rank; collective),
        after :meth:`prepare` on the restored system."""


# ------------------------------------------------------------------- explicit
class PaperNewmark(Integrator):
    """The paper's Newmark variant: elastic forces explicit, damping implicit.

    Args:
        cfl: fraction of the critical step used by :meth:`suggested_dt`.
        collision_hook: ``hook(sys, x_new, v_n) -> (x_new, v_tilde) | None`` called
            between the position and the velocity update, with
            ``(num_local_blocks, gdim)`` positions and velocities.
        estimate: ``"element"`` (bound from the parent elements, cheap, safe) or
            ``"lanczos"`` (largest eigenvalue of the assembled ``M^-1 K``).
        adapt_every: re-estimate the critical step every this many steps (the
            tangent changes with large deformation); 0: only after topology changes.
    """

    name = "paper-newmark"

    def __init__(
        self,
        cfl: float = 0.5,
        collision_hook: CollisionHook | None = None,
        estimate: str = "element",
        adapt_every: int = 20,
    ):
        if not (0 < cfl <= 1):
            raise ValueError(f"cfl must lie in (0, 1], got {cfl!r}")
        if estimate not in ("element", "lanczos"):
            raise ValueError(f"estimate must be 'element' or 'lanczos', got {estimate!r}")
        self.cfl = cfl
        self.collision_hook = collision_hook
        self.estimate = estimate
        self.adapt_every = int(adapt_every)
        self._f_int = None
        self._f_key = None
        self._dt_crit = None
        self._since = 0

    def prepare(self, sys: Mechanics) -> None:
        self._f_int = None
        self._dt_crit = None

    def checkpoint_state(self, sys: Mechanics) -> dict:
        """The critical-step estimate in use and the steps since it was made (the
        force cache is recomputed, to the same bits, at the first step)."""
        crit = np.nan if self._dt_crit is None else float(self._dt_crit)
        return {"dt_crit": np.array(crit), "since": np.array(int(self._since))}

    def restore_state(self, sys: Mechanics, state: dict) -> None:
        crit = float(state["dt_crit"])
        self._dt_crit = None if np.isnan(crit) else crit
        self._since = int(state["since"])

    def critical_step(self, sys: Mechanics) -> float:
        if self.estimate == "lanczos":
            return lanczos_critical_step(sys)
        return element_critical_step(sys)

    def suggested_dt(self, sys: Mechanics) -> float:
        if self._dt_crit is None or (self.adapt_every and self._since >= self.adapt_every):
            self._dt_crit = self.critical_step(sys)
            self._since = 0
        return self.cfl * self._dt_crit

    def _damped_velocity(self, sys: Mechanics, rhs, h: float, krylov: list) -> np.ndarray:
        """Solve ``(M + h C) v = rhs`` with ``C = alpha M + beta K``."""
        a, b = sys.damping.alpha, sys.damping.beta
        m = sys.mass[:, None]
        if b == 0.0 and not _extra_damping(sys):
            return rhs / (m * (1.0 + h * a))
        A = _matrix(sys, h * b, 1.0 + h * a, h)
        v, its = sys.solve(A, rhs)
        _release(sys, A)
        krylov.append(its)
        return v

    def _step(self, sys: Mechanics, dt: float) -> StepInfo:
        t = sys.t
        u = sys.arr(sys.u)
        v = sys.arr(sys.v)
        m = sys.mass[:, None]
        beta = sys.damping.beta
        extra = _extra_damping(sys)
        krylov: list[int] = []
        # the force at x_n is the last step's f(x_{n+1}) unless u, Fp or the mesh changed
        fresh = (
            self._f_int is not None
            and self._f_key is not None
            and beta == 0
            and not extra
            and self._f_key[0] is sys.forms
            and np.array_equal(self._f_key[1], u)
            and self._f_key[2] is (sys.plastic.Fp if sys.plastic is not None else None)
        )
        if not fresh:
            self._f_int = sys.internal_force(u, tangent=beta > 0 or extra)
        f0 = sys.external_force(t) - self._f_int
        # 1. half step, damping implicit
        v_half = self._damped_velocity(sys, m * v + 0.5 * dt * f0, 0.5 * dt, krylov)
        # 2. positions
        u_new = u + dt * v_half
        sys.apply_grips(u_new, None, t + dt)
        if sys.embedded is not None:
            sys.embedded.update(u_new, v)
        # 3. collisions
        v_tilde = v
        if self.collision_hook is not None:
            out = self.collision_hook(sys, sys.kin.X + u_new, v.copy())
            if out is not None:  # ghosts as their owners, to the bit (the rest
                x_c, v_tilde = out  # positions X of a ghost may differ in the last bit)
                u_new = sys.owners_values(np.asarray(x_c) - sys.kin.X)
                v_tilde = sys.owners_values(np.asarray(v_tilde))
            if sys.embedded is not None:
                sys.embedded.update(u_new, v_tilde)
        yielded = sys.plastic_update(u_new)
        # 4. velocity: trapezoidal in the forces, damping implicit at the end
        damp0 = sys.damping.alpha * m * v_tilde
        if beta > 0:
            damp0 = damp0 + beta * sys.K_mult(v_tilde)
        if extra:
            damp0 = damp0 + sys.extra_damping_force(v_tilde)
        f_int_new = sys.internal_force(u_new, tangent=False)
        f1 = sys.external_force(t + dt) - f_int_new
        rhs = m * v_tilde + 0.5 * dt * (f0 - damp0) + 0.5 * dt * f1
        v_new = self._damped_velocity(sys, rhs, 0.5 * dt, krylov)
        sys.apply_grips(None, v_new, t + dt)
        u[:] = u_new
        v[:] = v_new
        self._f_int = f_int_new
        self._f_key = (sys.forms, u.copy(), sys.plastic.Fp if sys.plastic is not None else None)
        if sys.embedded is not None:
            sys.embedded.update(u, v)
        self._since += 1
        return StepInfo(dt=dt, krylov_iterations=int(sum(krylov)), yielded=yielded)


# ------------------------------------------------------------------- implicit
class _NewtonFailure(Exception):
    """Newton did not converge (global: every rank raises it together)."""


class _Newton(Integrator):
    """Shared Newton machinery of the implicit integrators.

    Args:
        rtol: residual tolerance relative to the force scale of the step.
        stol: also converged when a Newton correction is below ``stol`` times the
            displacement of the step (scale free; robust where the forces pass
            through zero and the residual sits at its round-off floor).
        atol: absolute residual tolerance [N].
        max_iterations: Newton iteration limit.
        line_search: halvings of a Newton step allowed by the line search.
        max_halvings: when Newton fails, the step is split in two, recursively, at
            most this many times (then RuntimeError on every rank).
    """

    def __init__(
        self,
        rtol: float = 1e-9,
        atol: float = 1e-12,
        max_iterations: int = 30,
        line_search: int = 10,
        max_halvings: int = 6,
        stol: float = 1e-10,
    ):
        if not (0 < rtol < 1):
            raise ValueError(f"rtol must lie in (0, 1), got {rtol!r}")
        if not atol >= 0:
            raise ValueError(f"atol must be >= 0, got {atol!r}")
        self.rtol, self.atol = float(rtol), float(atol)
        self.max_iterations = int(max_iterations)
        self.line_search = int(line_search)
        self.max_halvings = int(max_halvings)
        self.stol = float(stol)

    # subclasses: kinematics of u_{n+1} and the coefficients of the Jacobian
    def _coefficients(self, dt: float) -> tuple[float, float]:
        """``(da/du, dv/du)``."""
        raise NotImplementedError

    def _av(self, sys, u_new, dt):
        raise NotImplementedError

    def _predict(self, sys, dt):
        raise NotImplementedError

    def _finish(self, sys, u_new, dt) -> None:
        raise NotImplementedError

    def _solve(self, sys: Mechanics, A, rhs):
        return sys.solve(A, rhs)

    def _merit(self, sys: Mechanics, u_new, t1, dt) -> float:
        """The incremental potential whose gradient is the residual (no stiffness
        damping): ``a.M a / (2 ca) + alpha v.M v / (2 cv) + E(u) - f_ext . u``."""
        ca, cv = self._coefficients(dt)
        a, v = self._av(sys, u_new, dt)
        n, m = sys.n_owned, sys.mass[: sys.n_owned, None]
        val = 0.0
        if ca > 0:
            val += np.sum(m * a[:n] ** 2) / (2 * ca)
        if cv > 0 and sys.damping.alpha > 0:
            val += sys.damping.alpha * np.sum(m * v[:n] ** 2) / (2 * cv)
        val -= np.sum(sys.external_force(t1)[:n] * u_new[:n])
        Fp = sys.plastic.Fp if sys.plastic is not None else None
        if sys.forms.kind != "numpy":  # UFL and shell forms evaluate at the given u
            sys.forms.update(u_new, Fp)
        val += sys.forms.strain_energy(sys.kin.F(u_new), Fp)
        return sys.gsum(val)

    def _line_search(self, sys, u, du, R, rn, t1, dt):
        """Backtracking: Armijo on the incremental potential (when there is one and
        ``du`` descends), else a decrease of the residual norm."""
        slope = sys.gsum(np.sum(R[: sys.n_owned] * du[: sys.n_owned]))
        use_merit = sys.damping.beta == 0 and not _extra_damping(sys) and slope < 0
        pi0 = self._merit(sys, u, t1, dt) if use_merit else 0.0
        s = 1.0
        for k in range(self.line_search + 1):
            trial = u + s * du
            pi = self._merit(sys, trial, t1, dt) if use_merit else np.inf
            R_t, scale_t = self._residual(sys, trial, t1, dt, tangent=True)
            rn_t = sys.norm(R_t)
            # a merit decrease below its round-off says nothing: then the residual decides
            merit_ok = use_merit and pi <= pi0 + 1e-4 * s * slope and pi0 - pi > 1e-11 * abs(pi0)
            ok = np.isfinite(rn_t) and (merit_ok or rn_t < (1 - 1e-4 * s) * rn)
            if ok or k == self.line_search:
                return trial, R_t, rn_t, scale_t
            s *= 0.5

    def _residual(self, sys: Mechanics, u_new, t1, dt, tangent: bool):
        a, v = self._av(sys, u_new, dt)
        m = sys.mass[:, None]
        extra = _extra_damping(sys)
        f_int = sys.internal_force(u_new, tangent=tangent or sys.damping.beta > 0 or extra)
        f_ext = sys.external_force(t1)
        damp = sys.damping.alpha * m * v
        if sys.damping.beta > 0:
            damp = damp + sys.damping.beta * sys.K_mult(v)
        if extra:
            damp = damp + sys.extra_damping_force(v)
        inertia = m * a
        R = inertia + damp + f_int - f_ext
        R[sys.held_dofs] = 0.0
        scale = max(sys.norm(f_int), sys.norm(f_ext), sys.norm(inertia), sys.norm(damp))
        return R, scale

    def _step(self, sys: Mechanics, dt: float) -> StepInfo:
        return self._substep(sys, dt, 0)

    def _substep(self, sys: Mechanics, dt: float, depth: int) -> StepInfo:
        """One step; if Newton fails, two half steps (at most ``max_halvings`` deep)."""
        try:
            return self._newton(sys, dt)
        except _NewtonFailure as failure:
            if depth >= self.max_halvings:  # Newton's test is global: every rank fails
                raise RuntimeError(str(failure)) from None
        t0 = sys.t
        first = self._substep(sys, 0.5 * dt, depth + 1)
        sys.t = t0 + 0.5 * dt
        try:
            second = self._substep(sys, 0.5 * dt, depth + 1)
        finally:
            sys.t = t0
        return StepInfo(
            dt=dt,
            newton_iterations=first.newton_iterations + second.newton_iterations,
            krylov_iterations=first.krylov_iterations + second.krylov_iterations,
            residual=second.residual,
            yielded=first.yielded + second.yielded,
            extra={"substeps": first.extra.get("substeps", 1) + second.extra.get("substeps", 1)},
        )

    def _newton(self, sys: Mechanics, dt: float) -> StepInfo:
        t1 = sys.t + dt
        u_new = self._predict(sys, dt)
        sys.apply_grips(u_new, None, t1)
        u_start = sys.arr(sys.u).copy()
        ca, cv = self._coefficients(dt)
        al, be = sys.damping.alpha, sys.damping.beta
        krylov = 0
        R, scale = self._residual(sys, u_new, t1, dt, tangent=True)
        rn = sys.norm(R)
        it = 0
        while True:
            if rn <= max(self.atol, self.rtol * scale):
                break
            if it >= self.max_iterations:
                raise _NewtonFailure(
                    f"{self.name}: Newton did not converge in {it} iterations at t = {t1:g} "
                    f"(residual {rn:.3e}, force scale {scale:.3e}), even with the step "
                    f"halved {self.max_halvings} times"
                )
            A = _matrix(sys, 1.0 + cv * be, ca + cv * al, cv)
            du, its = self._solve(sys, A, -R)
            _release(sys, A)
            krylov += its
            du[sys.held_dofs] = 0.0
            trial, R_t, rn_t, scale_t = self._line_search(sys, u_new, du, R, rn, t1, dt)
            stalled = not rn_t < rn
            correction = sys.norm(trial - u_new)
            u_new, R, rn, scale = trial, R_t, rn_t, scale_t
            it += 1
            if stalled and rn <= 1e3 * max(self.atol, self.rtol * scale):
                break  # at the round-off floor of the linear solver
            if correction <= self.stol * sys.norm(u_new - u_start):
                break  # the correction is negligible against the step's displacement
        self._finish(sys, u_new, dt)
        yielded = sys.plastic_update(sys.arr(sys.u))
        return StepInfo(
            dt=dt, newton_iterations=it, krylov_iterations=krylov, residual=rn, yielded=yielded
        )


class ImplicitNewmark(_Newton):
    """Newmark's method, fully implicit (Newton on ``u_{n+1}``).

    ``u_{n+1} = u_n + dt v_n + dt^2 ((1/2 - beta) a_n + beta a_{n+1})``,
    ``v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1})``; the default
    ``beta = 1/4, gamma = 1/2`` is the trapezoidal rule (second order, energy
    conserving for linear elasticity). The acceleration ``a_n`` is kept between steps
    (initialised from the equation of motion, and again after a topology change).
    """

    name = "newmark"

    def __init__(self, beta: float = 0.25, gamma: float = 0.5, **newton):
        super().__init__(**newton)
        if not (0 < beta <= 0.5 and 0.5 <= gamma <= 1):
            raise ValueError(
                f"Newmark needs 0 < beta <= 1/2 and 1/2 <= gamma <= 1, got "
                f"beta={beta!r}, gamma={gamma!r}"
            )
        self.beta, self.gamma = float(beta), float(gamma)
        self._a = None

    def prepare(self, sys: Mechanics) -> None:
        self._a = None

    def checkpoint_state(self, sys: Mechanics) -> dict:
        """The acceleration ``a_n`` per sim node (if there is one yet)."""
        if self._a is None:
            return {}
        got = sys.gather_blocks(self._a)
        return {} if got is None else {"a_ids": got[0], "a": got[1]}

    def restore_state(self, sys: Mechanics, state: dict) -> None:
        if "a" not in state:
            self._a = None
            return
        with collective_errors(sys.comm, (ValueError,)):
            a = sys.scatter_rows(state["a_ids"], state["a"], sys.block_ids(), "sim node")
        self._a = np.ascontiguousarray(a, dtype=np.float64)

    def _acceleration(self, sys: Mechanics) -> np.ndarray:
        u, v = sys.arr(sys.u), sys.arr(sys.v)
        m = sys.mass[:, None]
        extra = _extra_damping(sys)
        f = sys.external_force(sys.t) - sys.internal_force(u, tangent=sys.damping.beta > 0 or extra)
        f = f - sys.damping.alpha * m * v
        if sys.damping.beta > 0:
            f = f - sys.damping.beta * sys.K_mult(v)
        if extra:
            f = f - sys.extra_damping_force(v)
        a = f / m
        a[sys.held_dofs] = 0.0
        return a

    def _coefficients(self, dt):
        return 1.0 / (self.beta * dt * dt), self.gamma / (self.beta * dt)

    def _predict(self, sys, dt):
        if self._a is None or len(self._a) != len(sys.arr(sys.u)):
            self._a = self._acceleration(sys)
        return sys.arr(sys.u) + dt * sys.arr(sys.v) + 0.5 * dt * dt * self._a

    def _av(self, sys, u_new, dt):
        u, v, a0 = sys.arr(sys.u), sys.arr(sys.v), self._a
        b, g = self.beta, self.gamma
        a = (u_new - u - dt * v) / (b * dt * dt) - (0.5 - b) / b * a0
        return a, v + dt * ((1 - g) * a0 + g * a)

    def _finish(self, sys, u_new, dt):
        a, v_new = self._av(sys, u_new, dt)
        sys.apply_grips(None, v_new, sys.t + dt)
        a[sys.held_dofs] = 0.0
        sys.arr(sys.u)[:] = u_new
        sys.arr(sys.v)[:] = v_new
        self._a = a


class BackwardEuler(_Newton):
    """Backward (implicit) Euler: ``v_{n+1} = (u_{n+1} - u_n)/dt``,
    ``M (v_{n+1} - v_n)/dt = f(t_{n+1}, u_{n+1}, v_{n+1})``. First order, unconditionally
    stable, dissipates energy monotonically on linear problems."""

    name = "backward-euler"

    def _coefficients(self, dt):
        return 1.0 / (dt * dt), 1.0 / dt

    def _predict(self, sys, dt):
        return sys.arr(sys.u) + dt * sys.arr(sys.v)

    def _av(self, sys, u_new, dt):
        u, v = sys.arr(sys.u), sys.arr(sys.v)
        v_new = (u_new - u) / dt
        return (v_new - v) / dt, v_new

    def _finish(self, sys, u_new, dt):
        _, v_new = self._av(sys, u_new, dt)
        sys.apply_grips(None, v_new, sys.t + dt)
        sys.arr(sys.u)[:] = u_new
        sys.arr(sys.v)[:] = v_new


class QuasiStatic(_Newton):
    """Quasi-static equilibrium ``f_int(u) = f_ext(t)`` at each load step (Newton).

    Fragments that no grip holds float free: their rigid modes (per fragment, from
    :mod:`vnode_dolfinx.bridge.nullspace`, as in the linear
    :class:`~vnode_dolfinx.bridge.quasistatic.QuasiStaticElasticity`) are handed to
    PETSc as the null space and removed from the right-hand side and the solution. The
    velocity is set to zero.
    """

    name = "quasi-static"

    def _coefficients(self, dt):
        return 0.0, 0.0

    def _predict(self, sys, dt):
        return sys.arr(sys.u).copy()

    def _av(self, sys, u_new, dt):
        z = np.zeros_like(u_new)
        return z, z

    def _finish(self, sys, u_new, dt):
        sys.arr(sys.u)[:] = u_new
        sys.arr(sys.v)[:] = 0.0

    def _step(self, sys: Mechanics, dt: float) -> StepInfo:
        labels, nfrag = sys.body.fragment_labels()
        dof_frag = dof_fragments(sys.V, labels)
        free = free_fragments(dof_frag, sys.held_dofs.any(axis=1), nfrag, sys.comm)
        modes = fragment_rigid_modes(sys.V, dof_frag, free, sys.comm)
        self._ns = PETSc.NullSpace().create(vectors=modes, comm=sys.comm) if modes else None
        try:
            return super()._step(sys, dt)
        finally:
            for vec in modes:
                vec.destroy()
            self._ns = None

    def _solve(self, sys, A, rhs):
        if self._ns is None:
            return sys.solve(A, rhs)
        A.setNullSpace(self._ns)
        du, its = sys.solve(A, rhs)
        return _remove(sys, self._ns, du), its

    def _residual(self, sys, u_new, t1, dt, tangent):
        R, scale = super()._residual(sys, u_new, t1, dt, tangent)
        if self._ns is not None:
            R = _remove(sys, self._ns, R)
        return R, scale


def _remove(sys: Mechanics, ns: PETSc.NullSpace, a: np.ndarray) -> np.ndarray:
    vec = sys.K.createVecs()[0]
    vec.array[:] = a[: sys.n_owned].ravel()
    ns.remove(vec)
    out = a.copy()
    out[: sys.n_owned] = vec.array.reshape(-1, sys.gdim)
    vec.destroy()
    f = dolfinx.fem.Function(sys.V)
    f.x.array[:] = out.ravel()
    f.x.scatter_forward()
    return sys.arr(f).copy()


# ------------------------------------------------------------------- step estimates
def element_critical_step(sys: Mechanics, F: npt.NDArray[np.float64] | None = None) -> float:
    """Upper bound of ``omega_max`` from the parent elements, as a critical step.

    For every simulation cell (whose rest geometry is its parent element's) the
    element eigenvalue ``lambda_e = max eig(K_e) / (rho |e| / k)`` of the lumped P1
    element, with the tangent at ``F`` (default: the current state); each cell's
    value is scaled by ``max_i nominal_i / m_i`` over its nodes (1 under the fraction
    rule; at most 1 under the paper rule except at crack tips, where a real node can
    sit in two replicas of one parent). The element eigenvalue theorem gives
    ``omega_max^2 <= max_e``, so ``2 / sqrt(max_e)`` is a safe critical step; slivers
    do not change it because every replica keeps its parent's geometry and ratio of
    stiffness to mass.

    A system with its own bound (``sys.element_critical_step(F)``, shells) uses it.

    Returns:
        The estimated critical step [s] (global, equal on all ranks).
    """
    custom = getattr(sys, "element_critical_step", None)
    if custom is not None:
        return float(custom(F))
    kin = sys.kin
    n, d = len(kin.dofs), kin.d
    k = d + 1
    if n == 0:
        lam_max = 0.0
    else:
        if F is None:
            F = kin.F(sys.arr(sys.u))
        Fe = F if sys.plastic is None else F @ np.linalg.inv(sys.plastic.Fp)
        C = sys.forms.small_strain_tangent(Fe).reshape(n, d, d, d, d)
        lam = element_eigenvalue(C, kin.grad_N) * k / sys.density
        s = sys.nominal / np.where(sys.mass > 0, sys.mass, np.inf)
        lam = lam * s[kin.dofs].max(axis=1)
        lam_max = float(lam.max())
    lam_max = sys.comm.allreduce(lam_max, op=MPI.MAX)
    return 2.0 / np.sqrt(lam_max) if lam_max > 0 else np.inf


def element_eigenvalue(
    C: npt.NDArray[np.float64], grad_N: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """``(n,)`` largest eigenvalue of each P1 element stiffness per unit volume,
    ``K_e = B^T C B`` (``(k d, k d)``), without forming it.

    ``B`` maps the nodal displacements to ``grad u`` (``B_{(ij),(a m)} = delta_im
    dN_a/dX_j``), so ``B B^T = I (x) G`` with ``G = sum_a grad N_a grad N_a^T``
    ``(d, d)``. With ``G = R R^T`` (Cholesky), the nonzero eigenvalues of
    ``B^T C B`` are those of ``(I (x) R)^T C (I (x) R)``, a ``(d d, d d)`` matrix:
    a 9x9 instead of a 12x12 eigenproblem per tetrahedron, and no ``B``.

    Args:
        C: ``(n, d, d, d, d)`` tangent ``dP_ij/dF_kl`` per cell.
        grad_N: ``(n, k, d)`` shape-function gradients per cell.
    """
    n, d = C.shape[0], C.shape[1]
    if n == 0:
        return np.zeros(0)
    G = np.einsum("caj,cal->cjl", grad_N, grad_N)
    R = np.linalg.cholesky(G)
    # M_(ij),(kl) = sum_pq R_pj C_ipkq R_ql, as two batched (d, d) products
    T = np.ascontiguousarray(C).reshape(n, d * d * d, d) @ R  # (c, ipk, l)
    T = np.swapaxes(T.reshape(n, d, d, d * d), 1, 2).reshape(n, d, d * d * d)  # (c, p, ikl)
    U = np.swapaxes(R, 1, 2) @ T  # (c, j, ikl)
    M = np.swapaxes(U.reshape(n, d, d, d * d), 1, 2).reshape(n, d * d, d * d)
    M = 0.5 * (M + np.swapaxes(M, 1, 2))
    return np.linalg.eigvalsh(M)[:, -1]


def start_vector(sys: Mechanics) -> np.ndarray:
    """A deterministic pseudo-random field, ``(num_local_blocks, gdim)`` in [-0.5, 0.5),
    keyed by each block's global parent vertex id and whether its node is real (so
    the same on every rank count, and equal on ghosts and owners)."""
    num = sys.body.numbering
    node = num.dof_to_sim(sys.V)
    gid = num.node_parent_gid[node].astype(np.float64)
    real = num.node_is_real[node].astype(np.float64)
    comp = np.arange(sys.gdim)[None, :]
    z = np.sin(12.9898 * gid[:, None] + 78.233 * comp + 3.1 * real[:, None]) * 43758.5453
    return z - np.floor(z) - 0.5


def lanczos_critical_step(sys: Mechanics, iterations: int = 80, tol: float = 1e-10) -> float:
    """Critical step ``2 / omega_max`` from the largest eigenvalue of ``M^-1 K``.

    Lanczos with full reorthogonalisation on ``M^{-1/2} K M^{-1/2}`` with the tangent
    at the current state (grip dofs removed). The Ritz value converges to
    ``omega_max^2`` from below, so this is the honest estimate of the step at which
    the explicit scheme loses stability (for the current linearisation).

    Returns:
        The critical step [s] (global, equal on all ranks).
    """
    sys.internal_force(sys.arr(sys.u), tangent=True)
    K = sys.K
    n_own, d = sys.n_owned, sys.gdim
    dinv = 1.0 / np.sqrt(np.where(sys.mass > 0, sys.mass, np.inf))[:n_own, None]
    dinv = np.broadcast_to(dinv, (n_own, d)).copy()
    dinv[sys.held_dofs[:n_own]] = 0.0
    dinv = dinv.ravel()
    xv, yv = K.createVecs()
    comm = sys.comm

    def op(q):
        xv.array[:] = dinv * q
        K.mult(xv, yv)
        return dinv * yv.array

    def dot(a, b):
        return comm.allreduce(float(a @ b), op=MPI.SUM)

    q = start_vector(sys)[:n_own].ravel() * (dinv > 0)
    nq = np.sqrt(dot(q, q))
    if nq == 0:
        return np.inf
    Q = [q / nq]
    alpha, beta = [], []
    prev = None
    for j in range(iterations):
        w = op(Q[-1])
        a = dot(w, Q[-1])
        alpha.append(a)
        w = w - a * Q[-1] - (beta[-1] * Q[-2] if beta else 0.0)
        for qq in Q:  # full reorthogonalisation
            w = w - dot(w, qq) * qq
        b = np.sqrt(max(dot(w, w), 0.0))
        T = np.diag(alpha) + np.diag(beta, 1) + np.diag(beta, -1)
        top = float(np.linalg.eigvalsh(T)[-1])
        if b <= 1e-14 * abs(top) or (
            prev is not None and abs(top - prev) <= tol * abs(top) and j > 10
        ):
            break
        prev = top
        beta.append(b)
        Q.append(w / b)
    xv.destroy()
    yv.destroy()
    return 2.0 / np.sqrt(top) if top > 0 else np.inf
