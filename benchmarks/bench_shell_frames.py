"""Shell scenes: seconds per frame of the 40K-triangle cutting scene and of the
1K-triangle fracture scene, next to the same scene without cuts (paper section 8:
"simulating the 40K triangles in figure 18 runs at roughly ten minutes per frame";
the 1K spherical shells "took only minutes per simulation").

``shell_cut_frame`` (figure 18): a curved panel of 39762 triangles (``--quick``: 1152)
held along two edges, under gravity, run with the paper's Newmark scheme
(``shells.shell_scene(..., ShellModel(...))``), while a scalpel cuts it along a straight
path, one move per frame. Measured: the seconds of a time step on the cut and on the
uncut panel, and of a cut event (blade cut, virtual node rebuild, new dolfinx mesh,
exact state transfer, new operators). A frame is 1/30 s of simulated time at the
explicit step of the panel. value: seconds per frame with one cut per frame
(``steps_per_frame * step_cut + event``); baseline: the same frame without cuts
(``steps_per_frame * step_uncut``). Target 1.25: the cuts add at most a quarter.

``shell_fracture_frame`` (figures 6, 14): the ductile sphere of
``demos/demo_shell_ductile.py`` (980 triangles; ``--quick``: 320), frames of 10 steps
with a fracture test after every step and a rebuild whenever something breaks.
value: seconds per frame of the whole run; baseline: the same run with fracture off.
``params.whole_simulation_s`` is the run's total. Target 2.0.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "demos"))

import numpy as np
from _harness import emit, parse_args, timer

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import Scalpel
from vnode_dolfinx.core.meshgen import curved_sheet_triangles, sphere_triangles
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, ScheduledCut, fixed_grip
from vnode_dolfinx.physics import NeoHookean
from vnode_dolfinx.shells import ShellModel, shell_scene

PANEL = NeoHookean(E=1.0e6, nu=0.3, density=1000.0)
FRAME = 1.0 / 30.0  # s of simulated time per frame
ANGLE = np.deg2rad(17.0)
START = np.array([-0.05, 0.30, 0.0])


def _edge(s):
    p = START + s * np.array([np.cos(ANGLE), np.sin(ANGLE), 0.0])
    return np.array([p - [0, 0, 0.5], p + [0, 0, 0.5]])


def _panel_scene(comm, n):
    x, cells = curved_sheet_triangles(n, (1.0, 1.0), radius=1.2)
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    held = fixed_grip(lambda X: (X[:, 1] < 1e-9) | (X[:, 1] > 1 - 1e-9))
    scene = shell_scene(
        body,
        PANEL,
        ShellModel(thickness=1e-3),
        PaperNewmark(),
        loads=[Gravity((0.0, 0.0, -9.81))],
        grips=[held],
    )
    scene.run(steps=1)  # warm: forms, first force, first step estimate
    return body, scene, len(cells)


def _step_seconds(comm, scene, steps):
    with timer(comm) as t:
        scene.run(steps=steps)
    return t.seconds / steps


def cutting(comm, quick):
    n, moves, steps = (24, 3, 4) if quick else (141, 3, 4)
    _, plain, ncells = _panel_scene(comm, n)
    step_uncut = _step_seconds(comm, plain, steps)
    dt = plain.system.t / plain.system.step_count
    del plain
    body, scene, _ = _panel_scene(comm, n)
    scalpel = Scalpel(_edge(0.0))
    events, step_cut = [], []
    for k in range(1, moves + 1):
        blade = scalpel.move_to(_edge(1.25 * k / moves))
        scene.cuts.append(ScheduledCut(scene.system.t, lambda b, blade=blade: b.cut_blade(blade)))
        with timer(comm) as t_event:
            scene.run(steps=1)  # the cut, the rebuild, the transfer, one step
        step_cut.append(_step_seconds(comm, scene, steps))
        events.append(t_event.seconds - step_cut[-1])
    summary = body.summary()
    step_c = float(np.mean(step_cut))
    event = float(np.mean(events))
    per_frame = FRAME / dt
    emit(
        "shell_cut_frame",
        value=per_frame * step_c + event,
        baseline=per_frame * step_uncut,
        target=1.25,
        params={
            "triangles": ncells,
            "frame_s": FRAME,
            "dt": dt,
            "steps_per_frame": per_frame,
            "step_uncut_s": step_uncut,
            "step_cut_s": step_c,
            "cut_event_s": event,
            "cut_cells": summary["cut_cells"],
            "fragments": summary["fragments"],
            "paper_s_per_frame": 600.0,
        },
        notes="value: seconds per 1/30 s frame with one scalpel move per frame; baseline: "
        "the same frame of the uncut panel",
    )


def _sphere_scene(comm, n, with_fracture):
    import demo_shell_ductile as demo

    from vnode_dolfinx.dynamics import moving_grip
    from vnode_dolfinx.fracture import Fracture, SceneFracture

    x, cells = sphere_triangles(n, demo.RADIUS)
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    fracture = None
    if with_fracture:
        fracture = SceneFracture(
            Fracture(
                body.local.parent,
                demo.THRESHOLDS,
                beta1=demo.PROPAGATION_BIAS,
                initiation_budget=demo.INITIATIONS,
            ),
        )
    cap = demo.GRIP_CAP * demo.RADIUS
    grips = [
        moving_grip(lambda X: X[:, 2] > cap, (0.0, 0.0, demo.PULL_SPEED)),
        moving_grip(lambda X: X[:, 2] < -cap, (0.0, 0.0, -demo.PULL_SPEED)),
    ]
    scene = shell_scene(
        body,
        demo.MATERIAL,
        ShellModel(thickness=demo.THICKNESS, bending_yield=demo.BENDING_YIELD),
        PaperNewmark(),
        grips=grips,
        fracture=fracture,
    )
    return body, scene, len(cells)


def fracture(comm, quick):
    n, frames, steps = (4, 5, 10) if quick else (7, 20, 10)
    seconds = {}
    for flag in (False, True):
        body, scene, ncells = _sphere_scene(comm, n, flag)
        with timer(comm) as t:
            for _ in range(frames):
                scene.run(steps=steps)
        seconds[flag] = t.seconds
    stages = {f"{k}_s": round(v, 4) for k, v in scene.timings.items()}
    summary = body.summary()
    emit(
        "shell_fracture_frame",
        value=seconds[True] / frames,
        baseline=seconds[False] / frames,
        target=2.0,
        params={
            "triangles": ncells,
            "frames": frames,
            "steps_per_frame": steps,
            "whole_simulation_s": seconds[True],
            "no_fracture_s": seconds[False],
            "fracture_events": len(scene.fracture.events),
            "stages": stages,
            "cut_cells": summary["cut_cells"],
            "fragments": summary["fragments"],
            "paper_minutes_per_simulation": "5 (soft) to 20 (stiff)",
        },
        notes="value: seconds per frame (10 steps) with fracture tests and rebuilds; "
        "baseline: the same run with fracture off",
    )


def main() -> None:
    args = parse_args(__doc__.split("\n")[0])
    comm = MPI.COMM_WORLD
    cutting(comm, args.quick)
    fracture(comm, args.quick)


if __name__ == "__main__":
    main()
