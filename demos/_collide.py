"""Helpers shared by the self-collision demos (``demo_brick_drop.py``,
``demo_five_tets.py``, ``demo_fracture_pile.py``).

Not a demo itself (the demo tests glob ``demo_*.py``). Each demo drops a cut body of
soft rubber onto the ground plane with a :class:`SelfCollider`, saves frames every few
steps and writes a JSON summary; the pieces here are that common loop.

- :func:`parse_args`: the demos' command line (``--steps``, ``--every``, ``--quick``,
  ``--out``).
- :func:`output_dir`, :func:`throw`: the output directory; the initial velocity.
- :func:`ground_scene`: the scene (gravity, a frictional ground plane, self-collision
  with the saved surface checked for intersections after every step).
- :func:`run_frames`: step the scene, recording a frame every ``every`` steps.
- :func:`collision_summary`, :func:`finish`: the summary's collision figures; write it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import numpy.typing as npt
from _cli import DemoParser, report_results

from vnode_dolfinx.bridge.frames import SurfaceFrame, gather_surface, render_surface_png
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.collisions.obstacles import Plane
from vnode_dolfinx.collisions.rigid import RigidCollider
from vnode_dolfinx.collisions.self_scene import SelfCollider
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene

__all__ = [
    "collision_summary",
    "component_labels",
    "finish",
    "frame_record",
    "ground_scene",
    "output_dir",
    "parse_args",
    "run_frames",
    "throw",
]


def parse_args(argv, description: str, out: str, quick_every: int):
    """The demos' options; ``--quick`` runs 24 steps, a frame every ``quick_every``
    (options given explicitly win, :mod:`_cli`)."""
    parser = DemoParser(description, out)
    parser.add_argument("--steps", type=int, default=160, quick=24, help="time steps")
    parser.add_argument(
        "--every", type=int, default=8, quick=quick_every, help="save a frame every N steps"
    )
    return parser.parse(argv)


def output_dir(comm, out: Path) -> Path:
    """Create ``out`` on rank 0; return it."""
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    return out


def throw(scene, centre, speed: float, spin) -> None:
    """Initial velocity: ``speed`` [m/s] downwards plus the rotation ``spin (3,)``
    [rad/s] about ``centre (3,)``."""
    X = scene.system.kin.X
    scene.system.arr(scene.system.v)[:] = np.cross(spin, X - centre) + [0.0, 0.0, -speed]


def component_labels(faces: npt.NDArray[np.int64], n_vertices: int) -> npt.NDArray[np.int32]:
    """Fragment label of each face ``(n_faces,)``: connected components of ``faces
    (n_faces, 3)`` through shared vertices."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    nf = len(faces)
    inc = sp.csr_matrix(
        (np.ones(3 * nf), (faces.ravel(), np.repeat(np.arange(nf), 3))), shape=(n_vertices, nf)
    )
    _, lab = connected_components(inc.T @ inc, directed=False)
    return lab


def frame_record(scene, collider, out: Path, index: int, title: str, bounds) -> dict:
    """Count intersections of the collision surface and the synced surface (collective);
    rank 0 writes ``frame_{index:04d}.png`` and adds the synced count and lowest z."""
    faces, xs = collider.saved_surface
    n_saved = len(surface_self_intersections(faces, xs))
    synced = gather_surface(scene.body, scene.system.u)
    rec = {"t": scene.system.t, "intersections": n_saved, "ignored": collider.stats.ignored}
    if scene.body.comm.rank == 0:
        rec["intersections_synced"] = len(surface_self_intersections(synced.faces, synced.x))
        rec["min_z"] = float(xs[:, 2].min())
        frame = SurfaceFrame(
            x=xs, faces=faces, u=np.zeros_like(xs), fragment=component_labels(faces, len(xs))
        )
        render_surface_png(out / f"frame_{index:04d}.png", frame, title=title, bounds=bounds)
    return rec


def ground_scene(body, material, thickness: float, cuts=(), *, shapes=(), **options):
    """``(scene, collider)``: ``body`` of ``material`` under gravity above a frictional
    ground plane z = 0 (and the further rigid ``shapes``, same friction), with
    self-collision at proximity ``thickness`` [m] (its saved surface checked with the
    exact test after every step) and the scheduled ``cuts``; ``options`` go to
    :class:`~vnode_dolfinx.dynamics.Scene` (``fracture=``, ``progress=``)."""
    collider = SelfCollider(thickness=thickness, check=True)
    scene = Scene(
        body,
        material,
        PaperNewmark(cfl=0.5),
        loads=[Gravity((0.0, 0.0, -9.81))],
        obstacles=[RigidCollider([Plane((0, 0, 0), (0, 0, 1)), *shapes], friction=0.5)],
        self_collision=collider,
        cuts=list(cuts),
        **options,
    )
    return scene, collider


def run_frames(scene, collider, args, label: str, bounds) -> list[dict]:
    """Step ``args.steps`` times; a :func:`frame_record` every ``args.every`` steps and at
    the end, titled ``"{label}, t = ... ms"``."""
    frames = []
    for k in range(1, args.steps + 1):
        scene.step()
        if k % args.every == 0 or k == args.steps:
            title = f"{label}, t = {scene.system.t * 1e3:.1f} ms"
            frames.append(frame_record(scene, collider, args.out, len(frames), title, bounds))
    return frames


def collision_summary(name: str, scene, collider, args, frames: list[dict], **extra) -> dict:
    """The demo's summary: its name, ranks, steps, end time, surface size, ``extra``,
    the frames and the collision figures: intersecting pairs of the saved surface, the
    most at a frame and at any step (the exact check after every step); steps with
    ignored faces, impulses, repulsions, impact zones; faces moved by the crack offset;
    whether every step was collision free; time; gathered bytes."""
    hist = collider.stats.history
    per_step = [h["intersections"] for h in hist]
    return {
        "demo": name,
        "ranks": scene.body.comm.size,
        "steps": args.steps,
        "t_end": scene.system.t,
        "surface_faces": collider.stats.num_faces,
        **extra,
        "frames": frames,
        "max_intersections": max(f["intersections"] for f in frames),
        "max_intersections_any_step": max(per_step),
        "steps_with_intersections": sum(n != 0 for n in per_step),
        "steps_with_ignored": sum(h["ignored_start"] > 0 for h in hist),
        "crack_offset_faces": sum(h["offset_faces"] for h in hist),
        "steps_with_impulses": sum(h["ccd_pairs"] > 0 for h in hist),
        "steps_with_repulsions": sum(h["proximity"] > 0 for h in hist),
        "steps_with_zones": sum(h["zones"] > 0 for h in hist),
        "all_collision_free": all(h["collision_free"] for h in hist),
        "collision_seconds": sum(h["seconds"] for h in hist),
        "gather_bytes": collider.stats.gather_bytes,
    }


def finish(summary: dict, collider, out: Path, comm) -> dict:
    """Write ``summary.json`` and print it without frames (rank 0); return it with the
    final saved collision surface under ``"surface"`` (not written)."""
    if comm.rank == 0:
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
        print(json.dumps({k: v for k, v in summary.items() if k != "frames"}))
    report_results(comm, out)
    summary["surface"] = collider.saved_surface
    return summary
