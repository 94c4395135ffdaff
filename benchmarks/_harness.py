"""Helper for benchmarks: one JSON record per benchmark in ``out/bench/``.

A benchmark script ``benchmarks/bench_<name>.py`` measures a ``value`` and, in the
same run, a side-by-side ``baseline`` (the reference it is judged against), then
calls :func:`emit`::

    from _harness import emit, parse_args, timer

    args = parse_args("what this measures")
    with timer() as t_base:
        ...  # the reference
    with timer() as t_val:
        ...  # the thing measured
    emit("my_benchmark", value=t_val.seconds, baseline=t_base.seconds, target=2.0,
         params={"cells": n}, better="lower")

The record holds ``name, value, baseline, ratio = value / baseline, target, met,
better, unit, params`` (with ``ranks``, ``stack``, ``dolfinx``, ``python`` added) and
is written by rank 0 to ``$VNODE_BENCH_OUT/<name>.json`` (default ``out/bench``).
``met`` is ``ratio <= target`` when lower is better, ``ratio >= target`` otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import time
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Timing", "emit", "out_dir", "parse_args", "timer"]

ROOT = Path(__file__).resolve().parents[1]


def out_dir() -> Path:
    """Where records go: ``$VNODE_BENCH_OUT`` or ``out/bench`` of the checkout."""
    return Path(os.environ.get("VNODE_BENCH_OUT", ROOT / "out" / "bench"))


def parse_args(description: str, argv: typing.Sequence[str] | None = None) -> argparse.Namespace:
    """The options every benchmark takes: ``--quick`` (small sizes, for tests).

    Args:
        description: One line for ``--help``.
        argv: Arguments (default ``sys.argv[1:]``).

    Returns:
        Parsed arguments.
    """
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--quick", action="store_true", help="small sizes (seconds)")
    return parser.parse_args(argv)


@dataclass
class Timing:
    """Wall time of a :func:`timer` block [s] (max over ranks under MPI)."""

    seconds: float = float("nan")


@contextlib.contextmanager
def timer(comm: typing.Any = None) -> Iterator[Timing]:
    """Time a block; collective when ``comm`` is given (barrier before, max after).

    Args:
        comm: MPI communicator, or ``None`` for a rank-local time.

    Yields:
        A :class:`Timing` filled in on exit.
    """
    t = Timing()
    if comm is not None:
        comm.barrier()
    t0 = time.perf_counter()
    try:
        yield t
    finally:
        dt = time.perf_counter() - t0
        if comm is not None:
            from mpi4py import MPI

            dt = comm.allreduce(dt, op=MPI.MAX)
        t.seconds = dt


def _stack() -> dict[str, typing.Any]:
    info: dict[str, typing.Any] = {"python": platform.python_version(), "ranks": 1}
    try:
        from mpi4py import MPI

        info["ranks"] = MPI.COMM_WORLD.size
        import dolfinx

        info["dolfinx"] = dolfinx.__version__
        from vnode_dolfinx.study.cmd_info import stack_name

        info["stack"] = stack_name()
    except ImportError:
        info["dolfinx"] = None
        info["stack"] = None
    return info


def emit(
    name: str,
    value: float,
    baseline: float,
    target: float,
    params: dict[str, typing.Any] | None = None,
    *,
    better: str = "lower",
    unit: str = "s",
    notes: str = "",
) -> dict[str, typing.Any]:
    """Write one benchmark record (rank 0) and return it (all ranks).

    Args:
        name: Benchmark name, also the file name ``<name>.json``.
        value: The measured quantity.
        baseline: The side-by-side reference measured in the same run.
        target: Target for ``ratio = value / baseline``.
        params: Problem parameters (mesh size, ...); ranks and stack are added.
        better: ``"lower"`` or ``"higher"``: which way the ratio should go.
        unit: Unit of ``value`` and ``baseline``.
        notes: What value and baseline are, in a sentence.

    Returns:
        The record.
    """
    if better not in ("lower", "higher"):
        raise ValueError(f"better must be 'lower' or 'higher', got {better!r}")
    ratio = value / baseline if baseline else float("inf")
    met = ratio <= target if better == "lower" else ratio >= target
    record = {
        "name": name,
        "value": value,
        "baseline": baseline,
        "ratio": ratio,
        "target": target,
        "better": better,
        "met": bool(met),
        "unit": unit,
        "params": {**(params or {}), **_stack()},
        "notes": notes,
    }
    rank = 0
    try:
        from mpi4py import MPI

        rank = MPI.COMM_WORLD.rank
    except ImportError:
        pass
    if rank == 0:
        path = out_dir() / f"{name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(record, indent=2) + "\n")
        verdict = "met" if met else "MISSED"
        print(
            f"{name}: value {value:.4g} {unit}, baseline {baseline:.4g} {unit}, "
            f"ratio {ratio:.3g} (target {'<=' if better == 'lower' else '>='} {target:g}, "
            f"{verdict}) -> {path}"
        )
    return record


CHILD_ENV = "VNODE_BENCH_CHILD"


def is_child() -> bool:
    """True inside the ``mpirun`` re-run started by :func:`run_on_ranks`."""
    return bool(os.environ.get(CHILD_ENV))


def report_to_parent(comm: typing.Any, record: dict) -> None:
    """Print ``record`` for :func:`run_on_ranks` (rank 0 only)."""
    if comm.rank == 0:
        print("CHILD " + json.dumps(record), flush=True)


def run_on_ranks(script: str | Path, argv: typing.Sequence[str], ranks: int = 2) -> dict:
    """Re-run ``script`` under ``mpirun -n ranks`` and return the record its rank 0
    passed to :func:`report_to_parent`.

    The launcher is ``$VNODE_MPIRUN``, else the venv's own ``mpirun`` (MPICH on the
    PyPI stack), else ``mpirun`` on PATH (Open MPI gets ``--oversubscribe``).
    """
    import subprocess
    import sys

    venv_mpirun = Path(sys.prefix) / "bin" / "mpirun"
    if "VNODE_MPIRUN" in os.environ:
        mpirun = os.environ["VNODE_MPIRUN"].split()
    elif venv_mpirun.exists():
        mpirun = [str(venv_mpirun)]
    else:
        mpirun = ["mpirun"]
    extra = (
        [] if venv_mpirun.exists() or "mpich" in " ".join(mpirun).lower() else ["--oversubscribe"]
    )
    env = {
        **os.environ,
        CHILD_ENV: "1",
        "OMPI_ALLOW_RUN_AS_ROOT": "1",
        "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
    }
    env = {
        k: v for k, v in env.items() if not k.startswith(("PMIX_", "OMPI_COMM", "OMPI_MCA_orte"))
    }
    t0 = time.perf_counter()
    out = subprocess.run(
        [*mpirun, *extra, "-n", str(ranks), sys.executable, str(script), *argv],
        env=env,
        capture_output=True,
        text=True,
        timeout=3600,
    )
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("CHILD ")]
    if out.returncode != 0 or not line:
        raise SystemExit(
            f"{ranks}-rank run failed ({time.perf_counter() - t0:.0f} s):\n"
            f"{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
        )
    return json.loads(line[0][6:])
