# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Tearing a plastically deforming slab (paper figure 1 style)
#
# This demo emphasizes: ductile fracture. A slab of tetrahedra with a short notch is
# pulled apart by two grips; the metal-like material first flows plastically around
# the notch tip, and only later does the crack run through the slab. Fracture is a
# component of the dynamics `Scene` (`SceneFracture`): after every time step, the
# Cauchy stress of the *elastic* part of the deformation of every replica is combined
# per parent cell, smoothed, tested with the Rankine condition and the cuts are
# added by the virtual node algorithm; the mesh is rebuilt only when cuts appear.
#
# ```
# python demos/demo_plastic_tear.py                 # writes out_plastic_tear/
# mpirun -n 2 python demos/demo_plastic_tear.py
# python demos/demo_plastic_tear.py --quick         # what the tests run
# ```
#
# ## The model
#
# Neo-Hookean elasticity on $F_e = F F_p^{-1}$ (multiplicative plasticity, von Mises
# on the Hencky strain with linear hardening), backward Euler in time. The fracture
# criterion is applied to $\sigma = P(F_e) F_e^T / \det F_e$ after smoothing, with a
# propagation bias $\beta_1 p p^T$ that keeps the crack in the notch plane. The
# grips move the top and bottom faces apart at constant speed.

# +
from __future__ import annotations

from mpi4py import MPI

import numpy as np
from _fracture import distribute, max_cut_offset, notch_cut, output_dir, parse_args, write_result

from vnode_dolfinx.bridge.frames import gather_surface, render_surface_png
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import BackwardEuler, Grip, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import HenckyPlasticity, NeoHookean

# -

# ## Parameters (SI units)

# +
WIDTH, HEIGHT, THICKNESS = 2.0, 1.0, 0.2  # m
NOTCH_LENGTH = 0.5  # m, from the left face, at mid-height
YOUNG_MODULUS = 2.0e6  # Pa
POISSON_RATIO = 0.3
DENSITY = 1000.0  # kg/m^3
YIELD_STRAIN = 0.01  # equivalent Hencky strain at first yield
HARDENING = 0.2
TENSILE_THRESHOLD = 1.2e5  # Pa, first cut of a cell (later cuts: never)
PROPAGATION_BIAS = 4.0e4  # Pa, beta1
PULL_SPEED = 0.05  # m/s, each grip
DT = 0.15  # s


def make_body(comm, n):
    ny = 2 * max(n // 4, 1)  # even: the notch plane is mid-layer
    x, cells = box_tetrahedra((n, ny, 1), (WIDTH, HEIGHT, THICKNESS))
    body = distribute(comm, x, cells)
    y0 = 0.5 * HEIGHT + 0.5 * HEIGHT / ny  # mid-layer: no vertex on the notch plane
    body.apply_cut(notch_cut, y0, 1, 0, NOTCH_LENGTH)  # plane y = y0, x < notch
    return body, y0, HEIGHT / ny


def max_plastic_strain(sys):
    n = sys.kin.num_owned_cells
    a = float(sys.plastic.plastic_strain[:n].max()) if n else 0.0
    return sys.comm.allreduce(a, op=MPI.MAX)


# -

# ## The run


# +
def main(argv=None):
    args = parse_args(
        argv,
        "Ductile tearing of a notched slab.",
        out="out_plastic_tear",
        n=20,
        quick_n=10,
        along="along the slab",
        steps=(40, "maximum time steps"),
    )
    comm = MPI.COMM_WORLD
    out = output_dir(comm, args.out)
    body, y0, h = make_body(comm, args.n)
    fracture = SceneFracture(
        Fracture(
            body.local.parent,
            (TENSILE_THRESHOLD, 1e12, 1e12),
            beta1=PROPAGATION_BIAS,
            initiation_budget=0,  # the notch tears; no crack starts elsewhere
        )
    )
    top = Grip(lambda X: X[:, 1] > HEIGHT - 1e-9, 0.0, velocity=(0.0, PULL_SPEED, 0.0))
    bottom = Grip(lambda X: X[:, 1] < 1e-9, 0.0, velocity=(0.0, -PULL_SPEED, 0.0))
    scene = Scene(
        body,
        NeoHookean(E=YOUNG_MODULUS, nu=POISSON_RATIO, density=DENSITY),
        BackwardEuler(rtol=1e-8),
        dt=DT,
        plasticity=HenckyPlasticity(YIELD_STRAIN, HARDENING),
        grips=[top, bottom],
        pc="lu",
        fracture=fracture,
        progress_min_steps=10**6,
    )
    bounds = np.array([[-0.05, -0.3, 0.0], [WIDTH + 0.05, HEIGHT + 0.3, THICKNESS]])
    pictures = []

    def picture(tag):
        frame = gather_surface(body, scene.system.u)
        if comm.rank == 0:
            title = (
                f"t = {scene.system.t:.1f} s, max plastic strain "
                f"{max_plastic:.3f}, {body_summary['fragments']} fragment(s)"
            )
            p = render_surface_png(
                out / f"tear_{tag}.png", frame, title=title, view=(62.0, -90.0), bounds=bounds
            )
            pictures.append(str(p))

    rows = []
    for _ in range(args.steps):
        scene.step()
        max_plastic = max_plastic_strain(scene.system)
        body_summary = body.summary()
        rows.append(
            dict(
                t=scene.system.t,
                max_plastic_strain=max_plastic,
                cut_cells=body_summary["cut_cells"],
                fragments=body_summary["fragments"],
            )
        )
        if len(fracture.events) == 1 and fracture.events[0].step == scene.system.step_count:
            picture("first_crack")
        if body_summary["fragments"] == 2:
            break
    # pull the halves a little further apart, to see the torn faces
    for _ in range(2):
        scene.step()
    max_plastic = max_plastic_strain(scene.system)
    body_summary = body.summary()
    picture("torn")

    ev = fracture.events
    off = max_cut_offset(body, y0, 1, h)
    result = dict(
        ranks=comm.size,
        steps=scene.system.step_count,
        t_end_s=scene.system.t,
        first_fracture_t_s=ev[0].t if ev else None,
        plastic_strain_at_first_fracture=ev[0].max_plastic_strain if ev else None,
        fracture_events=len(ev),
        final_max_plastic_strain=max_plastic,
        max_offset_in_elements=off,
        pictures=pictures,
        **body_summary,
    )
    write_result(comm, out, result, history=rows)
    assert ev and ev[0].max_plastic_strain > 0, "the slab did not yield before tearing"
    assert body_summary["fragments"] == 2, body_summary
    return result


if __name__ == "__main__":
    main()
# -

# The first cut appears only once the cells at the notch tip have flowed
# (`plastic_strain_at_first_fracture` > 0 in the summary); the crack then runs along
# the notch plane, one ring of cells per step, and the slab ends in two pieces.
