"""A brittle block dropped on the ground: fracture and self-collision together.

The scene of issue 17's report, built from the public API only: a block of
tetrahedra (``box_tetrahedra``) falls onto a frictional ground plane
(``RigidCollider``) with stress-driven fracture (``SceneFracture`` over a Rankine
``Fracture``) and self-collision of its material surface (``SelfCollider`` with the
exact intersection test of the saved surface after every step), integrated with the
paper's Newmark scheme. Measured per step: the intersecting triangle pairs of the
saved collision surface, the ignored faces, the time step, the cut cells and
fragments, and the wall time of every stage of the scene (``Scene.timings``).

Every fracture option is passed explicitly (threshold, initiation budget, smoothing),
so the figures do not move when the library's defaults do. Collective.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from mpi4py import MPI

import numpy as np

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.collisions.obstacles import Plane
from vnode_dolfinx.collisions.rigid import RigidCollider
from vnode_dolfinx.collisions.self_scene import SelfCollider
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import NeoHookean

__all__ = ["DropResult", "DropSetup", "run_block_drop"]


@dataclass(frozen=True)
class DropSetup:
    """The block drop (SI units).

    Attributes:
        cubes: cubes per direction (6 tetrahedra each; (4, 3, 2): 144 tetrahedra).
        size: the block [m]; height: its initial gap to the ground [m]; speed: its
            initial downward speed [m/s].
        young, poisson, density: neo-Hookean material.
        threshold: Rankine threshold of a first cut [Pa] (second and third cuts: 10x).
        initiation_budget: cracks that may start (``Fracture(initiation_budget=)``).
        thickness: self-collision proximity [m].
        steps: time steps to run.
    """

    cubes: tuple[int, int, int] = (4, 3, 2)
    size: tuple[float, float, float] = (0.4, 0.3, 0.2)
    height: float = 0.01
    speed: float = 2.0
    young: float = 2.0e5
    poisson: float = 0.3
    density: float = 1000.0
    threshold: float = 1.5e4
    initiation_budget: int = 1
    thickness: float = 1e-3
    steps: int = 40


@dataclass
class DropResult:
    """What the drop measured (equal on all ranks, except the timings: rank 0's).

    Attributes:
        setup: the :class:`DropSetup`; ranks: MPI ranks.
        rows: one dict per step: ``step``, ``t`` [s], ``dt`` [s], ``intersections``
            (pairs in the saved surface), ``ignored`` (faces), ``cut_cells``,
            ``fragments``, ``seconds`` (wall time of the step).
        timings: wall seconds per stage of the scene (``Scene.timings``), rank 0.
        seconds: wall time of the run [s].
    """

    setup: DropSetup
    ranks: int
    rows: list[dict]
    timings: dict
    seconds: float

    def summary(self) -> dict:
        """Scalars: most intersections, steps with any, smallest and first step,
        final cut cells and fragments, seconds per step and per stage."""
        dts = [r["dt"] for r in self.rows]
        n = max(len(self.rows), 1)
        return dict(
            cells=6 * int(np.prod(self.setup.cubes)),
            threshold_pa=self.setup.threshold,
            ranks=self.ranks,
            steps=len(self.rows),
            max_intersections=max((r["intersections"] for r in self.rows), default=0),
            steps_with_intersections=sum(r["intersections"] > 0 for r in self.rows),
            max_ignored=max((r["ignored"] for r in self.rows), default=0),
            first_dt=dts[0] if dts else np.nan,
            min_dt=min(dts) if dts else np.nan,
            cut_cells=self.rows[-1]["cut_cells"] if self.rows else 0,
            fragments=self.rows[-1]["fragments"] if self.rows else 1,
            seconds_per_step=self.seconds / n,
            **{f"s_per_step_{k.replace(' ', '_')}": v / n for k, v in self.timings.items()},
        )


def run_block_drop(comm: MPI.Comm, setup: DropSetup | None = None) -> DropResult:
    """Drop the block for ``setup.steps`` steps (collective).

    Returns:
        The :class:`DropResult`.
    """
    setup = DropSetup() if setup is None else setup
    t0 = time.perf_counter()
    lower = (0.0, 0.0, setup.height)
    x, tets = box_tetrahedra(setup.cubes, setup.size)
    x = x + np.asarray(lower)
    root = comm.rank == 0
    body = CutBody.from_arrays(comm, x if root else None, tets if root else None)
    T = setup.threshold
    fracture = SceneFracture(
        Fracture(
            body.local.parent,
            (T, 10.0 * T, 10.0 * T),
            compressive_threshold=None,
            passes=4,
            initiation_budget=setup.initiation_budget,
        )
    )
    collider = SelfCollider(thickness=setup.thickness, check=True)
    scene = Scene(
        body,
        NeoHookean(E=setup.young, nu=setup.poisson, density=setup.density),
        PaperNewmark(cfl=0.5),
        loads=[Gravity((0.0, 0.0, -9.81))],
        obstacles=[RigidCollider([Plane((0, 0, 0), (0, 0, 1))], friction=0.5)],
        self_collision=collider,
        fracture=fracture,
        progress=False,
    )
    scene.system.arr(scene.system.v)[:] = [0.0, 0.0, -setup.speed]
    rows = []
    for _ in range(setup.steps):
        t_before = scene.system.t
        s0 = time.perf_counter()
        scene.step()
        s = body.summary()
        hist = collider.stats.history
        rows.append(
            dict(
                step=scene.system.step_count,
                t=scene.system.t,
                dt=scene.system.t - t_before,
                intersections=int(hist[-1]["intersections"]) if hist else 0,
                ignored=int(hist[-1]["ignored"]) if hist else 0,
                cut_cells=int(s["cut_cells"]),
                fragments=int(s["fragments"]),
                seconds=comm.allreduce(time.perf_counter() - s0, op=MPI.MAX),
            )
        )
    timings = comm.bcast(dict(scene.timings), root=0)
    seconds = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    return DropResult(setup=setup, ranks=comm.size, rows=rows, timings=timings, seconds=seconds)
