"""Every python block of docs/shells.md runs, in order, in one namespace (also under
mpirun: the examples are collective)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "shells.md"


@pytest.mark.mpi(2, 3)
def test_shells_doc_examples_run(monkeypatch, mpi_tmp_path):
    blocks = re.findall(r"^```python\n(.*?)^```$", DOC.read_text(), flags=re.S | re.M)
    assert len(blocks) >= 1, "docs/shells.md lost its example"
    monkeypatch.chdir(mpi_tmp_path)
    namespace = {"__name__": "__doc_example__"}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), namespace)
