"""Benchmarks of a whole topology event on the dolfinx bridge (issue: dolfinx bridge).

1. ``bridge_event_vs_uncut``: a planar cut through a box of about 384K tetrahedra:
   rebuild (virtual node algorithm + create_mesh), exact transfer of the
   displacement, assemble and solve (CG + GAMG), against the same assemble and solve
   on the uncut mesh, in the same run. Target: ratio <= 1.15 and at most 3 more CG
   iterations (in ``params``).
2. ``bridge_parallel_speedup``: rebuild plus solve on 1 rank over the same on 2
   ranks (the script re-runs itself under ``mpirun -n 2``). Target: >= 1.6.
3. ``bridge_rank_memory``: peak memory (max RSS) of rank 0 over rank 1 under
   ``mpirun -n 2``. Target: <= 1.3 (no rank gathers the mesh).

    .venv/bin/python benchmarks/bench_bridge_event.py [--quick]
"""

from __future__ import annotations

import resource
import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import emit, is_child, parse_args, report_to_parent, run_on_ranks, timer

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import Grip, solve_quasistatic
from vnode_dolfinx.core.meshgen import box_tetrahedra

E, NU = 1.0e6, 0.3
GRIPS = [Grip(lambda x: x[:, 0] < 1e-9, 0.0), Grip(lambda x: x[:, 0] > 1 - 1e-9, [0.01, 0.0, 0.0])]
PLANE = ([0.5013, 0.5, 0.5], [0.2, 1.0, 0.05])  # along the pull: two pieces, both held


def event(n: int) -> dict:
    """Times of one uncut solve and one cut event on an n^3 x 6 box (collective)."""
    comm = MPI.COMM_WORLD
    x, c = box_tetrahedra(n) if comm.rank == 0 else (None, None)
    body = CutBody.from_arrays(comm, x, c)
    solve_quasistatic(body, E, NU, GRIPS)  # warm-up: form compilation, caches
    with timer(comm) as t_uncut:
        r0 = solve_quasistatic(body, E, NU, GRIPS)
    with timer(comm) as t_rebuild:
        tr = body.cut_plane(*PLANE)
    with timer(comm) as t_transfer:
        tr(r0.u)
    with timer(comm) as t_solve:
        r1 = solve_quasistatic(body, E, NU, GRIPS)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return {
        "cells": 6 * n**3,
        "uncut": t_uncut.seconds,
        "rebuild": t_rebuild.seconds,
        "transfer": t_transfer.seconds,
        "solve_cut": t_solve.seconds,
        "it_uncut": r0.iterations,
        "it_cut": r1.iterations,
        "rss_kib": comm.gather(rss, root=0),
        "ranks": comm.size,
        "summary": body.summary(),
    }


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    n = 12 if args.quick else 40
    comm = MPI.COMM_WORLD
    if is_child():
        report_to_parent(comm, event(n))
        return
    if comm.size != 1:
        raise SystemExit("run this benchmark serially; it starts its own 2-rank run")
    one = event(n)
    event_time = one["rebuild"] + one["transfer"] + one["solve_cut"]
    emit(
        "bridge_event_vs_uncut",
        event_time,
        one["uncut"],
        1.15,
        {
            "cells": one["cells"],
            "iterations_uncut": one["it_uncut"],
            "iterations_cut": one["it_cut"],
            "extra_iterations": one["it_cut"] - one["it_uncut"],
            "rebuild_s": one["rebuild"],
            "transfer_s": one["transfer"],
            "topology": one["summary"],
        },
        notes="value: rebuild + transfer + assemble + solve after a cut; baseline: "
        "assemble + solve of the uncut mesh",
    )
    two = run_on_ranks(__file__, sys.argv[1:])
    t1 = one["rebuild"] + one["solve_cut"]
    t2 = two["rebuild"] + two["solve_cut"]
    emit(
        "bridge_parallel_speedup",
        t1 / t2,
        1.0,
        1.6,
        {
            "cells": one["cells"],
            "one_rank_s": t1,
            "two_ranks_s": t2,
            "same_topology": one["summary"] == two["summary"],
        },
        better="higher",
        unit="x",
        notes="value: (rebuild + solve on 1 rank) / (the same on 2 ranks)",
    )
    r0, r1 = two["rss_kib"]
    emit(
        "bridge_rank_memory",
        r0 / 1024.0,
        r1 / 1024.0,
        1.3,
        {"cells": one["cells"]},
        unit="MiB",
        notes="peak RSS of rank 0 (value) and rank 1 (baseline) under mpirun -n 2",
    )


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
