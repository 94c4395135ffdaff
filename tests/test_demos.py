"""Run every ``demos/demo_*.py`` briefly, serially and on 2 ranks.

Convention (docs/api.md, "Demos"): every demo accepts ``--quick`` (the shortest
meaningful run) and ``--out DIR`` (where all its files go). Demos are found by glob,
so a new demo is covered without touching this file.

These tests start their own processes (``mpirun -n 2 ...``), so they run only in
the serial leg of the test suite; under mpirun they are skipped.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from mpi4py import MPI

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEMOS = sorted((ROOT / "demos").glob("demo_*.py"))
TIMEOUT = 600  # s per demo run

# Variables an MPI library sets in a process it initialised (also a singleton); a
# child mpirun that inherits them believes it is nested and misbehaves.
_MPI_ENV_PREFIXES = ("OMPI_", "PMIX_", "PMI_", "HYDRA_", "MPIR_", "OPAL_", "ORTE_", "MPICH_")


def mpirun_command() -> list[str]:
    """The launcher that belongs to this Python's MPI.

    ``$VNODE_MPIRUN`` if set; else the venv's own ``mpirun`` (the PyPI stack ships
    MPICH's in the venv); else ``mpirun`` on PATH.
    """
    if os.environ.get("VNODE_MPIRUN"):
        return os.environ["VNODE_MPIRUN"].split()
    venv_mpirun = Path(sys.prefix) / "bin" / "mpirun"
    if venv_mpirun.exists():
        return [str(venv_mpirun)]
    found = shutil.which("mpirun")
    if found is None:
        pytest.skip("no mpirun found")
    return [found]


def _child_env() -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(_MPI_ENV_PREFIXES) or k.startswith("OMPI_ALLOW_RUN_AS_ROOT")
    }
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env["MPLBACKEND"] = "Agg"
    return env


def test_demos_found():
    assert DEMOS, "no demos/demo_*.py found"


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own MPI processes")
@pytest.mark.parametrize("nprocs", [1, 2])
@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_demo(demo, nprocs, tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, str(demo), "--quick", "--out", str(out)]
    if nprocs > 1:
        cmd = [*mpirun_command(), "-n", str(nprocs), *cmd]
    proc = subprocess.run(
        cmd, cwd=tmp_path, env=_child_env(), capture_output=True, text=True, timeout=TIMEOUT
    )
    assert proc.returncode == 0, (
        f"{' '.join(cmd)} exited with {proc.returncode}\n"
        f"--- stdout ---\n{proc.stdout[-4000:]}\n--- stderr ---\n{proc.stderr[-4000:]}"
    )
    assert out.is_dir() and any(out.iterdir()), f"{demo.name} wrote nothing into --out {out}"
    stray = [p.name for p in tmp_path.iterdir() if p.name != "out"]
    assert not stray, f"{demo.name} wrote outside --out: {stray}"
