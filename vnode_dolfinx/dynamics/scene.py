"""A simulation driver that composes a scene from the components it names.

A :class:`Scene` is a body, a material and an integrator, plus only what the scene
names: loads, grips, damping, plasticity, scheduled cuts, a fracture criterion,
obstacles, self-collision, outputs, the embedded surface. What it does not name is not
constructed, not imported and costs nothing per step: this module imports nothing
beyond the dynamics core, and a component is any object with the small method it is
called through (duck typing), so later issues plug fracture and collisions in without
touching the driver:

============== ================================================ =======================
component      called as                                        when
============== ================================================ =======================
cuts           ``ScheduledCut(time, apply)``: ``apply(body)``   before the first step
               returns a ``Transfer`` or None                   at or after ``time``
fracture       ``fracture(scene) -> Transfer | None``           after every step
obstacles      ``obstacle(sys, x, v) -> (x, v) | None``         between the position
                                                                and velocity updates
self_collision ``self_collision(sys, x, v) -> (x, v) | None``   after the obstacles
outputs        ``output(scene)`` (``every`` steps, if set),     after every step;
               ``output.close()`` if it has one                 at the end
hooks          ``after_topology_change``: ``hook(scene)``       after every rebuild,
               each hook, e.g. ``shells.CrackPerturbation``     before re-preparing
============== ================================================ =======================

After a topology change (a cut or fracture), the state moves exactly to the new mesh
(:meth:`Mechanics.on_topology_change`) and the integrator is re-prepared. The driver
times every stage (``report.timings``, this rank's wall seconds) and shows a progress
bar (tqdm, one line that updates, on rank 0's stderr) for runs of at least
``progress_min_steps`` steps when stderr is a terminal, or always with
``progress=True``; without tqdm installed there is no bar.
"""

from __future__ import annotations

import sys as _sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from vnode_dolfinx._mpi import collective_errors

try:  # optional (Debian: python3-tqdm): without it a run shows no progress bar
    from tqdm import tqdm as _tqdm
except ImportError:  # pragma: no cover - depends on the stack
    _tqdm = None

from .integrators import Integrator, PaperNewmark, StepInfo
from .system import Mechanics, check_dt

__all__ = ["EnergyLog", "RunReport", "Scene", "ScheduledCut"]


@dataclass
class ScheduledCut:
    """A cut applied once, at the first step at or after ``time`` [s].

    ``apply(body)`` calls a cut method of the body (``body.cut_plane(...)`` etc.) and
    returns its ``Transfer`` (None or an identity Transfer when nothing changed)."""

    time: float
    apply: Callable
    done: bool = False


class EnergyLog:
    """An output that records ``(t, kinetic, strain, potential)`` every ``every`` steps."""

    def __init__(self, every: int = 1):
        self.every = every
        self.rows: list[tuple[float, float, float, float]] = []

    def __call__(self, scene: Scene) -> None:
        e = scene.system.energy()
        self.rows.append((scene.system.t, e.kinetic, e.strain, e.potential))


@dataclass
class RunReport:
    """What :meth:`Scene.run` did.

    Attributes:
        steps: steps taken; t: final time [s].
        timings: wall seconds per stage on this rank.
        infos: the :class:`StepInfo` of every step.
        topology_changes: number of rebuilds.
    """

    steps: int
    t: float
    timings: dict[str, float]
    infos: list[StepInfo] = field(default_factory=list)
    topology_changes: int = 0


