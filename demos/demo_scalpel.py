# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Slicing a brick with a scalpel (paper figure 4)
#
# This demo emphasizes: cutting a tetrahedral body along a path that does not follow
# the mesh, with the virtual node algorithm, and handing every new topology to
# dolfinx:
#
# - a brick shipped in `meshes/box.msh` ($[0, 2] \times [0, 0.5] \times [0, 0.5]$ m,
#   unstructured tetrahedra) becomes a `CutBody`, distributed over the MPI ranks;
# - a scalpel's cutting edge, a segment across the brick's width, is swept down
#   through the brick in `--stages` stages. The swept surface is a *blade*: only the
#   tetrahedra it crosses completely are cut, so the first stages leave a partial
#   cut whose crack front ends inside the brick (three or more replicas share the
#   edges at the front, as in the paper's figure 5);
# - after each stage the virtual node algorithm rebuilds the topology (replicas of
#   the cut tetrahedra, virtual nodes for every scoop cut out of a node's one ring)
#   and a new dolfinx mesh; the displacement of the previous stage is carried over
#   by exact copy;
# - one end of the brick is held, the other pulled along $x$; each stage is solved
#   quasi-statically (linear elasticity, CG + GAMG). The partial cut opens like a
#   notch; once the blade is through, the two halves separate.
#
# Outputs in `out_scalpel/`: `surface.pvd` (the material surface of every stage, open
# it in ParaView), `volume_epoch*.xdmf` (the simulation mesh of each topology epoch
# with the displacement and the material volume fraction), `frame_*.png`, and
# `summary.json` with the topology counts of every stage.
#
# ```
# python demos/demo_scalpel.py
# mpirun -n 2 python demos/demo_scalpel.py
# python demos/demo_scalpel.py --quick     # what the tests run
# ```
#
# ## The problem
#
# Rest configuration $\Omega_0$ (the brick), material cut by the blade surfaces
# $\Gamma_c$ swept so far. Find $u$ with $u = 0$ on $x = 0$, $u = (d, 0, 0)$ on
# $x = 2$, traction free elsewhere, including both faces of $\Gamma_c$:
#
# $$
# \int_{\Omega_h} w\, \sigma(u) : \varepsilon(v)\,dx = 0 \quad \forall v,
# $$
#
# where $\Omega_h$ is the replica mesh and $w$ the material volume fraction of each
# replica (exact for linear elements, floored at $10^{-3}$).

# +
from __future__ import annotations

import json
from pathlib import Path

from mpi4py import MPI

import numpy as np
from _cli import DemoParser, report_results

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import FrameWriter
from vnode_dolfinx.bridge.quasistatic import Grip, solve_quasistatic
from vnode_dolfinx.core import Scalpel

ROOT = Path(__file__).resolve().parents[1]
# -

# ## Parameters (SI units)

# +
YOUNG = 1.0e6  # Pa, a soft rubbery solid
POISSON = 0.3
LENGTH = 2.0  # m, brick length along x (from the mesh file)
PULL = 0.04  # m, displacement of the pulled end
BLADE_X = 1.013  # m, the plane of the cut (off the mesh's vertex planes)
TOP = 0.5  # m, height of the brick
# -

# ## The scalpel
#
# The cutting edge spans the brick's width ($y$ from $-0.1$ to $0.6$), starting a
# little above the top. Stage $s$ moves it down to depth $D_s$ below the top. Cuts
# accumulate, so each stage cuts with the whole surface swept since the start
# (`Scalpel.move_to`): cells at the seam between two stages are cut as soon as the
# swept surface crosses them completely.


def edge_at(depth: float) -> np.ndarray:
    """The cutting edge ``(2, 3)`` at a depth below the top of the brick."""
    return np.array([[BLADE_X, -0.1, TOP - depth], [BLADE_X, 0.6, TOP - depth]])


def main(argv=None) -> dict:
    parser = DemoParser("Slice a brick with a scalpel.", out="out_scalpel", quick_help="two stages")
    parser.add_argument("--mesh", type=Path, default=ROOT / "meshes" / "box.msh")
    parser.add_argument("--stages", type=int, default=4, quick=2, help="cutting stages")
    args = parser.parse(argv)
    stages = args.stages
    comm = MPI.COMM_WORLD

    body = CutBody.from_file(comm, args.mesh)
    grips = [
        Grip(lambda x: x[:, 0] < 1e-9, 0.0),
        Grip(lambda x: x[:, 0] > LENGTH - 1e-9, [PULL, 0.0, 0.0]),
    ]
    writer = FrameWriter(args.out, comm, bounds=[[-0.05, -0.1, -0.05], [2.2, 0.6, 0.55]])
    scale = 3.0  # displacement magnification in the pictures
    history = []

    result = solve_quasistatic(body, YOUNG, POISSON, grips)
    writer.write(body, 0.0, result.u, [body.volume_fraction()], title="uncut", scale=scale)
    history.append({"stage": 0, "depth": 0.0, **body.summary(), "energy": result.energy})

    # Depths: partial stages first, the last one goes through the brick.
    depths = np.r_[np.linspace(0.3, 0.8, max(stages - 1, 1))[: stages - 1] * TOP, TOP + 0.1]
    scalpel = Scalpel(edge_at(-0.1))
    for s, depth in enumerate(depths, start=1):
        transfer = body.cut_blade(scalpel.move_to(edge_at(depth)))
        if transfer is not None:
            carried = transfer(result.u)  # exact copy of the previous displacement
            del carried
        result = solve_quasistatic(body, YOUNG, POISSON, grips)
        summary = body.summary()
        title = (
            f"stage {s}: blade {min(depth, TOP) / TOP:.0%} through, "
            f"{summary['fragments']} fragment(s), {summary['virtual_nodes']} virtual nodes"
        )
        writer.write(
            body,
            float(s),
            result.u,
            [body.volume_fraction(), body.fragment()],
            title=title,
            scale=scale,
        )
        history.append(
            {
                "stage": s,
                "depth": float(depth),
                **summary,
                "energy": result.energy,
                "iterations": result.iterations,
            }
        )
    writer.close()
    if comm.rank == 0:
        (args.out / "summary.json").write_text(json.dumps(history, indent=2))
        for h in history:
            print(json.dumps(h))
    report_results(comm, args.out)
    return {"history": history}


if __name__ == "__main__":
    main()
