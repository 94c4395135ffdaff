# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A brittle wall shattered by a heavy ball
#
# This demo emphasizes: stress-driven fracture and self-collision together (paper
# sections 6.2 and 7, issue 17):
#
# - a wall of tetrahedra stands on a frictional ground plane; a heavy ball (a
#   kinematic `Sphere`: its motion is prescribed, as if infinitely heavy) flies into
#   it at `--speed`; the wall cracks where its tensile stress passes `--threshold`
#   (`SceneFracture` over a Rankine `Fracture`), the pieces fall and pile up on the
#   ground, integrated with the paper's Newmark scheme;
# - the pieces collide with each other (`SelfCollider`): at every fracture event the
#   fresh crack faces (coincident) retreat into their own material until the exact
#   test finds no intersecting pair (`untangle.separate`, `cone_directions`), and a new
#   surface starts from the old collision-free one where its vertices are the old ones
#   (`carry_drift`);
# - after *every* step the saved collision surface is checked for intersecting
#   triangle pairs (exact test, `SelfCollider(check=True)`): the summary's
#   `intersections_per_step` lists them and `max_intersections_any_step` must be 0.
#
# Outputs in `--out`: `frame_*.png` (the saved collision surface, coloured by
# fragment), `volume.pvd` with `volume_*.vtu` (open the .pvd in ParaView: the cut
# simulation mesh with its displacement and velocity) and `summary.json`.
#
# ```
# python demos/demo_shatter.py                  # writes out_shatter/
# mpirun -n 2 python demos/demo_shatter.py
# python demos/demo_shatter.py --quick          # what the tests run
# ```

# +
from __future__ import annotations

from mpi4py import MPI

import numpy as np
from _cli import DemoParser
from _collide import collision_summary, finish, frame_record, ground_scene, output_dir

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import VolumeWriter
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.collisions.obstacles import Moving, Sphere, linear_motion
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import NeoHookean

# -

# ## Scene (SI units)

# +
size = (0.4, 0.1, 0.3)  # the wall [m]: x along it, y its thickness, z up
height = 5e-4  # gap to the ground at t = 0 [m]
radius = 0.07  # the ball [m]
material = NeoHookean(E=2.0e5, nu=0.3, density=1000.0)  # a soft, brittle block
thickness = 1e-3  # self-collision proximity [m]


def main(argv=None, comm=None):
    """Run the demo (collective on ``comm``, default ``COMM_WORLD``); returns the summary
    with the final saved collision surface under ``"surface"`` (not written)."""
    parser = DemoParser("A brittle wall shattered by a heavy ball.", "out_shatter")
    parser.add_argument("--cells", type=int, nargs=3, default=(6, 2, 4), quick=(3, 1, 2),
                        help="cubes per direction (6 tetrahedra each)")  # fmt: skip
    parser.add_argument("--steps", type=int, default=300, quick=16, help="time steps")
    parser.add_argument("--every", type=int, default=20, quick=8, help="frame every N steps")
    parser.add_argument("--speed", type=float, default=4.0, help="ball speed [m/s]")
    parser.add_argument("--threshold", type=float, default=2e3, help="tensile threshold [Pa]")
    args = parser.parse(argv)
    comm = MPI.COMM_WORLD if comm is None else comm
    out = output_dir(comm, args.out)
    x, tets = box_simplices(
        tuple(args.cells), lower=(0.0, 0.0, height), upper=(size[0], size[1], height + size[2])
    )
    root = comm.rank == 0
    body = CutBody.from_arrays(comm, x if root else None, tets if root else None)
    T = args.threshold
    fracture = SceneFracture(
        Fracture(body.local.parent, (T, 10.0 * T, 10.0 * T), initiation_budget="auto")
    )
    # the ball starts touching the wall's face y = 0 at mid height, a third along it
    ball = Moving(
        Sphere((0.0, 0.0, 0.0), radius),
        linear_motion((0.0, args.speed, 0.0), offset=(size[0] / 3, -radius, height + size[2] / 2)),
    )
    scene, collider = ground_scene(
        body, material, thickness, shapes=[ball], fracture=fracture, progress=False
    )
    volume = VolumeWriter(out, comm)
    bounds = np.array([[-0.05, -0.1, 0.0], [size[0] + 0.05, size[1] + 0.3, size[2] + 0.02]])
    dt0 = scene.integrator.suggested_dt(scene.system)
    frames, dts = [], []
    for k in range(1, args.steps + 1):
        t = scene.system.t
        scene.step()
        dts.append(scene.system.t - t)
        if k % args.every == 0 or k == args.steps:
            title = f"shattered wall, t = {scene.system.t * 1e3:.1f} ms"
            frames.append(frame_record(scene, collider, out, len(frames), title, bounds))
            volume.write(scene.body, scene.system.t, scene.system.u, scene.system.v)
    labels = scene.body.fragment_labels()
    summary = collision_summary(
        "shatter",
        scene,
        collider,
        args,
        frames,
        cells=len(tets),
        cut_cells=int(scene.body.summary()["cut_cells"]),
        fragments=int(labels[1]),
        surface_rebuilds=sum(1 for h in collider.stats.history if h.get("rebuilt")),
        intersections_per_step=[int(h["intersections"]) for h in collider.stats.history],
        uncut_dt=dt0,
        min_dt_over_uncut_dt=min(dts) / dt0,
    )
    return finish(summary, collider, out, comm)


if __name__ == "__main__":
    main()
