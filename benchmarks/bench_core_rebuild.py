"""Benchmarks of the virtual node core (issue: virtual node algorithm core).

Three figures, each next to a baseline measured in the same run:

1. ``vna_vs_create_mesh``: rebuild (virtual node algorithm) after a planar cut through
   a box of about 384K tetrahedra, against dolfinx ``create_mesh`` on the same replica
   mesh (one rank). Target: ratio <= 0.3.
2. ``vna_locality``: on the same mesh, a cut touching about 1 % of the cells against
   one touching about half of them. Target: ratio <= 0.1.
3. ``vna_time_per_cell``: time per cell of a rebuild whose cut touches a fixed
   fraction of the cells, from about 50K to 1.3M tetrahedra; value = largest relative
   deviation from the mean. Target: <= 0.3.

Run: ``python benchmarks/bench_core_rebuild.py [--quick]``; JSON goes to stdout and
``out/bench/<name>.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import emit, parse_args

from vnode_dolfinx.core import CutState, ParentMesh, build_topology, cut_level_set, cut_plane
from vnode_dolfinx.core.meshgen import box_tetrahedra


def best_of(f, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def parent_box(n: int) -> ParentMesh:
    parent = ParentMesh.from_arrays(*box_tetrahedra(n))
    _ = (parent.vertex_cells, parent.facet_local)  # one-time adjacency, part of the parent
    return parent


def bench_vs_create_mesh(n: int) -> None:
    from mpi4py import MPI

    from vnode_dolfinx.bridge.spaces import create_mesh

    parent = parent_box(n)
    state = cut_plane(CutState.empty(parent), [0.5013, 0.5, 0.5], [1.0, 0.1, 0.05])
    t_vna = best_of(lambda: build_topology(state))
    topo = build_topology(state)
    t_cm = best_of(lambda: create_mesh(MPI.COMM_SELF, topo.cells, topo.x), repeat=2)
    emit(
        "vna_vs_create_mesh",
        t_vna,
        t_cm,
        0.3,
        {
            "num_cells": parent.num_cells,
            "replicas": topo.num_replicas,
            "cut_cells": len(state.cut_cells),
        },
        notes="value: virtual node algorithm after a planar cut; baseline: dolfinx "
        "create_mesh of the same replica mesh on one rank",
    )


def bench_locality(n: int) -> None:
    parent = parent_box(n)
    x = parent.x
    small = cut_level_set(
        CutState.empty(parent), np.linalg.norm(x - [0.5013, 0.4987, 0.5021], axis=1) - 0.17
    )
    waves = 0.5 * n  # sheets close enough to cross about half of the cells
    half = cut_level_set(
        CutState.empty(parent), np.sin(np.pi * waves * x[:, 0] + 0.3) + 1e-3 * x[:, 1]
    )
    t_small = best_of(lambda: build_topology(small))
    t_half = best_of(lambda: build_topology(half), repeat=2)
    emit(
        "vna_locality",
        t_small,
        t_half,
        0.1,
        {
            "num_cells": parent.num_cells,
            "small_fraction": len(small.cut_cells) / parent.num_cells,
            "half_fraction": len(half.cut_cells) / parent.num_cells,
        },
        notes="value: rebuild after a cut touching about 1 % of the cells; baseline: "
        "one touching about half of them, same mesh",
    )


def bench_time_per_cell(sizes: list[int]) -> None:
    per_cell = []
    cells = []
    for n in sizes:
        parent = parent_box(n)
        phi = np.sin(np.pi * 0.2 * n * parent.x[:, 0] + 0.3) + 1e-3 * parent.x[:, 1]
        state = cut_level_set(CutState.empty(parent), phi)
        t = best_of(lambda: build_topology(state), repeat=2)
        per_cell.append(t / parent.num_cells)
        cells.append(parent.num_cells)
    per_cell = np.array(per_cell)
    dev = float(np.max(np.abs(per_cell / per_cell.mean() - 1.0)))
    emit(
        "vna_time_per_cell",
        dev,
        1.0,
        0.3,
        {"num_cells": cells, "seconds_per_cell": per_cell.tolist()},
        unit="1",
        notes="value: largest relative deviation of the rebuild time per cell from the "
        "mean over the sizes; baseline 1",
    )


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    if args.quick:
        bench_vs_create_mesh(12)
        bench_locality(16)
        bench_time_per_cell([8, 12, 16])
    else:
        bench_vs_create_mesh(40)  # 384K tetrahedra
        bench_locality(40)
        bench_time_per_cell([20, 30, 40, 60])  # 48K .. 1.3M tetrahedra


if __name__ == "__main__":
    main()
