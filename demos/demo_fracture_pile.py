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
# - every fresh crack leaves coincident faces: at the fracture event the collider moves
#   them apart by a tiny offset (`1e-5` of the surface's size, into each side's own
#   material) and checks the result with the exact test; from the first step on they
#   are ordinary faces that CCD keeps apart (the few the check still finds are ignored
#   and untangled), and the pieces collide with each other (`SelfCollider`) and with
#   the ground (`RigidCollider`);
# - after *every* step the saved collision surface is checked for intersecting
#   triangle pairs (exact test, `SelfCollider(check=True)`): the summary's
#   `max_intersections_any_step` must be 0, also in the steps right after the mid-run
#   cut; PNG frames and a JSON summary go to `--out`.
#
# ```
# python demos/demo_fracture_pile.py                  # writes out_fracture_pile/
# mpirun -n 2 python demos/demo_fracture_pile.py
# python demos/demo_fracture_pile.py --quick          # what the tests run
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
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.dynamics import ScheduledCut
from vnode_dolfinx.physics import NeoHookean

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


def main(argv=None, comm=None):
    """Run the demo (collective on ``comm``, default ``COMM_WORLD``); returns the summary
    with the final saved collision surface under ``"surface"`` (not written)."""
    args = parse_args(argv, "Fractured pieces colliding.", "out_fracture_pile", quick_every=8)
    comm = MPI.COMM_WORLD if comm is None else comm
    out = output_dir(comm, args.out)
    x, tets = box_simplices(
        cells, lower=(0.0, 0.0, height), upper=(size[0], size[1], height + size[2])
    )
    body = CutBody.from_arrays(comm, x, tets)
    for point, normal in cuts_before:
        body.cut_plane(point, normal)
    cuts = [ScheduledCut(cut_time, lambda b: b.cut_plane(*cut_later))]
    scene, collider = ground_scene(body, material, thickness, cuts)
    throw(scene, np.array(size) / 2 + [0.0, 0.0, height], speed, spin)
    bounds = np.array([[-0.05, -0.05, 0.0], [size[0] + 0.05, size[1] + 0.05, 0.3]])
    frames = run_frames(scene, collider, args, "fractured pieces", bounds)
    summary = collision_summary(
        "fracture_pile",
        scene,
        collider,
        args,
        frames,
        fragments=int(scene.body.fragment_labels()[1]),
        surface_rebuilds=sum(1 for h in collider.stats.history if h.get("rebuilt")),
    )
    return finish(summary, collider, out, comm)


if __name__ == "__main__":
    main()
