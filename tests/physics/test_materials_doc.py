"""The runnable example of docs/materials.md runs and its assertions hold."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "materials.md"


def test_materials_doc_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    blocks = re.findall(r"^```python\n(.*?)^```$", DOC.read_text(), flags=re.S | re.M)
    runnable = [b for b in blocks if "import numpy" in b]
    assert runnable, "docs/materials.md lost its runnable example"
    for code in runnable:
        exec(compile(code, str(DOC), "exec"), {"__name__": "__doc_example__"})
    assert "yielded: [False  True False]" in capsys.readouterr().out
