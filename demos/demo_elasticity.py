# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A cantilever under its own weight: the bridge from mesh to picture
#
# This demo emphasizes: the end-to-end pipeline of `vnode_dolfinx` on an uncut body,
# which later demos reuse for cut and fractured ones:
#
# - a tetrahedral mesh shipped in `meshes/box.msh`, read with meshio on one rank and
#   distributed by `dolfinx.mesh.create_mesh` (the same call takes the replica cells
#   of the virtual node algorithm);
# - linear elasticity solved with PETSc CG preconditioned by GAMG, with the rigid
#   body modes as near-nullspace;
# - results in a file ParaView opens (XDMF) and a PNG picture.
#
# It runs serially and under MPI:
#
# ```
# python demos/demo_elasticity.py                  # writes out_elasticity/
# mpirun -n 2 python demos/demo_elasticity.py --out out
# python demos/demo_elasticity.py --quick          # what the tests run
# ```
#
# ## The problem
#
# A beam $\Omega = [0, 2] \times [0, 0.5] \times [0, 0.5]$ m, clamped at $x = 0$,
# loaded by gravity $\rho g$ and otherwise traction free. The displacement $u$ solves
#
# $$
# -\nabla\cdot\sigma(u) = \rho g \ \text{in } \Omega, \qquad
# \sigma(u) = 2\mu\,\varepsilon(u) + \lambda\,\mathrm{tr}\,\varepsilon(u)\,I, \qquad
# \varepsilon(u) = \tfrac12(\nabla u + \nabla u^T),
# $$
#
# with $u = 0$ on $x = 0$. The weak form: find $u \in V$ (P1 vectors, zero on the
# clamp) such that
#
# $$
# \int_\Omega \sigma(u) : \varepsilon(v)\,dx = \int_\Omega \rho g \cdot v\,dx
# \quad \text{for all } v \in V .
# $$
#
# The load is applied in `--steps` equal increments (linear elasticity: each step
# reuses the matrix, the preconditioner and the right-hand side, scaled by the load
# factor), so the XDMF file holds a small time series to play in ParaView.
# `LinearElasticity` is the package's one linear elasticity solve
# (`bridge.quasistatic.QuasiStaticElasticity`) set up with a clamp grip and gravity.
#
# For comparison, Euler-Bernoulli beam theory predicts a tip deflection of
# $w = q L^4 / (8 E I)$ with $q = \rho g A$, $I = b h^3 / 12$.

# +
from __future__ import annotations

import json
from pathlib import Path

from mpi4py import MPI

from _cli import DemoParser, report_results

from vnode_dolfinx.bridge import elasticity, meshes, output

# -

# ## Parameters
#
# Named values with their units; nothing below hides a number.

# +
YOUNG_MODULUS = 1.0e7  # Pa (a stiff rubber)
POISSON_RATIO = 0.3  # -
DENSITY = 1000.0  # kg/m^3
GRAVITY = 9.81  # m/s^2
LENGTH, WIDTH, HEIGHT = 2.0, 0.5, 0.5  # m, the shipped box
PICTURE_SCALE = 5.0  # displacement magnification in the PNG


def parse_args(argv=None):
    parser = DemoParser(
        "Cantilever under gravity (elasticity slice).",
        out="out_elasticity",
        quick_help="shortest meaningful run (one load step), as the tests use",
    )
    parser.add_argument(
        "--mesh",
        type=Path,
        default=meshes.MESH_DIR / "box.msh",
        help="mesh file (any format meshio reads; default meshes/box.msh)",
    )
    parser.add_argument("--steps", type=int, default=4, quick=1, help="load increments")
    return parser.parse(argv)


# -

# ## The pipeline


def main(argv=None) -> dict:
    args = parse_args(argv)
    comm = MPI.COMM_WORLD

    # Mesh: read on rank 0, validated, distributed by dolfinx's partitioner.
    msh = meshes.mesh_from_file(comm, args.mesh)
    tdim = msh.topology.dim
    num_cells = msh.topology.index_map(tdim).size_global

    # Elasticity: matrix, near-nullspace and GAMG are set up once.
    params = elasticity.ElasticityParameters(
        E=YOUNG_MODULUS, nu=POISSON_RATIO, density=DENSITY, gravity=GRAVITY
    )
    problem = elasticity.LinearElasticity(msh, params)

    # Load steps; every step is kept as a copy for the XDMF time series.
    series = []
    for k in range(1, args.steps + 1):
        t = k / args.steps
        sol = problem.solve(load_factor=t)
        uk = sol.uh.copy()
        uk.name = "displacement"
        series.append((t, [uk]))

    # Output: XDMF (+ .h5) for ParaView, a PNG, and the key numbers as JSON.
    xdmf = output.write_xdmf(args.out / "elasticity.xdmf", msh, series)
    png = output.plot_deformed(
        args.out / "elasticity.png",
        sol.uh,
        scale=PICTURE_SCALE,
        title=f"cantilever under gravity, {num_cells} tetrahedra, {comm.size} rank(s)",
    )

    area, inertia = WIDTH * HEIGHT, WIDTH * HEIGHT**3 / 12.0
    beam_tip = DENSITY * GRAVITY * area * LENGTH**4 / (8.0 * YOUNG_MODULUS * inertia)
    summary = {
        "cells": num_cells,
        "dofs": sol.num_dofs,
        "ranks": comm.size,
        "load_steps": args.steps,
        "cg_iterations": sol.iterations,
        "strain_energy_J": sol.energy,
        "max_displacement_m": sol.max_displacement,
        "beam_theory_tip_deflection_m": beam_tip,
        "xdmf": str(xdmf),
        "png": str(png) if png else None,
    }
    if comm.rank == 0:
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(json.dumps(summary, indent=2))
    report_results(comm, args.out)
    problem.destroy()
    return summary


# The P1 tetrahedra are stiffer than the beam (locking in bending), so the computed
# maximum displacement lies below the beam-theory value on this coarse mesh; it
# approaches it as the mesh is refined.

if __name__ == "__main__":
    main()
