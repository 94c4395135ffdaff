"""The figure-1 scene of the benchmarks: ``demos/demo_figure1.py``'s notched slab torn
by stress-driven ductile fracture, explicit in time (the paper's Newmark scheme).

A slab ``2 x 1 x 0.2`` m of ``6 n (n/2) max(n/10, 1)`` tetrahedra (n = 112: 414K;
the paper's figure 1 has 380K) with a notch from the left face at mid-height, pulled
apart by grips on its top and bottom faces (the body starts with their linear velocity
field); neo-Hookean elasticity on ``Fe = F Fp^-1`` with Hencky plasticity; the fracture
test (:class:`~vnode_dolfinx.fracture.SceneFracture`) after every step. Used by
``bench_figure1_frame.py`` and ``bench_fracture_step_share.py``.
"""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "demos"))
from demo_figure1 import BIAS, FRAME, THRESHOLD, slab_cells
from demo_figure1 import make_scene as _demo_scene

__all__ = ["BIAS", "FRAME", "THRESHOLD", "make_scene", "measure", "peak_memory_mb", "slab_cells"]


def make_scene(comm, n: int, cfl: float = 0.5):
    """The demo's scene of size ``n`` (collective): ``(scene, fracture component)``."""
    scene, frac, _ = _demo_scene(comm, n, cfl)
    return scene, frac


def peak_memory_mb() -> float:
    """This process's peak resident memory [MB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(n: int, steps: int, warm: int = 1) -> dict:
    """Run ``warm`` + ``steps`` steps of the scene of size ``n`` on COMM_WORLD and
    report per-step stage times (max over ranks), the step size and what broke."""
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    scene, frac = make_scene(comm, n)
    setup = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    for _ in range(warm):
        scene.step()
    scene.timings.clear()
    dts = []
    t0 = time.perf_counter()
    for _ in range(steps):
        dts.append(scene.step().dt)
    wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    stages = {k: comm.allreduce(v, op=MPI.MAX) / steps for k, v in scene.timings.items()}
    s = scene.body.summary()
    mem = comm.gather(peak_memory_mb(), root=0)
    dt = float(np.mean(dts))
    return {
        "n": n,
        "ranks": comm.size,
        "cells": slab_cells(n),
        "setup_s": setup,
        "steps": steps,
        "step_s": wall / steps,
        "stage_s_per_step": stages,
        "dt": dt,
        "steps_per_frame": FRAME / dt,
        "frame_s": FRAME / dt * wall / steps,
        "fracture_events": len(frac.events),
        "cut_cells": int(s["cut_cells"]),
        "fragments": int(s["fragments"]),
        "peak_memory_mb": mem if comm.rank == 0 else None,
    }
