"""The benchmark harness: run_all runs a benchmark and collects its JSON record."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from mpi4py import MPI

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")
def test_run_all_quick_elasticity(tmp_path):
    out = tmp_path / "bench"
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "run_all.py"),
            "--quick",
            "--only",
            "elasticity_slice",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rec = json.loads((out / "elasticity_slice.json").read_text())
    for key in ("name", "value", "baseline", "ratio", "target", "met", "params"):
        assert key in rec
    assert rec["params"]["ranks"] == 1 and rec["params"]["stack"] in {"debian", "pypi", "other"}
    assert rec["ratio"] == pytest.approx(rec["value"] / rec["baseline"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failed"] == []


def test_harness_emit(tmp_path, monkeypatch, comm):
    monkeypatch.setenv("VNODE_BENCH_OUT", str(tmp_path))
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import _harness
    finally:
        sys.path.pop(0)
    rec = _harness.emit(
        "unit_test_bench", value=2.0, baseline=4.0, target=1.0, params={"cells": 10}, better="lower"
    )
    assert rec["ratio"] == 0.5 and rec["met"] is True
    assert rec["params"]["cells"] == 10 and rec["params"]["ranks"] == comm.size
    if comm.rank == 0:
        assert json.loads((tmp_path / "unit_test_bench.json").read_text())["value"] == 2.0
    with pytest.raises(ValueError):
        _harness.emit("x", 1.0, 1.0, 1.0, better="sideways")


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")
def test_constitutive_vs_ufl_quick(tmp_path):
    """The quick benchmark runs and records a ratio for every material and quantity."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_constitutive_vs_ufl.py"), "--quick"],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "VNODE_BENCH_OUT": str(tmp_path)},
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rec = json.loads((tmp_path / "constitutive_vs_ufl.json").read_text())
    ratios = rec["params"]["ratios"]
    for name in ("LinearElastic", "Corotated", "FixedCorotated", "NeoHookean"):
        assert f"{name}.P" in ratios and f"{name}.stress_and_tangent(definite=True)" in ratios
    assert "HenckyPlasticity.return_mapping" in ratios
    assert rec["ratio"] == pytest.approx(max(ratios.values()), rel=1e-2)
    assert rec["params"]["inverted_cells"] > 0 and rec["target"] == 2.0
