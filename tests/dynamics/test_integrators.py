"""Integrators: free fall, energy conservation (trapezoidal Newmark) and dissipation
(backward Euler), honest critical step, grips across cuts, plasticity, quasi-static,
bad input rejected before any state changes."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.dynamics import (
    BackwardEuler,
    Gravity,
    Grip,
    ImplicitNewmark,
    Mechanics,
    PaperNewmark,
    QuasiStatic,
    element_critical_step,
    element_eigenvalue,
    fixed_grip,
    lanczos_critical_step,
    moving_grip,
)
from vnode_dolfinx.dynamics.integrators import start_vector
from vnode_dolfinx.physics import (
    Corotated,
    HenckyPlasticity,
    LinearElastic,
    NeoHookean,
    RayleighDamping,
)

LIN = LinearElastic(E=1e6, nu=0.3, density=1000.0)
LEFT = fixed_grip(lambda X: X[:, 0] < 1e-9)


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("rule", ["paper", "fraction"])
def test_free_fall_is_exact(body2d, rule, assert_all):
    body2d.cut_plane((1.0 + 0.25e-6, 0.0), (1.0, 0.0))
    sys = Mechanics(
        body2d,
        NeoHookean(E=1e6, nu=0.3, density=1000.0),
        mass_rule=rule,
        loads=[Gravity((0.0, -9.81))],
    )
    integ = PaperNewmark(cfl=0.5)
    for _ in range(20):
        integ.step(sys, integ.suggested_dt(sys))
    uy = sys.arr(sys.u)[:, 1]
    exact = -0.5 * 9.81 * sys.t**2
    assert_all(np.allclose(uy, exact, rtol=1e-12), f"{uy.min()} {uy.max()} vs {exact}")


@pytest.mark.mpi(2, 3)
def test_critical_step_is_rank_independent_and_bounded(body2d, assert_all):
    sys = Mechanics(body2d, LIN)
    dt = lanczos_critical_step(sys)
    el = element_critical_step(sys)
    # regression value (serial, 1 and 2 ranks, both stacks)
    assert_all(abs(dt - 0.004716870734923) < 1e-9, f"{dt!r}")
    assert_all(0.85 * dt < el <= dt, f"element bound {el} vs {dt}")


@pytest.mark.parametrize("d", [2, 3])
def test_element_eigenvalue_is_that_of_the_assembled_element(d):
    rng = np.random.default_rng(d)
    n, k = 5, d + 1
    A = rng.standard_normal((n, d * d, d * d))
    C = A @ np.swapaxes(A, 1, 2)  # symmetric positive semi-definite tangents
    X = rng.standard_normal((n, k, d))
    Dm = np.swapaxes(X[:, 1:] - X[:, :1], 1, 2)
    gN = np.empty((n, k, d))
    gN[:, 1:] = np.linalg.inv(Dm)
    gN[:, 0] = -gN[:, 1:].sum(axis=1)
    B = np.einsum("im,caj->cijam", np.eye(d), gN).reshape(n, d * d, k * d)
    Ke = np.swapaxes(B, 1, 2) @ C @ B
    want = np.linalg.eigvalsh(Ke)[:, -1]
    got = element_eigenvalue(C.reshape(n, d, d, d, d), gN)
    assert np.allclose(got, want, rtol=1e-10), (got, want)


def test_element_step_bounds_the_true_one_on_a_cut_deformed_body(body3d):
    body3d.cut_plane((0.75 + 1e-3, 0.0, 0.0), (1.0, 0.2, 0.0))
    sys = Mechanics(body3d, NeoHookean(E=1e6, nu=0.3, density=1000.0))
    sys.arr(sys.u)[:] = 0.05 * np.sin(3.0 * sys.kin.X)  # a few per cent of strain
    el, true = element_critical_step(sys), lanczos_critical_step(sys)
    assert 0.3 * true < el <= true, (el, true)


def _perturbed(sys, amp=1e-6):
    sys.arr(sys.u)[:] = amp * start_vector(sys)
    sys.arr(sys.u)[sys.held] = 0.0


@pytest.mark.mpi(2, 3)
def test_explicit_step_is_honest(body2d, assert_all):
    dt = lanczos_critical_step(Mechanics(body2d, LIN))
    growth = {}
    for f in (0.9, 1.1):
        sys = Mechanics(body2d, LIN)
        _perturbed(sys)
        e0 = sys.energy().total
        integ = PaperNewmark()
        worst = 1.0
        for _ in range(60):
            integ.step(sys, f * dt)
            worst = max(worst, sys.energy().total / e0)
            if worst > 1e6:
                break
        growth[f] = worst
    assert_all(growth[0.9] < 1.5 and growth[1.1] > 1e6, str(growth))


@pytest.mark.mpi(2, 3)
def test_trapezoidal_newmark_conserves_energy(body2d, assert_all):
    sys = Mechanics(body2d, LIN, grips=[LEFT], pc="lu")
    sys.arr(sys.v)[:, 1] = 0.5 * (sys.kin.X[:, 0] / 2.0) ** 2
    sys.arr(sys.v)[sys.held] = 0.0
    e0 = sys.energy().total
    integ = ImplicitNewmark(rtol=1e-12, atol=0.0)
    dt = 5 * element_critical_step(sys)
    drift = 0.0
    for _ in range(40):
        integ.step(sys, dt)
        drift = max(drift, abs(sys.energy().total - e0) / e0)
    assert_all(drift < 1e-9, f"drift {drift:.2e}")


@pytest.mark.mpi(2, 3)
def test_backward_euler_dissipates_monotonically(body2d, assert_all):
    sys = Mechanics(body2d, LIN, grips=[LEFT], pc="lu")
    sys.arr(sys.v)[:, 1] = 0.5 * (sys.kin.X[:, 0] / 2.0) ** 2
    sys.arr(sys.v)[sys.held] = 0.0
    integ = BackwardEuler(rtol=1e-11, atol=0.0)
    dt = 5 * element_critical_step(sys)
    e = [sys.energy().total]
    for _ in range(15):
        integ.step(sys, dt)
        e.append(sys.energy().total)
    # Newton stops at rtol 1e-11, and a parallel LU (MUMPS) is not bitwise
    # reproducible: allow round-off of that size, far below any real energy growth.
    assert_all(bool(np.all(np.diff(e) <= 1e-9 * e[0])) and e[-1] < 0.9 * e[0], str(e))


@pytest.mark.mpi(2, 3)
def test_damped_paper_newmark_loses_energy(body2d, assert_all):
    sys = Mechanics(
        body2d, LIN, grips=[LEFT], damping=RayleighDamping(alpha=1.0, beta=1e-4), pc="jacobi"
    )
    sys.arr(sys.v)[:, 1] = 0.5 * (sys.kin.X[:, 0] / 2.0) ** 2
    sys.arr(sys.v)[sys.held] = 0.0
    e0 = sys.energy().total
    integ = PaperNewmark(cfl=0.5)
    for _ in range(30):
        info = integ.step(sys, integ.suggested_dt(sys))
    e1 = sys.energy().total
    assert_all(e1 < e0 and info.krylov_iterations > 0, f"{e0} -> {e1}")


@pytest.mark.mpi(2, 3)
def test_grips_survive_a_cut_and_state_is_copied(body2d, assert_all):
    pull = moving_grip(lambda X: X[:, 0] > 2 - 1e-9, (0.1, 0.0))
    sys = Mechanics(
        body2d,
        Corotated(E=1e5, nu=0.3, density=1000.0),
        grips=[LEFT, pull],
        mass_rule="fraction",
        pc="lu",
    )
    integ = BackwardEuler()
    for _ in range(3):
        integ.step(sys, 1e-3)
    before = sys.energy()
    tr = body2d.cut_level_set(lambda X: X[:, 1] - 0.5 - 0.3 * (X[:, 0] - 1.0))
    sys.on_topology_change(tr)
    integ.prepare(sys)
    after = sys.energy()
    X = sys.kin.X
    right = sys.held & (X[:, 0] > 1)
    ux = sys.arr(sys.u)[right, 0]
    # under the fraction rule the replicas of a cut cell share its mass and stiffness,
    # so the exactly copied state has the same energies
    ok = np.allclose(ux, 0.1 * sys.t)
    integ.step(sys, 1e-3)
    ux = sys.arr(sys.u)[sys.held & (X[:, 0] > 1), 0]
    ok &= np.allclose(ux, 0.1 * sys.t)
    assert_all(
        ok
        and after.strain == pytest.approx(before.strain, rel=1e-10)
        and after.kinetic == pytest.approx(before.kinetic, rel=1e-10),
        f"{before} {after}",
    )


@pytest.mark.mpi(2, 3)
def test_plastic_flow_under_a_pulling_grip(body2d, assert_all):
    pull = moving_grip(lambda X: X[:, 0] > 2 - 1e-9, (1.0, 0.0))
    sys = Mechanics(
        body2d,
        NeoHookean(E=1e5, nu=0.3, density=1000.0),
        grips=[LEFT, pull],
        plasticity=HenckyPlasticity(yield_strain=0.01, hardening=0.1),
        pc="lu",
    )
    integ = BackwardEuler()
    yielded = 0
    for _ in range(5):
        yielded += integ.step(sys, 0.02).yielded
    alpha = sys.plastic.plastic_strain
    det = np.linalg.det(sys.plastic.Fp)
    assert_all(yielded > 0 and alpha.max() > 0 and np.allclose(det, 1.0), f"{yielded}")


@pytest.mark.mpi(2, 3)
def test_quasistatic_matches_the_bridge(body2d, assert_all):
    from vnode_dolfinx.bridge.quasistatic import solve_quasistatic

    body2d.cut_plane((1.0 + 0.25 * 0.4, 0.0), (1.0, 0.0))  # right piece floats free
    shift = 1e-3
    ref = solve_quasistatic(
        body2d,
        1e6,
        0.3,
        [
            Grip(lambda X: X[:, 0] < 1e-9),
            Grip(lambda X: np.abs(X[:, 0] - 0.5) < 1e-9, (shift, 0.0)),
        ],
        weighting="full",
        pc="lu",
    )
    grips = [LEFT, Grip(lambda X: np.abs(X[:, 0] - 0.5) < 1e-9, (shift, 0.0))]
    sys = Mechanics(body2d, LIN, grips=grips, pc="lu")
    QuasiStatic().step(sys, 1.0)
    e = sys.energy().strain
    assert_all(abs(e - ref.energy) <= 1e-8 * ref.energy, f"{e} vs {ref.energy}")


@pytest.mark.mpi(2, 3)
def test_bad_input_is_rejected_before_any_change(body2d, assert_all):
    sys = Mechanics(body2d, LIN)
    sys.arr(sys.u)[:] = 1e-3
    integ = PaperNewmark()
    for dt in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="time step"):
            integ.step(sys, dt)
    assert_all(np.all(sys.arr(sys.u) == 1e-3) and sys.t == 0.0, "state changed")
    sys.arr(sys.v)[0, 0] = np.nan
    u0 = sys.arr(sys.u).copy()
    for integ in (PaperNewmark(), BackwardEuler()):
        with pytest.raises(ValueError, match="NaN"):
            integ.step(sys, 1e-4)
    assert_all(np.array_equal(sys.arr(sys.u), u0) and sys.t == 0.0, "state changed")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"E": -1.0, "nu": 0.3, "density": 1.0}, "E"),
        ({"E": 1.0, "nu": 0.5, "density": 1.0}, "nu"),
        ({"E": 1.0, "nu": -1.0, "density": 1.0}, "nu"),
        ({"E": 1.0, "nu": 0.3, "density": -1.0}, "density"),
    ],
)
def test_bad_material_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NeoHookean(**kwargs)


def test_bad_options(body2d):
    with pytest.raises(ValueError, match="scalar"):
        Mechanics(body2d, LinearElastic(E=np.ones(64), nu=0.3))
    with pytest.raises(ValueError, match="pc"):
        Mechanics(body2d, LIN, pc="ilu")
    with pytest.raises(ValueError, match="cfl"):
        PaperNewmark(cfl=0.0)
    with pytest.raises(ValueError, match="Newmark"):
        ImplicitNewmark(beta=0.0)
