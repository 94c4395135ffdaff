# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Edge-edge collision of a fractured spherical shell (paper figure 3)
#
# This demo emphasizes: self-collision of the embedded surface of a broken shell
# (paper section 6.2), whose contacts are between the crack rims, edge against edge:
#
# - a geodesic sphere of 980 triangles (radius 0.1 m, thickness 1 mm, soft
#   neo-Hookean membrane with hinge bending) broken in two along a tilted plane by
#   virtual nodes: the two rims coincide;
# - the paper's remedy for shells: after fracture the material is perturbed in its
#   plane, so the collision loop starts from a collision-free state:
#   `perturb_cracks(sys)` moves the nodes of the cut triangles in their plane, away
#   from the crack, by "an amount just larger than round-off" (1e-9 of the sphere's
#   size); the exact intersection test of the surface then finds nothing;
# - the upper piece is thrown sideways and down onto the lower one
#   (`Scene(..., self_collision=SelfCollider(...))`: proximity repulsions, CCD
#   impulses and rigid impact zones on the gathered material surface, between the
#   position and the velocity update of the paper's Newmark scheme). Its rim strikes
#   the lower rim and slides over it; the shells bend where they touch;
# - after *every* step the saved collision surface is checked for intersecting
#   triangle pairs (exact test, `SelfCollider(check=True)`): the summary's
#   `max_intersections_any_step` must be 0. The collider leaves a surface that is
#   already free of intersections as it is (no offset of its own pushes the rims out
#   of their plane).
#
# Outputs in `--out` (default `out_shell_collide/`): `frame_NNNN.png`,
# `summary.json` (contacts per frame, intersections, seconds per frame).
#
# ```
# python demos/demo_shell_collide.py
# mpirun -n 2 python demos/demo_shell_collide.py
# python demos/demo_shell_collide.py --quick       # 320 triangles (what tests run)
# ```

# +
from __future__ import annotations

import time

from mpi4py import MPI

import numpy as np
from _cli import DemoParser
from _shells import fragment_areas, render_shell, write_summary

from vnode_dolfinx.bridge import spaces
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import gather_surface
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.collisions.self_scene import SelfCollider
from vnode_dolfinx.core.meshgen import sphere_triangles
from vnode_dolfinx.dynamics import PaperNewmark
from vnode_dolfinx.physics import NeoHookean
from vnode_dolfinx.shells import ShellModel, perturb_cracks, shell_scene

# -

# ## Parameters (SI units)

# +
RADIUS = 0.1  # m
THICKNESS = 1.0e-3  # m, shell thickness
MATERIAL = NeoHookean(E=2.0e5, nu=0.3, density=1000.0)  # soft rubber
CUT_POINT = (0.0, 0.0, 0.0013)  # m, the fracture plane (off the mesh's vertices)
CUT_NORMAL = np.array([0.25, 0.0, 1.0]) / np.linalg.norm([0.25, 0.0, 1.0])
COLLISION_THICKNESS = 1.0e-3  # m, proximity distance of the repulsions
THROW = np.array([0.3, 0.0, -0.3])  # m/s, velocity of the upper piece
FRAME_STEPS = 10


def parse_args(argv=None):
    parser = DemoParser(
        "Edge-edge collision of a broken shell.",
        out="out_shell_collide",
        quick_help="320 triangles, 4 frames",
    )
    parser.add_argument(
        "--n", type=int, default=7, quick=4, help="sphere frequency (20 n^2 triangles)"
    )
    parser.add_argument("--frames", type=int, default=14, quick=4, help="frames of 10 steps")
    return parser.parse(argv)


def upper_blocks(sys):
    """Local dof blocks of the upper piece (the fragment with the larger mean height)."""
    body = sys.body
    labels, nfrag = body.fragment_labels()
    dofs = spaces.cell_dofs(sys.V)[: len(labels)]
    z = sys.kin.X[dofs].mean(axis=1)[:, 2]
    zsum = body.comm.allreduce(np.bincount(labels, weights=z, minlength=nfrag), op=MPI.SUM)
    count = body.comm.allreduce(np.bincount(labels, minlength=nfrag), op=MPI.SUM)
    top = int(np.argmax(zsum / count))
    return np.unique(dofs[labels == top])


