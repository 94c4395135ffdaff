"""The fracture test's share of a step, in the figure-1 scene (``benchmarks/_figure1.py``).

``fracture_step_share`` value: one full fracture test as the scene runs it after a
step (``SceneFracture``: the Cauchy stress of the elastic part, replicas to parent
cells, 4 smoothing passes, the Rankine test), on a stress near the threshold in every
cell so that no cheap bound skips the work (nothing breaks), on the scene's body at
n = 56 (47K tetrahedra; ``--quick``: n = 12) [s]. Baseline: one step of the scene's
integrator (the paper's explicit Newmark scheme with plasticity) [s]. Target <= 0.25.
Both on 1 rank and on 2 ranks (the value is the 2-rank one); ``params`` also has the
fracture stage per step as the scene really ran it (mostly quiet tests).

    .venv/bin/python benchmarks/bench_fracture_step_share.py [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _figure1 import BIAS, THRESHOLD, make_scene
from _harness import emit, is_child, parse_args, report_to_parent, run_on_ranks

from vnode_dolfinx.fracture import Fracture, fracture_body_step, replicas_to_parent


def measure(n: int, steps: int) -> dict:
    comm = MPI.COMM_WORLD
    scene, frac = make_scene(comm, n)
    scene.step()  # warm: forms compiled, ghost exchange plan built
    scene.timings.clear()
    for _ in range(steps):
        scene.step()
    stages = {k: comm.allreduce(v, op=MPI.MAX) / steps for k, v in scene.timings.items()}
    sys_, body = scene.system, scene.body
    a, b = 0.5 * THRESHOLD, 0.4 * THRESHOLD  # eigenvalues 0.9 T (twice), -0.3 T
    near = np.array([[a, b, -b], [b, a, b], [-b, b, a]])
    sim = np.tile(near, (len(sys_.kin.dofs), 1, 1))
    # the scene's test with the thresholds raised by the bias: the same work (bias
    # included), and the biased stress stays below them (nothing breaks)
    full = Fracture(
        body.local.parent, (THRESHOLD + BIAS, 1e12, 1e12), beta1=BIAS, initiation_budget=0
    )
    best = np.inf
    for _ in range(3):
        comm.Barrier()
        t0 = time.perf_counter()
        sys_.cauchy_stress()  # what SceneFracture computes first (reused from the step)
        tr = fracture_body_step(body, full, replicas_to_parent(body, sim))
        best = min(best, comm.allreduce(time.perf_counter() - t0, op=MPI.MAX))
    return {
        "n": n,
        "ranks": comm.size,
        "cells": int(comm.allreduce(sys_.kin.num_owned_cells)),
        "step_s": stages["integrator"],
        "full_test_s": best,
        "full_test_broke": tr is not None,
        "scene_fracture_s_per_step": stages.get("fracture", 0.0),
        "stage_s_per_step": stages,
        "steps": steps,
    }


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    n, steps = (12, 3) if args.quick else (56, 5)
    comm = MPI.COMM_WORLD
    if is_child():
        report_to_parent(comm, measure(n, steps))
        return
    if comm.size != 1:
        raise SystemExit("run this benchmark serially; it starts its own 2-rank run")
    one = measure(n, steps)
    two = run_on_ranks(__file__, sys.argv[1:], ranks=2)
    emit(
        "fracture_step_share",
        value=two["full_test_s"],
        baseline=two["step_s"],
        target=0.25,
        params={
            "one_rank": one,
            "two_ranks": two,
            "share_one_rank": one["full_test_s"] / one["step_s"],
            "scene_share_one_rank": one["scene_fracture_s_per_step"] / one["step_s"],
            "scene_share_two_ranks": two["scene_fracture_s_per_step"] / two["step_s"],
        },
        notes="value: one full fracture test (stress near the threshold everywhere, "
        "nothing breaks) in the figure-1 scene, 2 ranks [s]; baseline: one integrator "
        "step of the scene, 2 ranks [s]",
    )


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
