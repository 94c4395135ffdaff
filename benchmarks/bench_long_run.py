"""Long run: a tiny scene with fracture and collisions for 10,000 steps, no memory growth.

A block of 18 tetrahedra is thrown spinning onto a frictional ground plane (the
paper's explicit Newmark scheme, gravity, a ``RigidCollider``, a ``SelfCollider``
between the pieces) and breaks on impact (``SceneFracture``, Rankine with a small
initiation budget). It is stepped 10,000 times (``--quick``: 400).

``long_run_memory`` value: resident memory [MB] at the end (the largest over the
ranks, after ``gc.collect()``); baseline: the same after step 100 (when every form is
compiled and every cache warm). The target ratio 1.10 is the acceptance of issue 19:
at most 10 % growth over the run. The record's params hold the steps, the fracture
events, the fragments, the contact impulses and whether every displacement and
velocity stayed finite (checked every 100 steps and at the end; a NaN stops the run
with ``met`` false).
"""

from __future__ import annotations

import gc
import os
import sys
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import emit, parse_args

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.collisions import Plane, RigidCollider, SelfCollider
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import NeoHookean

SIZE = (0.3, 0.1, 0.1)  # block [m]
CELLS = (3, 1, 1)  # cubes per direction (6 tetrahedra each)
HEIGHT = 0.01  # initial gap to the ground [m]
SPEED = 1.0  # initial downward speed [m/s]
SPIN = (0.0, 3.0, 0.0)  # initial angular velocity [rad/s]
MATERIAL = NeoHookean(E=2.0e5, nu=0.3, density=1000.0)  # soft rubber
TENSILE = 5.0e3  # Rankine threshold [Pa]
THICKNESS = 1e-3  # self-collision proximity [m]


def resident_mb() -> float:
    """This process's resident memory [MB] (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def scene(comm):
    x, tets = box_simplices(
        CELLS, lower=(0.0, 0.0, HEIGHT), upper=(SIZE[0], SIZE[1], HEIGHT + SIZE[2])
    )
    body = CutBody.from_arrays(comm, x, tets)
    fracture = SceneFracture(Fracture(body.local.parent, TENSILE, initiation_budget=1))
    sc = Scene(
        body,
        MATERIAL,
        PaperNewmark(cfl=0.5),
        loads=[Gravity((0.0, 0.0, -9.81))],
        obstacles=[RigidCollider([Plane((0, 0, 0), (0, 0, 1))], friction=0.5)],
        self_collision=SelfCollider(thickness=THICKNESS),
        fracture=fracture,
    )
    centre = np.array(SIZE) / 2 + [0.0, 0.0, HEIGHT]
    X = sc.system.kin.X
    sc.system.arr(sc.system.v)[:] = np.cross(SPIN, X - centre) + [0.0, 0.0, -SPEED]
    return sc, fracture


def finite(comm, sc) -> bool:
    s = sc.system
    ok = bool(np.isfinite(s.arr(s.u)).all() and np.isfinite(s.arr(s.v)).all())
    return bool(comm.allreduce(ok, op=MPI.LAND))


def main(argv=None) -> dict:
    args = parse_args("long run with fracture and collisions: memory growth, NaN", argv)
    comm = MPI.COMM_WORLD
    steps = 400 if args.quick else 10_000
    sc, fracture = scene(comm)
    t0 = time.perf_counter()
    base = end = None
    ok = True
    done = 0
    for k in range(1, steps + 1):
        sc.step()
        done = k
        if k == 100 or k == steps:
            gc.collect()
            mb = comm.allreduce(resident_mb(), op=MPI.MAX)
            base, end = (mb, end) if k == 100 else (base, mb)
        if k % 100 == 0 or k == steps:
            ok = finite(comm, sc)
            if not ok:
                break
        if k % 1000 == 0 and comm.rank == 0:
            print(
                f"[long_run] step {k} of {steps}, {len(fracture.events)} fracture events, "
                f"{time.perf_counter() - t0:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    seconds = time.perf_counter() - t0
    if end is None:  # stopped early on a NaN
        gc.collect()
        end = comm.allreduce(resident_mb(), op=MPI.MAX)
    base = end if base is None else base
    return emit(
        "long_run_memory",
        value=end,
        baseline=base,
        target=1.10 if ok else 0.0,
        params={
            "steps": done,
            "finite": ok,
            "fracture_events": len(fracture.events),
            "fragments": int(sc.body.summary()["fragments"]),
            "t_end": float(sc.system.t),
            "seconds": round(seconds, 1),
            "ms_per_step": round(1e3 * seconds / max(done, 1), 2),
        },
        unit="MB",
        notes="resident memory at the end / after step 100 (max over ranks)",
    )


if __name__ == "__main__":
    main()
