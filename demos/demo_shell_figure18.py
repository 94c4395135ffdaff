# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A scalpel cutting a 40K-triangle shell while it simulates (paper figure 18)
#
# This demo emphasizes: the paper's figure 18 at its size, physics and cutting
# together. A curved panel of 39762 triangles (`--n 141`), 1 mm thick, hangs from two
# grips along its edges `y = 0` and `y = 1` under gravity and is simulated with the
# paper's Newmark scheme (`shells.shell_scene`). A scalpel whose vertical edge moves
# along a straight path oblique to the mesh lines cuts it progressively: at the start
# of every frame (1/24 s of simulated time) the edge moves on, the body is cut with
# the whole surface swept so far (`core.Scalpel`, `CutBody.cut_blade`), the virtual
# node algorithm rebuilds the topology and the shell system is rebuilt on the new
# mesh with the state copied exactly; then the frame's steps run on the cut panel.
# Once the blade is through, the two pieces hang from one grip each and swing apart.
#
# (`demo_shell_blade` stays what it is, the cut of the rest geometry with its
# straightness measurements; this demo is the simulated scene, with its own timing
# table, so the two claims stay apart.)
#
# Outputs in `--out` (default `out_shell_figure18/`): `frame_NNNN.png` (deformed
# panel, crack in red), `frame_NNNN.xdmf/.h5` (ParaView: the simulation mesh of that
# frame with the displacement), `summary.json` (also printed as one JSON line): per
# frame the wall seconds, the seconds of the cut event and of the rebuild, the steps
# and the sag; the fingerprint of the cut (the same on any number of ranks).
#
# ```
# python demos/demo_shell_figure18.py                 # 39762 triangles, 8 frames
# mpirun -n 2 python demos/demo_shell_figure18.py
# python demos/demo_shell_figure18.py --quick         # 288 triangles, 2 frames
# ```

# +
from __future__ import annotations

import time

from mpi4py import MPI

import numpy as np
from _cli import DemoParser
from _fracture import distribute
from _shells import fracture_fingerprint, output_dir, render_state, write_summary

from vnode_dolfinx.bridge.output import write_xdmf
from vnode_dolfinx.core import Scalpel
from vnode_dolfinx.core.meshgen import curved_sheet_triangles
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, ScheduledCut, fixed_grip
from vnode_dolfinx.physics import NeoHookean
from vnode_dolfinx.shells import ShellModel, shell_scene

# -

# ## Scene (SI units)
#
# The panel is the unit square (arc length along `x`) wrapped onto a cylinder of
# radius 1.2 m about an axis parallel to `y`, as in `demo_shell_blade`. The scalpel
# travels `PATH_LENGTH` along the plan direction at 17 degrees to the `x` mesh lines,
# from outside the panel across it, in `--frames` equal moves. The critical step is
# the element-eigenvalue bound of `ShellMechanics.element_critical_step` (no tangent
# is assembled); it is re-estimated after every cut and every `ADAPT_EVERY` steps
# (the panel's strains stay small, so its bound changes little between cuts). The
# bound lies above the true `lambda_max(M^-1 K)` (1.2 to 1.8 times it in
# tests/shells), so the demo runs at `CFL = 0.8` of its step, not the integrator's
# default 0.5: still below the true critical step, with 1.6 times fewer steps.

# +
MATERIAL = NeoHookean(E=1.0e6, nu=0.3, density=1000.0)
THICKNESS = 1e-3  # m
RADIUS = 1.2  # m
ANGLE = np.deg2rad(17.0)
START = np.array([-0.05, 0.30, 0.0])  # m, first plan position of the edge
PATH_LENGTH = 1.25  # m (the blade leaves the panel)
FRAME = 1.0 / 24.0  # s of simulated time per frame
ADAPT_EVERY = 100
CFL = 0.8  # of the element bound's step (the bound lies above lambda_max: 0.8 is safe)


def edge_at(s: float) -> np.ndarray:
    """The cutting edge ``(2, 3)`` after a travel ``s`` [m]."""
    p = START + s * np.array([np.cos(ANGLE), np.sin(ANGLE), 0.0])
    return np.array([p - [0, 0, 0.5], p + [0, 0, 0.5]])


