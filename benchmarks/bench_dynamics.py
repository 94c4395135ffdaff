"""Dynamics: cost of an explicit step (paper's Newmark) against dolfinx assembly, and
on a cut mesh against the uncut one.

``dynamics_explicit_step`` value: wall time of one step of the paper's scheme (per-cell
F, batched-SVD stress of a neo-Hookean material, DG0 coefficients, one dolfinx
assembly of the internal force, lumped updates); baseline: the two parts no driver can
avoid, the material's ``P(F)`` on the same cells plus one dolfinx assembly of the
residual form. The ratio is the overhead of the dynamics layer; target 1.5. (On this
machine ``P(F)`` dominates: the batched SVD and determinants of
``vnode_dolfinx.physics`` take about 90 % of a step at 9 K tetrahedra.)

``dynamics_cut_step`` value: the same step on the mesh after a plane cut through the
middle (lambda 1e-6, a sliver); baseline: the uncut step. Virtual nodes and replicas
add a few cells; the target 1.25 says a cut costs only its extra cells.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import emit, parse_args, timer

import dolfinx.fem

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.dynamics import Gravity, Mechanics, PaperNewmark
from vnode_dolfinx.physics import NeoHookean

MAT = NeoHookean(E=1e6, nu=0.3, density=1000.0)


def _steps(comm, body, n_steps):
    sys_ = Mechanics(body, MAT, loads=[Gravity((0.0, 0.0, -9.81))])
    integ = PaperNewmark(cfl=0.5)
    dt = integ.suggested_dt(sys_)
    integ.step(sys_, dt)  # warm: forms compiled, first force cached
    with timer(comm) as t:
        for _ in range(n_steps):
            integ.step(sys_, dt)
    return sys_, t.seconds / n_steps


def main() -> None:
    args = parse_args(__doc__.split("\n")[0])
    comm = MPI.COMM_WORLD
    n = (8, 4, 4) if args.quick else (24, 8, 8)
    n_steps = 10 if args.quick else 20
    x, cells = box_simplices(n, upper=(3.0, 1.0, 1.0))
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    sys_, t_step = _steps(comm, body, n_steps)
    f = sys_._f
    with timer(comm) as t_asm:
        for _ in range(n_steps):
            f.x.array[:] = 0.0
            dolfinx.fem.assemble_vector(f.x.array, sys_.forms.residual_form)
    t_asm = t_asm.seconds / n_steps
    F = sys_.deformation_gradient()
    with timer(comm) as t_p:
        for _ in range(n_steps):
            MAT.P(F)
    t_p = t_p.seconds / n_steps
    ncells = 6 * n[0] * n[1] * n[2]
    emit(
        "dynamics_explicit_step",
        value=t_step,
        baseline=t_asm + t_p,
        target=1.5,
        params={
            "cells": ncells,
            "dofs": sys_.num_dofs,
            "steps": n_steps,
            "assembly_s": t_asm,
            "material_P_s": t_p,
        },
        notes="value: one paper-Newmark step [s]; baseline: material P(F) + one residual "
        "assembly [s]",
    )
    h = 3.0 / n[0]
    body.cut_plane((1.5 + 1e-6 * h, 0.0, 0.0), (1.0, 0.0, 0.0))
    summary = body.summary()
    _, t_cut = _steps(comm, body, n_steps)
    emit(
        "dynamics_cut_step",
        value=t_cut,
        baseline=t_step,
        target=1.25,
        params={
            "cells": ncells,
            "replicas": summary["replicas"],
            "virtual_nodes": summary["virtual_nodes"],
            "steps": n_steps,
        },
        notes="value: step after a sliver cut [s]; baseline: uncut step [s]",
    )


if __name__ == "__main__":
    main()
