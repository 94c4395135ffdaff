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

Checkpoints: :meth:`Scene.checkpoint` writes, :meth:`Scene.restore` reads back
(:mod:`.checkpoint`, docs/reliability.md); a component with
``checkpoint_state(scene) -> dict`` and ``restore_state(scene, dict)`` has its state
saved under a stable name (:meth:`Scene.checkpoint_components`), and
``checkpoints=PeriodicCheckpoints(...)`` writes them every N steps or T seconds. After
the integrator of every step the scene checks for faults (NaN or inf, a failed solve,
cells inverted beyond ``FaultPolicy.min_jacobian``) and raises
:class:`~.checkpoint.SimulationFault` naming the step, time and cell, or retries the
step with a smaller one (``faults=FaultPolicy(retries=...)``).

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
from pathlib import Path

from mpi4py import MPI

import numpy as np

from vnode_dolfinx._mpi import collective_errors

try:  # optional (Debian: python3-tqdm): without it a run shows no progress bar
    from tqdm import tqdm as _tqdm
except ImportError:  # pragma: no cover - depends on the stack
    _tqdm = None

from .checkpoint import (
    FaultPolicy,
    PeriodicCheckpoints,
    SimulationFault,
    cell_of_blocks,
    min_jacobian_cell,
    restore_checkpoint,
    write_checkpoint,
)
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

    def checkpoint_state(self, scene: Scene) -> dict:
        """The rows so far (a restarted log goes on from them)."""
        return {"rows": np.array(self.rows, dtype=np.float64).reshape(-1, 4)}

    def restore_state(self, scene: Scene, state: dict) -> None:
        self.rows = [tuple(float(x) for x in r) for r in state["rows"]]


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
        checkpoints: a :class:`~vnode_dolfinx.dynamics.checkpoint.PeriodicCheckpoints`
            called after every step (writes every N steps or T seconds, keeps the last
            K), or None.
        faults: the :class:`~vnode_dolfinx.dynamics.checkpoint.FaultPolicy` of the
            checks after every step (default ``FaultPolicy()``: stop at the first
            fault, no retry).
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
        checkpoints: PeriodicCheckpoints | None = None,
        faults: FaultPolicy | None = None,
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
            if checkpoints is not None and not isinstance(checkpoints, PeriodicCheckpoints):
                raise ValueError(
                    f"Scene: checkpoints must be a PeriodicCheckpoints, got "
                    f"{type(checkpoints).__name__}"
                )
            if faults is not None and not isinstance(faults, FaultPolicy):
                raise ValueError(
                    f"Scene: faults must be a FaultPolicy, got {type(faults).__name__}"
                )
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
        self.checkpoints = checkpoints
        self.faults = faults if faults is not None else FaultPolicy()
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
        info = self._advance(dt)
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
        if self.checkpoints is not None:
            t0 = time.perf_counter()
            self.checkpoints(self)
            self._time("checkpoints", t0)
        info.extra["topology_changes"] = changed
        return info

    # ------------------------------------------------------------------ faults
    def _try_step(self, dt: float) -> StepInfo:
        """The integrator (collisions inside or after it) and the fault checks."""
        sys = self.system
        step, t = sys.step_count + 1, sys.t
        t0 = time.perf_counter()
        sys.t_next = sys.t + dt  # colliders evaluate moving obstacles at the step's end
        try:
            info = self.integrator.step(sys, dt)
        except RuntimeError as e:  # Newton or linear solver: global tests, every rank
            if isinstance(e, SimulationFault):
                raise
            _, cell = min_jacobian_cell(sys)
            raise self._fault("solver", f"{e}; smallest det F", step, t, dt, cell) from e
        finally:
            self._time("integrator", t0)
        if self.colliders and not isinstance(self.integrator, PaperNewmark):
            x, v = self._collide(sys, sys.positions, sys.arr(sys.v))
            sys.arr(sys.u)[:] = sys.owners_values(np.asarray(x) - sys.kin.X)
            sys.arr(sys.v)[:] = sys.owners_values(v)
        t0 = time.perf_counter()
        for name, f in (("displacement", sys.u), ("velocity", sys.v)):
            bad = ~np.isfinite(sys.arr(f)).all(axis=1)  # the displacement first: its
            if sys.comm.allreduce(bool(bad.any()), op=MPI.LOR):  # NaN spreads less
                raise self._fault(
                    "nan", f"NaN or inf in the {name}", step, t, dt, cell_of_blocks(sys, bad)
                )
        limit = self.faults.jacobian_limit(sys)
        if limit > -np.inf:
            j, cell = min_jacobian_cell(sys)
            if j < limit:
                raise self._fault(
                    "inversion",
                    f"det F = {j:.6g} below min_jacobian = {limit:g}",
                    step,
                    t,
                    dt,
                    cell,
                )
        self._time("fault checks", t0)
        return info

    def _fault(self, kind, what, step, t, dt, cell) -> SimulationFault:
        last = None if self.checkpoints is None else self.checkpoints.latest
        where = f"cell {cell} (global parent cell id)" if cell >= 0 else "no cell"
        return SimulationFault(
            f"step {step} at t = {t:.9g} s (dt = {dt:.6g} s) failed: {what}, at {where}; "
            f"last checkpoint: {last if last is not None else 'none'}",
            kind=kind,
            step=step,
            t=t,
            dt=dt,
            cell=cell,
            checkpoint=None if last is None else str(last),
        )

    def _snapshot(self) -> dict:
        """What a step changes, to go back to the start of the step exactly."""
        sys = self.system

        def own(obj):
            return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(obj).items()}

        snap = {
            "u": sys.arr(sys.u).copy(),
            "v": sys.arr(sys.v).copy(),
            "plastic": sys.plastic,
            "t": sys.t,
            "step_count": sys.step_count,
            "integrator": own(self.integrator),
            "colliders": [own(c) for c in self.colliders],
        }
        hinges = getattr(sys, "hinges", None)
        if hinges is not None:
            snap["rest"] = hinges.rest.copy()
        return snap

    def _rollback(self, snap: dict) -> None:
        sys = self.system
        sys.arr(sys.u)[:] = snap["u"]
        sys.arr(sys.v)[:] = snap["v"]
        sys.plastic, sys.t, sys.step_count = snap["plastic"], snap["t"], snap["step_count"]
        for obj, saved in [
            (self.integrator, snap["integrator"]),
            *zip(self.colliders, snap["colliders"]),
        ]:
            vars(obj).clear()
            vars(obj).update(
                {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in saved.items()}
            )
        if "rest" in snap:
            sys.hinges.rest = snap["rest"].copy()
        if sys.embedded is not None:
            sys.embedded.update(sys.arr(sys.u), sys.arr(sys.v))

    def _advance(self, dt: float) -> StepInfo:
        """One integrator step with the fault checks; a failed step is retried with a
        smaller one while the policy allows (the state goes back to the start of the
        step first)."""
        policy = self.faults
        snap = self._snapshot() if policy.retries else None
        tries = 0
        while True:
            try:
                info = self._try_step(dt)
                break
            except SimulationFault:
                if tries >= policy.retries:
                    raise
            self._rollback(snap)
            dt *= policy.factor
            tries += 1
        info.extra["retries"] = tries
        return info

    # ------------------------------------------------------------------ restart
    def checkpoint_components(self) -> dict:
        """The components that take part in checkpoints (they have
        ``checkpoint_state(scene)`` and ``restore_state(scene, state)``), by stable
        name: ``fracture``, ``collider<i>`` (obstacles, then self-collision),
        ``hook<i>`` (``after_topology_change``), ``output<i>``."""
        named = [("fracture", self.fracture)]
        named += [(f"collider{i}", c) for i, c in enumerate(self.colliders)]
        named += [(f"hook{i}", h) for i, h in enumerate(self.after_topology_change)]
        named += [(f"output{i}", o) for i, o in enumerate(self.outputs)]
        return {
            name: c
            for name, c in named
            if c is not None and hasattr(c, "checkpoint_state") and hasattr(c, "restore_state")
        }

    def checkpoint(self, path) -> Path:
        """Write everything this scene needs to go on to ``path`` (collective; an
        ``.npz`` file, see :mod:`vnode_dolfinx.dynamics.checkpoint`).

        Returns:
            The path written.
        """
        return write_checkpoint(self, path)

    def restore(self, path) -> dict:
        """Put this scene back into the state of the checkpoint at ``path``
        (collective; a scene built by the same script, on any number of ranks).

        Returns:
            The checkpoint's meta header (``step``, ``t``, ``ranks``, ...).

        Raises:
            CheckpointError: on every rank, saying what is wrong with the file or
                what differs from this scene; the scene is unchanged then.
        """
        return restore_checkpoint(self, path)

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
