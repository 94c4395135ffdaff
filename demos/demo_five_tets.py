# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Embedded collisions with five tetrahedra (paper figure 15)
#
# This demo emphasizes: collisions of an *embedded* surface, the paper's simple
# scenario of figure 15: a cube made of only five tetrahedra (a central one and four
# corners) is cut by a tilted plane, so both pieces' surfaces run through the
# elements, and only the virtual nodes let them move apart:
#
# - the cut faces coincide after the cut: the collision loop ignores them and
#   untangling pushes them apart (section 6.2, after fracture);
# - the cube, spinning, is thrown at the ground (`RigidCollider`): the lower piece
#   stops and the upper one hits it (`SelfCollider`: repulsions, CCD impulses, rigid
#   impact zones); corrections of embedded surface vertices go to the virtual and
#   interior nodes as the average over their embedded children;
# - every saved frame counts the surface triangle pairs that intersect (exact test):
#   it must be 0; PNG frames and a JSON summary go to `--out`.
#
# ```
# python demos/demo_five_tets.py                  # writes out_five_tets/
# mpirun -n 2 python demos/demo_five_tets.py
# python demos/demo_five_tets.py --quick          # what the tests run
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
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.collisions.obstacles import Plane
from vnode_dolfinx.collisions.rigid import RigidCollider
from vnode_dolfinx.collisions.self_scene import SelfCollider
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene
from vnode_dolfinx.physics import NeoHookean


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description="Five tetrahedra with an embedded cut.")
    parser.add_argument("--steps", type=int, default=160, help="time steps (default 160)")
    parser.add_argument("--every", type=int, default=8, help="save a frame every N steps")
    parser.add_argument("--quick", action="store_true", help="short run, for the tests")
    parser.add_argument("--out", type=Path, default=Path("out_five_tets"), help="output dir")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.every = 24, 6
    return args


# -

# ## Scene (SI units)

# +
size = (0.2, 0.2, 0.2)  # the cube [m]
height = 0.01  # initial gap to the ground [m]
speed = 1.0  # initial downward speed [m/s]
spin = (0.0, 6.0, 0.0)  # initial angular velocity [rad/s]
cut_point, cut_normal = (0.1, 0.1, 0.107), (0.5, 0.2, 1.0)  # tilted, clear of vertices


def five_tetrahedra():
    """A cube split into five tetrahedra: ``x (8, 3)``, ``cells (5, 4)``, positive."""
    x = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=float)
    x = x * np.array(size) + [0.0, 0.0, height]
    cells = np.array([[1, 2, 4, 7], [0, 1, 2, 4], [3, 1, 2, 7], [5, 1, 4, 7], [6, 2, 4, 7]])
    d = x[cells]
    vol = np.einsum("ij,ij->i", np.cross(d[:, 1] - d[:, 0], d[:, 2] - d[:, 0]), d[:, 3] - d[:, 0])
    cells[vol < 0] = cells[vol < 0][:, [1, 0, 2, 3]]
    return x, cells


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
    x, tets = five_tetrahedra()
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
    X = scene.system.kin.X
    centre = np.array(size) / 2 + [0.0, 0.0, height]
    scene.system.arr(scene.system.v)[:] = np.cross(spin, X - centre) + [0.0, 0.0, -speed]
    bounds = np.array([[-0.05, -0.05, 0.0], [size[0] + 0.05, size[1] + 0.05, 0.25]])
    frames = []
    for k in range(1, args.steps + 1):
        scene.step()
        if k % args.every == 0 or k == args.steps:
            title = f"five tetrahedra, t = {scene.system.t * 1e3:.1f} ms"
            frames.append(frame_record(scene, collider, out, len(frames), title, bounds))
    hist = collider.stats.history
    summary = {
        "demo": "five_tets",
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
