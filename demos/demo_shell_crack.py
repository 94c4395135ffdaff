# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A single crack initiation propagating through a spherical shell (paper figure 6)
#
# This demo emphasizes: fracture of a thin shell from one initiation point (paper
# section 7), on a distributed `CutBody` of about 1K triangles, in two settings:
#
# - **dynamic (default): a balloon bursts.** A geodesic sphere of 980 triangles
#   (`core.meshgen.sphere_triangles(7)`, radius 0.1 m, thickness 1 mm, a soft
#   neo-Hookean membrane with hinge bending) is inflated by an internal pressure
#   (`shells.shell_scene` with a `ShellModel(...)`, the paper's Newmark scheme). Fracture is
#   tested after every step (`fracture.SceneFracture`): Rankine on the smoothed
#   membrane stress, the fracture normal projected onto each triangle, propagation
#   bias, and an initiation budget of one, at a seed on the 20th parallel. Once the
#   stretched membrane reaches its strength there, a single crack starts, runs
#   through the shell driven by the stress at its tips, and the flaps peel open;
# - **quasi-static (`--quasistatic`): a cap breaks off.** The sphere's membrane
#   equilibrium stress under internal pressure and pulled poles is held while
#   fracture steps run until nothing breaks: the largest principal stress is
#   meridional, the crack grows one ring per step along the 25th parallel in both
#   directions, its ends meet and a cap breaks off.
#
# Outputs in `--out` (default `out_shell_crack/`): `frame_NNNN.png` (crack in red),
# `exploded.png` (quasi-static) and `summary.json` (steps, cut triangles,
# fragments and their areas, seconds per frame).
#
# ```
# python demos/demo_shell_crack.py                 # dynamic burst, 980 triangles
# python demos/demo_shell_crack.py --quasistatic
# mpirun -n 2 python demos/demo_shell_crack.py
# python demos/demo_shell_crack.py --quick         # what the tests run
# ```
#
# ## The loads
#
# *Dynamic:* the pressure $p$ acts on the rest normal $n = X / |X|$ as a body force
# $f = (p / t)\, n$ per unit volume (so $p\, n$ per unit area; a load that does not
# follow the deforming normal, which is adequate while the flaps open). The first
# crack appears where the membrane stress $\approx pR'/2t$ of the inflated sphere
# (radius $R'$) reaches the threshold.
#
# *Quasi-static:* for a sphere of radius $R$ under internal pressure $p$ and forces
# $F$ pulling the poles apart, the equilibrium of the cap above colatitude
# $\varphi$ and of a membrane element give the stress resultants (N/m)
#
# $$ N_\varphi = \frac{pR}{2} + \frac{F}{2\pi R \sin^2\varphi}, \qquad
#    N_\theta = pR - N_\varphi, $$
#
# and the Cauchy stress $\sigma = (N_\theta P + (N_\varphi - N_\theta)\, m m^T)/t$
# with $P$ the tangent projector and $m$ the meridian direction
# (`_shells.sphere_membrane_stress`). This is the stress of the intact shell, held
# as in `demo_notched_bar.py`: the crack path comes from the Rankine condition and the
# propagation bias alone.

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
from vnode_dolfinx.dynamics import BodyForce, PaperNewmark
from vnode_dolfinx.fracture import Fracture, SceneFracture, fracture_body_step
from vnode_dolfinx.physics import NeoHookean
from vnode_dolfinx.shells import ShellModel, shell_scene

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

# dynamic burst
MATERIAL = NeoHookean(E=1.0e6, nu=0.3, density=1000.0)  # a soft rubbery membrane
BURST_PRESSURE = 3.0e3  # Pa, internal pressure (held from t = 0)
BURST_THRESHOLDS = (2.0e5, 1.0e6)  # Pa
BURST_BIAS = 1.0e5  # Pa, beta1
BURST_SEED_LATITUDE_DEG = 20.0
FRAME_STEPS = 10  # time steps per frame


