# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Brittle fracture of a notched beam in three-point bending
#
# This demo emphasizes: a crack that the stress field starts by itself. A beam of
# tetrahedra with a notch in the middle of its lower face is supported at its ends
# and pushed down in the middle of its upper face. Each load step is a quasi-static
# equilibrium (`QuasiStatic` in the dynamics `Scene`, small-strain elasticity);
# after each step `SceneFracture` tests the Cauchy stress with the Rankine
# condition. The bending stress is largest at the notch tip, so the crack leaves the
# notch there once the load is high enough (the cells at the notch get no bias: the
# stress alone must break them). Once running, a strong propagation bias stands in
# for the stress concentration at the crack tip that this coarse mesh does not
# resolve, and carries the crack straight up through the compressed upper half, one
# ring of cells per step, until the beam is in two pieces. No crack may start away
# from the notch (initiation budget 0).
#
# ```
# python demos/demo_three_point_bending.py             # writes out_three_point_bending/
# mpirun -n 2 python demos/demo_three_point_bending.py
# python demos/demo_three_point_bending.py --quick     # what the tests run
# ```
#
# ## Set-up
#
# Beam $[0, L] \times [0, B] \times [0, T]$; supports: pins along the end faces at
# mid-depth; load: a downward force per unit volume in the top cells over the
# middle, held while the crack runs and raised by 20 % after a step in which nothing
# broke (load control). Notch: the plane $x = x_0$ (mid-layer, so no vertex lies on
# it) from $y = 0$ to $y = a$.

# +
from __future__ import annotations

from mpi4py import MPI

import numpy as np
from _fracture import (
    distribute,
    max_cut_offset,
    notch_cut,
    output_dir,
    parse_args,
    quasi_static_scene,
    write_result,
)

from vnode_dolfinx.bridge.frames import gather_surface, render_surface_png
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import BodyForce, Grip
from vnode_dolfinx.fracture import Fracture, SceneFracture, propagation_direction

LENGTH, DEPTH, THICKNESS = 4.0, 0.5, 0.25  # m
NOTCH_DEPTH = 0.125  # m
YOUNG_MODULUS = 1.0e7  # Pa
POISSON_RATIO = 0.3
TENSILE_THRESHOLD = 1.5e5  # Pa (first cut of a cell; later cuts never)
PROPAGATION_BIAS = 7.5e5  # Pa: a running crack goes straight, even into compression
FIRST_LOAD = 1.0e4  # N/m^3, the load of the first step
LOAD_FACTOR = 1.2  # the load grows by this factor after a step in which nothing broke


def make_body(comm, n):
    ny = max(n // 4, 2)
    x, cells = box_tetrahedra((n, ny, max(ny // 2, 1)), (LENGTH, DEPTH, THICKNESS))
    body = distribute(comm, x, cells)
    h = LENGTH / n
    x0 = 0.5 * LENGTH + 0.5 * h
    body.apply_cut(notch_cut, x0, 0, 1, NOTCH_DEPTH)  # plane x = x0, y < a
    return body, x0, h


def supports():
    """Pins along the lines of the end faces at mid-depth (the neutral axis: pins
    there carry the reactions without an arch thrust)."""

    def line(X, x):
        return (np.abs(X[:, 0] - x) < 1e-9) & (np.abs(X[:, 1] - 0.5 * DEPTH) < 1e-9)

    return [Grip(lambda X: line(X, 0.0), 0.0), Grip(lambda X: line(X, LENGTH), 0.0)]


def load(h, magnitude):
    """A downward force per unit volume ``magnitude[0]`` [N/m^3] in the top layer of
    cells over the middle two columns (load control: a crack that starts runs)."""

    def f(t, X):
        inside = (np.abs(X[:, 0] - 0.5 * LENGTH) <= h + 1e-9) & (X[:, 1] >= DEPTH - h - 1e-9)
        out = np.zeros_like(X)
        out[inside, 1] = -magnitude[0]
        return out

    return BodyForce(f)


# -

# ## The run


# +
def main(argv=None):
    args = parse_args(
        argv,
        "Notched beam in three-point bending.",
        out="out_three_point_bending",
        n=24,
        quick_n=16,
        along="along the beam",
        steps=(60, "maximum load steps"),
    )
    comm = MPI.COMM_WORLD
    out = output_dir(comm, args.out)
    body, x0, h = make_body(comm, args.n)
    # the crack must break out of the notch by the stress alone (no bias in the cells at
    # the notch); once it runs, the bias stands in for the stress concentration at its
    # tip that a coarse mesh does not resolve
    at_notch = np.linalg.norm(propagation_direction(body.state), axis=1) > 0
    beta1 = np.where(at_notch, 0.0, PROPAGATION_BIAS)
    fracture = SceneFracture(
        Fracture(
            body.local.parent,
            (TENSILE_THRESHOLD, 1e12, 1e12),
            beta1=beta1,
            initiation_budget=0,
            passes=1,
        )
    )
    magnitude = [FIRST_LOAD]
    scene = quasi_static_scene(
        body, YOUNG_MODULUS, POISSON_RATIO, fracture, supports(), loads=[load(h, magnitude)]
    )
    rows = []
    for _ in range(args.steps):
        events = len(fracture.events)
        scene.step()
        s = body.summary()
        rows.append(
            dict(
                step=scene.system.step_count,
                load_N_per_m3=magnitude[0],
                cut_cells=s["cut_cells"],
                fragments=s["fragments"],
            )
        )
        if s["fragments"] == 2:
            break
        if len(fracture.events) == events:  # nothing broke: load more
            magnitude[0] *= LOAD_FACTOR
    # where the crack went: heights of the cut cells, offsets from the notch plane
    lp = body.local.parent
    own = np.flatnonzero((body.state.mask != 0) & body.local.owned)
    cen = lp.x[lp.cells[own]].mean(axis=1)
    off = max_cut_offset(body, x0, 0, h)
    top = comm.allreduce(float(cen[:, 1].max(initial=0.0)), op=MPI.MAX)
    frame = gather_surface(body, scene.system.u, scale=3.0)
    summary = body.summary()
    ev = fracture.events
    result = dict(
        ranks=comm.size,
        load_steps=scene.system.step_count,
        first_crack_step=ev[0].step if ev else None,
        fracture_events=len(ev),
        crack_top_y_m=top,
        max_offset_in_elements=off,
        **summary,
    )
    if comm.rank == 0:
        png = render_surface_png(
            out / "three_point_bending.png",
            frame,
            view=(70.0, -90.0),
            title=f"after {result['load_steps']} load steps "
            f"(displacement x3): {summary['fragments']} pieces",
        )
        result["png"] = str(png)
    write_result(comm, out, result, history=rows)
    assert summary["fragments"] == 2, summary
    assert off <= 1.5, off  # the crack stays within one element layer of the notch plane
    return result


if __name__ == "__main__":
    main()
# -

# The first cut appears at the notch tip after a few load steps (`first_crack_step`);
# the crack then climbs to the loaded face within the notch layer
# (`max_offset_in_elements` <= 1.5) and the beam breaks in two.
