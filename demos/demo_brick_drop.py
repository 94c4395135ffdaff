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

from mpi4py import MPI

import numpy as np
from _collide import (
    collision_summary,
    finish,
    ground_scene,
    output_dir,
    parse_args,
    run_frames,
)

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.physics import NeoHookean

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


def main(argv=None, comm=None):
    """Run the demo (collective on ``comm``, default ``COMM_WORLD``); returns the summary
    with the final saved collision surface under ``"surface"`` (not written)."""
    args = parse_args(argv, "A cut brick falling onto the ground.", "out_brick_drop", quick_every=6)
    comm = MPI.COMM_WORLD if comm is None else comm
    out = output_dir(comm, args.out)
    x, tets = box_simplices(
        cells, lower=(0.0, 0.0, height), upper=(size[0], size[1], height + size[2])
    )
    body = CutBody.from_arrays(comm, x, tets)
    body.cut_plane(cut_point, cut_normal)
    scene, collider = ground_scene(body, material, thickness)
    scene.system.arr(scene.system.v)[:, 2] = -speed
    bounds = np.array([[-0.05, -0.05, 0.0], [size[0] + 0.05, size[1] + 0.05, 0.25]])
    frames = run_frames(scene, collider, args, "cut brick", bounds)
    summary = collision_summary("brick_drop", scene, collider, args, frames)
    return finish(summary, collider, out, comm)


if __name__ == "__main__":
    main()
