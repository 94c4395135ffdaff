"""The names that README.md and docs/*.md write in backticks exist in the code.

Checked precisely (so that the test is not flaky on prose):

- every ``demo_<name>`` is a file ``demos/demo_<name>.py``;
- every dotted package path (``vnode_dolfinx.x.y``, or ``room.x.y`` with ``room`` one
  of the package's rooms) resolves to a module or an attribute;
- every ``ClassName.attr`` whose ``ClassName`` is a public class of the package names
  an attribute of it (a class attribute, a dataclass field or annotation, or an
  attribute its methods set on ``self``).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import vnode_dolfinx

pytestmark = pytest.mark.serial  # arrays only: no communicator (tests/conftest.py)

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
ROOMS = ("core", "bridge", "physics", "dynamics", "fracture", "collisions", "shells", "study")
FILE_SUFFIXES = (".md", ".py", ".json", ".csv", ".png", ".msh", ".xdmf", ".pvd", ".vtu", ".h5")

DEMO = re.compile(r"\bdemo_[a-z0-9_]*[a-z0-9]")
CODE = re.compile(r"`([^`\n]+)`")
DOTTED = re.compile(r"^((?:vnode_dolfinx|" + "|".join(ROOMS) + r")(?:\.[A-Za-z_]\w*)+)(?:\(.*\))?$")
CLASS_ATTR = re.compile(r"^([A-Z]\w*)\.([A-Za-z_]\w*)(?:\(.*\))?$")


def _snippets() -> list[tuple[str, str]]:
    return [(p.name, m) for p in DOCS for m in CODE.findall(p.read_text())]


def _public_classes() -> dict[str, type]:
    """Every class in the ``__all__`` of a module of the package, by name."""
    classes: dict[str, type] = {}
    for info in pkgutil.walk_packages(vnode_dolfinx.__path__, "vnode_dolfinx."):
        if any(part.startswith("_") for part in info.name.split(".")[1:]):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name, None)
            if inspect.isclass(obj) and obj.__module__.startswith("vnode_dolfinx"):
                classes.setdefault(name, obj)
    return classes


def _has_attribute(cls: type, attr: str) -> bool:
    if hasattr(cls, attr):
        return True
    if dataclasses.is_dataclass(cls) and attr in {f.name for f in dataclasses.fields(cls)}:
        return True
    for klass in cls.__mro__:
        if attr in getattr(klass, "__annotations__", {}):
            return True
        try:
            source = inspect.getsource(klass)
        except (OSError, TypeError):
            continue
        if re.search(rf"\bself\.{attr}\s*(:[^=\n]*)?=[^=]", source):
            return True
    return False


def _resolve(path: str) -> object:
    """The object named by a dotted path under ``vnode_dolfinx`` (AttributeError if none)."""
    parts = path.split(".")
    if parts[0] != "vnode_dolfinx":
        parts = ["vnode_dolfinx", *parts]
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ModuleNotFoundError:
            continue
        rest = parts[k:]
        for i, name in enumerate(rest):
            if not hasattr(obj, name):
                if inspect.isclass(obj) and i == len(rest) - 1 and _has_attribute(obj, name):
                    return obj
                raise AttributeError(f"{'.'.join(parts[: k + i])} has no {name!r}")
            obj = getattr(obj, name)
        return obj
    raise AttributeError(f"no module for {path}")


def test_named_demos_exist():
    missing = sorted(
        {
            f"{doc.name}: {name}"
            for doc in DOCS
            for name in DEMO.findall(doc.read_text())
            if not (ROOT / "demos" / f"{name}.py").is_file()
        }
    )
    assert not missing, missing


DOTTED_NAMES = sorted({(doc, m.group(1)) for doc, s in _snippets() if (m := DOTTED.match(s))})


@pytest.mark.parametrize("doc,path", [d for d in DOTTED_NAMES if not d[1].endswith(FILE_SUFFIXES)])
def test_dotted_names_resolve(doc, path):
    try:
        _resolve(path)
    except AttributeError as e:
        pytest.fail(f"{doc}: `{path}`: {e}")


def test_class_attributes_exist():
    classes = _public_classes()
    bad = []
    for doc, snippet in _snippets():
        m = CLASS_ATTR.match(snippet)
        if m and m.group(1) in classes and not _has_attribute(classes[m.group(1)], m.group(2)):
            bad.append(f"{doc}: `{snippet}`")
    assert not bad, bad


@pytest.mark.parametrize(
    "snippet,exists",
    [
        ("FractureEvent.t", True),
        ("FractureEvent.time", False),  # docs/fracture.md once said so
        ("FrameWriter.every", True),  # set in __init__
        ("Scene.run", True),
        ("vnode_dolfinx.bridge.frames.FrameWriter", True),
        ("collisions.untangle.perturb", True),
        ("vnode_dolfinx.bridge.frames.NoSuchWriter", False),
        ("vnode_dolfinx.no_such_room.x", False),
    ],
)
def test_the_checks_tell_names_apart(snippet, exists):
    """The checks above would catch a stale name."""
    classes = _public_classes()
    m = CLASS_ATTR.match(snippet)
    if m and m.group(1) in classes:
        assert _has_attribute(classes[m.group(1)], m.group(2)) == exists
        return
    try:
        _resolve(DOTTED.match(snippet).group(1))
    except AttributeError:
        assert not exists
    else:
        assert exists