class Scene:
    """A scene: only the named components are used (see the module docstring).

    The mechanical system is either built by the scene (give ``material`` and the
    options of :class:`Mechanics`: a volume body) or built by you and passed as
    ``system`` (any :class:`Mechanics`, e.g. a
    :class:`~vnode_dolfinx.shells.ShellMechanics`; then leave ``material`` and the
    system options unset; :func:`vnode_dolfinx.shells.shell_scene` does this for
    shells).

    Args:
        body: the cut body.
        material: elastic material (physics or :class:`UFLMaterial`) of the
            :class:`Mechanics` the scene builds.
        integrator: an :class:`Integrator` (default :class:`PaperNewmark`).
        system: a mechanical system already built on ``body`` (instead of
            ``material`` and the options below).
        dt: the time step [s]; None: the integrator's :meth:`suggested_dt` each step
            (CFL-adaptive for the explicit scheme).
        mass_rule, floor, damping, plasticity, loads, grips, pc: passed to
            :class:`Mechanics` (defaults ``"paper"``, ``1e-3``, none, ``"gamg"``).
        track_surface: keep the embedded surface
            (:class:`~vnode_dolfinx.bridge.embedding.EmbeddedNodes`) up to date.
        progress: show a progress bar of :meth:`run` (tqdm, rank 0, stderr): None (the
            default) for runs of at least ``progress_min_steps`` steps when stderr is a
            terminal, True always (also into a file or pipe), False never. Without
            tqdm installed there is no bar.
        progress_min_steps: with ``progress=None``, the fewest steps that show a bar.
        cuts: :class:`ScheduledCut` instances.
        fracture, obstacles, self_collision, outputs: components (duck typed).
        after_topology_change: callables ``hook(scene)`` run after every rebuild, once
            the state is on the new mesh and before the integrator is re-prepared.
    """

    def __init__(
        self,
        body,
        material=None,
        integrator: Integrator | None = None,
        *,
        system: Mechanics | None = None,
        dt: float | None = None,
        mass_rule: str | None = None,
        floor: float | None = None,
        damping=None,
        plasticity=None,
        loads: Sequence = (),
        grips: Sequence = (),
        pc: str | None = None,
        cuts: Sequence[ScheduledCut] = (),
        fracture=None,
        obstacles: Sequence = (),
        self_collision=None,
        outputs: Sequence = (),
        track_surface: bool = False,
        progress: bool | None = None,
        progress_min_steps: int = 200,
        after_topology_change: Sequence[Callable] = (),
    ):
        options = dict(
            mass_rule=mass_rule,
            floor=floor,
            damping=damping,
            plasticity=plasticity,
            loads=tuple(loads),
            grips=tuple(grips),
            pc=pc,
        )
        with collective_errors(body.comm, (ValueError,)):
            if dt is not None:
                dt = check_dt(dt)
            if system is not None:
                given = [k for k, v in options.items() if v not in (None, ())]
                if material is not None:
                    given.insert(0, "material")
                if given:
                    raise ValueError(
                        f"Scene: system= is already built, so {', '.join(given)} cannot "
                        "be given to the scene; give them to the system"
                    )
                if not isinstance(system, Mechanics):
                    raise ValueError(
                        f"Scene: system must be a Mechanics (or a subclass such as "
                        f"ShellMechanics), got {type(system).__name__}"
                    )
                if system.body is not body:
                    raise ValueError("Scene: the system is built on another body")
            elif material is None:
                raise ValueError("Scene: give a material (or a built system=...)")
        self.body = body
        self.dt = dt
        self.integrator = integrator if integrator is not None else PaperNewmark()
        if system is None:
            defaults = dict(mass_rule="paper", floor=1e-3, pc="gamg")
            for k, v in defaults.items():
                options[k] = v if options[k] is None else options[k]
            system = Mechanics(body, material, **options)
        self.system = system
        self.cuts = list(cuts)
        self.fracture = fracture
        self.colliders = [*obstacles, *([self_collision] if self_collision else [])]
        self.outputs = list(outputs)
        not_callable = [
            f"outputs[{i}] ({type(out).__name__})"
            for i, out in enumerate(self.outputs)
            if not callable(out)
        ]
        if not_callable:  # the same list on every rank: raised on all alike
            raise TypeError(
                f"{', '.join(not_callable)}: a scene output is called as out(scene) every "
                "out.every steps; give an object with __call__(scene)"
            )
        self.after_topology_change = list(after_topology_change)
        self.progress = progress
        self.progress_min_steps = progress_min_steps
        if self.colliders and isinstance(self.integrator, PaperNewmark):
            self.integrator.collision_hook = self._collide
        if track_surface or self.colliders:
            self.system.embedded_nodes()
        self.integrator.prepare(self.system)
        self.timings: dict[str, float] = {}

    # ------------------------------------------------------------------
    def _time(self, stage: str, t0: float) -> None:
        self.timings[stage] = self.timings.get(stage, 0.0) + time.perf_counter() - t0

    def _collide(self, sys: Mechanics, x, v):
        t0 = time.perf_counter()
        for c in self.colliders:
            out = c(sys, x, v)
            if out is not None:
                x, v = out
        self._time("collisions", t0)
        return x, v

    def _topology(self, transfer) -> bool:
        if transfer is None or not transfer.changed:
            return False
        t0 = time.perf_counter()
        self.system.on_topology_change(transfer)
        for hook in self.after_topology_change:  # e.g. shells.CrackPerturbation
            hook(self)
        self.integrator.prepare(self.system)
        self._time("transfer", t0)
        return True

    def _wants_bar(self, steps: int) -> bool:
        """Whether a run of (at least) ``steps`` steps shows a bar on this rank."""
        if _tqdm is None or self.progress is False or self.body.comm.rank != 0:
            return False
        if self.progress:
            return True
        isatty = getattr(_sys.stderr, "isatty", None)
        return steps >= self.progress_min_steps and bool(isatty and isatty())

    def _open_bar(self, steps: int | None, t_end: float | None):
        """A tqdm bar over the steps, or over the simulated time of a ``t_end`` run."""
        if steps is not None:
            return _tqdm(total=steps, unit="step", file=_sys.stderr, dynamic_ncols=True)
        return _tqdm(
            total=t_end,
            initial=self.system.t,
            unit="s",
            file=_sys.stderr,
            dynamic_ncols=True,
            bar_format="{l_bar}{bar}| t = {n:.4g}/{total:.4g} s [{elapsed}<{remaining}]",
        )

    def step(self, dt: float | None = None) -> StepInfo:
        """One step: due cuts, the integrator (collisions inside), fracture, outputs.

        Args:
            dt: this step's size; default the scene's ``dt`` or the integrator's
                suggestion.
        """
        sys = self.system
        changed = 0
        t0 = time.perf_counter()
        for c in self.cuts:
            if not c.done and sys.t >= c.time - 1e-14:
                c.done = True
                changed += self._topology(c.apply(self.body))
        self._time("cuts", t0)
        t0 = time.perf_counter()
        if dt is None:
            dt = self.dt if self.dt is not None else self.integrator.suggested_dt(sys)
        self._time("time step estimate", t0)
        t0 = time.perf_counter()
        sys.t_next = sys.t + dt  # colliders evaluate moving obstacles at the step's end
        info = self.integrator.step(sys, dt)
        self._time("integrator", t0)
        if self.colliders and not isinstance(self.integrator, PaperNewmark):
            x, v = self._collide(sys, sys.positions, sys.arr(sys.v))
            sys.arr(sys.u)[:] = np.asarray(x) - sys.kin.X
            sys.arr(sys.v)[:] = v
        if self.fracture is not None:
            t0 = time.perf_counter()
            tr = self.fracture(self)
            self._time("fracture", t0)
            changed += self._topology(tr)
        t0 = time.perf_counter()
        for out in self.outputs:
            every = getattr(out, "every", 1)
            if every and sys.step_count % every == 0:
                out(self)
        self._time("outputs", t0)
        info.extra["topology_changes"] = changed
        return info

    def run(self, steps: int | None = None, t_end: float | None = None) -> RunReport:
        """Run ``steps`` steps, or until ``t_end`` (with a step limit of 10^7).

        Returns:
            A :class:`RunReport` (collective; timings are this rank's).
        """
        if (steps is None) == (t_end is None):
            raise ValueError("give exactly one of steps and t_end")
        infos = []
        changes = 0
        n = steps if steps is not None else 10**7
        # a t_end run shows its bar (if wanted) from its progress_min_steps-th step on
        bar = self._open_bar(steps, t_end) if self._wants_bar(steps or 0) else None
        for k in range(1, n + 1):
            if t_end is not None and self.system.t >= t_end * (1 - 1e-12):
                break
            dt = None
            if t_end is not None:
                dt = self.dt if self.dt is not None else self.integrator.suggested_dt(self.system)
                dt = min(dt, t_end - self.system.t)  # land on t_end
            t_before = self.system.t
            info = self.step(dt)
            infos.append(info)
            changes += info.extra.get("topology_changes", 0)
            if bar is None and steps is None and k >= self.progress_min_steps:
                bar = self._open_bar(None, t_end) if self._wants_bar(k) else None
            elif bar is not None:
                bar.update(1 if steps is not None else self.system.t - t_before)
        if bar is not None:
            bar.close()
        t0 = time.perf_counter()
        for out in self.outputs:
            close = getattr(out, "close", None)
            if close is not None:
                close()
        self._time("outputs", t0)
        return RunReport(
            steps=len(infos),
            t=self.system.t,
            timings=dict(self.timings),
            infos=infos,
            topology_changes=changes,
        )
