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

from mpi4py import MPI

import numpy as np
from _collide import (
    collision_summary,
    finish,
    ground_scene,
    output_dir,
    parse_args,
    run_frames,
    throw,
)

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.physics import NeoHookean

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


def main(argv=None, comm=None):
    """Run the demo (collective on ``comm``, default ``COMM_WORLD``); returns the summary
    with the final saved collision surface under ``"surface"`` (not written)."""
    args = parse_args(argv, "Five tetrahedra with an embedded cut.", "out_five_tets", quick_every=6)
    comm = MPI.COMM_WORLD if comm is None else comm
    out = output_dir(comm, args.out)
    x, tets = five_tetrahedra()
    body = CutBody.from_arrays(comm, x, tets)
    body.cut_plane(cut_point, cut_normal)
    scene, collider = ground_scene(body, material, thickness)
    throw(scene, np.array(size) / 2 + [0.0, 0.0, height], speed, spin)
    bounds = np.array([[-0.05, -0.05, 0.0], [size[0] + 0.05, size[1] + 0.05, 0.25]])
    frames = run_frames(scene, collider, args, "five tetrahedra", bounds)
    summary = collision_summary("five_tets", scene, collider, args, frames)
    return finish(summary, collider, out, comm)


if __name__ == "__main__":
    main()
