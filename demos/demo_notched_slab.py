# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A notched slab pulled apart: dynamics and plasticity on a cut mesh
#
# This demo emphasizes: a body with a crack that is *embedded* in the mesh (virtual
# nodes, no remeshing), moved by the time integrators of `vnode_dolfinx.dynamics`
# and deforming plastically, a step toward the paper's figure 1:
#
# - a slab meshed with triangles, and a notch cut into it by a blade: the cells the
#   blade crosses are duplicated into replicas, with virtual nodes where the two lips
#   separate;
# - two grips (top and bottom edges, on real nodes only) pull the lips apart;
# - neo-Hookean elasticity in the invertible diagonalized form, multiplicative
#   plasticity `F = Fe Fp` (von Mises on the Hencky strain, linear hardening);
# - backward Euler with Newton and PETSc, composed by the `Scene` driver, which
#   times every stage;
# - a PNG of the deformed slab coloured by accumulated plastic strain with its
#   material surface (the opened notch lips) drawn on top, a CSV time series and a
#   JSON summary in `out_notched_slab/`.
#
# ```
# python demos/demo_notched_slab.py                  # writes out_notched_slab/
# mpirun -n 2 python demos/demo_notched_slab.py
# python demos/demo_notched_slab.py --quick          # what the tests run
# ```
#
# ## The problem
#
# The slab $\Omega = [0, W] \times [0, H]$ has a notch from the left edge along
# $y = H/2$ of length $a$. With $u$ the displacement, $F = I + \nabla u$ and the
# first Piola-Kirchhoff stress $P = \partial\psi/\partial F$ evaluated at the elastic
# part $F_e = F F_p^{-1}$, the weak form of the equation of motion is
#
# $$
# \int_\Omega \rho\, \ddot u \cdot v \, dx + \int_\Omega P(F F_p^{-1}) F_p^{-T} : \nabla v \, dx = 0
# \quad \text{for all } v \text{ vanishing on the grips},
# $$
#
# with $u = \pm v_\text{pull} t\, e_y$ on the top and bottom edges. Mass is lumped by
# the paper's rule (every replica a full element, virtual nodes with their real
# parent's mass). Backward Euler gives, at each step, the nonlinear problem
# $M (u_{n+1} - u_n - \Delta t\, v_n)/\Delta t^2 + f_\text{int}(u_{n+1}) = 0$, solved by
# Newton; after each step the plastic flow is applied by the return mapping.

# +
from __future__ import annotations

import csv
import json
from pathlib import Path

from mpi4py import MPI

import numpy as np
from _cli import DemoParser, report_results

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import gather_surface
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.core import Blade
from vnode_dolfinx.dynamics import BackwardEuler, Grip, Scene
from vnode_dolfinx.physics import HenckyPlasticity, NeoHookean

# -

# ## Parameters
#
# Named values with their units.

# +
WIDTH, HEIGHT = 2.0, 1.0  # m
NOTCH_LENGTH = 0.8  # m, from the left edge
CELLS = (20, 10)  # triangles: 2 per square
YOUNG_MODULUS = 2.0e6  # Pa
POISSON_RATIO = 0.3  # -
DENSITY = 1000.0  # kg/m^3
YIELD_STRAIN = 0.01  # equivalent Hencky strain at first yield
HARDENING = 0.2  # linear isotropic hardening
PULL_SPEED = 0.05  # m/s, each grip
DURATION = 2.0  # s


def parse_args(argv=None):
    parser = DemoParser(
        "Notched slab pulled apart (dynamics).",
        out="out_notched_slab",
        quick_help="shortest meaningful run (4 steps), as the tests use",
    )
    parser.add_argument("--steps", type=int, default=40, quick=4, help="time steps")
    return parser.parse(argv)


# -

# ## The body and its notch
#
# The blade is a segment from outside the left edge to the notch tip, half a cell
# above the mesh line $y = H/2$ so that it crosses cells, not vertices. Every cell it
# crosses completely is split into two replicas; the cell holding the tip is left
# whole (a partial crossing), so the crack closes at the tip.


def make_body(comm):
    x, cells = box_simplices(CELLS, upper=(WIDTH, HEIGHT))
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    h = HEIGHT / CELLS[1]
    y = 0.5 * HEIGHT + 0.5 * h
    body.cut_blade(Blade(np.array([[-0.1, y], [NOTCH_LENGTH, y]]), np.array([[0, 1]])))
    return body


# ## Recording and drawing
#
# A scene output is any callable `out(scene)`; this one records the notch-mouth
# opening (the gap between the real nodes just above and below the notch on the left
# edge), the plastic strain and the Newton iterations.


