"""The python blocks of the "Surface map" and "Rigid obstacles" sections of
docs/collisions.md run, in order, in one namespace (also under mpirun: they are
collective)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "collisions.md"


def _section(text: str, title: str) -> str:
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


@pytest.mark.mpi(2, 3)
def test_obstacle_doc_examples_run(monkeypatch, mpi_tmp_path):
    text = DOC.read_text()
    blocks = []
    for title in ("Surface map", "Rigid obstacles"):
        blocks += re.findall(r"^```python\n(.*?)^```$", _section(text, title), flags=re.S | re.M)
    assert len(blocks) >= 2, "docs/collisions.md lost its surface-map/obstacle examples"
    monkeypatch.chdir(mpi_tmp_path)
    namespace = {"__name__": "__doc_example__"}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), namespace)
