"""The import rules of scripts/check_architecture.py: the tree, and planted violations.

Each planted case edits a copy of the package and checks that the violations the
check reports afterwards include the expected one (rule and file) that it did not
report before, so the cases pass whatever the state of the real tree.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.serial  # arrays only: no communicator (tests/conftest.py)

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "check_architecture.py"


def _load_checker():
    spec = importlib.util.spec_from_file_location("check_architecture", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


check_architecture = _load_checker()


def test_the_tree_follows_the_rules():
    violations = check_architecture.check(ROOT)
    assert not violations, "\n".join(map(str, violations))


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """A copy of the package (and nothing else) and its violations."""
    root = tmp_path_factory.mktemp("pristine")
    shutil.copytree(ROOT / "vnode_dolfinx", root / "vnode_dolfinx")
    return root, frozenset(check_architecture.check(root))


@pytest.fixture
def tree(pristine, tmp_path):
    """A fresh copy of the package to plant violations in."""
    shutil.copytree(pristine[0] / "vnode_dolfinx", tmp_path / "vnode_dolfinx")
    return tmp_path


@pytest.fixture
def before(pristine):
    """The violations of the unchanged copy."""
    return pristine[1]


def _append(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", encoding="utf-8") as f:
        f.write("\n" + text + "\n")


# (name, file to edit relative to the root, text appended, expected rule, words in
# the message)
PLANTED = [
    (
        "tier-1 imports dolfinx",
        "vnode_dolfinx/core/tables.py",
        "import dolfinx",
        "third-party",
        "imports dolfinx",
    ),
    (
        "core imports mpi4py",
        "vnode_dolfinx/core/mesh.py",
        "from mpi4py import MPI",
        "third-party",
        "imports mpi4py",
    ),
    (
        "tier-1 reaches dolfinx through the bridge",
        "vnode_dolfinx/physics/plasticity.py",
        "from vnode_dolfinx.bridge import meshes",
        "third-party",
        "through",
    ),
    (
        "tier 1 imports tier 3",
        "vnode_dolfinx/physics/materials.py",
        "from vnode_dolfinx.dynamics import Scene",
        "tier",
        "tier 3",
    ),
    (
        "bridge imports fracture",
        "vnode_dolfinx/bridge/output.py",
        "from vnode_dolfinx.fracture import criterion",
        "tier",
        "tier 3",
    ),
    (
        "shells imports fracture",
        "vnode_dolfinx/shells/bending.py",
        "from vnode_dolfinx.fracture import Fracture",
        "order",
        "tier 3 order",
    ),
    (
        "dynamics imports study",
        "vnode_dolfinx/dynamics/mass.py",
        "import vnode_dolfinx.study.sif",
        "order",
        "tier 3 order",
    ),
    (
        "private name",
        "vnode_dolfinx/fracture/grain.py",
        "from vnode_dolfinx.core.mesh import _planted_private",
        "private",
        "_planted_private",
    ),
    (
        "private attribute of an imported module",
        "vnode_dolfinx/fracture/grain.py",
        "from vnode_dolfinx.core import mesh as planted_mesh\nplanted_mesh._hidden(1)",
        "private",
        "_hidden",
    ),
    (
        "private module of another package",
        "vnode_dolfinx/dynamics/mass.py",
        "from vnode_dolfinx.shells import _parallel",
        "private",
        "shells._parallel",
    ),
    (
        "import inside a function",
        "vnode_dolfinx/core/sources.py",
        "def _planted():\n    import json\n    return json",
        "function-import",
        "import json",
    ),
    (
        "import inside a method",
        "vnode_dolfinx/physics/materials.py",
        "class _Planted:\n    def f(self):\n        from os import path\n        return path",
        "function-import",
        "from os import",
    ),
    (
        "importlib outside the helper",
        "vnode_dolfinx/collisions/obstacles.py",
        "import importlib\nimportlib.import_module('json')",
        "function-import",
        "import_module",
    ),
    (
        "cycle",
        "vnode_dolfinx/core/tables.py",
        "from . import mesh as planted_cycle",
        "cycle",
        "vnode_dolfinx.core.mesh",
    ),
    ("module without a tier", "vnode_dolfinx/planted.py", "X = 1", "tier", "no tier"),
    (
        "demo imports a private module",
        "demos/demo_planted.py",
        "from vnode_dolfinx._compat import create_mesh",
        "private",
        "vnode_dolfinx._compat",
    ),
    (
        "docs test imports a private name",
        "tests/test_docs_planted.py",
        "from vnode_dolfinx.core.mesh import _planted",
        "private",
        "_planted",
    ),
]


@pytest.mark.parametrize(
    "path, text, rule, words", [p[1:] for p in PLANTED], ids=[p[0] for p in PLANTED]
)
def test_planted_violation_is_reported(tree, before, path, text, rule, words):
    _append(tree / path, text)
    new = set(check_architecture.check(tree)) - before
    hits = [v for v in new if v.rule == rule and words in v.message]
    assert hits, f"no new {rule!r} violation naming {words!r}; new: {sorted(map(str, new))}"
    if rule != "cycle":  # a cycle is reported at one of its modules
        assert all(v.path == path for v in hits), hits


def test_docs_code_blocks_are_checked(tree, before):
    _append(
        tree / "docs" / "planted.md",
        "Text.\n\n```python\nimport numpy as np\nfrom vnode_dolfinx import _log\n```\n",
    )
    new = set(check_architecture.check(tree)) - before
    assert [v for v in new if v.path == "docs/planted.md" and v.rule == "private"], new
    line = next(v.line for v in new if v.path == "docs/planted.md")
    assert line == 6  # the line in the Markdown file


def test_allowed_imports_are_not_reported(tree, before):
    """Public names, private modules of the own package, TYPE_CHECKING, the helper."""
    _append(
        tree / "vnode_dolfinx/shells/bending.py",
        "from vnode_dolfinx import _mpi\nfrom vnode_dolfinx.shells import _parallel\n"
        "from vnode_dolfinx.dynamics import Mechanics\nimport typing\n"
        "if typing.TYPE_CHECKING:\n    from vnode_dolfinx.shells.mechanics import ShellModel\n",
    )
    _append(tree / "vnode_dolfinx/_lazy.py", "def _later():\n    import json\n    return json")
    assert set(check_architecture.check(tree)) - before == set()


def test_command_line_prints_and_exits_1(tree):
    _append(tree / "vnode_dolfinx/core/tables.py", "import dolfinx")
    run = subprocess.run(
        [sys.executable, str(SCRIPT), str(tree)], capture_output=True, text=True, check=False
    )
    assert run.returncode == 1
    lines = [ln for ln in run.stdout.splitlines() if "third-party" in ln]
    assert any(ln.startswith("vnode_dolfinx/core/tables.py:") for ln in lines), run.stdout
    path, line, rule, _ = lines[0].split(":", 3)
    assert line.isdigit() and rule.strip() == "third-party"
    assert "architecture violations" in run.stderr


def test_command_line_exits_0_on_a_clean_tree(tmp_path):
    pkg = tmp_path / "vnode_dolfinx"
    _append(pkg / "__init__.py", '"""Top."""\nfrom vnode_dolfinx import core')
    _append(pkg / "core" / "__init__.py", '"""Core."""\nfrom .mesh import X')
    _append(pkg / "core" / "mesh.py", '"""Mesh."""\nimport numpy as np\nX = np.pi')
    run = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True, text=True, check=False
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout == ""


def test_collective_errors_are_not_written_by_hand():
    """One implementation of the collective error: ``collective_errors`` (or
    ``raise_gathered`` where the error rides along a data allgather); no module outside
    ``_mpi.py`` calls ``raise_on_all``."""
    calls = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in sorted((ROOT / "vnode_dolfinx").rglob("*.py"))
        if p.name != "_mpi.py"
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if "raise_on_all(" in line
    ]
    assert not calls, calls
