"""Benchmark: the block drop with stress-driven fracture and self-collision (issue 17).

A block of 6 x 2 x 2 cubes (144 tetrahedra, 0.6 x 0.2 x 0.2 m, soft neo-Hookean
rubber) falls at ``--speed`` onto a frictional ground plane under gravity, with the
paper's Newmark scheme, ``SceneFracture`` (tensile threshold ``--threshold``,
initiation budget 1, every other fracture option at its default, passed explicitly)
and a ``SelfCollider(thickness=1e-3, check=True)``: after every step the saved
collision surface is checked with the exact intersection test.

It records, per step: the intersecting pairs of the saved surface, ignored faces,
step length, cut cells, faces parted at a new surface, seconds of the step and of the
collider. The value is the mean seconds per step of this scene; the baseline the same
block and drop without fracture and self-collision (ground contact only); also the
share of the collider in each step, the most intersections at any step (and the
intersections of every step), the share of every stage of the scene
(``Scene.timings``) and the smallest step over the uncut CFL step. ``--steps``
(default: until ``t = 2 s``).

    .venv/bin/python benchmarks/bench_shatter.py [--quick] [--threshold 2e3] [--steps N]
"""

from __future__ import annotations

import argparse
import json
import time

from mpi4py import MPI

import numpy as np
from _harness import emit, out_dir

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.collisions.obstacles import Plane
from vnode_dolfinx.collisions.rigid import RigidCollider
from vnode_dolfinx.collisions.self_scene import SelfCollider
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import NeoHookean

SIZE = (0.6, 0.2, 0.2)
CELLS = (6, 2, 2)
HEIGHT = 0.02
MATERIAL = NeoHookean(E=2.0e5, nu=0.3, density=1000.0)


def scene_of(comm, threshold: float | None, speed: float):
    """``(scene, collider)``: the block drop; ``threshold`` None: no fracture and no
    self-collision (the baseline)."""
    x, tets = box_simplices(
        CELLS, lower=(0.0, 0.0, HEIGHT), upper=(SIZE[0], SIZE[1], HEIGHT + SIZE[2])
    )
    root = comm.rank == 0
    body = CutBody.from_arrays(comm, x if root else None, tets if root else None)
    collider = fracture = None
    if threshold is not None:
        fracture = SceneFracture(Fracture(body.local.parent, threshold, initiation_budget=1))
        collider = SelfCollider(thickness=1e-3, check=True)
    scene = Scene(
        body,
        MATERIAL,
        PaperNewmark(cfl=0.5),
        loads=[Gravity((0.0, 0.0, -9.81))],
        obstacles=[RigidCollider([Plane((0, 0, 0), (0, 0, 1))], friction=0.5)],
        self_collision=collider,
        fracture=fracture,
    )
    scene.system.arr(scene.system.v)[:] = [0.0, 0.0, -speed]
    return scene, collider


def run(scene, collider, steps: int, t_end: float):
    """Step until ``steps`` steps or ``t_end``; per-step rows."""
    rows = []
    dt0 = scene.integrator.suggested_dt(scene.system)
    for _ in range(steps):
        if scene.system.t >= t_end:
            break
        t = scene.system.t
        t0 = time.perf_counter()
        scene.step()
        row = {"t": scene.system.t, "dt": scene.system.t - t, "seconds": time.perf_counter() - t0}
        if collider is not None:
            st = collider.stats
            row.update(
                intersections=st.intersections,
                ignored=st.ignored,
                parted_faces=st.offset_faces,
                untangle_pairs=st.untangle_pairs,
                collider_seconds=st.seconds,
                cut_cells=int(scene.body.summary()["cut_cells"]),
            )
        rows.append(row)
    return rows, dt0


def stage_share(timings: dict) -> dict:
    """Share of each stage of ``Scene.timings`` in the step time (this rank): the
    ``"collisions"`` stage runs inside ``"integrator"`` (the paper's Newmark calls the
    colliders), so it is left out of the total and ``"integrator"`` is given without it."""
    t = dict(timings)
    if "collisions" in t and "integrator" in t:
        t["integrator"] -= t["collisions"]
    total = sum(t.values()) or 1.0
    return {k: v / total for k, v in sorted(t.items())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="30 steps (through the first cuts)")
    parser.add_argument("--threshold", type=float, default=1.5e4, help="tensile threshold [Pa]")
    parser.add_argument("--speed", type=float, default=3.0, help="drop speed [m/s]")
    parser.add_argument("--steps", type=int, default=None, help="step limit")
    parser.add_argument("--t-end", type=float, default=2.0, help="end time [s]")
    args = parser.parse_args()
    comm = MPI.COMM_WORLD
    steps = args.steps if args.steps is not None else (30 if args.quick else 10**7)
    scene, collider = scene_of(comm, args.threshold, args.speed)
    rows, dt0 = run(scene, collider, steps, args.t_end)
    base, _ = scene_of(comm, None, args.speed)
    base_rows, _ = run(base, None, len(rows), args.t_end)
    per_step = float(np.mean([r["seconds"] for r in rows]))
    base_step = float(np.mean([r["seconds"] for r in base_rows]))
    share = [r["collider_seconds"] / r["seconds"] for r in rows if r["seconds"] > 0]
    params = {
        "threshold": args.threshold,
        "speed": args.speed,
        "steps": len(rows),
        "t_end": scene.system.t,
        "cells": int(np.prod(CELLS)) * 6,
        "max_intersections_any_step": max(r["intersections"] for r in rows),
        "steps_with_intersections": sum(r["intersections"] != 0 for r in rows),
        "max_ignored": max(r["ignored"] for r in rows),
        "cut_cells": rows[-1]["cut_cells"],
        "uncut_dt": dt0,
        "min_dt_over_uncut_dt": min(r["dt"] for r in rows) / dt0,
        "collider_share_mean": float(np.mean(share)),
        "collider_share_max": float(np.max(share)),
        "intersections_per_step": [int(r["intersections"]) for r in rows],
        "stage_share": stage_share(scene.timings),
        "ranks": comm.size,
    }
    name = f"shatter_{args.threshold:g}"
    emit(
        name,
        value=per_step,
        baseline=base_step,
        target=10.0,
        params=params,
        notes="seconds per step of the block drop with fracture and self-collision, "
        "against the same drop without either",
    )
    if comm.rank == 0:
        path = out_dir() / f"{name}_steps.json"
        path.write_text(json.dumps(rows) + "\n")


if __name__ == "__main__":
    main()
