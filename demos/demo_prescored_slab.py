# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A prescored slab breaks out along a star (paper figure 16 style)
#
# This demo emphasizes: level-set prescoring. A slab of tetrahedra is given a nodal
# level set `phi` whose zero set is a five-pointed star through the thickness. The
# stress still decides *whether* a cell breaks (Rankine condition), but in the
# prescored cells (where `phi` changes sign) it is `phi` that decides *how*: the cut
# is the one the signs of `phi` at the corners give, with the embedded nodes where
# `phi` interpolates to zero. The slab is pulled by grips on both ends
# (quasi-static `Scene`); cracks start in the prescored band (initiation only there,
# at most `INITIATIONS` of them, where the stress is largest), run around the star
# and join, and the star falls out.
#
# ```
# python demos/demo_prescored_slab.py                 # writes out_prescored_slab/
# mpirun -n 2 python demos/demo_prescored_slab.py
# python demos/demo_prescored_slab.py --quick         # what the tests run
# ```

# +
from __future__ import annotations

from mpi4py import MPI

import numpy as np
from _fracture import (
    distribute,
    output_dir,
    parse_args,
    pull_grips,
    quasi_static_scene,
    write_result,
)

from vnode_dolfinx.bridge.frames import gather_surface, render_surface_png
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.fracture import Fracture, SceneFracture

SIDE, THICKNESS = 1.0, 0.1  # m
CENTRE = np.array([0.5, 0.5])  # m
RADIUS, ARMS, DEPTH = 0.27, 5, 0.3  # star: r = R (1 + depth cos(arms theta))
YOUNG_MODULUS = 1.0e6  # Pa
POISSON_RATIO = 0.3
TENSILE_THRESHOLD = 5.0e3  # Pa
PROPAGATION_BIAS = 5.0e3  # Pa
PULL = 0.003  # m per load step, each end
INITIATIONS = 5  # cracks that may start in the prescored band


def star_phi(p):
    """Signed distance-like level set of the star: negative inside, ``(m,)``."""
    d = p[:, :2] - CENTRE
    r = np.linalg.norm(d, axis=1)
    theta = np.arctan2(d[:, 1], d[:, 0]) + 0.5 * np.pi  # an arm points up
    return r - RADIUS * (1.0 + DEPTH * np.cos(ARMS * theta))


# -

# ## The run


# +
def main(argv=None):
    args = parse_args(
        argv,
        "A slab prescored with a star.",
        out="out_prescored_slab",
        n=32,
        quick_n=14,
        along="per side",
        steps=(60, "maximum load steps"),
    )
    comm = MPI.COMM_WORLD
    out = output_dir(comm, args.out)
    n = args.n
    x, cells = box_tetrahedra((n, n, 1), (SIDE, SIDE, THICKNESS))
    body = distribute(comm, x, cells)
    lp = body.local.parent
    phi = star_phi(lp.x)  # one value per local parent vertex
    pv = phi[lp.cells]
    band = (pv > 0).any(axis=1) & (pv <= 0).any(axis=1)
    fracture = SceneFracture(
        Fracture(
            lp,
            (TENSILE_THRESHOLD, 1e12, 1e12),
            beta1=PROPAGATION_BIAS,
            prescore_phi=phi,
            initiation_cells=band,
            initiation_budget=INITIATIONS,
            no_crack=~band,
        )
    )
    grips = pull_grips(SIDE, PULL)
    scene = quasi_static_scene(body, YOUNG_MODULUS, POISSON_RATIO, fracture, grips)
    rows = []
    for _ in range(args.steps):
        scene.step()
        s = body.summary()
        rows.append(
            dict(step=scene.system.step_count, cut_cells=s["cut_cells"], fragments=s["fragments"])
        )
        if s["fragments"] == 2:
            break
    # how close the crack is to phi = 0: the level set at the embedded nodes
    _, pos = body.state.embedded_positions()
    err = comm.allreduce(float(np.abs(star_phi(pos)).max(initial=0.0)), op=MPI.MAX)
    h = SIDE / n
    frame = gather_surface(body)
    summary = body.summary()
    result = dict(
        ranks=comm.size,
        load_steps=scene.system.step_count,
        prescored_cells=int(comm.allreduce(int((band & body.local.owned).sum()))),
        max_phi_at_crack_in_elements=err / h,
        **summary,
    )
    if comm.rank == 0:
        # the star, moved out of the slab to show the break-out
        frag = frame.fragment
        inner = np.unique(frame.faces[frag != np.bincount(frag).argmax()])
        frame.x[inner] += [0.0, 0.0, 0.5 * SIDE]
        png = render_surface_png(
            out / "prescored_slab.png",
            frame,
            view=(35.0, -60.0),
            title=f"prescored star: {summary['fragments']} pieces "
            f"after {result['load_steps']} load steps",
        )
        result["png"] = str(png)
    write_result(comm, out, result, history=rows)
    assert summary["fragments"] == 2, summary
    assert err <= h, err / h  # the crack follows phi = 0 within one element size
    return result


if __name__ == "__main__":
    main()
# -

# The cracks start where the pull opens the star's outline most, follow the
# prescored band all around (the embedded nodes lie on `phi = 0` up to the
# interpolation error of `phi`, `max_phi_at_crack_in_elements` well below one), and
# the star comes out as the second piece.
