"""The python blocks of the restart and fault sections of docs/reliability.md run, in
order, in one namespace (collective)."""

from __future__ import annotations

import re
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "reliability.md"
SECTIONS = ("## Checkpoints and restarts", "## Faults during a run")


def _blocks() -> list[str]:
    text = DOC.read_text()
    parts = re.split(r"^(?=## )", text, flags=re.M)
    mine = [p for p in parts if p.startswith(SECTIONS)]
    return [b for p in mine for b in re.findall(r"^```python\n(.*?)^```$", p, flags=re.S | re.M)]


def test_restart_and_fault_examples_run(monkeypatch, mpi_tmp_path, assert_all):
    blocks = _blocks()
    assert_all(len(blocks) == 2, f"docs/reliability.md: {len(blocks)} examples, expected 2")
    monkeypatch.chdir(mpi_tmp_path)
    namespace = {"__name__": "__doc_example__"}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), namespace)
    MPI.COMM_WORLD.barrier()
    files = sorted(p.name for p in (mpi_tmp_path / "out_restart").glob("*.npz"))
    assert_all(files == ["checkpoint_000000020.npz", "checkpoint_000000030.npz"], str(files))
