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

import argparse
import json
from pathlib import Path

from mpi4py import MPI

import numpy as np

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import gather_surface, render_surface_png
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Grip, QuasiStatic, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import LinearElastic

SIDE, THICKNESS = 1.0, 0.1  # m
CENTRE = np.array([0.5, 0.5])  # m
RADIUS, ARMS, DEPTH = 0.27, 5, 0.3  # star: r = R (1 + depth cos(arms theta))
YOUNG_MODULUS = 1.0e6  # Pa
POISSON_RATIO = 0.3
TENSILE_THRESHOLD = 5.0e3  # Pa
PROPAGATION_BIAS = 5.0e3  # Pa
PULL = 0.003  # m per load step, each end
INITIATIONS = 5  # cracks that may start in the prescored band


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description="A slab prescored with a star.")
    parser.add_argument("--n", type=int, default=32, help="cells per side (default 32)")
    parser.add_argument("--steps", type=int, default=60, help="maximum load steps")
    parser.add_argument("--quick", action="store_true", help="coarse mesh, for the tests")
    parser.add_argument(
        "--out", type=Path, default=Path("out_prescored_slab"), help="output directory"
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.n = 14
    return args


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
    args = parse_args(argv)
    comm = MPI.COMM_WORLD
    out = args.out
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    n = args.n
    x, cells = box_tetrahedra((n, n, 1), (SIDE, SIDE, THICKNESS))
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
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
    grips = [
        Grip(lambda X: X[:, 0] < 1e-9, 0.0, velocity=(-PULL, 0.0, 0.0)),
        Grip(lambda X: X[:, 0] > SIDE - 1e-9, 0.0, velocity=(PULL, 0.0, 0.0)),
    ]
    scene = Scene(
        body,
        LinearElastic(E=YOUNG_MODULUS, nu=POISSON_RATIO, density=1.0),
        QuasiStatic(),
        dt=1.0,
        grips=grips,
        pc="lu",
        fracture=fracture,
        progress_min_steps=10**6,
    )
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
        (out / "summary.json").write_text(json.dumps(dict(result, history=rows), indent=2))
        print(json.dumps(result))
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
