"""The figure-1 style scene of the benchmarks: a notched slab torn by stress-driven
ductile fracture, explicit in time (the paper's Newmark scheme).

A slab ``2 x 1 x 0.2`` m of ``6 n (n/2) max(n/10, 1)`` tetrahedra (n = 108: 385K,
the paper's figure 1 has 380K) with a notch from the left face at mid-height. The top
and bottom faces are gripped and pulled apart at ``PULL`` m/s, and the body starts
with the matching linear velocity field, so it stretches from the first step.
Neo-Hookean elasticity on ``Fe = F Fp^-1`` with Hencky plasticity; the fracture test
(:class:`~vnode_dolfinx.fracture.SceneFracture`) runs after every step on the Cauchy
stress of the elastic part, with a propagation bias that keeps the crack in the notch
plane. Used by ``bench_figure1_frame.py`` and ``bench_fracture_step_share.py``.
"""

from __future__ import annotations

import resource
import time

from mpi4py import MPI

import numpy as np

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import cut_cells_with_planes
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Grip, PaperNewmark, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import HenckyPlasticity, NeoHookean

WIDTH, HEIGHT, THICKNESS = 2.0, 1.0, 0.2  # m
NOTCH = 0.5  # m from the left face
MATERIAL = NeoHookean(E=2.0e6, nu=0.3, density=1000.0)
PLASTICITY = HenckyPlasticity(0.01, 0.2)
THRESHOLD = 6.0e4  # Pa, the first cut of a cell (later cuts: never)
BIAS = 2.0e4  # Pa, beta1
PULL = 1.0  # m/s, each grip
FRAME = 1.0 / 24.0  # s of simulated time per frame


def slab_cells(n: int) -> int:
    """Tetrahedra of the slab of size ``n``."""
    ny = 2 * max(n // 4, 1)
    return 6 * n * ny * max(n // 10, 1)


def make_scene(comm, n: int, cfl: float = 0.5):
    """The scene of size ``n`` (collective). Returns ``(scene, fracture component)``."""
    ny, nz = 2 * max(n // 4, 1), max(n // 10, 1)
    x, c = (None, None)
    if comm.rank == 0:
        x, c = box_tetrahedra((n, ny, nz), (WIDTH, HEIGHT, THICKNESS))
    body = CutBody.from_arrays(comm, x, c)
    y0 = 0.5 * HEIGHT + 0.5 * HEIGHT / ny  # mid-layer: no vertex on the notch plane

    def notch(st):
        xv = st.parent.x[st.parent.cells]
        lay = (xv[:, :, 1].min(axis=1) < y0) & (xv[:, :, 1].max(axis=1) > y0)
        cells = np.flatnonzero(lay & (xv[:, :, 0].mean(axis=1) < NOTCH))
        nrm = np.tile([0.0, 1.0, 0.0], (len(cells), 1))
        return cut_cells_with_planes(st, cells, y0 * nrm, nrm)

    body.apply_cut(notch)
    frac = SceneFracture(
        Fracture(body.local.parent, (THRESHOLD, 1e12, 1e12), beta1=BIAS, initiation_budget=0)
    )
    top = Grip(lambda X: X[:, 1] > HEIGHT - 1e-9, 0.0, velocity=(0.0, PULL, 0.0))
    bottom = Grip(lambda X: X[:, 1] < 1e-9, 0.0, velocity=(0.0, -PULL, 0.0))
    scene = Scene(
        body,
        MATERIAL,
        PaperNewmark(cfl=cfl),
        plasticity=PLASTICITY,
        grips=[top, bottom],
        fracture=frac,
        progress=False,
    )
    sys_ = scene.system
    v = sys_.arr(sys_.v)
    v[:, 1] = PULL * (2.0 * sys_.kin.X[:, 1] / HEIGHT - 1.0)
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
