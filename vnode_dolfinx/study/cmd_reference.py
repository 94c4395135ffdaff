"""``vnode-study reference``: sharper K_I references for the SENT and centre-crack
plates (Richardson-extrapolated enriched ladders on graded meshes), cached as JSON,
and convergence CSVs rescored against them. Example::

    vnode-study reference --cases sent centre --n 20 40 80 160 320 \\
        --output docs/sif/reference.json
    vnode-study reference --rescore docs/sif/sif_convergence.csv \\
        --output docs/sif/reference.json --out docs/accuracy --name sif_sharp
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vnode_dolfinx._lazy import module

from .cli import check_output_dir

__all__ = ["HELP", "add_arguments", "run"]

HELP = "sharper K_I references of the 2D study plates (Richardson), and rescoring against them"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--cases", nargs="+", choices=("sent", "centre"), default=["sent", "centre"]
    )
    parser.add_argument("--a-over-w", type=float, default=0.3)
    parser.add_argument("--two-a-over-w", type=float, default=0.4)
    parser.add_argument(
        "--n", type=int, nargs="+", default=[20, 40, 80, 160, 320], help="doubling ladder"
    )
    parser.add_argument("--refine", type=float, default=16.0, help="grading (default 16)")
    parser.add_argument(
        "--output", default="docs/sif/reference.json", help="the reference JSON (cache)"
    )
    parser.add_argument(
        "--rescore",
        metavar="CSV",
        default=None,
        help="instead of computing: rescore a convergence CSV against the cached references",
    )
    parser.add_argument(
        "--min-error",
        type=float,
        default=0.0005,
        help="rescoring: the references' accuracy floor (default 0.05 %%)",
    )
    parser.add_argument("--out", default="out/sif_sharp", help="rescoring: output directory")
    parser.add_argument("--name", default="sif_sharp", help="rescoring: file stem")


def run(args: argparse.Namespace) -> int:
    comm = module("mpi4py.MPI").COMM_WORLD
    refs = module("vnode_dolfinx.study.references")
    conv = module("vnode_dolfinx.study.convergence")
    try:
        check_output_dir(Path(args.output).parent, "--output")
        if args.rescore is not None:
            check_output_dir(args.out)
            panels = []
            for case, rows in conv.read_rows(args.rescore):
                ref = refs.load_reference(args.output, case)
                rel = ref["relative_error_estimate"]
                title = rows and ("SENT a/W = 0.3" if case == "sent" else "centre crack 2a/W = 0.4")
                panels.append(
                    (case, f"{title} against the sharp reference", refs.rescore(rows, ref["K_ref"]))
                )
            if comm.rank == 0:
                paths = conv.write_report(
                    panels,
                    args.out,
                    args.name,
                    tols=(0.01, 0.001),
                    min_error=args.min_error,
                    band_label=f"below the reference's accuracy ({100 * args.min_error:g} %)",
                    reference=f" (sharp reference, estimated error {100 * rel:.3f} %)",
                )
                print(paths["md"].read_text())
            return 0
        out = []
        for case in args.cases:
            ratio = args.a_over_w if case == "sent" else args.two_a_over_w
            out.append(
                refs.sharp_reference(
                    case,
                    ratio,
                    args.n,
                    args.refine,
                    comm=comm,
                    log=lambda s: print(s, file=sys.stderr, flush=True),
                )
            )
    except ValueError as e:
        if comm.rank == 0:
            print(f"error: {e}", file=sys.stderr)
        return 2
    if comm.rank == 0:
        path = refs.write_references(out, args.output)
        print(
            json.dumps(
                {
                    r["case"]: {
                        k: r[k]
                        for k in ("K_ref", "relative_error_estimate", "handbook_over_reference")
                    }
                    for r in out
                },
                indent=1,
            )
        )
        print(path)
    return 0
