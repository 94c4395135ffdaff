"""Seconds per frame of the figure-1 scene: a notched slab torn by stress-driven
ductile fracture (``benchmarks/_figure1.py``), on 1 and 2 ranks.

``figure1_frame`` value: seconds per frame (1/24 s of simulated time) on 2 ranks at
the paper's 380K tetrahedra, extrapolated from the sizes run with the growth law
fitted to them. At each size the frame is the wall time per step over ``steps`` steps
after a warm-up step (integrator, fracture test after every step, rebuilds after
fracture events, step estimates) times the steps a frame takes at the scene's CFL
step. Baseline: the paper's figure 1, about 1,200 s per frame at 380K tetrahedra
(Molino et al. 2004, section 9). Target ratio <= 0.05 (60 s per frame).

The frame cost at each size, on 1 and 2 ranks, is fitted with ``a N^b`` (least squares
on the logs) and extrapolated to 380K and 1.5M tetrahedra; ``params`` holds the
measured rows (sizes, stage times per step, steps per frame, frame seconds), the
2-rank speedup at each size and each rank's peak resident memory. Default sizes
n = 24, 40, 64 (3.5K, 19K and 74K tetrahedra; a few minutes on 2 shared cores);
``--quick``: n = 12 and 16, 3 steps.

    .venv/bin/python benchmarks/bench_figure1_frame.py [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _figure1 import measure, slab_cells
from _harness import emit, is_child, parse_args, report_to_parent, run_on_ranks

PAPER_FRAME_S = 1200.0  # s per frame, figure 1 (380K tetrahedra)
PAPER_CELLS = 380_000


def sizes(quick: bool):
    return ((12, 16), 3) if quick else ((24, 40, 64), 10)


def run_all(quick: bool) -> list[dict]:
    ns, steps = sizes(quick)
    return [measure(n, steps) for n in ns]


def fit(rows: list[dict]) -> dict:
    """``frame_s = a cells^b`` fitted on the logs; with one size, b = 4/3 assumed
    (cost per step linear in the cells, steps per frame growing as cells^1/3)."""
    N = np.array([r["cells"] for r in rows], dtype=float)
    T = np.array([r["frame_s"] for r in rows], dtype=float)
    if len(N) > 1:
        b, loga = np.polyfit(np.log(N), np.log(T), 1)
    else:
        b = 4.0 / 3.0
        loga = np.log(T[0]) - b * np.log(N[0])
    at = lambda n: float(np.exp(loga) * n**b)  # noqa: E731
    return {
        "exponent": float(b),
        "frame_s_at_380K": at(PAPER_CELLS),
        "frame_s_at_1_5M": at(1.5e6),
    }


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    comm = MPI.COMM_WORLD
    if is_child():
        report_to_parent(comm, {"rows": run_all(args.quick)})
        return
    if comm.size != 1:
        raise SystemExit("run this benchmark serially; it starts its own 2-rank run")
    one = run_all(args.quick)
    two = run_on_ranks(__file__, sys.argv[1:], ranks=2)["rows"]
    f1, f2 = fit(one), fit(two)
    last1, last2 = one[-1], two[-1]
    speedup = [a["step_s"] / b["step_s"] for a, b in zip(one, two)]
    mem2 = last2["peak_memory_mb"]
    emit(
        "figure1_frame",
        value=f2["frame_s_at_380K"],
        baseline=PAPER_FRAME_S,
        target=0.05,
        params={
            "largest_cells_run": last2["cells"],
            "frame_s_two_ranks_largest_run": last2["frame_s"],
            "one_rank": one,
            "two_ranks": two,
            "fit_one_rank": f1,
            "fit_two_ranks": f2,
            "speedup_two_ranks": speedup,
            "frame_s_one_rank": last1["frame_s"],
            "peak_memory_mb_two_ranks": mem2,
            "rank0_over_rank1_memory": mem2[0] / mem2[1] if mem2 and len(mem2) > 1 else None,
            "paper_cells": PAPER_CELLS,
            "sizes_cells": [slab_cells(r["n"]) for r in one],
        },
        notes="value: seconds per frame (1/24 s simulated) on 2 ranks at 380K tetrahedra, "
        "extrapolated with the growth law fitted to the sizes run (params.two_ranks, "
        "fit_two_ranks); baseline: the paper's ~1,200 s per frame at 380K tetrahedra",
    )


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
