"""``vnode-study sif``: stress intensity factors of a cracked plate (or a penny crack), as JSON.

Examples::

    vnode-study sif --edge-crack 0.3                      # SENT a/W = 0.3, embedded
    vnode-study sif --edge-crack 0.3 --method conforming --mesh unstructured
    vnode-study sif --crack 0.3 1.0 0.7 1.2 --plane-stress --h 0.01
    vnode-study sif --edge-crack 0.3 --h 0.1 --refine 16      # graded towards the tip
    vnode-study sif --edge-crack 0.3 --h 0.025 --enrich tip   # crack-tip enrichment
    vnode-study sif --penny 0.15                          # 3D penny-shaped crack
    mpirun -n 2 vnode-study sif --edge-crack 0.5

Bad input (crack outside the plate, tip on the boundary, zero length, negative
modulus, ...) prints ``error: ...`` and exits with status 2 on every rank, before
anything is solved.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vnode_dolfinx._lazy import module

__all__ = ["HELP", "add_arguments", "case_from_args", "run"]

HELP = "K_I, K_II per crack tip of a plate under tension (embedded or conforming crack) as JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("plate and crack")
    g.add_argument("--width", type=float, default=1.0, help="plate width W [m] (default 1)")
    g.add_argument("--height", type=float, default=2.0, help="plate height H [m] (default 2)")
    c = g.add_mutually_exclusive_group()
    c.add_argument(
        "--crack",
        type=float,
        nargs=4,
        metavar=("X0", "Y0", "X1", "Y1"),
        help="interior crack between two points",
    )
    c.add_argument(
        "--edge-crack",
        type=float,
        metavar="A",
        help="edge crack of length A from the left side (default 0.3)",
    )
    c.add_argument(
        "--penny",
        type=float,
        metavar="A",
        help="3D: penny-shaped crack of radius A in a cube of side --width",
    )
    g.add_argument(
        "--tilt",
        type=float,
        default=0.0,
        help="penny: angle of the remote tension from the crack normal [deg] (mixed mode)",
    )
    g.add_argument(
        "--angle", type=float, default=0.0, help="edge crack angle to the x axis [deg] (default 0)"
    )
    g.add_argument(
        "--mouth", type=float, default=None, help="height of the edge crack mouth (default H/2)"
    )
    m = parser.add_argument_group("material and load")
    m.add_argument("--E", type=float, default=1.0, help="Young's modulus [Pa] (default 1)")
    m.add_argument("--nu", type=float, default=0.3, help="Poisson's ratio (default 0.3)")
    m.add_argument(
        "--sigma", type=float, default=1.0, help="remote tension on top and bottom [Pa] (default 1)"
    )
    m.add_argument("--plane-stress", action="store_true", help="plane stress (default strain)")
    n = parser.add_argument_group("discretisation")
    n.add_argument(
        "--h",
        type=float,
        default=None,
        help="mesh size (default W/80 in 2D, A/6 near the penny crack)",
    )
    n.add_argument("--mesh", choices=("structured", "unstructured"), default="structured")
    n.add_argument("--method", choices=("embedded", "conforming"), default="embedded")
    n.add_argument(
        "--tip-placement",
        choices=("mesh", "inside", "snap"),
        default="mesh",
        help="embedded: mesh = the background mesh puts each tip inside an edge "
        "crossing the crack (default); inside = only cells the crack "
        "crosses completely are cut; snap = also the tip cell if most of "
        "its chord is cracked",
    )
    n.add_argument(
        "--radius",
        type=float,
        default=None,
        help="outer radius of the integration domain (default: half the "
        "distance to the boundary or the other tip)",
    )
    n.add_argument(
        "--refine",
        type=float,
        default=1.0,
        help="grade the mesh towards the tips: cell size h/REFINE at a tip (default 1: uniform)",
    )
    n.add_argument(
        "--growth",
        type=float,
        default=1.2,
        help="graded mesh: cell size growth per cell away from a tip (default 1.2)",
    )
    n.add_argument(
        "--enrich",
        default="none",
        metavar="none|tip|R",
        help="crack-tip enrichment (2D): none (default, plain P1), tip (Williams branch "
        "functions at the nodes of the cells holding each tip) or a radius R (also every "
        "node within R of a tip)",
    )
    n.add_argument("--seed", type=int, default=0, help="gmsh random seed")
    n.add_argument(
        "--compliance",
        action="store_true",
        help="also G = dU/da at the last tip by two more solves (a +- h)",
    )
    parser.add_argument("--indent", type=int, default=2, help="JSON indentation")
    parser.add_argument("--output", default=None, help="also write the JSON to this file")


def case_from_args(args: argparse.Namespace):
    """The :class:`~vnode_dolfinx.study.plates.SifCase` (2D) or
    :class:`~vnode_dolfinx.study.penny.PennyCase` (3D) of the arguments."""
    enrich = module("vnode_dolfinx.study.enrich").parse_enrich(args.enrich)
    if args.penny is not None:
        PennyCase = module("vnode_dolfinx.study.penny").PennyCase
        if enrich != "none":
            raise ValueError("--enrich is 2D only (not for the penny crack)")

        h = args.h if args.h is not None else args.penny / 6
        return PennyCase(
            side=args.width,
            a=args.penny,
            E=args.E,
            nu=args.nu,
            sigma=args.sigma,
            h=h,
            tilt=args.tilt,
            method=args.method,
        )
    plates = module("vnode_dolfinx.study.plates")
    SifCase, edge_crack, interior_crack = plates.SifCase, plates.edge_crack, plates.interior_crack
    if args.crack is not None:
        x0, y0, x1, y1 = args.crack
        plate = interior_crack(args.width, args.height, (x0, y0), (x1, y1))
    else:
        a = 0.3 * args.width if args.edge_crack is None else args.edge_crack
        plate = edge_crack(args.width, args.height, a, args.angle, args.mouth)
    h = args.h if args.h is not None else args.width / 80
    return SifCase(
        plate=plate,
        E=args.E,
        nu=args.nu,
        sigma=args.sigma,
        plane_stress=args.plane_stress,
        h=h,
        mesh=args.mesh,
        method=args.method,
        tip_placement=args.tip_placement,
        radius=args.radius,
        seed=args.seed,
        refine=args.refine,
        growth=args.growth,
        enrich=enrich,
    )


def run(args: argparse.Namespace) -> int:
    comm = module("mpi4py.MPI").COMM_WORLD
    try:
        case = case_from_args(args)
        if args.penny is not None:
            out = module("vnode_dolfinx.study.penny").run_penny(case, comm).as_dict()
        else:
            plates = module("vnode_dolfinx.study.plates")
            out = plates.run_sif(case, comm).as_dict()
            if args.compliance:
                cg = plates.compliance_G(case, comm=comm)
                out["compliance"] = {
                    **cg,
                    "G_from_K_last_tip": out["tips"][-1]["G_from_K"],
                    "J_last_tip": out["tips"][-1]["J"],
                }
    except ValueError as e:
        if comm.rank == 0:
            print(f"error: {e}", file=sys.stderr)
        return 2
    if comm.rank == 0:
        text = json.dumps(out, indent=args.indent)
        print(text)
        if args.output:
            Path(args.output).parent.mkdir(parents=True, exist_ok=True)
            Path(args.output).write_text(text + "\n")
    return 0
