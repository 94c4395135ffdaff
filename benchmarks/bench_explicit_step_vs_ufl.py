"""One explicit step of the paper's scheme against one compiled UFL residual assembly.

``explicit_step_vs_ufl`` value: the wall time of one step of
:class:`~vnode_dolfinx.dynamics.PaperNewmark` on a box of ``6 n^3`` tetrahedra (n = 40:
384K, the paper's figure-1 size; ``--quick``: n = 8) with a neo-Hookean material and
gravity, after a warm-up step (so the force at ``x_n`` is the last step's: one stress
evaluation per step, as in a run). Baseline: one assembly of a neo-Hookean residual
written in UFL (``psi = mu/2 (I1 - 3) - mu ln J + lam/2 ln^2 J``), compiled by dolfinx,
``F`` and ``P`` evaluated at the quadrature point inside the generated kernel, on the
same mesh and displacement. Target ratio <= 4. The step's parts (the batched stress
``P(F)`` of :mod:`vnode_dolfinx.physics`, the assembly of the DG0 residual, the rest)
are in ``params``.

    .venv/bin/python benchmarks/bench_explicit_step_vs_ufl.py [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import emit, parse_args, timer

import dolfinx.fem
import ufl

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Gravity, Mechanics, PaperNewmark
from vnode_dolfinx.physics import NeoHookean

MAT = NeoHookean(E=1e6, nu=0.3, density=1000.0)


def ufl_residual(V, mu: float, lam: float):
    """The compiled neo-Hookean residual form on ``V`` and its displacement Function."""
    u = dolfinx.fem.Function(V)
    v = ufl.TestFunction(V)
    d = V.mesh.geometry.dim
    F = ufl.variable(ufl.Identity(d) + ufl.grad(u))
    J = ufl.det(F)
    psi = 0.5 * mu * (ufl.tr(F.T * F) - d) - mu * ufl.ln(J) + 0.5 * lam * ufl.ln(J) ** 2
    P = ufl.diff(psi, F)
    return dolfinx.fem.form(ufl.inner(P, ufl.grad(v)) * ufl.dx), u


def best_of(comm, fn, repeat: int) -> float:
    """The smallest of ``repeat`` timings of ``fn()`` (max over ranks) [s]."""
    best = np.inf
    for _ in range(repeat):
        with timer(comm) as t:
            fn()
        best = min(best, t.seconds)
    return best


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    comm = MPI.COMM_WORLD
    n = 8 if args.quick else 40
    repeat = 3
    x, c = box_tetrahedra(n) if comm.rank == 0 else (None, None)
    body = CutBody.from_arrays(comm, x, c)
    sys_ = Mechanics(body, MAT, loads=[Gravity((0.0, 0.0, -9.81))])
    integ = PaperNewmark(cfl=0.5)
    dt = integ.suggested_dt(sys_)
    sys_.v.x.array[:] = 0.01 * np.sin(np.arange(sys_.v.x.array.size))  # some strain
    integ.step(sys_, dt)  # warm: forms compiled, first force cached
    t_step = best_of(comm, lambda: integ.step(sys_, dt), repeat)

    form, u = ufl_residual(sys_.V, float(MAT.mu), float(MAT.lam))
    u.x.array[:] = sys_.u.x.array
    f = dolfinx.fem.Function(sys_.V)

    def assemble(form_):
        f.x.array[:] = 0.0
        dolfinx.fem.assemble_vector(f.x.array, form_)

    assemble(form)  # warm
    t_ufl = best_of(comm, lambda: assemble(form), repeat)
    F = sys_.deformation_gradient()
    t_P = best_of(comm, lambda: MAT.P(F), repeat)
    t_F = best_of(comm, sys_.deformation_gradient, repeat)
    t_dg0 = best_of(comm, lambda: assemble(sys_.forms.residual_form), repeat)
    cells = comm.allreduce(sys_.kin.num_owned_cells)
    emit(
        "explicit_step_vs_ufl",
        value=t_step,
        baseline=t_ufl,
        target=4.0,
        params={
            "cells": cells,
            "dofs": sys_.num_dofs,
            "ranks": comm.size,
            "material_P_s": t_P,
            "F_s": t_F,
            "dg0_residual_assembly_s": t_dg0,
            "rest_of_step_s": t_step - t_P - t_F - t_dg0,
            "us_per_cell_step": 1e6 * t_step / cells,
            "us_per_cell_ufl": 1e6 * t_ufl / cells,
            "repeat": repeat,
        },
        notes="value: one paper-Newmark step (best of 3) [s]; baseline: one compiled UFL "
        "neo-Hookean residual assembly on the same mesh (best of 3) [s]",
    )


if __name__ == "__main__":
    main()
