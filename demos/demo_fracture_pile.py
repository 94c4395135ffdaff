# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Fractured pieces colliding
#
# This demo emphasizes: self-collision across topology changes (paper section 6.2,
# "fracture is handled after self collision"):
#
# - a block of tetrahedra is broken by a tilted plane before the run and by a second
#   one while it tumbles (a `ScheduledCut`: the surface is rebuilt mid-run, and the
#   collider saves a new state from it);
# - every fresh crack leaves coincident faces: they are ignored by the collision loop
#   and untangled apart, after which the pieces collide normally with each other
#   (`SelfCollider`) and with the ground (`RigidCollider`);
# - every saved frame counts the surface triangle pairs that intersect (exact test):
#   it must be 0; PNG frames and a JSON summary go to `--out`.
#
# ```
# python demos/demo_fracture_pile.py                  # writes out_fracture_pile/
# mpirun -n 2 python demos/demo_fracture_pile.py
# python demos/demo_fracture_pile.py --quick          # what the tests run
# ```

# +
from __future__ import annotations

import argparse
import json
from pathlib import Path

from mpi4py import MPI

import numpy as np

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import SurfaceFrame, gather_surface, render_surface_png
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.collisions.obstacles import Plane
from vnode_dolfinx.collisions.rigid import RigidCollider
from vnode_dolfinx.collisions.self_scene import SelfCollider
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene, ScheduledCut
from vnode_dolfinx.physics import NeoHookean


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description="Fractured pieces colliding.")
    parser.add_argument("--steps", type=int, default=160, help="time steps (default 160)")
    parser.add_argument("--every", type=int, default=8, help="save a frame every N steps")
    parser.add_argument("--quick", action="store_true", help="short run, for the tests")
    parser.add_argument("--out", type=Path, default=Path("out_fracture_pile"), help="output dir")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.every = 24, 8
    return args


# -

# ## Scene (SI units)

# +
size = (0.6, 0.2, 0.2)  # block [m]
cells = (6, 2, 2)  # cubes per direction (6 tetrahedra each)
height = 0.02  # initial gap to the ground [m]
speed = 1.0  # initial downward speed [m/s]
spin = (0.0, 3.0, 0.0)  # initial angular velocity [rad/s]
cuts_before = [((0.207, 0.1, 0.1), (1.0, 0.3, 0.4))]  # planes (point, normal)
cut_later, cut_time = ((0.413, 0.1, 0.1), (1.0, -0.2, -0.5)), 0.006  # plane, time [s]
material = NeoHookean(E=2.0e5, nu=0.3, density=1000.0)  # soft rubber
thickness = 1e-3  # self-collision proximity [m]


def component_labels(faces, n_vertices):
    """Fragment label of each face: connected components through shared vertices."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    nf = len(faces)
    inc = sp.csr_matrix(
        (np.ones(3 * nf), (faces.ravel(), np.repeat(np.arange(nf), 3))), shape=(n_vertices, nf)
    )
    _, lab = connected_components(inc.T @ inc, directed=False)
    return lab


def frame_record(scene, collider, out, index, title, bounds):
    """Count intersections of the collision surface and the synced surface; PNG."""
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


def main(argv=None, comm=None):
    """Run the demo (collective on ``comm``, default ``COMM_WORLD``); returns the summary
    with the final saved collision surface under ``"surface"`` (not written)."""
    args = parse_args(argv)
    comm = MPI.COMM_WORLD if comm is None else comm
    out = args.out
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    x, tets = box_simplices(
        cells, lower=(0.0, 0.0, height), upper=(size[0], size[1], height + size[2])
    )
    body = CutBody.from_arrays(comm, x, tets)
    for point, normal in cuts_before:
        body.cut_plane(point, normal)
    collider = SelfCollider(thickness=thickness)
    scene = Scene(
        body,
        material,
        PaperNewmark(cfl=0.5),
        loads=[Gravity((0.0, 0.0, -9.81))],
        obstacles=[RigidCollider([Plane((0, 0, 0), (0, 0, 1))], friction=0.5)],
        self_collision=collider,
        cuts=[ScheduledCut(cut_time, lambda b: b.cut_plane(*cut_later))],
    )
    X = scene.system.kin.X
    centre = np.array(size) / 2 + [0.0, 0.0, height]
    scene.system.arr(scene.system.v)[:] = np.cross(spin, X - centre) + [0.0, 0.0, -speed]
    bounds = np.array([[-0.05, -0.05, 0.0], [size[0] + 0.05, size[1] + 0.05, 0.3]])
    frames = []
    for k in range(1, args.steps + 1):
        scene.step()
        if k % args.every == 0 or k == args.steps:
            title = f"fractured pieces, t = {scene.system.t * 1e3:.1f} ms"
            frames.append(frame_record(scene, collider, out, len(frames), title, bounds))
    hist = collider.stats.history
    summary = {
        "demo": "fracture_pile",
        "ranks": comm.size,
        "steps": args.steps,
        "t_end": scene.system.t,
        "surface_faces": collider.stats.num_faces,
        "fragments": int(scene.body.fragment_labels()[1]),
        "surface_rebuilds": sum(1 for h in hist if h.get("rebuilt")),
        "frames": frames,
        "max_intersections": max(f["intersections"] for f in frames),
        "steps_with_impulses": sum(h["ccd_pairs"] > 0 for h in hist),
        "steps_with_repulsions": sum(h["proximity"] > 0 for h in hist),
        "steps_with_zones": sum(h["zones"] > 0 for h in hist),
        "all_collision_free": all(h["collision_free"] for h in hist),
        "collision_seconds": sum(h["seconds"] for h in hist),
        "gather_bytes": collider.stats.gather_bytes,
    }
    if comm.rank == 0:
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
        print(json.dumps({k: v for k, v in summary.items() if k != "frames"}))
    summary["surface"] = collider.saved_surface
    return summary


if __name__ == "__main__":
    main()
