"""Fracture as a component of the dynamics :class:`~vnode_dolfinx.dynamics.Scene`.

The scene calls ``fracture(scene)`` after every step, after collisions (paper section
6.2). :class:`SceneFracture` computes the Cauchy stress of every simulation cell from
the dynamics state (``scene.system.cauchy_stress()``: ``P(Fe) Fe^T / J_e`` with
``Fe = F Fp^{-1}`` the elastic part when the scene has plasticity, so a ductile body
flows before it tears), combines the replicas of each parent cell weighted by their
material volume fractions, and runs :func:`~vnode_dolfinx.fracture.body.fracture_body_step`.
The scene rebuilds the topology only when that returns a ``Transfer`` (new cuts).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from mpi4py import MPI

import numpy as np

from .body import fracture_body_step
from .fracture import Fracture
from .stress import replicas_to_parent

__all__ = ["FractureEvent", "SceneFracture"]


@dataclass(frozen=True)
class FractureEvent:
    """One step that added cuts (equal on all ranks).

    Attributes:
        t: scene time [s] after the step; step: the scene's step count.
        cut_cells: global number of cut parent cells after the event.
        fragments: global number of fragments after the event.
        max_plastic_strain: largest accumulated plastic strain at the event (0
            without plasticity).
    """

    t: float
    step: int
    cut_cells: int
    fragments: int
    max_plastic_strain: float


class SceneFracture:
    """A Scene fracture component: ``scene_fracture(scene) -> Transfer | None``.

    Args:
        fracture: a :class:`~vnode_dolfinx.fracture.Fracture` built on
            ``body.local.parent`` of the scene's body.
        stress: ``"cauchy"`` (``scene.system.cauchy_stress()``) or a callable
            ``scene -> (num_local_sim_cells, d, d)`` Cauchy stress per simulation cell.
        every: test for fracture every ``every`` steps (1: every step).

    Attributes:
        events: the :class:`FractureEvent` of every step that added cuts.

    Raises:
        ValueError: for a ``stress`` that is neither, or ``every`` < 1.
    """

    def __init__(self, fracture: Fracture, stress: str | Callable = "cauchy", *, every: int = 1):
        if not isinstance(fracture, Fracture):
            raise ValueError(f"fracture: must be a Fracture, got {type(fracture).__name__}")
        if not (callable(stress) or (isinstance(stress, str) and stress == "cauchy")):
            raise ValueError(
                f"stress: must be 'cauchy' or a callable scene -> stress, got {stress!r}"
            )
        if int(every) != every or every < 1:
            raise ValueError(f"every: must be a positive integer, got {every!r}")
        self.fracture = fracture
        self.stress = stress
        self.every = int(every)
        self.events: list[FractureEvent] = []

    def checkpoint_state(self, scene) -> dict:
        """For checkpoints: the events so far and the initiation budgets spent (the
        same on every rank)."""
        fr = self.fracture
        ev = np.array(
            [(e.t, e.step, e.cut_cells, e.fragments, e.max_plastic_strain) for e in self.events],
            dtype=np.float64,
        ).reshape(-1, 5)
        out = {"events": ev, "initiations_used": np.array(int(fr.initiations_used))}
        if fr.region_used is not None:
            out["region_used"] = np.asarray(fr.region_used, dtype=np.int64)
            out["region_budget"] = np.asarray(fr.region_budget, dtype=np.int64)
        return out

    def restore_state(self, scene, state: dict) -> None:
        """Put back what :meth:`checkpoint_state` gave."""
        fr = self.fracture
        self.events = [
            FractureEvent(float(r[0]), int(r[1]), int(r[2]), int(r[3]), float(r[4]))
            for r in state["events"]
        ]
        fr.initiations_used = int(state["initiations_used"])
        if "region_used" in state:
            fr.region_used = np.array(state["region_used"], dtype=np.int64)
            fr.region_budget = np.array(state["region_budget"], dtype=np.int64)

    def parent_fields(self, scene):
        """``(sigma, F)`` per local parent cell ``(num_local_parent_cells, d, d)``
        (``F`` None unless the grain is mapped to world space). Not collective."""
        sys = scene.system
        sim = sys.cauchy_stress() if self.stress == "cauchy" else self.stress(scene)
        sigma = replicas_to_parent(scene.body, sim)
        F = None
        if self.fracture.grain is not None and self.fracture.grain_world:
            F = replicas_to_parent(scene.body, sys.deformation_gradient())
            lp = scene.body.local
            F[~lp.owned] = np.eye(F.shape[1])  # ghost rows: not read, keep invertible
        return sigma, F

    def __call__(self, scene):
        sys = scene.system
        if sys.step_count % self.every:
            return None
        sigma, F = self.parent_fields(scene)
        tr = fracture_body_step(scene.body, self.fracture, sigma, deformation_gradient=F)
        if tr is not None and tr.changed:
            s = scene.body.summary()
            amax = 0.0
            if sys.plastic is not None:
                n = sys.kin.num_owned_cells
                a = sys.plastic.plastic_strain[:n]
                amax = float(a.max()) if n else 0.0
            amax = float(sys.comm.allreduce(amax, op=MPI.MAX))
            self.events.append(
                FractureEvent(
                    t=sys.t,
                    step=sys.step_count,
                    cut_cells=int(s["cut_cells"]),
                    fragments=int(s["fragments"]),
                    max_plastic_strain=amax,
                )
            )
        return tr
