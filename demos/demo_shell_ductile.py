# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Ductile fracture of a spherical shell (paper figure 14)
#
# This demo emphasizes: a thin shell that folds plastically and tears, simulated in
# time with the paper's mixed explicit-implicit scheme on a cut triangle mesh that
# changes as it tears:
#
# - a geodesic sphere of 980 triangles (radius 0.1 m, thickness 2 mm), a soft
#   neo-Hookean membrane (plane stress) with hinge bending
#   (`shells.ShellModel`), and **bending plasticity**: wherever a hinge bends more
#   than the yield angle from its rest angle, the rest angle follows, so the folds
#   stay (the ductile part);
# - its polar caps are gripped and pulled apart; the shell stretches into a
#   crumpled tube and tears near the grips;
# - fracture in the scene (`fracture.SceneFracture`): after every step, the Rankine
#   condition on the smoothed membrane Cauchy stress, the fracture normal projected
#   onto each triangle, propagation bias, and at most two initiation points; every
#   new crack rebuilds the topology (virtual nodes) and the state moves exactly onto
#   the new mesh;
# - the library's fracture decisions do not depend on the partition (smoothing in
#   global id order, tie rule `tie_tolerance`, docs/fracture.md), so 1 and 2 ranks
#   give the same cracks without any rounding here.
#
# Outputs in `--out` (default `out_shell_ductile/`): `frame_NNNN.png` (deformed
# shell, crack in red), `summary.json` (steps, fracture events, fragments,
# seconds per frame).
#
# ```
# python demos/demo_shell_ductile.py
# mpirun -n 2 python demos/demo_shell_ductile.py
# python demos/demo_shell_ductile.py --quick       # 320 triangles (what tests run)
# ```

# +
from __future__ import annotations

import time

from mpi4py import MPI

import numpy as np
from _cli import DemoParser
from _shells import (
    fracture_fingerprint,
    output_dir,
    render_state,
    sphere_body,
    write_summary,
)

from vnode_dolfinx.dynamics import PaperNewmark, moving_grip
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import NeoHookean
from vnode_dolfinx.shells import ShellModel, shell_scene

# -

# ## Parameters (SI units)

# +
RADIUS = 0.1  # m
THICKNESS = 2.0e-3  # m
MATERIAL = NeoHookean(E=1.0e6, nu=0.3, density=1000.0)  # a soft rubbery membrane
BENDING_YIELD = 0.05  # rad: folds beyond this stay
GRIP_CAP = 0.85  # the caps z > 0.85 R and z < -0.85 R are gripped
PULL_SPEED = 4.0  # m/s, each cap
THRESHOLDS = (2.0e5, 1.0e6)  # Pa, first and second cut of a triangle
PROPAGATION_BIAS = 1.0e5  # Pa
INITIATIONS = 2  # crack initiation points (global budget)
FRAME_STEPS = 10  # time steps per frame


def parse_args(argv=None):
    parser = DemoParser(
        "Ductile fracture of a spherical shell.",
        out="out_shell_ductile",
        quick_help="320 triangles",
    )
    parser.add_argument(
        "--n", type=int, default=7, quick=4, help="sphere frequency (20 n^2 triangles)"
    )
    parser.add_argument("--frames", type=int, default=20, quick=5, help="frames (10 steps each)")
    return parser.parse(argv)


# -

# ## The scene
#
# `shell_scene(body, material, ShellModel(...), PaperNewmark(), grips=..., fracture=...)`:
# the explicit step is CFL-adaptive (re-estimated after every topology change), the
# grips hold the real nodes of the caps (a virtual copy of a gripped vertex, material
# of another piece, stays free).


# +
def main(argv=None, comm=MPI.COMM_WORLD):
    args = parse_args(argv)
    out = output_dir(comm, args.out)
    body, cells = sphere_body(comm, args.n, RADIUS)
    fracture = SceneFracture(
        Fracture(
            body.local.parent, THRESHOLDS, beta1=PROPAGATION_BIAS, initiation_budget=INITIATIONS
        ),
    )
    cap = GRIP_CAP * RADIUS
    grips = [
        moving_grip(lambda X: X[:, 2] > cap, (0.0, 0.0, PULL_SPEED)),
        moving_grip(lambda X: X[:, 2] < -cap, (0.0, 0.0, -PULL_SPEED)),
    ]
    scene = shell_scene(
        body,
        MATERIAL,
        ShellModel(thickness=THICKNESS, bending_yield=BENDING_YIELD),
        PaperNewmark(),
        grips=grips,
        fracture=fracture,
    )
    bounds = None
    t0 = time.perf_counter()
    steps, rows = 0, []
    for k in range(1, args.frames + 1):
        report = scene.run(steps=FRAME_STEPS)
        steps += report.steps
        if bounds is None:  # fixed axes for the film: the caps' travel at the end
            reach = RADIUS + PULL_SPEED * scene.system.t * args.frames
            bounds = np.array([[-RADIUS, -RADIUS, -reach], [RADIUS, RADIUS, reach]]) * 1.05
        s = body.summary()
        rows.append(
            dict(frame=k, t=scene.system.t, cut_cells=s["cut_cells"], fragments=s["fragments"])
        )
        if args.quick and k < args.frames:
            continue  # the tests' run draws only its last frame
        render_state(
            out / f"frame_{k:04d}.png",
            body,
            scene.system.u,
            bounds=bounds,
            view=(10.0, -30.0),
            title=f"t = {1e3 * scene.system.t:.1f} ms: {s['cut_cells']} cut triangles, "
            f"{s['fragments']} fragment(s)",
        )
    seconds = time.perf_counter() - t0
    result = dict(
        demo="shell_ductile",
        ranks=comm.size,
        triangles=int(len(cells)),
        steps=steps,
        frames=args.frames,
        t_end=scene.system.t,
        **fracture_fingerprint(body),
        fracture_events=len(fracture.events),
        first_fracture_t=fracture.events[0].t if fracture.events else None,
        seconds=seconds,
        seconds_per_frame=seconds / args.frames,
        seconds_per_step=seconds / max(steps, 1),
        frames_table=rows,
    )
    write_summary(out, "shell_ductile", result, comm)
    if comm.rank == 0:
        assert result["cut_cells"] > 0, result
    return result


if __name__ == "__main__":
    main()
# -
