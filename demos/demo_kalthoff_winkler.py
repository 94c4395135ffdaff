# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # The Kalthoff-Winkler experiment: a crack leaves a notch at an angle
#
# This demo emphasizes: stress-driven dynamic fracture checked against an
# experiment. A maraging steel plate (18Ni300: E = 190 GPa, nu = 0.3,
# rho = 8000 kg/m^3) with two parallel edge notches 50 mm long and 50 mm apart is hit
# between the notches at 16.5 m/s (Kalthoff and Winkler 1988). The notch tips are
# loaded mainly in shear (mode II), and the cracks leave them at about 70 degrees to
# the notch axis, running away from the impacted strip.
#
# The model is the half plate (100 x 100 mm, symmetry `u_y = 0` on `y = 0`) in plane
# strain, a gmsh triangle mesh refined at the notch tip, the notch a pre-cut of the
# virtual node algorithm (a crack of zero width), the impact a velocity grip on the
# edge `x = 0` below the notch, linear elasticity with the paper's Newmark scheme
# (explicit elastic forces), and the Rankine condition of `Fracture` deciding where
# the crack grows (`vnode_dolfinx.study.kalthoff` has the set-up and the
# measurements). Printed: the initial crack angle, the crack speed and the Rayleigh
# wave speed; written: `kalthoff_winkler.png` (the crack path on the mesh, with the
# experiment's 70 degrees) and `summary.json`.
#
# ```
# python demos/demo_kalthoff_winkler.py                # writes out_kalthoff_winkler/
# mpirun -n 2 python demos/demo_kalthoff_winkler.py
# python demos/demo_kalthoff_winkler.py --quick        # what the tests run
# ```
#
# `vnode-study fracture` runs it at three resolutions (docs/fracture.md has the
# figures).

# +
from __future__ import annotations

import json

from mpi4py import MPI

from _cli import DemoParser, report_results

from vnode_dolfinx.study.kalthoff import KalthoffSetup, plot_crack, run_kalthoff

# -

# ## The run


# +
def main(argv=None):
    parser = DemoParser("The Kalthoff-Winkler experiment.", out="out_kalthoff_winkler")
    parser.add_argument("--h", type=float, default=4.0, quick=8.0, help="mesh size [mm]")
    parser.add_argument(
        "--h-tip", type=float, default=1.0, quick=4.0, help="mesh size at the notch tip [mm]"
    )
    parser.add_argument("--t-end", type=float, default=80.0, quick=35.0, help="end time [us]")
    args = parser.parse(argv)
    comm = MPI.COMM_WORLD
    setup = KalthoffSetup(
        h=args.h * 1e-3,
        h_tip=args.h_tip * 1e-3,
        coarse_radius=max(0.03, 5 * args.h * 1e-3),
        t_end=args.t_end * 1e-6,
    )
    result = run_kalthoff(comm, setup)
    summary = result.summary()
    if comm.rank == 0:
        args.out.mkdir(parents=True, exist_ok=True)
        summary["png"] = str(plot_crack(result, args.out / "kalthoff_winkler.png"))
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
        print(json.dumps(summary))
    report_results(comm, args.out)
    assert len(result.path) > 0, "no crack grew"
    return summary


if __name__ == "__main__":
    main()
# -

# On the default mesh (4 mm, 1 mm at the tip) the crack leaves the notch at about
# 60 degrees and turns flatter where the mesh coarsens; see docs/fracture.md for the
# figures at three resolutions, and for the crack speed, which this stress-only
# criterion does not bound by the Rayleigh wave speed.