class Recorder:
    every = 1

    def __init__(self, comm):
        self.comm = comm
        self.rows = []

    def __call__(self, scene):
        sys = scene.system
        X, x = sys.kin.X, sys.positions
        h = HEIGHT / CELLS[1]
        real = sys.body.numbering.real_dof_mask(sys.V)  # grips and probes: real nodes
        lo = real & (np.abs(X[:, 0]) < 1e-9) & (np.abs(X[:, 1] - 0.5 * HEIGHT) < 1e-9)
        hi = real & (np.abs(X[:, 0]) < 1e-9) & (np.abs(X[:, 1] - 0.5 * HEIGHT - h) < 1e-9)
        y_lo = self.comm.allreduce(float(x[lo, 1].max()) if lo.any() else -np.inf, op=MPI.MAX)
        y_hi = self.comm.allreduce(float(x[hi, 1].max()) if hi.any() else -np.inf, op=MPI.MAX)
        n = sys.kin.num_owned_cells
        alpha = sys.plastic.plastic_strain[:n]
        amax = self.comm.allreduce(float(alpha.max()) if n else 0.0, op=MPI.MAX)
        nyield = self.comm.allreduce(int((alpha > 0).sum()), op=MPI.SUM)
        e = sys.energy()
        self.rows.append(
            {
                "t_s": sys.t,
                "mouth_opening_m": (y_hi - y_lo) - h,
                "max_plastic_strain": amax,
                "plastic_cells": nyield,
                "kinetic_J": e.kinetic,
                "strain_J": e.strain,
            }
        )


def draw(path: Path, scene, title: str) -> Path | None:
    """PNG of the deformed replicas coloured by plastic strain, with the material
    surface (outer boundary and both lips of the notch) on top (rank 0 draws)."""
    sys = scene.system
    comm = sys.comm
    frame = gather_surface(sys.body, sys.u)  # collective
    n = sys.kin.num_owned_cells
    tri = sys.positions[sys.kin.dofs[:n]]
    alpha = sys.plastic.plastic_strain[:n]
    frac = sys.body.topology.volume_fraction[sys.body.cell_replica[:n]]
    parts = comm.gather((tri, alpha, frac), root=0)
    if comm.rank != 0:
        return None
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import PolyCollection
        from matplotlib.figure import Figure
    except ImportError:  # plotting is optional
        return None
    tri = np.concatenate([p[0] for p in parts])
    alpha = np.concatenate([p[1] for p in parts])
    frac = np.concatenate([p[2] for p in parts])
    fig = Figure(figsize=(8, 4.6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    coll = PolyCollection(tri, array=alpha, cmap="inferno", edgecolors="0.4", linewidths=0.2)
    coll.set_alpha(np.clip(frac, 0.35, 1.0))
    ax.add_collection(coll)
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(frame.x[frame.faces], colors="tab:cyan", linewidths=1.2))
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    fig.colorbar(coll, ax=ax, label="accumulated plastic strain")
    fig.savefig(path, dpi=120)
    return path


# ## The scene and the run


def main(argv=None) -> dict:
    args = parse_args(argv)
    comm = MPI.COMM_WORLD
    body = make_body(comm)
    material = NeoHookean(E=YOUNG_MODULUS, nu=POISSON_RATIO, density=DENSITY)
    plasticity = HenckyPlasticity(yield_strain=YIELD_STRAIN, hardening=HARDENING)
    top = Grip(lambda X: X[:, 1] > HEIGHT - 1e-9, 0.0, velocity=(0.0, PULL_SPEED))
    bottom = Grip(lambda X: X[:, 1] < 1e-9, 0.0, velocity=(0.0, -PULL_SPEED))
    recorder = Recorder(comm)
    dt = DURATION / args.steps
    scene = Scene(
        body,
        material,
        BackwardEuler(rtol=1e-8),
        dt=dt,
        plasticity=plasticity,
        grips=[top, bottom],
        pc="lu",
        outputs=[recorder],
        progress_min_steps=20,
    )
    report = scene.run(steps=args.steps)

    if comm.rank == 0:
        args.out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    summary_body = body.summary()
    png = draw(
        args.out / "notched_slab.png",
        scene,
        f"notched slab at t = {scene.system.t:.2f} s: {summary_body['replicas']} "
        f"replicas, {summary_body['virtual_nodes']} virtual nodes, {comm.size} rank(s)",
    )
    last = recorder.rows[-1]
    summary = {
        "ranks": comm.size,
        "steps": report.steps,
        "t_end_s": report.t,
        **summary_body,
        "mouth_opening_m": last["mouth_opening_m"],
        "grip_separation_m": 2 * PULL_SPEED * report.t,
        "max_plastic_strain": last["max_plastic_strain"],
        "plastic_cells": last["plastic_cells"],
        "newton_iterations": sum(i.newton_iterations for i in report.infos),
        "timings_s": {k: round(v, 4) for k, v in report.timings.items()},
        "png": str(png) if png else None,
    }
    if comm.rank == 0:
        with open(args.out / "notched_slab.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(recorder.rows[0]))
            w.writeheader()
            w.writerows(recorder.rows)
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(json.dumps(summary, indent=2))
    report_results(comm, args.out)
    return summary


# The mouth opens by more than the slab is stretched on average (the notch
# concentrates the deformation), and the cells around the notch tip yield first:
# plastic strain accumulates there while the lips stay elastic.

if __name__ == "__main__":
    main()
