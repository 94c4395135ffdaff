"""``vnode-study dynamics``: accuracy of the dynamics on cut bodies, embedded vs conforming.

Two cases (docs/accuracy.md): the first modal frequencies of a cantilever with a
partial through-crack (against the Richardson extrapolated conforming ladder and an
Euler-Bernoulli cracked-beam formula), and a stress pulse reflected at a full cut
(arrival time and amplitude against the 1D solution) for the paper's Newmark,
implicit Newmark and backward Euler and both mass rules. Writes CSV, a markdown table
and a PNG plot (error against wall time) into ``--out``. Examples::

    vnode-study dynamics --out docs/accuracy
    vnode-study dynamics --cases modal --modal-n 5 10 20 40 80 --reference-n 20 40 80
    vnode-study dynamics --cases pulse --pulse-n 50 100 --integrators paper-newmark
    mpirun -n 2 vnode-study dynamics --cases modal --modal-n 5 10 --reference-n 5 10 20
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

from vnode_dolfinx._lazy import module

from .cli import UsageError

__all__ = ["HELP", "add_arguments", "run"]

HELP = (
    "modal frequencies of a cracked cantilever and a pulse reflected at a cut: error "
    "against wall time, embedded vs conforming (CSV, md, PNG)"
)

_INTEGRATORS = ("paper-newmark", "newmark", "backward-euler")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--cases", nargs="+", choices=("modal", "pulse"), default=["modal", "pulse"]
    )
    parser.add_argument(
        "--methods",
        nargs="+",
        choices=("embedded", "conforming"),
        default=["embedded", "conforming"],
    )
    parser.add_argument(
        "--mass-rules", nargs="+", choices=("paper", "fraction"), default=["paper", "fraction"]
    )
    parser.add_argument("--repeat", type=int, default=1, help="runs per point (fastest kept)")
    m = parser.add_argument_group("modal case (cantilever along y, clamped at y = 0)")
    m.add_argument(
        "--modal-n", type=int, nargs="+", default=[5, 10, 20, 40], help="cells across the depth"
    )
    m.add_argument(
        "--reference-n",
        type=int,
        nargs="+",
        default=[10, 20, 40],
        help="conforming meshes of the Richardson reference (3; default 10 20 40)",
    )
    m.add_argument(
        "--meshes", nargs="+", choices=("structured", "unstructured"), default=["structured"]
    )
    m.add_argument("--length", type=float, default=2.0, help="beam length L (default 2)")
    m.add_argument("--depth", type=float, default=0.2, help="beam depth D (default 0.2)")
    m.add_argument(
        "--crack-at", type=float, default=0.5, help="crack distance from the clamp (0.5)"
    )
    m.add_argument("--crack-depth", type=float, default=0.08, help="crack depth a (default 0.08)")
    m.add_argument("--nu", type=float, default=0.3, help="Poisson's ratio (default 0.3)")
    m.add_argument("--modes", type=int, default=3, help="frequencies (default 3)")
    p = parser.add_argument_group("pulse case (bar along x, loaded at x = 0, cut at x_c)")
    p.add_argument(
        "--pulse-n", type=int, nargs="+", default=[50, 100, 200], help="cells along the bar"
    )
    p.add_argument("--integrators", nargs="+", choices=_INTEGRATORS, default=list(_INTEGRATORS))
    p.add_argument("--cut-at", type=float, default=0.7037, help="cut position x_c (0.7037)")
    p.add_argument("--sensor-at", type=float, default=0.3, help="sensor position x_s (0.3)")
    p.add_argument("--duration", type=float, default=0.2, help="pulse duration T (0.2)")
    p.add_argument("--cfl", type=float, default=0.5, help="step / element critical step (0.5)")
    parser.add_argument("--out", default="out/dynamics_accuracy", help="output directory")
    parser.add_argument("--name", default="dynamics", help="output file stem")


def _check_ns(option: str, ns, minimum: int) -> None:
    bad = [n for n in ns if n < minimum]
    if bad:
        raise UsageError(f"{option}: mesh sizes must be at least {minimum}, got {bad[0]}")


def run(args: argparse.Namespace) -> int:
    comm = module("mpi4py.MPI").COMM_WORLD
    acc = module("vnode_dolfinx.study.dynamics_accuracy")
    study = module("vnode_dolfinx.study.dynamics_study")
    if args.repeat < 1:
        raise UsageError(f"--repeat must be at least 1, got {args.repeat}")
    _check_ns("--modal-n", args.modal_n, 1)
    _check_ns("--pulse-n", args.pulse_n, 2)
    if "modal" in args.cases and len(set(args.reference_n)) != 3:
        raise UsageError(f"--reference-n: needs 3 distinct mesh sizes, got {args.reference_n}")
    _check_ns("--reference-n", args.reference_n, 1)
    modal_base = acc.CantileverCase(
        length=args.length,
        depth=args.depth,
        crack_at=args.crack_at,
        crack_depth=args.crack_depth,
        nu=args.nu,
        modes=args.modes,
    )
    pulse_base = acc.PulseCase(
        cut_at=args.cut_at, sensor_at=args.sensor_at, duration=args.duration, cfl=args.cfl
    )
    # every case and every ladder point checked before any work
    try:
        for n in args.modal_n + args.reference_n if "modal" in args.cases else ():
            for method in args.methods + ["conforming"]:
                acc.check_cantilever(replace(modal_base, n=n, method=method))
        for n in args.pulse_n if "pulse" in args.cases else ():
            for method in args.methods:
                acc.check_pulse(replace(pulse_base, n=n, method=method))
    except ValueError as e:
        raise UsageError(str(e)) from None

    def log(s: str) -> None:
        print(s, file=sys.stderr, flush=True)

    modal = pulse = None
    if "modal" in args.cases:
        rows, ref = study.modal_ladder(
            modal_base,
            args.modal_n,
            reference_ns=args.reference_n,
            methods=args.methods,
            mass_rules=args.mass_rules,
            meshes=args.meshes,
            repeat=args.repeat,
            comm=comm,
            log=log,
        )
        modal = (rows, ref, modal_base)
    if "pulse" in args.cases:
        rows = study.pulse_ladder(
            pulse_base,
            args.pulse_n,
            integrators=args.integrators,
            methods=args.methods,
            mass_rules=args.mass_rules,
            repeat=args.repeat,
            comm=comm,
            log=log,
        )
        pulse = (rows, pulse_base)
    if comm.rank == 0:
        paths = study.write_report(args.out, args.name, modal=modal, pulse=pulse)
        print(paths["md"].read_text())
        print(json.dumps({k: str(v) for k, v in paths.items()}))
    return 0
