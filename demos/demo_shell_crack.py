# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A single crack initiation propagating through a spherical shell (paper figure 6)
#
# This demo emphasizes: fracture of a thin shell with one initiation point (paper
# section 7), on a distributed `CutBody` of about 1K triangles:
#
# - a geodesic sphere of 980 triangles (`core.meshgen.sphere_triangles(7)`), radius
#   0.1 m, thickness 1 mm;
# - the load: internal pressure plus two forces pulling the poles apart, given by the
#   membrane equilibrium stress of the sphere (below). The largest principal stress is
#   meridional everywhere, so cracks want to run along parallels;
# - the Rankine condition on the smoothed stress with the fracture normal projected
#   onto each triangle's plane, propagation bias `beta1`, and an initiation budget of
#   one, at a seed on the 25th parallel: a single crack starts there and grows by one
#   ring of triangles per step, in both directions, until its ends meet and a cap
#   breaks off;
# - pictures of the growing crack and an exploded view of the two pieces, and a JSON
#   summary (steps, cut triangles, fragments and their areas).
#
# Outputs in `--out` (default `out_shell_crack/`): `frame_NNNN.png`, `exploded.png`,
# `shell_crack.json`.
#
# ```
# python demos/demo_shell_crack.py
# mpirun -n 2 python demos/demo_shell_crack.py
# python demos/demo_shell_crack.py --quick         # what the tests run
# ```
#
# ## The load: membrane stress of a sphere
#
# For a sphere of radius $R$ under internal pressure $p$ and forces $F$ pulling the
# poles apart, the equilibrium of the cap above colatitude $\varphi$ and of a
# membrane element give the stress resultants (N/m)
#
# $$ N_\varphi = \frac{pR}{2} + \frac{F}{2\pi R \sin^2\varphi}, \qquad
#    N_\theta = pR - N_\varphi, $$
#
# and the Cauchy stress $\sigma = (N_\theta P + (N_\varphi - N_\theta)\, m m^T)/t$
# with $P$ the tangent projector and $m$ the meridian direction
# (`_shells.sphere_membrane_stress`). This is the stress of the intact shell: the
# run is quasi-static with the load held, as in `demo_notched_bar.py`; the crack
# path is decided by the Rankine condition and the propagation bias alone.

# +
from __future__ import annotations

import argparse
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np
from _shells import (
    cut_cell_gids,
    explode,
    fragment_areas,
    gather_crack,
    render_shell,
    sphere_membrane_stress,
    write_summary,
)

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import gather_surface
from vnode_dolfinx.core.meshgen import sphere_triangles
from vnode_dolfinx.fracture import Fracture, fracture_body_step

# -

# ## Parameters (SI units)

# +
RADIUS = 0.1  # m
THICKNESS = 1.0e-3  # m
PRESSURE = 2.0e4  # Pa, internal pressure
POLE_FORCE = 400.0  # N, pulling each pole outward
THRESHOLDS = (1.2e6, 1.0e7)  # Pa, tensile strength of a triangle's 1st and 2nd cut
PROPAGATION_BIAS = 2.0e6  # Pa, beta1
SEED_LATITUDE_DEG = 25.0  # the one initiation point, on the meridian y = 0


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description="A crack running through a spherical shell.")
    parser.add_argument("--n", type=int, default=7, help="sphere frequency (20 n^2 triangles)")
    parser.add_argument("--quick", action="store_true", help="500 triangles (for the tests)")
    parser.add_argument("--out", type=Path, default=Path("out_shell_crack"))
    args = parser.parse_args(argv)
    if args.quick:
        args.n = 5
    return args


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
    lp = body.local.parent
    sigma = sphere_membrane_stress(lp.x, lp.cells, (0, 0, 0), PRESSURE, POLE_FORCE, THICKNESS)
    lat = np.deg2rad(SEED_LATITUDE_DEG)
    seed = RADIUS * np.array([np.cos(lat), 0.0, np.sin(lat)])
    h = 2 * np.pi * RADIUS / (5 * args.n)  # about one edge length
    fracture = Fracture(
        lp,
        THRESHOLDS,
        beta1=PROPAGATION_BIAS,
        initiation_budget=1,
        seeds=[seed],
        seed_radii=h,
    )
    every = 10 if args.quick else 2
    bounds = np.array([[-RADIUS] * 3, [RADIUS] * 3]) * 1.05
    rows, pictures = [], 0
    t0 = time.perf_counter()
    for step in range(1, 20 * args.n):
        if fracture_body_step(body, fracture, sigma) is None:
            break  # nothing broke: the crack has stopped
        s = body.summary()
        rows.append(dict(step=step, cut_cells=s["cut_cells"], fragments=s["fragments"]))
        if step % every == 0:
            frame, crack = gather_surface(body), gather_crack(body)
            if comm.rank == 0:
                pictures += 1
                render_shell(
                    out / f"frame_{pictures:04d}.png",
                    frame,
                    crack,
                    bounds=bounds,
                    view=(15.0, -20.0),
                    front_of=(0, 0, 0),
                    title=f"step {step}: {s['cut_cells']} cut triangles, "
                    f"{s['fragments']} fragment(s)",
                )
    seconds = time.perf_counter() - t0
    frame = gather_surface(body)
    areas = fragment_areas(body)
    gids = cut_cell_gids(body)
    result = dict(
        demo="shell_crack",
        ranks=comm.size,
        triangles=int(len(cells)),
        steps=len(rows),
        cut_cells=int(len(gids)),
        fragments=int(len(areas)),
        fragment_areas=[float(a) for a in areas],
        cut_cell_gid_digest=int(np.sum((gids + 1) * 7919 % 1000003)),
        seconds=seconds,
        seconds_per_step=seconds / max(len(rows), 1),
    )
    if comm.rank == 0:
        render_shell(
            out / "exploded.png",
            explode(frame, (0, 0, 0), 0.4 * RADIUS),
            None,
            view=(15.0, -20.0),
            title=f"{len(areas)} pieces after {len(rows)} steps (exploded view)",
        )
        result["growth"] = rows
    write_summary(out, "shell_crack", result, comm)
    if comm.rank == 0:
        assert result["fragments"] == 2, result
    return result


if __name__ == "__main__":
    main()
# -
