"""Grips on a subset of components (rollers, symmetry planes): the held components
follow the grip, the others keep their dynamics, on every integrator; bad subsets are
rejected on every rank before anything is built."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import BackwardEuler, Gravity, Grip, Mechanics, PaperNewmark
from vnode_dolfinx.physics import LinearElastic

LIN = LinearElastic(E=1e6, nu=0.3, density=1000.0)
DELTA = 1e-4  # compression of the unit cube [m]


def _cube(comm, n=3):
    x, cells = box_tetrahedra(n)
    root = comm.rank == 0
    return CutBody.from_arrays(comm, x if root else None, cells if root else None)


def _rollers():
    """Bottom face held in z, top face pushed down by DELTA in z; x, y free."""
    bottom = Grip(lambda X: X[:, 2] < 1e-9, components=(2,))
    top = Grip(lambda X: X[:, 2] > 1 - 1e-9, displacement=(0.0, 0.0, -DELTA), components=(2,))
    return [bottom, top]


@pytest.mark.mpi(2, 3)
def test_rollers_give_the_exact_uniaxial_state(comm, assert_all):
    """Linear elasticity between two rollers is uniaxial stress: ``u_z = -DELTA z``,
    ``u_x = nu DELTA (x - 1/2)``, ``u_y = nu DELTA (y - 1/2)``, which P1 represents
    exactly. Whole-node grips would hold ``u_x = u_y = 0`` on both faces instead."""
    sys = Mechanics(_cube(comm), LIN, grips=_rollers(), pc="lu")
    # one backward Euler step of 100 s from rest is the static solution up to
    # M / dt^2 ~ 1e-10 K; the rigid modes the rollers leave free carry no load (a much
    # longer step leaves them too little mass to pin their round-off)
    BackwardEuler(rtol=1e-12).step(sys, 100.0)
    X, u = sys.kin.X, sys.arr(sys.u)
    nu = LIN.nu
    exact = np.column_stack(
        [nu * DELTA * (X[:, 0] - 0.5), nu * DELTA * (X[:, 1] - 0.5), -DELTA * X[:, 2]]
    )
    err = np.abs(u - exact).max()
    assert_all(err < 1e-7 * DELTA, f"max error {err:.3e} against uniaxial stress")
    held = sys.held_dofs
    assert_all(held[:, 2].any() and not held[:, :2].any(), "only z components are held")
    assert_all(not sys.held.any(), "no node is held in all components")


@pytest.mark.mpi(2)
def test_explicit_roller_holds_only_its_component(comm, assert_all):
    """Under gravity on a bottom roller (z held) the bottom nodes keep ``u_z = v_z = 0``
    exactly while they spread sideways (Poisson), with no tangential reaction."""
    bottom = Grip(lambda X: X[:, 2] < 1e-9, components=(2,))
    sys = Mechanics(_cube(comm), LIN, grips=[bottom], loads=[Gravity((0.0, 0.0, -9.81))])
    integ = PaperNewmark(cfl=0.5)
    for _ in range(40):
        integ.step(sys, integ.suggested_dt(sys))
    X, u, v = sys.kin.X, sys.arr(sys.u), sys.arr(sys.v)
    bot = X[:, 2] < 1e-9
    spread = np.sign(X[bot, 0] - 0.5) * u[bot, 0]
    assert_all(np.all(u[bot, 2] == 0.0) and np.all(v[bot, 2] == 0.0), "u_z, v_z held")
    top = comm.allreduce(float(np.abs(u[:, 2]).max()), op=max)
    side = comm.allreduce(float(spread.max()) if spread.size else 0.0, op=max)
    assert_all(top > 0 and side > 1e-3 * top, f"free components move: {side} vs {top}")
    # a roller has no tangential reaction: the x and y momentum stays zero
    n = sys.n_owned
    mv = comm.allreduce((sys.mass[:n, None] * v[:n]).sum(axis=0), op=MPI.SUM)
    px, pz = float(np.abs(mv[:2]).max()), float(abs(mv[2]))
    assert_all(px < 1e-12 * pz, f"tangential momentum {px} against {pz}")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize(
    "components, match",
    [
        ((3,), r"grip 1: component 3 is outside \[0, 3\) for a 3D body"),
        ((), r"grip 1: components=\(\) must be a non-empty tuple"),
        ((0, 0), r"grip 1: components=\(0, 0\) must be a non-empty tuple of distinct"),
        (("x",), r"grip 1: components=\('x',\) must be"),
        ((0.5,), r"grip 1: components=\(0.5,\) must be"),
    ],
)
def test_bad_components_are_rejected_on_every_rank(comm, components, match):
    body = _cube(comm, 2)
    grips = [
        Grip(lambda X: X[:, 0] < 1e-9),
        Grip(lambda X: X[:, 0] > 1 - 1e-9, components=components),
    ]
    with pytest.raises(ValueError, match=match):
        Mechanics(body, LIN, grips=grips)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own process")
def test_docs_roller_example_runs():
    """The example of docs/dynamics.md "Rollers and symmetry planes" runs as written
    and prints the uniaxial lateral strain."""
    import subprocess
    import sys
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "dynamics.md").read_text()
    section = text.split("## Rollers and symmetry planes", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    strain = float(proc.stdout.split("lateral strain")[1].split("=")[0])
    assert abs(strain - 0.3e-4) < 1e-10, proc.stdout
