# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A spherical shell prescored with a level set breaks out along it (paper figure 16)
#
# This demo emphasizes: fracture control by level-set prescoring and "no crack"
# regions (paper section 7), on a shell of about 1K triangles:
#
# - a geodesic sphere of 980 triangles, radius 0.1 m, thickness 1 mm, under internal
#   pressure (membrane stress $pR/2t$ in every tangent direction, so the Rankine
#   condition alone has no preferred direction);
# - a level set $\phi$ stored at the nodes: the outline of a "mouse" (a head and two
#   ears, a union of three discs) drawn on the sphere;
# - the prescored triangles are those where $\phi$ changes sign: there the cut is
#   the one the signs of $\phi$ give, with its nodes where $\phi$ interpolates to
#   zero; everywhere else is a no-crack region;
# - one initiation point on the outline (budget 1): the crack starts there and runs
#   around the outline, one ring per step, until the mouse breaks out.
#
# Outputs in `--out` (default `out_shell_prescored/`): `frame_NNNN.png` (crack in
# red), `exploded.png`, `summary.json`.
#
# ```
# python demos/demo_shell_prescored.py
# mpirun -n 2 python demos/demo_shell_prescored.py
# python demos/demo_shell_prescored.py --quick     # what the tests run
# ```

# +
from __future__ import annotations

import time

from mpi4py import MPI

import numpy as np
from _cli import DemoParser
from _shells import (
    explode,
    fracture_fingerprint,
    output_dir,
    render_shell,
    render_state,
    sphere_body,
    sphere_membrane_stress,
    write_summary,
)

from vnode_dolfinx.bridge.frames import gather_surface
from vnode_dolfinx.fracture import Fracture, fracture_body_step

# -

# ## Parameters (SI units) and the mouse
#
# The mouse is drawn on the hemisphere facing $+x$ in the chart
# $(u, v) = (y, z) / R$ (orthographic projection onto the plane $x = 0$):
# $\phi = \min_i (|(u, v) - c_i| - r_i)$ over the discs of the head and the ears,
# and $\phi = 1$ on the far hemisphere.

# +
RADIUS = 0.1  # m
THICKNESS = 1.0e-3  # m
PRESSURE = 2.0e4  # Pa: membrane stress p R / (2 t) = 1 MPa
THRESHOLDS = (0.5e6, 5.0e6)  # Pa, first and second cut of a triangle
DISCS = ((0.0, -0.1, 0.42), (-0.38, 0.35, 0.24), (0.38, 0.35, 0.24))  # (u, v, r)


def mouse_phi(x: np.ndarray) -> np.ndarray:
    """The mouse level set at points ``x (n, 3)`` (negative inside the mouse)."""
    u, v = x[:, 1] / RADIUS, x[:, 2] / RADIUS
    d = np.min([np.hypot(u - a, v - b) - r for a, b, r in DISCS], axis=0)
    return np.where(x[:, 0] > 0, d, 1.0)


def parse_args(argv=None):
    parser = DemoParser(
        "A prescored spherical shell breaking out.",
        out="out_shell_prescored",
        quick_help="500 triangles",
    )
    parser.add_argument(
        "--n", type=int, default=7, quick=5, help="sphere frequency (20 n^2 triangles)"
    )
    return parser.parse(argv)


# -

# ## The run


# +
def main(argv=None, comm=MPI.COMM_WORLD):
    args = parse_args(argv)
    out = output_dir(comm, args.out)
    body, cells = sphere_body(comm, args.n, RADIUS)
    lp = body.local.parent
    sigma = sphere_membrane_stress(lp.x, lp.cells, (0, 0, 0), PRESSURE, 0.0, THICKNESS)
    phi = mouse_phi(lp.x)
    pv = phi[lp.cells]
    prescored = (pv.min(axis=1) <= 0) & (pv.max(axis=1) > 0)
    # the initiation point: the bottom of the head, on the outline
    a, b, r = DISCS[0]
    v0 = b - r
    seed = RADIUS * np.array([np.sqrt(1 - a**2 - v0**2), a, v0])
    h = 2 * np.pi * RADIUS / (5 * args.n)
    fracture = Fracture(
        lp,
        THRESHOLDS,
        initiation_budget=1,
        seeds=[seed],
        seed_radii=h,
        prescore_phi=phi,
        no_crack=~prescored,
    )
    every = 20 if args.quick else 3
    bounds = np.array([[-RADIUS] * 3, [RADIUS] * 3]) * 1.05
    view = (10.0, 5.0)
    rows, pictures = [], 0
    t0 = time.perf_counter()
    for step in range(1, 20 * args.n):
        if fracture_body_step(body, fracture, sigma) is None:
            break
        s = body.summary()
        rows.append(dict(step=step, cut_cells=s["cut_cells"], fragments=s["fragments"]))
        if step % every == 0:
            pictures += 1
            render_state(
                out / f"frame_{pictures:04d}.png",
                body,
                bounds=bounds,
                view=view,
                front_of=(0, 0, 0),
                title=f"step {step}: {s['cut_cells']} cut triangles, {s['fragments']} fragment(s)",
            )
    seconds = time.perf_counter() - t0
    frame = gather_surface(body)
    n_prescored = int(comm.allreduce(int((prescored & body.local.owned).sum()), op=MPI.SUM))
    result = dict(
        demo="shell_prescored",
        ranks=comm.size,
        triangles=int(len(cells)),
        steps=len(rows),
        prescored_cells=n_prescored,
        **fracture_fingerprint(body),
        seconds=seconds,
        seconds_per_step=seconds / max(len(rows), 1),
    )
    if comm.rank == 0:
        render_shell(
            out / "exploded.png",
            explode(frame, (0, 0, 0), 0.5 * RADIUS),
            None,
            view=view,
            title=f"the mouse broke out after {len(rows)} steps (exploded view)",
        )
        result["growth"] = rows
    write_summary(out, "shell_prescored", result, comm)
    if comm.rank == 0:
        assert result["fragments"] == 2, result
        assert result["cut_cells"] == n_prescored, result  # only the outline broke
    return result


if __name__ == "__main__":
    main()
# -
