# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A cut brick whose halves fall onto the ground and onto each other
#
# This demo emphasizes: self-collision of the embedded material surface (paper
# section 6.2) together with a rigid obstacle (section 6.1), on a distributed
# `CutBody`:
#
# - a brick of tetrahedra is cut in two by a tilted plane with virtual nodes (no
#   remeshing); the two cut faces coincide, so the collision loop starts by ignoring
#   them and untangling pushes them apart (the paper's treatment after fracture);
# - the brick is thrown at the ground: the lower half stops on the ground plane
#   (`RigidCollider`), the upper half lands on it (`SelfCollider`: proximity
#   repulsions, CCD impulses, rigid impact zones on the gathered global surface);
# - every saved frame counts the surface triangle pairs that intersect (exact test):
#   it must be 0; PNG frames and a JSON summary go to `--out`.
#
# ```
# python demos/demo_brick_drop.py                  # writes out_brick_drop/
# mpirun -n 2 python demos/demo_brick_drop.py
# python demos/demo_brick_drop.py --quick          # what the tests run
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
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene
from vnode_dolfinx.physics import NeoHookean


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description="A cut brick falling onto the ground.")
    parser.add_argument("--steps", type=int, default=160, help="time steps (default 160)")
    parser.add_argument("--every", type=int, default=8, help="save a frame every N steps")
    parser.add_argument("--quick", action="store_true", help="short run, for the tests")
    parser.add_argument("--out", type=Path, default=Path("out_brick_drop"), help="output dir")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.every = 24, 6
    return args


# -

# ## Scene (SI units)

# +
size = (0.4, 0.2, 0.2)  # brick [m]
cells = (4, 2, 2)  # cubes per direction (6 tetrahedra each)
height = 0.01  # initial gap to the ground [m]
speed = 1.0  # initial downward speed [m/s]
cut_point, cut_normal = (0.2, 0.1, 0.117), (0.35, 0.0, 1.0)  # tilted, clear of vertices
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
    body.cut_plane(cut_point, cut_normal)
    collider = SelfCollider(thickness=thickness)
    scene = Scene(
        body,
        material,
        PaperNewmark(cfl=0.5),
        loads=[Gravity((0.0, 0.0, -9.81))],
        obstacles=[RigidCollider([Plane((0, 0, 0), (0, 0, 1))], friction=0.5)],
        self_collision=collider,
    )
    scene.system.arr(scene.system.v)[:, 2] = -speed
    bounds = np.array([[-0.05, -0.05, 0.0], [size[0] + 0.05, size[1] + 0.05, 0.25]])
    frames = []
    for k in range(1, args.steps + 1):
        scene.step()
        if k % args.every == 0 or k == args.steps:
            title = f"cut brick, t = {scene.system.t * 1e3:.1f} ms"
            frames.append(frame_record(scene, collider, out, len(frames), title, bounds))
    hist = collider.stats.history
    summary = {
        "demo": "brick_drop",
        "ranks": comm.size,
        "steps": args.steps,
        "t_end": scene.system.t,
        "surface_faces": collider.stats.num_faces,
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
