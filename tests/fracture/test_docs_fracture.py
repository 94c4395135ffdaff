"""Every python block of docs/fracture.md runs, in order, in one namespace (also
under mpirun: the bridge example is collective)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "fracture.md"


def test_fracture_doc_examples_run(monkeypatch, mpi_tmp_path):
    blocks = re.findall(r"^```python\n(.*?)^```$", DOC.read_text(), flags=re.S | re.M)
    assert len(blocks) >= 2, "docs/fracture.md lost its examples"
    monkeypatch.chdir(mpi_tmp_path)
    namespace = {"__name__": "__doc_example__"}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), namespace)
