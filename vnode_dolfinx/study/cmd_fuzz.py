"""``vnode-study fuzz``: a fuzz campaign of random and degenerate cut sequences."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vnode_dolfinx._lazy import module

from .cli import UsageError

__all__ = ["HELP", "add_arguments", "run"]

HELP = (
    "fuzz campaign: random and degenerate cut sequences on tetrahedra, triangles and "
    "shells, every step checked (table, CSV, JSON)"
)

KINDS = ("tet", "tri", "shell")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--n", type=int, default=300, help="sequences in all, cycling over the kinds (300)"
    )
    parser.add_argument("--seed", type=int, default=0, help="campaign seed (0)")
    parser.add_argument(
        "--kind",
        default="all",
        help="tet, tri, shell, or all (default); comma-separated for several",
    )
    parser.add_argument(
        "--rank-every",
        type=int,
        default=50,
        help="under mpirun: also run every N-th sequence through a CutBody on all "
        "ranks and compare with the serial core (50; 0: never)",
    )
    parser.add_argument(
        "--malformed",
        type=int,
        default=1000,
        help="random malformed-argument calls of the core per kind, each of which must "
        "be refused (1000; 0: none)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out_fuzz"), help="directory for fuzz.csv and fuzz.json"
    )


def run(args: argparse.Namespace) -> int:
    kinds = KINDS if args.kind == "all" else tuple(k.strip() for k in args.kind.split(","))
    unknown = [k for k in kinds if k not in KINDS]
    if unknown or not kinds:
        raise UsageError(
            f"--kind: unknown kind(s) {', '.join(unknown) or '(none)'}; choose from "
            f"{', '.join(KINDS)} or all"
        )
    if args.n < 1:
        raise UsageError(f"--n must be a positive number of sequences, got {args.n}")
    if args.malformed < 0:
        raise UsageError(f"--malformed must be >= 0, got {args.malformed}")
    if args.rank_every < 0:
        raise UsageError(f"--rank-every must be >= 0, got {args.rank_every}")
    comm = module("mpi4py.MPI").COMM_WORLD
    fuzz = module("vnode_dolfinx.study.fuzz")

    def progress(done: int, total: int) -> None:
        print(f"[fuzz] {done} of {total} sequences", file=sys.stderr, flush=True)

    report = fuzz.run_campaign(
        args.n,
        seed=args.seed,
        kinds=kinds,
        comm=comm,
        rank_every=args.rank_every if comm.size > 1 else 0,
        progress=progress,
    )
    report.malformed = fuzz.run_malformed(args.malformed, seed=args.seed, kinds=kinds)
    fuzz.write_outputs(report, args.out, comm)
    if comm.rank == 0:
        print(fuzz.format_table(report))
        for e in report.examples:
            print(f"FAILED {e[0]} variant {e[1]} sequence {e[2]}: {e[3]}: {e[4]}")
        pinched = sum(report.pinched_complete.values())
        print(
            f"\n{report.n} sequences ({sum(report.steps.values())} cuts), seed {report.seed}, "
            f"{report.num_failed} failed; {report.rank_sequences} also on {report.ranks} "
            f"rank(s), {report.rank_failed} differed; {pinched} pinched after complete cuts "
            f"(issue 15, counted, not failed); {report.seconds:.1f} s; written to "
            f"{args.out}/fuzz.csv and fuzz.json"
        )
        mal = report.malformed
        print(
            f"malformed arguments: {mal['calls']} calls, {mal['refused']} refused, "
            f"{len(mal['failures'])} not refused as they should be"
        )
        for f in mal["failures"][:5]:
            print(f"NOT REFUSED {f}")
    return 0 if report.num_failed == 0 and not report.malformed["failures"] else 1
