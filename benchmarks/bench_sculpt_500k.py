"""Sculpting a 500K-tetrahedron block against dolfinx create_mesh (paper figure 10).

``sculpt_500k``: the wall time of ``CutBody.sculpt`` on a block of 499,200
tetrahedra (the level set of ``demos/demo_sculpt.py``, its pedestal indelible): the
cut state, the virtual node algorithm, the new dolfinx mesh (``create_mesh`` with
the keep-in-place partitioner), the numbering, the fragment labels and the counts,
everything the call does. Baseline, in the same run: dolfinx ``create_mesh`` of the
sculpted mesh (the same cells and coordinates, dolfinx's default partitioner).
Both are timed as CPU (process) seconds, best of two, so that a machine shared with
other jobs does not distort the ratio (wall seconds are recorded too).
Target: ratio <= 1.5. The record also holds the peak resident memory of every rank
and, under ``scaling``, the same measurement at 48K, 138K and 258K tetrahedra.

Run: ``python benchmarks/bench_sculpt_500k.py [--quick]`` or under ``mpirun -n 2``;
JSON goes to ``out/bench/sculpt_500k.json``.
"""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "demos"))
from _harness import emit, parse_args
from demo_sculpt import BLOCK, figure, in_pedestal

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.spaces import create_mesh
from vnode_dolfinx.core import CutState
from vnode_dolfinx.core.meshgen import box_tetrahedra

FULL = (40, 40, 52)  # 499,200 tetrahedra
SCALING = [(20, 20, 20), (26, 26, 34), (32, 32, 42)]  # 48,000, 137,904, 258,048
QUICK = (10, 10, 13)  # 7,800


def sculpted_arrays(body: CutBody) -> tuple[np.ndarray, np.ndarray]:
    """This rank's block of the sculpted mesh as ``create_mesh`` takes it: ``cells
    (n_owned_replicas, 4)`` global node ids and ``x (n_owned_nodes, 3)`` the nodes
    this rank owns, in global order."""
    num, topo = body.numbering, body.topology
    cells = num.node_gid[topo.cells[num.owned_replicas]]
    mine = np.flatnonzero(num.node_owned & (num.node_gid >= 0))
    mine = mine[np.argsort(num.node_gid[mine])]
    return cells, topo.x[mine]


def timed(comm, f) -> tuple[float, float]:
    """``(cpu, wall)`` seconds of ``f()`` (max over ranks; cpu is process time, which
    a loaded machine does not inflate as it does the wall time)."""
    comm.barrier()
    c0, t0 = time.process_time(), time.perf_counter()
    f()
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    return comm.allreduce(cpu, op=MPI.MAX), comm.allreduce(wall, op=MPI.MAX)


def measure(comm, n: tuple[int, int, int]) -> dict:
    """Sculpt the block of ``6 * nx * ny * nz`` tetrahedra and time it against
    ``create_mesh`` of the sculpted mesh, best of two each (the body is reset to its
    uncut state between the two sculpts); sizes, counts, times."""
    x, cells = box_tetrahedra(n, BLOCK) if comm.rank == 0 else (None, None)
    phi = comm.bcast(figure(x) if comm.rank == 0 else None)
    keep = comm.bcast(in_pedestal(x) if comm.rank == 0 else None)
    body = CutBody.from_arrays(comm, x, cells)
    del x, cells
    sculpt = []
    for r in range(2):
        if r:
            body.reset_state(CutState.empty(body.local.parent, eps=body.state.eps))
        sculpt.append(timed(comm, lambda: body.sculpt(phi, indelible=keep)))
    rep_cells, rep_x = sculpted_arrays(body)
    cm = [timed(comm, lambda: create_mesh(comm, rep_cells, rep_x)) for _ in range(2)]
    s = body.summary()
    (sc, sw), (cc, cw) = min(sculpt), min(cm)
    return {
        "num_cells": body.local.num_global_cells,
        "replicas": s["replicas"],
        "nodes": s["nodes"],
        "cut_cells": s["cut_cells"],
        "sculpt_cpu_s": sc,
        "create_mesh_cpu_s": cc,
        "ratio": sc / cc,
        "sculpt_wall_s": sw,
        "create_mesh_wall_s": cw,
    }


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    comm = MPI.COMM_WORLD
    sizes = [QUICK] if args.quick else SCALING + [FULL]
    rows = [measure(comm, n) for n in sizes]
    peak = comm.allgather(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    last = rows[-1]
    emit(
        "sculpt_500k",
        last["sculpt_cpu_s"],
        last["create_mesh_cpu_s"],
        1.5,
        {
            **{k: last[k] for k in ("num_cells", "replicas", "nodes", "cut_cells")},
            "peak_rss_mb_per_rank": [round(p, 1) for p in peak],
            "scaling": rows,
        },
        notes="value: CPU seconds of CutBody.sculpt of the block (cut state, virtual node "
        "algorithm, dolfinx mesh, numbering, counts); baseline: CPU seconds of dolfinx "
        "create_mesh of the sculpted mesh (same cells and coordinates), same run, best of "
        "two each; scaling: the same (and wall seconds) at every size",
    )


if __name__ == "__main__":
    main()
