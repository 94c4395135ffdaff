"""The one linear elasticity solve: grips on some components, time-dependent grips,
one Grip for quasi-static solves and dynamics, and load scaling."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import (
    Grip,
    QuasiStaticElasticity,
    grip_real_dofs,
    select_grips,
    solve_quasistatic,
)
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Grip as DynamicsGrip

E, NU, DELTA = 1e6, 0.3, 1e-4


def _cube(comm, n=2):
    x, cells = box_tetrahedra(n)
    root = comm.rank == 0
    return CutBody.from_arrays(comm, x if root else None, cells if root else None)


def _symmetric_press(top: Grip) -> list[Grip]:
    """Symmetry planes x = 0, y = 0, z = 0 (one component each) and a press on top."""
    return [
        Grip(lambda X: X[:, 0] < 1e-9, components=(0,)),
        Grip(lambda X: X[:, 1] < 1e-9, components=(1,)),
        Grip(lambda X: X[:, 2] < 1e-9, components=(2,)),
        top,
    ]


def test_dynamics_and_bridge_share_one_grip():
    assert DynamicsGrip is Grip


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("how", ["constant", "velocity"])
def test_component_grips_give_the_exact_uniaxial_state(comm, assert_all, how):
    """Between symmetry planes and a pressed top face the cube is in uniaxial stress:
    ``u = (nu DELTA x, nu DELTA y, -DELTA z)``, exact in P1 (whole-node grips would
    hold ``u_x = u_y = 0`` on the faces instead)."""
    body = _cube(comm)
    if how == "constant":
        top, t = Grip(lambda X: X[:, 2] > 1 - 1e-9, (0.0, 0.0, -DELTA), components=(2,)), 0.0
    else:  # the same displacement reached at t = 2 s by a constant velocity
        vel = (0.0, 0.0, -DELTA / 2)
        top, t = Grip(lambda X: X[:, 2] > 1 - 1e-9, 0.0, velocity=vel, components=(2,)), 2.0
    res = solve_quasistatic(body, E, NU, _symmetric_press(top), pc="lu", t=t)
    V = res.u.function_space
    X = V.tabulate_dof_coordinates()[:, :3]
    u = res.u.x.array.reshape(-1, 3)
    exact = np.column_stack([NU * DELTA * X[:, 0], NU * DELTA * X[:, 1], -DELTA * X[:, 2]])
    err = float(np.abs(u - exact).max()) if len(u) else 0.0
    err = comm.allreduce(err, op=MPI.MAX)
    assert_all(err < 1e-9 * DELTA + 1e-16, f"max error {err}")
    assert_all(res.free_fragments == [], f"{res.free_fragments}")
    assert_all(abs(res.energy - 0.5 * E * DELTA**2) < 1e-8 * E * DELTA**2, f"{res.energy}")


@pytest.mark.mpi(2, 3)
def test_time_dependent_grip_callable_takes_t_and_X(comm, assert_all):
    """``displacement(t, X)`` is evaluated at the solve's ``t``: a stretch ``t * s``
    of the right end gives the energy of the stretch ``s`` at t = 1, four times it at 2."""
    body = _cube(comm)
    grips = [
        Grip(lambda X: X[:, 0] < 1e-9),
        Grip(lambda X: X[:, 0] > 1 - 1e-9, lambda t, X: np.tile([1e-3 * t, 0, 0], (len(X), 1))),
    ]
    e1 = solve_quasistatic(body, E, NU, grips, pc="lu", t=1.0).energy
    e2 = solve_quasistatic(body, E, NU, grips, pc="lu", t=2.0).energy
    assert_all(e1 > 0 and abs(e2 - 4 * e1) < 1e-9 * e2, f"{e1} {e2}")


@pytest.mark.mpi(2, 3)
def test_load_factor_scales_the_whole_load(comm, assert_all):
    """One set-up, several load factors: ``u`` scales linearly, energy quadratically."""
    body = _cube(comm)
    grips = [Grip(lambda X: X[:, 0] < 1e-9), Grip(lambda X: X[:, 0] > 1 - 1e-9, (1e-3, 0, 0))]
    problem = QuasiStaticElasticity(body, E, NU, grips, body_force=(0.0, 0.0, -1e4))
    full = problem.solve(1.0)
    u1 = full.u.x.array.copy()
    e1 = full.energy
    half = problem.solve(0.5)
    problem.destroy()
    ref = solve_quasistatic(body, E, NU, grips, body_force=(0.0, 0.0, -1e4))
    ok = np.allclose(half.u.x.array, 0.5 * u1, rtol=1e-7, atol=1e-12)
    ok &= np.allclose(ref.u.x.array, u1, rtol=1e-7, atol=1e-12)
    assert_all(ok and abs(half.energy - 0.25 * e1) < 1e-7 * e1, f"{half.energy} {e1}")


@pytest.mark.mpi(2, 3)
def test_grips_hold_real_nodes_only(comm, assert_all):
    """After a cut next to the gripped face its vertices have virtual copies (material
    of the other piece): the grip holds the real nodes only."""
    body = _cube(comm, 3)
    body.cut_plane((1.0 / 6.0, 0.5, 0.5), (1.0, 0.0, 0.0))
    V = _compat.vector_function_space(body.mesh)
    X = V.tabulate_dof_coordinates()[:, :3]
    on_face = X[:, 0] < 1e-9
    sel = select_grips(body, V, [Grip(lambda X: X[:, 0] < 1e-9, components=(0, 2))])
    n_owned = V.dofmap.index_map.size_local
    counts = np.array(
        [on_face[:n_owned].sum(), sel.held_dofs[:n_owned].any(axis=1).sum(), sel.held.sum()]
    )
    counts = comm.allreduce(counts, op=MPI.SUM)
    real = grip_real_dofs(body, V)
    ok = np.array_equal(sel.blocks[0], np.flatnonzero(on_face & real))
    ok &= bool((sel.held_dofs[:, [0, 2]].any(axis=1) == (on_face & real)).all())
    ok &= not sel.held_dofs[:, 1].any() and not sel.held.any()
    assert_all(ok and 0 < counts[1] < counts[0], f"{counts}")


def test_component_grip_with_a_callable_is_rejected():
    body = _cube(MPI.COMM_SELF)
    bad = Grip(lambda X: X[:, 2] > 1 - 1e-9, lambda t, X: 0 * X, components=(2,))
    with pytest.raises(ValueError, match="grip 0: a quasi-static grip with components"):
        solve_quasistatic(body, E, NU, [bad])
    with pytest.raises(ValueError, match="grips must be Grip instances"):
        solve_quasistatic(body, E, NU, [object()])
