"""Elasticity slice: assemble + GAMG setup + CG solve, against create_mesh of the same mesh.

value: wall time of matrix assembly, GAMG set-up, right-hand side and CG solve of
P1 elasticity (``LinearElasticity``, the bridge's one quasi-static solve; forms
compiled beforehand, so JIT time is excluded); baseline: wall time of
``create_mesh`` of the same mesh, in the same run. The reference figures of
this machine (384 K tets: create_mesh 1.4 s; assembly 1.2 s + GAMG 4.9 s + solve 3.7 s)
give a ratio of about 7; the target allows for the fixed costs of smaller meshes.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import emit, parse_args, timer

from vnode_dolfinx.bridge import elasticity, meshes


def main() -> None:
    args = parse_args(__doc__.split("\n")[0])
    comm = MPI.COMM_WORLD
    n = (16, 4, 4) if args.quick else (48, 12, 12)
    x, cells = meshes.box_simplices(n, upper=(2.0, 0.5, 0.5)) if comm.rank == 0 else (None, None)
    # Warm up: compile the forms and touch every code path once on a tiny mesh.
    tiny = meshes.box_simplices((4, 1, 1), upper=(2.0, 0.5, 0.5))
    warm = meshes.mesh_from_arrays(comm, *(tiny if comm.rank == 0 else (None, None)))
    elasticity.solve_elasticity(warm)

    with timer(comm) as t_mesh:
        msh = meshes.mesh_from_arrays(comm, x, cells, validate=False)
    with timer(comm) as t_solve:
        problem = elasticity.LinearElasticity(msh)
        sol = problem.solve()
    emit(
        "elasticity_slice",
        value=t_solve.seconds,
        baseline=t_mesh.seconds,
        target=10.0,
        params={
            "cells": 6 * n[0] * n[1] * n[2],
            "dofs": sol.num_dofs,
            "cg_iterations": sol.iterations,
            "stages_s": {k: round(v, 4) for k, v in sol.timings.items()},
        },
        notes="value: assemble + GAMG setup + solve [s]; baseline: create_mesh [s]",
    )


if __name__ == "__main__":
    main()
