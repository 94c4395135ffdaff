"""MPI cost of gathering the material surface for collisions, next to a dynamics step
and a topology event on the same cut body, in the same run.

A box of ``6 n^3`` tetrahedra (n = 26: 105K; ``--quick``: n = 8) is cut by a plane
(the topology event: virtual node algorithm plus ``create_mesh``, timed), then one
explicit step of the paper's Newmark scheme is timed. The material surface
(:class:`vnode_dolfinx.collisions.SurfaceMap`, from
:func:`~vnode_dolfinx.collisions.system_surface_map`) is gathered to every rank twice: the
first gather sends the surface structure (parent keys, weights, faces) and the
positions, later ones only positions (the per-step cost of a gathered-surface
collision pass). Bytes are what one rank receives.

``collision_gather_vs_step`` value: the per-step gather (positions) on 2 ranks;
baseline: one dynamics step on 2 ranks; target ratio <= 0.1. The 1-rank figures,
the first gather, the topology event and the mesh size in bytes are in ``params``.
The script re-runs itself under ``mpirun -n 2`` (as ``bench_bridge_event.py``).

    .venv/bin/python benchmarks/bench_collision_mpi.py [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import emit, is_child, parse_args, report_to_parent, run_on_ranks, timer

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.collisions import system_surface_map
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Mechanics, PaperNewmark
from vnode_dolfinx.physics import NeoHookean

MAT = NeoHookean(E=1e6, nu=0.3, density=1000.0)
PLANE = ([0.5013, 0.5, 0.5], [0.2, 1.0, 0.05])


def measure(n: int) -> dict:
    """All timings on this communicator (collective); times are max over ranks."""
    comm = MPI.COMM_WORLD
    x, c = box_tetrahedra(n) if comm.rank == 0 else (None, None)
    mesh_bytes = (x.nbytes + c.nbytes) if comm.rank == 0 else 0
    body = CutBody.from_arrays(comm, x, c)
    with timer(comm) as t_event:
        body.cut_plane(*PLANE)
    sys_ = Mechanics(body, MAT)
    integ = PaperNewmark(cfl=0.5)
    dt = integ.suggested_dt(sys_)
    integ.step(sys_, dt)  # warm up: forms compiled, first force cached
    with timer(comm) as t_step:
        integ.step(sys_, dt)
    with timer(comm) as t_map:
        smap = system_surface_map(sys_)
    with timer(comm) as t_first:
        g = smap.gather(sys_.positions)
    first_bytes = comm.allreduce(g.nbytes, op=MPI.MAX)
    steps = []
    for _ in range(3):
        with timer(comm) as t:
            g2 = smap.gather(sys_.positions)
        steps.append(t.seconds)
    step_bytes = comm.allreduce(g2.nbytes, op=MPI.MAX)
    return {
        "ranks": comm.size,
        "cells": 6 * n**3,
        "mesh_bytes": comm.allreduce(mesh_bytes, op=MPI.MAX),
        "surface_vertices": g.num_vertices,
        "surface_faces": len(g.faces),
        "event_s": t_event.seconds,
        "step_s": t_step.seconds,
        "surface_map_s": t_map.seconds,
        "first_gather_s": t_first.seconds,
        "first_gather_bytes": first_bytes,
        "gather_s": min(steps),
        "gather_bytes": step_bytes,
        "summary": body.summary(),
    }


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    n = 8 if args.quick else 26
    comm = MPI.COMM_WORLD
    if is_child():
        report_to_parent(comm, measure(n))
        return
    if comm.size != 1:
        raise SystemExit("run this benchmark serially; it starts its own 2-rank run")
    one = measure(n)
    two = run_on_ranks(__file__, sys.argv[1:])
    params = {
        "one_rank": one,
        "two_ranks": two,
        "same_surface": all(one[k] == two[k] for k in ("surface_vertices", "surface_faces"))
        and one["summary"] == two["summary"],
    }
    params["gather_over_step_1_rank"] = one["gather_s"] / one["step_s"]
    params["first_gather_over_event_2_ranks"] = two["first_gather_s"] / two["event_s"]
    params["gathered_bytes_over_mesh_bytes"] = two["first_gather_bytes"] / two["mesh_bytes"]
    emit(
        "collision_gather_vs_step",
        value=two["gather_s"],
        baseline=two["step_s"],
        target=0.1,
        params=params,
        notes="value: allgather of the surface positions to every rank (2 ranks) [s]; "
        "baseline: one explicit dynamics step on the same body (2 ranks) [s]",
    )


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
