"""``vnode-study stability``: the numerical stability study of the dynamics."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from vnode_dolfinx._lazy import module

from .cli import UsageError

__all__ = ["HELP", "add_arguments", "run"]

HELP = (
    "stability of the dynamics on cut meshes: slivers, stiff, inverted, energy, "
    "explicit step, fragmented (table, CSV, markdown)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out_stability"),
        help="directory for stability.csv and stability.md",
    )
    parser.add_argument(
        "--cases",
        default="all",
        help="comma-separated subset of: slivers, stiff, inverted, energy, "
        "explicit-step, fragmented (default all)",
    )
    parser.add_argument("--quick", action="store_true", help="smaller variants (tests)")


def run(args: argparse.Namespace) -> int:
    comm = module("mpi4py.MPI").COMM_WORLD
    stability = module("vnode_dolfinx.study.stability")
    cases = None if args.cases == "all" else [c.strip() for c in args.cases.split(",")]
    unknown = [c for c in cases or () if c not in stability.CASES]
    if unknown:
        raise UsageError(
            f"--cases: unknown case(s) {', '.join(unknown)}; choose from "
            f"{', '.join(stability.CASES)} or all"
        )
    t0 = time.perf_counter()

    def progress(name: str) -> None:
        if comm.rank == 0:
            print(f"[stability] {name} ...", file=sys.stderr, flush=True)

    rows = stability.run_study(comm, cases, quick=args.quick, progress=progress)
    stability.write_outputs(rows, args.out, comm)
    ok = all(r.passed for r in rows)
    if comm.rank == 0:
        print(stability.format_table(rows, markdown=False))
        print(
            f"\n{sum(r.passed for r in rows)} of {len(rows)} pass "
            f"({comm.size} rank(s), {time.perf_counter() - t0:.1f} s); "
            f"written to {args.out}/stability.csv and stability.md"
        )
    return 0 if ok else 1
