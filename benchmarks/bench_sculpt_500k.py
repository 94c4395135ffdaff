"""Sculpting a 500K-tetrahedron block against dolfinx create_mesh (paper figure 10).

``sculpt_500k``: the wall time of ``CutBody.sculpt`` on a block of 499,200
tetrahedra (the level set of ``demos/demo_sculpt.py``, its pedestal indelible): the
cut state, the virtual node algorithm, the new dolfinx mesh (``create_mesh`` with
the keep-in-place partitioner), the numbering, the fragment labels and the counts,
everything the call does. Baseline, in the same run: dolfinx ``create_mesh`` of the
sculpted mesh (the same cells and coordinates, dolfinx's default partitioner).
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


def measure(comm, n: tuple[int, int, int]) -> dict:
    """Sculpt the block of ``6 * nx * ny * nz`` tetrahedra once and time it against
    ``create_mesh`` of the sculpted mesh (best of two); sizes, counts, peak memory."""
    x, cells = box_tetrahedra(n, BLOCK) if comm.rank == 0 else (None, None)
    phi = comm.bcast(figure(x) if comm.rank == 0 else None)
    keep = comm.bcast(in_pedestal(x) if comm.rank == 0 else None)
    body = CutBody.from_arrays(comm, x, cells)
    del x, cells
    comm.barrier()
    t0 = time.perf_counter()
    body.sculpt(phi, indelible=keep)
    t_sculpt = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    rep_cells, rep_x = sculpted_arrays(body)
    t_cm = []
    for _ in range(2):
        comm.barrier()
        t0 = time.perf_counter()
        msh = create_mesh(comm, rep_cells, rep_x)
        t_cm.append(comm.allreduce(time.perf_counter() - t0, op=MPI.MAX))
        del msh
    s = body.summary()
    return {
        "num_cells": body.local.num_global_cells,
        "replicas": s["replicas"],
        "nodes": s["nodes"],
        "cut_cells": s["cut_cells"],
        "sculpt_s": t_sculpt,
        "create_mesh_s": min(t_cm),
        "ratio": t_sculpt / min(t_cm),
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
        last["sculpt_s"],
        last["create_mesh_s"],
        1.5,
        {
            **{k: last[k] for k in ("num_cells", "replicas", "nodes", "cut_cells")},
            "peak_rss_mb_per_rank": [round(p, 1) for p in peak],
            "scaling": rows,
        },
        notes="value: CutBody.sculpt of the block (cut state, virtual node algorithm, "
        "dolfinx mesh, numbering, counts); baseline: dolfinx create_mesh of the sculpted "
        "mesh (same cells and coordinates), same run; scaling: the same at smaller sizes",
    )


if __name__ == "__main__":
    main()
