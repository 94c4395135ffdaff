"""The top-level API (``import vnode_dolfinx as vn``), the lazy names of the package
``__init__`` files, and the one lazy-loading helper vnode_dolfinx._lazy."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

from mpi4py import MPI

import pytest

import vnode_dolfinx as vn
from vnode_dolfinx import _lazy

HEAVY = ("dolfinx", "petsc4py", "mpi4py", "ufl")
PACKAGES = ("bridge", "collisions", "core", "dynamics", "fracture", "physics", "shells", "study")

# A fresh interpreter per case; under mpirun a child would start its own MPI.
fresh = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts a fresh interpreter")


def _loaded_after(code: str) -> dict:
    """Heavy modules and vnode_dolfinx modules loaded after ``code`` in a fresh process."""
    probe = (
        f"{code}\nimport json, sys\n"
        f"print(json.dumps({{'heavy': [m for m in {HEAVY!r} if m in sys.modules], "
        "'ours': sorted(m for m in sys.modules if m.startswith('vnode_dolfinx'))}))"
    )
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


@fresh
@pytest.mark.parametrize(
    "code",
    [
        "import vnode_dolfinx",
        "import vnode_dolfinx as vn; vn.cut_plane; vn.ParentMesh; vn.Scalpel",
        "import vnode_dolfinx as vn; vn.NeoHookean; vn.HenckyPlasticity; vn.Fracture",
        "import vnode_dolfinx as vn; vn.Plane; vn.Sphere",
        "import vnode_dolfinx.bridge",
        "import vnode_dolfinx.study",
        "import vnode_dolfinx.fracture",
    ],
)
def test_light_names_import_no_dolfinx_petsc_or_mpi(code):
    assert _loaded_after(code)["heavy"] == []


@fresh
def test_cut_plane_loads_only_the_core():
    ours = _loaded_after("import vnode_dolfinx as vn; vn.cut_plane")["ours"]
    others = [m for m in ours if not m.startswith("vnode_dolfinx.core")]
    assert set(others) <= {"vnode_dolfinx", "vnode_dolfinx._lazy"}, others


@fresh
def test_collision_arrays_do_not_load_the_scene_adapters():
    ours = _loaded_after("import vnode_dolfinx.collisions")["ours"]
    assert not [m for m in ours if m.startswith("vnode_dolfinx.dynamics")], ours
    for adapter in ("rigid", "scene_map", "self_scene", "surface_map"):
        assert f"vnode_dolfinx.collisions.{adapter}" not in ours


@fresh
def test_cut_body_loads_dolfinx():
    loaded = _loaded_after("import vnode_dolfinx as vn; vn.CutBody")
    assert "dolfinx" in loaded["heavy"]
    assert not [m for m in loaded["ours"] if m.startswith("vnode_dolfinx.dynamics")]


def test_dir_lists_every_name():
    names = set(dir(vn))
    assert set(vn.__all__) <= names
    assert {"CutBody", "Scene", "cut_plane", "NeoHookean", "SceneFracture"} <= names


@pytest.mark.parametrize("name", [n for n in vn.__all__ if n != "__version__"])
def test_every_top_level_name_is_its_packages(name):
    package = importlib.import_module(vn._NAMES[name])
    assert getattr(vn, name) is getattr(package, name)
    assert name in package.__all__


@pytest.mark.parametrize("package", PACKAGES)
def test_every_package_name_resolves(package):
    pkg = importlib.import_module(f"vnode_dolfinx.{package}")
    assert pkg.__doc__
    missing = [n for n in pkg.__all__ if not hasattr(pkg, n)]
    assert not missing
    assert set(pkg.__all__) <= set(dir(pkg))


def test_unknown_names_raise_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'NoSuchName'"):
        vn.NoSuchName  # noqa: B018
    with pytest.raises(AttributeError, match="no attribute"):
        importlib.import_module("vnode_dolfinx.bridge").no_such_name  # noqa: B018


def test_lazy_submodules_are_attributes():
    assert vn.core.ParentMesh is vn.ParentMesh
    collisions = importlib.import_module("vnode_dolfinx.collisions")
    assert collisions.rigid.RigidCollider is vn.RigidCollider


def test_optional_names_the_missing_package():
    with pytest.raises(ImportError, match=r"'no_such_pkg_vn'.*needed for tests.*pip install x"):
        _lazy.optional("no_such_pkg_vn", needed_for="tests", install="pip install x")
    assert _lazy.optional("json") is json


def test_available():
    assert _lazy.available("json")
    assert not _lazy.available("no_such_pkg_vn")
    assert not _lazy.available("no_such_pkg_vn.sub")
