"""``vnode-study convergence``: K_I error against run time, embedded vs conforming cracks.

Runs a ladder of mesh sizes ``h = W/n`` for each method and mesh kind on plates with
a handbook K (single edge notch, centre crack) and writes CSV, a markdown table and a
PNG plot (error against wall time, one curve per method) into ``--out``. Example::

    vnode-study convergence --cases sent centre --n 20 40 80 160 --out docs/sif
    vnode-study convergence --cases sent --n 10 20 40 80 --refine 16   # graded meshes
    vnode-study convergence --cases sent --n 20 40 80 --enrich none tip  # + tip enrichment
    mpirun -n 2 vnode-study convergence --cases sent --n 20 40 --meshes structured
"""

from __future__ import annotations

import argparse
import json
import sys

from vnode_dolfinx._lazy import module

__all__ = ["HELP", "add_arguments", "run"]

HELP = "K_I error against wall time over a ladder of meshes, embedded vs conforming (CSV, md, PNG)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--cases",
        nargs="+",
        choices=("sent", "centre"),
        default=["sent", "centre"],
        help="plates (default both)",
    )
    parser.add_argument("--a-over-w", type=float, default=0.3, help="SENT a/W (default 0.3)")
    parser.add_argument(
        "--two-a-over-w", type=float, default=0.4, help="centre crack 2a/W (default 0.4)"
    )
    parser.add_argument(
        "--n",
        type=int,
        nargs="+",
        default=[20, 40, 80, 160],
        help="cells across the width W, one run each (default 20 40 80 160)",
    )
    parser.add_argument(
        "--methods",
        nargs="+",
        choices=("embedded", "conforming"),
        default=["embedded", "conforming"],
    )
    parser.add_argument(
        "--meshes",
        nargs="+",
        choices=("structured", "unstructured"),
        default=["structured", "unstructured"],
    )
    parser.add_argument(
        "--placements",
        nargs="+",
        choices=("mesh", "inside", "snap"),
        default=["mesh"],
        help="tip placements of the embedded method",
    )
    parser.add_argument(
        "--refine",
        type=float,
        nargs="+",
        default=[1.0],
        help="mesh grading towards the tips, h/h_tip, one set of curves each (default 1: "
        "uniform); the same grading for both methods",
    )
    parser.add_argument(
        "--enrich",
        nargs="+",
        default=["none"],
        metavar="none|tip|R",
        help="crack-tip enrichments of the embedded curves, one curve each (default none)",
    )
    parser.add_argument(
        "--conforming-enrich",
        nargs="+",
        default=["none"],
        metavar="none|tip|R",
        help="crack-tip enrichments of the conforming curves (default none: the usual peer)",
    )
    parser.add_argument(
        "--growth", type=float, default=1.2, help="graded meshes: size growth per cell (1.2)"
    )
    parser.add_argument("--nu", type=float, default=0.3, help="Poisson's ratio (default 0.3)")
    parser.add_argument("--plane-stress", action="store_true")
    parser.add_argument("--repeat", type=int, default=1, help="runs per point (fastest kept)")
    parser.add_argument("--out", default="out/sif_convergence", help="output directory")
    parser.add_argument("--name", default="sif_convergence", help="output file stem")


def run(args: argparse.Namespace) -> int:
    comm = module("mpi4py.MPI").COMM_WORLD
    convergence = module("vnode_dolfinx.study.convergence")
    make_case, run_ladder = convergence.make_case, convergence.run_ladder
    parse_enrich = module("vnode_dolfinx.study.enrich").parse_enrich
    panels = []
    try:
        enrich = [parse_enrich(e) for e in args.enrich]
        conforming_enrich = [parse_enrich(e) for e in args.conforming_enrich]
        for name in args.cases:
            ratio = args.a_over_w if name == "sent" else args.two_a_over_w
            base = make_case(
                name, ratio, nu=args.nu, plane_stress=args.plane_stress, growth=args.growth
            )
            title = (
                (f"SENT a/W = {ratio:g}" if name == "sent" else f"centre crack 2a/W = {ratio:g}")
                + f" (H = 2W, nu = {args.nu:g}, "
                + ("plane stress)" if args.plane_stress else "plane strain)")
            )
            rows = run_ladder(
                base,
                args.n,
                methods=args.methods,
                meshes=args.meshes,
                placements=args.placements,
                refines=args.refine,
                enrich=enrich,
                conforming_enrich=conforming_enrich,
                repeat=args.repeat,
                comm=comm,
                log=lambda s: print(s, file=sys.stderr, flush=True),
            )
            panels.append((name, title, rows))
    except ValueError as e:
        if comm.rank == 0:
            print(f"error: {e}", file=sys.stderr)
        return 2
    if comm.rank == 0:
        paths = convergence.write_report(panels, args.out, args.name)
        print(paths["md"].read_text())
        print(json.dumps({k: str(v) for k, v in paths.items()}))
    return 0
