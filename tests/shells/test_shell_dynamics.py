"""Shells through the dynamics integrators and the Scene (serially, 2 and 3 ranks)."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import meshgen
from vnode_dolfinx.dynamics import (
    BackwardEuler,
    EnergyLog,
    Gravity,
    ImplicitNewmark,
    PaperNewmark,
    QuasiStatic,
    ScheduledCut,
    fixed_grip,
    lanczos_critical_step,
)
from vnode_dolfinx.physics import NeoHookean
from vnode_dolfinx.shells import ShellMechanics, ShellModel, shell_scene

MAT = NeoHookean(E=1e6, nu=0.3, density=500.0)
L, B = 1.0, 0.25


def strip(n=(8, 2), comm=None):
    x, c = meshgen.sheet_triangles(n, lengths=(L, B))
    return CutBody.from_arrays(MPI.COMM_WORLD if comm is None else comm, x, c)


def clamp(n=8):
    """Two columns of nodes held: a clamped edge (one column would be a hinge line)."""
    return fixed_grip(lambda X: X[:, 0] < L / n + 1e-9)


def tip_drop(sys):
    return -sys.comm.allreduce(float(sys.arr(sys.u)[:, 2].min(initial=0.0)), op=MPI.MIN)


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("integrator", [PaperNewmark, ImplicitNewmark, BackwardEuler])
def test_scene_runs_a_cut_cantilever_with_every_integrator(integrator, assert_all):
    log = EnergyLog()
    cut = ScheduledCut(0.01, lambda b: b.cut_plane((0.5 + 0.3 / 8, 0.0, 0.0), (1.0, 0.0, 0.0)))
    dt = None if integrator is PaperNewmark else 0.005
    scene = shell_scene(
        strip(),
        MAT,
        ShellModel(0.01),
        integrator(),
        dt=dt,
        loads=[Gravity((0.0, 0.0, -9.81))],
        grips=[clamp()],
        cuts=[cut],
        outputs=[log],
        track_surface=True,
    )
    report = scene.run(t_end=0.03)
    sys = scene.system
    _, nfrag = sys.body.fragment_labels()
    # the cut-off half falls freely: its lowest point follows g t^2 / 2 after the cut
    drop = tip_drop(sys)
    ok = report.topology_changes == 1 and nfrag == 2 and abs(report.t - 0.03) < 1e-12
    ok &= bool(np.isfinite(sys.embedded.x).all()) and len(log.rows) == report.steps
    ok &= drop > 0.5 * 9.81 * 0.02**2 * 0.9
    assert_all(ok, f"{report.steps} {report.topology_changes} {nfrag} {drop}")


@pytest.mark.mpi(2, 3)
def test_explicit_scheme_conserves_energy_and_backward_euler_dissipates(assert_all):
    def run(integrator, steps, shell, dt=None, pc="jacobi"):
        sys = ShellMechanics(strip(), MAT, shell, grips=[clamp()], pc=pc)
        X = sys.kin.X
        sys.arr(sys.v)[:] = np.column_stack([0 * X[:, 0], 0 * X[:, 0], 2.0 * X[:, 0] ** 2])
        sys.apply_grips(None, sys.arr(sys.v), 0.0)
        energies = [sys.energy().total]
        dt = integrator.suggested_dt(sys) if dt is None else dt
        for k in range(steps):
            integrator.step(sys, dt)
            if k % 5 == 4:
                energies.append(sys.energy().total)
        return np.array(energies)

    e_exp = run(PaperNewmark(cfl=0.5), 25, ShellModel(0.01))
    drift = np.abs(e_exp - e_exp[0]).max() / e_exp[0]
    e_be = run(BackwardEuler(), 5, ShellModel(0.01), dt=2e-3, pc="lu")
    mono = bool((np.diff(e_be) <= 1e-9 * e_be[0]).all())
    e_damped = run(PaperNewmark(cfl=0.5), 25, ShellModel(0.01, bending_damping=2e-3))
    lost = (e_exp[-1] - e_damped[-1]) / e_exp[0]  # what bending damping took
    ok = drift < 1e-4 and mono and e_be[-1] < e_be[0] and lost > 100 * drift
    assert_all(ok, f"drift {drift}, BE {e_be[[0, -1]]}, damped {e_damped[-1]} vs {e_exp[-1]}")


@pytest.mark.mpi(2, 3)
def test_element_step_is_a_safe_bound_and_the_explicit_scheme_is_stable(assert_all):
    sys = ShellMechanics(strip((8, 4)), MAT, ShellModel(0.01), grips=[clamp()])
    dt_el = sys.element_critical_step()
    dt_lz = lanczos_critical_step(sys)
    X = sys.kin.X
    sys.arr(sys.v)[:] = np.column_stack([0 * X[:, 0], 0.1 * X[:, 1], X[:, 0] ** 2])
    sys.apply_grips(None, sys.arr(sys.v), 0.0)
    e0 = sys.energy().total
    integ = PaperNewmark()
    for _ in range(100):
        integ.step(sys, 0.9 * dt_lz)
    e1 = sys.energy().total
    ok = 0.3 * dt_lz < dt_el <= dt_lz * (1 + 1e-6) and abs(e1 - e0) < 0.05 * e0
    assert_all(ok, f"element {dt_el}, lanczos {dt_lz}, energy {e0} -> {e1}")


@pytest.mark.mpi(2, 3)
def test_quasi_static_cantilever_is_close_to_plate_theory_and_rank_independent(assert_all):
    def drop(comm):
        n = (16, 4)
        E, h, rho, g = 1e10, 0.01, 1000.0, 9.81
        body = strip(n, comm)
        sys = ShellMechanics(
            body,
            NeoHookean(E=E, nu=0.3, density=rho),
            ShellModel(h),
            loads=[Gravity((0.0, 0.0, -g))],
            grips=[clamp(n[0])],
        )
        info = QuasiStatic().step(sys, 1.0)
        D = E * h**3 / (12 * (1 - 0.3**2))
        free = L - L / n[0]
        return tip_drop(sys), rho * h * g * free**4 / (8 * D), info.newton_iterations

    w, w_plate, its = drop(MPI.COMM_WORLD)
    w_serial, _, _ = drop(MPI.COMM_SELF)
    # structured right-triangle meshes bend about 1.3-1.4 times softer than the plate
    ratio = w / w_plate
    ok = 1.0 < ratio < 1.6 and abs(w - w_serial) < 1e-8 * w and its < 30
    assert_all(ok, f"ratio {ratio}, {w} vs serial {w_serial}, {its} Newton iterations")


def _true_lambda_max(sys) -> float:
    """Largest eigenvalue of the assembled ``M^-1 K`` on the free dofs (serial, dense)."""
    K = sys.assemble_tangent()
    ai, aj, av = K.getValuesCSR()
    n = len(ai) - 1
    A = np.zeros((n, n))
    A[np.repeat(np.arange(n), np.diff(ai)), aj] = av
    free = ~np.repeat(sys.held[: sys.n_owned].astype(bool), 3)
    s = 1.0 / np.sqrt(np.repeat(sys.mass[: sys.n_owned], 3)[free])
    return float(np.linalg.eigvalsh(A[np.ix_(free, free)] * s[:, None] * s[None, :])[-1])


@pytest.mark.serial  # a dense eigenvalue of the whole matrix: one rank
@pytest.mark.parametrize("mass_rule", ["paper", "fraction"])
@pytest.mark.parametrize("thickness", [0.002, 0.05])
def test_element_eigenvalue_bound_is_above_the_true_one_and_close(mass_rule, thickness):
    """The tangent-free element bound (membrane eigenvalues + Gauss-Newton hinges) lies
    above the assembled ``lambda_max(M^-1 K)`` of a bent, stretched, cut strip, and
    within a factor 2 of it; the critical step is ``2 / sqrt(bound)``."""
    body = strip((6, 3))
    body.cut_plane((0.5 + 0.3 / 6, 0.1, 0.0), (1.0, 0.4, 0.0))
    sys = ShellMechanics(body, MAT, ShellModel(thickness), grips=[clamp(6)], mass_rule=mass_rule)
    X = sys.kin.X
    u = sys.arr(sys.u)
    u[:] = np.column_stack([0.05 * X[:, 0], 0.02 * X[:, 1], 0.3 * X[:, 0] ** 2])
    sys.apply_grips(u, None, 0.0)
    sys.internal_force(u)
    bound = sys.element_eigenvalue_bound()
    true = _true_lambda_max(sys)
    assert true <= bound <= 2.0 * true, (true, bound)
    assert sys.element_critical_step() == pytest.approx(2.0 / np.sqrt(bound))
