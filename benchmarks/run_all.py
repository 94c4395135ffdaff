"""Run every ``benchmarks/bench_*.py``; each writes one JSON record into ``out/bench/``.

    .venv/bin/python benchmarks/run_all.py [--quick] [--ranks N] [--only PATTERN]

Each benchmark runs in its own process (under ``mpirun -n N`` with ``--ranks N``).
Benchmarks should write their records with ``benchmarks/_harness.py``; a record
printed as one JSON line (with at least ``name``, ``value``, ``baseline``) is
adopted too. A summary table is printed and written to ``out/bench/summary.json``. The exit code
is 1 when a benchmark fails or writes no record; missed targets are reported, and
fail the run only with ``--strict``.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _mpirun() -> list[str]:
    if os.environ.get("VNODE_MPIRUN"):
        return os.environ["VNODE_MPIRUN"].split()
    venv = Path(sys.prefix) / "bin" / "mpirun"
    return [str(venv) if venv.exists() else (shutil.which("mpirun") or "mpirun")]


def _run(cmd: list[str], env: dict[str, str], timeout: float) -> tuple[int | str, list[dict]]:
    """Run a benchmark, echoing its output; also collect JSON records it printed."""
    records = []
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    t0 = time.perf_counter()
    assert proc.stdout is not None
    for line in proc.stdout:
        sys.stdout.write(line)
        text = line.strip()
        if text.startswith("{") and text.endswith("}"):
            try:
                rec = json.loads(text)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and {"name", "value", "baseline"} <= rec.keys():
                records.append(rec)
        if time.perf_counter() - t0 > timeout:
            proc.kill()
            return "timeout", records
    return proc.wait(), records


def _adopt_printed_records(records: list[dict], out: Path) -> None:
    """Write records a benchmark printed as JSON lines but did not write itself."""
    for rec in records:
        path = out / f"{rec['name']}.json"
        if path.exists() and time.time() - path.stat().st_mtime < 5.0:
            continue  # written by the benchmark through _harness.emit
        rec = dict(rec)
        if "ratio" not in rec and rec["baseline"]:
            rec["ratio"] = rec["value"] / rec["baseline"]
        if "met" not in rec:
            rec["met"] = bool(rec.get("pass", rec.get("ratio", 0) <= rec.get("target", 0)))
        rec.setdefault("target", float("nan"))
        rec.setdefault("params", {})
        path.write_text(json.dumps(rec, indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench")
    parser.add_argument("--quick", action="store_true", help="pass --quick to every benchmark")
    parser.add_argument("--ranks", type=int, default=1, help="run each under mpirun -n RANKS")
    parser.add_argument("--only", default="*", help="glob on the benchmark name (bench_<name>)")
    parser.add_argument("--strict", action="store_true", help="fail when a target is missed")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per benchmark")
    args = parser.parse_args(argv)

    scripts = [
        p
        for p in sorted(HERE.glob("bench_*.py"))
        if fnmatch.fnmatch(p.stem[len("bench_") :], args.only)
    ]
    if not scripts:
        print(f"no benchmarks/bench_*.py match {args.only!r}")
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    env = dict(
        os.environ,
        VNODE_BENCH_OUT=str(args.out),
        MPLBACKEND="Agg",
        OMPI_ALLOW_RUN_AS_ROOT="1",
        OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
    )
    rows, failed = [], []
    for script in scripts:
        before = {p: p.stat().st_mtime for p in args.out.glob("*.json")}
        cmd = [sys.executable, str(script)] + (["--quick"] if args.quick else [])
        if args.ranks > 1:
            cmd = [*_mpirun(), "-n", str(args.ranks), *cmd]
        print(f"=== {script.name}: {' '.join(cmd)}", flush=True)
        t0 = time.perf_counter()
        rc, printed = _run(cmd, env, args.timeout)
        wall = time.perf_counter() - t0
        _adopt_printed_records(printed, args.out)
        new = [
            p
            for p in args.out.glob("*.json")
            if p.name != "summary.json" and before.get(p) != p.stat().st_mtime
        ]
        if rc != 0 or not new:
            failed.append(script.name)
            print(f"=== {script.name}: FAILED (exit {rc}, {len(new)} records)")
            continue
        for p in sorted(new):
            rec = json.loads(p.read_text())
            if not isinstance(rec, dict) or "name" not in rec:
                continue  # a side file of the benchmark (e.g. per-step data), not a record
            rec["wall_s"] = wall
            rows.append(rec)
    print()
    print(f"{'benchmark':32s} {'value':>10s} {'baseline':>10s} {'ratio':>8s} {'target':>8s}  met")
    for r in rows:
        print(
            f"{r['name']:32s} {r['value']:10.4g} {r['baseline']:10.4g} {r['ratio']:8.3g} "
            f"{r['target']:8.3g}  {'yes' if r['met'] else 'NO'}"
        )
    (args.out / "summary.json").write_text(
        json.dumps({"records": rows, "failed": failed}, indent=2) + "\n"
    )
    missed = [r["name"] for r in rows if not r["met"]]
    if failed:
        print(f"failed: {', '.join(failed)}")
    if missed:
        print(f"targets missed: {', '.join(missed)}")
    return 1 if failed or (args.strict and missed) else 0


if __name__ == "__main__":
    sys.exit(main())