# -

# ## The run


# +
def main(argv=None, comm=MPI.COMM_WORLD):
    args = parse_args(argv)
    out = args.out
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    x, cells = sphere_triangles(args.n, RADIUS)
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    body.cut_plane(CUT_POINT, CUT_NORMAL)  # the fracture: two pieces, coincident rims
    collider = SelfCollider(thickness=COLLISION_THICKNESS, check=True)
    scene = shell_scene(
        body,
        MATERIAL,
        ShellModel(thickness=THICKNESS),
        PaperNewmark(),
        self_collision=collider,
    )
    sys_ = scene.system
    top = upper_blocks(sys_)
    perturbed = perturb_cracks(
        sys_, check=surface_self_intersections
    )  # separate the rims (section 6.2)
    sys_.arr(sys_.v)[top] = THROW
    bounds = np.array([[-1.2, -1.1, -1.1], [1.4, 1.1, 1.2]]) * RADIUS
    rows = []
    t0 = time.perf_counter()
    for k in range(1, args.frames + 1):
        scene.run(steps=FRAME_STEPS)
        hist = collider.stats.history[-FRAME_STEPS:]
        faces, xs = collider.saved_surface
        frame = gather_surface(body, sys_.u)
        if comm.rank == 0:
            rows.append(
                dict(
                    frame=k,
                    t=sys_.t,
                    proximity_pairs=sum(h["proximity"] for h in hist),
                    ccd_pairs=sum(h["ccd_pairs"] for h in hist),
                    collision_free=all(h["collision_free"] for h in hist),
                    intersections=int(len(surface_self_intersections(faces, xs))),
                    max_intersections_any_step=max(h["intersections"] for h in hist),
                    intersections_synced=int(len(surface_self_intersections(frame.faces, frame.x))),
                )
            )
            if not args.quick or k == args.frames:
                render_shell(
                    out / f"frame_{k:04d}.png",
                    frame,
                    None,
                    bounds=bounds,
                    view=(10.0, -60.0),
                    title=f"t = {1e3 * sys_.t:.1f} ms: {rows[-1]['proximity_pairs']} "
                    f"close pairs, {rows[-1]['ccd_pairs']} collisions this frame",
                )
    seconds = time.perf_counter() - t0
    areas = fragment_areas(body)
    hist = collider.stats.history
    result = dict(
        demo="shell_collide",
        ranks=comm.size,
        triangles=int(len(cells)),
        steps=len(hist),
        frames=args.frames,
        t_end=sys_.t,
        fragments=int(len(areas)),
        perturbation=perturbed.amount,
        perturbed_nodes=perturbed.moved_nodes,
        intersections_after_perturbation=perturbed.intersections,
        fragment_areas=[float(a) for a in areas],
        surface_faces=collider.stats.num_faces,
        max_intersections_any_step=max(h["intersections"] for h in hist),
        steps_with_intersections=sum(h["intersections"] != 0 for h in hist),
        steps_with_contact=sum(h["proximity"] > 0 or h["ccd_pairs"] > 0 for h in hist),
        all_collision_free=all(h["collision_free"] for h in hist),
        collision_seconds=sum(h["seconds"] for h in hist),
        seconds=seconds,
        seconds_per_frame=seconds / args.frames,
    )
    if comm.rank == 0:
        result["max_intersections"] = max(r["intersections"] for r in rows)
        result["frames_table"] = rows
    write_summary(out, "shell_collide", result, comm)
    if comm.rank == 0:
        assert result["fragments"] == 2 and result["max_intersections"] == 0, result
        assert result["max_intersections_any_step"] == 0, result
        assert result["intersections_after_perturbation"] == 0, result
    return result


if __name__ == "__main__":
    main()
# -
