"""``vnode-study penny``: 3D penny crack, K_I, K_II, K_III error against run time,
embedded against conforming (CSV, markdown, PNG). Example::

    vnode-study penny --tilt 45 --side 2 --a-over-h 3 4 6 --out docs/accuracy
    mpirun -n 2 vnode-study penny --tilt 45 --a-over-h 2 3 --methods embedded
"""

from __future__ import annotations

import argparse
import json
import sys

from vnode_dolfinx._lazy import module

from .cli import check_output_dir

__all__ = ["HELP", "add_arguments", "run"]

HELP = "3D penny crack (inclined: mixed mode), K error against wall time, embedded vs conforming"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--a", type=float, default=0.15, help="crack radius (default 0.15)")
    parser.add_argument("--side", type=float, default=2.0, help="cube side (default 2)")
    parser.add_argument(
        "--tilt", type=float, default=45.0, help="tension angle from the crack normal [deg]"
    )
    parser.add_argument(
        "--a-over-h", type=float, nargs="+", default=[3.0, 4.0, 6.0], help="resolutions"
    )
    parser.add_argument(
        "--methods",
        nargs="+",
        choices=("embedded", "conforming"),
        default=["embedded", "conforming"],
    )
    parser.add_argument("--nu", type=float, default=0.3)
    parser.add_argument("--stations", type=int, default=8)
    parser.add_argument("--out", default="out/penny", help="output directory")
    parser.add_argument("--name", default="penny", help="output file stem")


def run(args: argparse.Namespace) -> int:
    comm = module("mpi4py.MPI").COMM_WORLD
    penny = module("vnode_dolfinx.study.penny")
    study = module("vnode_dolfinx.study.penny_study")
    try:
        check_output_dir(args.out)
        base = penny.PennyCase(
            side=args.side,
            a=args.a,
            nu=args.nu,
            tilt=args.tilt,
            stations=args.stations,
            h=args.a / 2,
        )
        rows = study.run_penny_ladder(
            base,
            args.a_over_h,
            args.methods,
            comm,
            log=lambda s: print(s, file=sys.stderr, flush=True),
        )
    except ValueError as e:
        if comm.rank == 0:
            print(f"error: {e}", file=sys.stderr)
        return 2
    if comm.rank == 0:
        title = f"penny a/L = {args.a / args.side:g}, tilt {args.tilt:g} deg, nu = {args.nu:g}"
        paths = study.write_penny_report(rows, title, args.out, args.name)
        print(paths["md"].read_text())
        print(json.dumps({k: str(v) for k, v in paths.items()}))
    return 0
