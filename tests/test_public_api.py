"""Demos, benchmarks and the docs' examples use only the public API: no private
attribute of a cut body (``._maps``, ``._apply(``, ``._after(``), no
``vnode_dolfinx._compat`` and no private name imported from the package."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.serial  # arrays only: no communicator (tests/conftest.py)

ROOT = Path(__file__).resolve().parents[1]
_BLOCK = re.compile(r"^```python[^\n]*\n(?P<code>.*?)^```", re.M | re.S)
_FORBIDDEN = (
    ("._maps", "a cut body's private maps (use body.numbering)"),
    ("._apply(", "CutBody._apply (use body.apply_cut)"),
    ("._after(", "CutBody._after (use body.apply_cut)"),
    ("_compat", "the internal compatibility layer (use vnode_dolfinx.bridge.spaces)"),
)


def _sources() -> list[tuple[str, str]]:
    """``(where, code)`` of every demo and benchmark script and every python block of
    the docs."""
    out = []
    for folder in ("demos", "benchmarks"):
        for path in sorted((ROOT / folder).glob("*.py")):
            out.append((str(path.relative_to(ROOT)), path.read_text()))
    for path in sorted((ROOT / "docs").glob("*.md")):
        text = path.read_text()
        for m in _BLOCK.finditer(text):
            line = text[: m.start()].count("\n") + 1
            out.append((f"{path.relative_to(ROOT)}:{line}", m.group("code")))
    return out


def private_uses(code: str) -> list[str]:
    """What ``code`` uses that is not public API, one message per use."""
    found = []
    for no, line in enumerate(code.splitlines(), 1):
        for needle, why in _FORBIDDEN:
            if needle in line:
                found.append(f"line {no}: {needle!r}: {why}")
    try:
        tree = ast.parse(code)
    except SyntaxError:
        return found
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("vnode_dolfinx"):
            for alias in node.names:
                if alias.name.startswith("_"):
                    found.append(
                        f"line {node.lineno}: from {node.module} import {alias.name}: "
                        "a private name"
                    )
    return found


@pytest.mark.parametrize(
    "code, bad",
    [
        ("body._after(body._apply(cut, 1))", 2),
        ("n = body._maps['node_gid']", 1),
        ("from vnode_dolfinx import _compat", 2),
        ("from vnode_dolfinx.bridge.frames import (\n    gather_surface,\n    _sim_x,\n)", 1),
        ("from vnode_dolfinx.bridge.frames import gather_surface\nbody.apply_cut(f)", 0),
    ],
)
def test_the_check_finds_private_uses(code, bad):
    assert len(private_uses(code)) == bad, private_uses(code)


def test_demos_benchmarks_and_docs_use_only_the_public_api():
    sources = _sources()
    assert len(sources) > 60, "demos, benchmarks or doc examples went missing"
    bad = [f"{where}: {msg}" for where, code in sources for msg in private_uses(code)]
    assert not bad, "private API used:\n" + "\n".join(bad)
