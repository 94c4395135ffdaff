"""Every ```python block of docs/api.md runs as it stands (on every rank under mpirun)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

API = Path(__file__).resolve().parents[2] / "docs" / "api.md"
_BLOCK = re.compile(r"^```python[ \t]*(?P<info>[^\n]*)\n(?P<code>.*?)^```", re.M | re.S)


def _blocks():
    text = API.read_text()
    out = []
    for m in _BLOCK.finditer(text):
        if "no-run" in m.group("info"):
            continue
        line = text.count("\n", 0, m.start()) + 1
        heading = [h for h in re.findall(r"^## (.*)$", text[: m.start()], re.M)][-1:] or ["top"]
        out.append(pytest.param(m.group("code"), id=f"line{line}-{heading[0][:30]}"))
    return out


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("code", _blocks())
def test_api_example_runs(code, mpi_tmp_path):
    cwd = os.getcwd()
    os.chdir(mpi_tmp_path)
    try:
        exec(compile(code, str(API), "exec"), {"__name__": "__api_doc__"})
    finally:
        os.chdir(cwd)
