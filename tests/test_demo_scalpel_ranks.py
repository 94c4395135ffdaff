"""The scalpel demo (paper figure 4) gives the same topology and fields on 1, 2 and 3
ranks (issue: the dolfinx bridge, acceptance)."""

from __future__ import annotations

import json
import subprocess
import sys

from mpi4py import MPI

import pytest
from test_demos import ROOT, _child_env, mpirun_command

DEMO = ROOT / "demos" / "demo_scalpel.py"


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own MPI processes")
def test_scalpel_demo_is_rank_independent(tmp_path):
    runs = {}
    for n in (1, 2, 3):
        out = tmp_path / f"n{n}"
        cmd = [sys.executable, str(DEMO), "--stages", "3", "--out", str(out)]
        if n > 1:
            launcher = mpirun_command()
            extra = (
                ["--oversubscribe"]
                if "open"
                in subprocess.run(
                    [*launcher, "--version"], capture_output=True, text=True
                ).stdout.lower()
                else []
            )
            cmd = [*launcher, "-n", str(n), *extra, *cmd]
        proc = subprocess.run(
            cmd, cwd=tmp_path, env=_child_env(), capture_output=True, text=True, timeout=600
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        runs[n] = json.loads((out / "summary.json").read_text())
    keys = ("nodes", "virtual_nodes", "replicas", "fragments", "cut_cells")
    for n in (2, 3):
        for a, b in zip(runs[1], runs[n]):
            assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
            assert b["energy"] == pytest.approx(a["energy"], rel=1e-7, abs=1e-12)
    assert runs[1][-1]["fragments"] == 2 and runs[1][1]["fragments"] == 1