def parse_args(argv=None):
    parser = DemoParser(
        "A crack running through a spherical shell.",
        out="out_shell_crack",
        quick_help="320-500 triangles",
    )
    parser.add_argument(
        "--n",
        type=int,
        default=7,
        quick=lambda a: 5 if a.quasistatic else 4,
        help="sphere frequency (20 n^2 triangles; with --quick 5 quasi-static, 4 dynamic)",
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=14,
        quick=lambda a: 0 if a.quasistatic else 5,
        help="dynamic: frames of 10 steps (with --quick 5)",
    )
    parser.add_argument(
        "--quasistatic",
        action="store_true",
        help="hold the intact sphere's stress instead of simulating",
    )
    return parser.parse(argv)


# -

# ## The run


# +
def quasistatic(args, comm):
    """The held-stress run: fracture steps until nothing breaks."""
    out = args.out
    body, cells = sphere_body(comm, args.n, RADIUS)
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
            pictures += 1
            render_state(
                out / f"frame_{pictures:04d}.png",
                body,
                bounds=bounds,
                view=(15.0, -20.0),
                front_of=(0, 0, 0),
                title=f"step {step}: {s['cut_cells']} cut triangles, {s['fragments']} fragment(s)",
            )
    seconds = time.perf_counter() - t0
    frame = gather_surface(body)
    result = dict(
        demo="shell_crack",
        mode="quasistatic",
        ranks=comm.size,
        triangles=int(len(cells)),
        steps=len(rows),
        **fracture_fingerprint(body),
        seconds=seconds,
        seconds_per_step=seconds / max(len(rows), 1),
    )
    if comm.rank == 0:
        render_shell(
            out / "exploded.png",
            explode(frame, (0, 0, 0), 0.4 * RADIUS),
            None,
            view=(15.0, -20.0),
            title=f"{result['fragments']} pieces after {len(rows)} steps (exploded view)",
        )
        result["growth"] = rows
    if comm.rank == 0:
        assert result["fragments"] == 2, result
    return result


def burst(args, comm):
    """The dynamic run: an inflated sphere, one initiation point."""
    out = args.out
    body, cells = sphere_body(comm, args.n, RADIUS)
    lat = np.deg2rad(BURST_SEED_LATITUDE_DEG)
    seed = RADIUS * np.array([np.cos(lat), 0.0, np.sin(lat)])
    h = 2 * np.pi * RADIUS / (5 * args.n)
    fracture = SceneFracture(
        Fracture(
            body.local.parent,
            BURST_THRESHOLDS,
            beta1=BURST_BIAS,
            initiation_budget=1,
            seeds=[seed],
            seed_radii=h,
        ),
    )

    def pressure(t, X):  # (p / thickness) along the rest normal, per unit volume
        return (BURST_PRESSURE / THICKNESS) * X / np.linalg.norm(X, axis=1)[:, None]

    scene = shell_scene(
        body,
        MATERIAL,
        ShellModel(thickness=THICKNESS),
        PaperNewmark(),
        loads=[BodyForce(pressure)],
        fracture=fracture,
    )
    bounds = np.array([[-RADIUS] * 3, [RADIUS] * 3]) * 1.6
    rows, steps = [], 0
    t0 = time.perf_counter()
    for k in range(1, args.frames + 1):
        steps += scene.run(steps=FRAME_STEPS).steps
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
            view=(15.0, -20.0),
            title=f"t = {1e3 * scene.system.t:.1f} ms: {s['cut_cells']} cut triangles",
        )
    seconds = time.perf_counter() - t0
    result = dict(
        demo="shell_crack",
        mode="dynamic",
        ranks=comm.size,
        triangles=int(len(cells)),
        steps=steps,
        frames=args.frames,
        t_end=scene.system.t,
        **fracture_fingerprint(body),
        fracture_events=len(fracture.events),
        first_fracture_t=fracture.events[0].t if fracture.events else None,
        seconds=seconds,
        seconds_per_frame=seconds / max(args.frames, 1),
        seconds_per_step=seconds / max(steps, 1),
        frames_table=rows,
    )
    if comm.rank == 0:
        assert result["cut_cells"] > 0, result
    return result


def main(argv=None, comm=MPI.COMM_WORLD):
    args = parse_args(argv)
    output_dir(comm, args.out)
    result = quasistatic(args, comm) if args.quasistatic else burst(args, comm)
    write_summary(args.out, "shell_crack", result, comm)
    return result


if __name__ == "__main__":
    main()
# -