def panel_scene(comm, n: int):
    """``(body, scene, num_triangles)``: the gripped panel under gravity (collective)."""
    x, cells = curved_sheet_triangles(n, (1.0, 1.0), radius=RADIUS)
    body = distribute(comm, x, cells)
    grip = fixed_grip(lambda X: (X[:, 1] < 1e-9) | (X[:, 1] > 1.0 - 1e-9))
    scene = shell_scene(
        body,
        MATERIAL,
        ShellModel(thickness=THICKNESS),
        PaperNewmark(cfl=CFL, adapt_every=ADAPT_EVERY),
        loads=[Gravity((0.0, 0.0, -9.81))],
        grips=[grip],
        progress=False,
    )
    return body, scene, len(cells)


def parse_args(argv=None):
    parser = DemoParser(
        "A scalpel cutting a 40K-triangle shell while it simulates (figure 18).",
        out="out_shell_figure18",
        quick_help="288 triangles, 2 frames",
    )
    parser.add_argument(
        "--n", type=int, default=141, quick=12, help="cells per side (2 n^2 triangles)"
    )
    parser.add_argument("--frames", type=int, default=8, quick=2, help="frames (scalpel moves)")
    return parser.parse(argv)


# -

# ## The run
#
# Every frame: a `ScheduledCut` at the frame's start time, then `scene.run(t_end=...)`
# to the frame's end. The scene's own timings split the cut event (`cuts`: blade cut,
# virtual nodes, new dolfinx mesh, and inside it `transfer`: the new shell system and
# the exact state copy) from the steps.


# +
def main(argv=None, comm=MPI.COMM_WORLD):
    args = parse_args(argv)
    out = output_dir(comm, args.out)
    t0 = time.perf_counter()
    body, scene, ntri = panel_scene(comm, args.n)
    setup_s = time.perf_counter() - t0
    sys_ = scene.system
    scalpel = Scalpel(edge_at(0.0))
    bounds = np.array([[-0.05, -0.05, -0.25], [0.95, 1.05, 0.45]])
    rows = []
    for k in range(1, args.frames + 1):
        blade = scalpel.move_to(edge_at(PATH_LENGTH * k / args.frames))
        scene.cuts.append(ScheduledCut(sys_.t, lambda b, blade=blade: b.cut_blade(blade)))
        before = dict(scene.timings)
        comm.barrier()
        t0 = time.perf_counter()
        report = scene.run(t_end=k * FRAME)
        comm.barrier()
        wall = time.perf_counter() - t0
        sys_ = scene.system
        u = sys_.arr(sys_.u)
        sag = -comm.allreduce(float(u[:, 2].min(initial=0.0)), op=MPI.MIN)
        summary = body.summary()
        t1 = time.perf_counter()
        render_state(
            out / f"frame_{k:04d}.png",
            body,
            sys_.u,
            bounds=bounds,
            edges=args.n <= 48,
            view=(28.0, -62.0),
            title=f"t = {sys_.t:.3f} s: {summary['cut_cells']} cut triangles, "
            f"{summary['fragments']} piece(s)",
        )
        write_xdmf(out / f"frame_{k:04d}.xdmf", body.mesh, [(sys_.t, [sys_.u])])
        out_s = time.perf_counter() - t1

        def delta(key):
            return scene.timings.get(key, 0.0) - before.get(key, 0.0)

        rows.append(
            dict(
                frame=k,
                t=sys_.t,
                steps=report.steps,
                wall_s=wall,
                cut_event_s=delta("cuts"),
                rebuild_s=delta("transfer"),
                step_s=(wall - delta("cuts")) / max(report.steps, 1),
                output_s=out_s,
                sag=sag,
                cut_cells=summary["cut_cells"],
                fragments=summary["fragments"],
            )
        )
    walls = np.array([r["wall_s"] for r in rows])
    steps = np.array([r["steps"] for r in rows])
    result = dict(
        demo="shell_figure18",
        ranks=comm.size,
        triangles=ntri,
        frames=args.frames,
        frame_s=FRAME,
        steps=int(steps.sum()),
        setup_s=setup_s,
        seconds_per_frame=float(walls.mean()),
        paper_seconds_per_frame=600.0,
        cut_event_s=float(np.mean([r["cut_event_s"] for r in rows])),
        rebuild_s=float(np.mean([r["rebuild_s"] for r in rows])),
        step_s=float((walls.sum() - sum(r["cut_event_s"] for r in rows)) / steps.sum()),
        max_sag=float(max(r["sag"] for r in rows)),
        finite=bool(comm.allreduce(bool(np.isfinite(sys_.arr(sys_.u)).all()), op=MPI.LAND)),
        frames_table=rows,
        **fracture_fingerprint(body),
    )
    result["cut_event_over_step"] = result["cut_event_s"] / result["step_s"]
    write_summary(out, "shell_figure18", result, comm)
    return result


if __name__ == "__main__":
    main()
# -
