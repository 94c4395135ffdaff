"""The composition seams: a Scene takes a built system (or builds the volume one),
shells go through ``shells.shell_scene`` and honour the user's ``pc``, and the lower
tiers import no higher one (dynamics no shells, shells no collisions, the array
modules of collisions nothing of dynamics, bridge or shells)."""

from __future__ import annotations

import ast
import subprocess
import sys as _sys
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import meshgen
from vnode_dolfinx.dynamics import (
    BackwardEuler,
    Gravity,
    ImplicitNewmark,
    Mechanics,
    PaperNewmark,
    Scene,
    fixed_grip,
)
from vnode_dolfinx.physics import NeoHookean
from vnode_dolfinx.shells import ShellMechanics, ShellModel, default_shell_pc, shell_scene

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "vnode_dolfinx"
MAT = NeoHookean(E=1e6, nu=0.3, density=500.0)


def _sheet(comm):
    x, c = meshgen.sheet_triangles((6, 2), lengths=(1.0, 0.3))
    return CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)


def _box(comm):
    x, c = meshgen.box_tetrahedra(2)
    return CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)


@pytest.mark.mpi(2, 3)
def test_scene_takes_a_built_system_and_builds_the_volume_one(comm, assert_all):
    body = _box(comm)
    built = Scene(body, MAT, PaperNewmark(), loads=[Gravity((0.0, 0.0, -9.81))])
    ok = type(built.system) is Mechanics and built.system.pc == "gamg"
    ok &= built.system.mass_rule == "paper" and len(built.system.loads) == 1
    mine = Mechanics(body, MAT, pc="jacobi", mass_rule="fraction")
    given = Scene(body, integrator=PaperNewmark(), system=mine, track_surface=True)
    ok &= given.system is mine and mine.embedded is not None
    given.step()
    ok &= mine.step_count == 1
    assert_all(ok, f"{type(built.system).__name__} {built.system.pc}")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"material": MAT}, "material cannot"),
        ({"pc": "lu"}, "pc cannot"),
        ({"grips": [fixed_grip(lambda X: X[:, 0] < 1e-9)]}, "grips cannot"),
        ({"mass_rule": "fraction", "floor": 1e-2}, "mass_rule, floor cannot"),
    ],
)
def test_a_built_system_with_system_options_is_a_clear_error(kwargs, match):
    body = _box(MPI.COMM_SELF)
    system = Mechanics(body, MAT)
    with pytest.raises(ValueError, match=match):
        Scene(body, system=system, **kwargs)


def test_a_scene_needs_a_material_or_a_system_of_its_body():
    body = _box(MPI.COMM_SELF)
    with pytest.raises(ValueError, match="give a material"):
        Scene(body)
    with pytest.raises(ValueError, match="another body"):
        Scene(body, system=Mechanics(_box(MPI.COMM_SELF), MAT))
    with pytest.raises(ValueError, match="must be a Mechanics"):
        Scene(body, system=object())


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize(
    "integrator, pc, expected",
    [
        (PaperNewmark, None, "jacobi"),
        (BackwardEuler, None, "lu"),
        (ImplicitNewmark, "gamg", "gamg"),  # the user's choice is kept
        (PaperNewmark, "lu", "lu"),
    ],
)
def test_shell_scene_picks_a_pc_only_when_none_is_given(comm, assert_all, integrator, pc, expected):
    scene = shell_scene(
        _sheet(comm),
        MAT,
        ShellModel(0.01),
        integrator(),
        pc=pc,
        dt=None if integrator is PaperNewmark else 1e-3,
        grips=[fixed_grip(lambda X: X[:, 0] < 1.0 / 6 + 1e-9)],
        loads=[Gravity((0.0, 0.0, -9.81))],
    )
    info = scene.step()
    sys = scene.system
    drop = -comm.allreduce(float(sys.arr(sys.u)[:, 2].min(initial=0.0)), op=MPI.MIN)
    ok = isinstance(sys, ShellMechanics) and sys.pc == expected
    ok &= default_shell_pc(scene.integrator) == ("jacobi" if integrator is PaperNewmark else "lu")
    ok &= drop > 0 and np.isfinite(drop)
    assert_all(ok, f"{sys.pc} {drop} {info}")


def _module_imports(path: Path) -> set[str]:
    """Every module an ``import`` statement of the file names (at any depth), resolved
    against the package for relative imports."""
    tree = ast.parse(path.read_text())
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            out.add(base)
    return out


ARRAY_MODULES = [
    "broadphase",
    "ccd",
    "continuous",
    "intersect",
    "untangle",
    "obstacles",
    "selfcollision",
    "surface_map",
]


@pytest.mark.parametrize(
    "module, forbidden",
    [
        *[(f"collisions/{m}.py", ("dynamics", "bridge", "shells")) for m in ARRAY_MODULES],
        *[
            (f"dynamics/{m}.py", ("shells", "collisions", "fracture"))
            for m in ("scene", "system", "integrators", "mass", "forms", "loads")
        ],
        ("shells/perturb.py", ("collisions", "fracture")),
        ("shells/mechanics.py", ("collisions", "fracture")),
    ],
)
def test_lower_tiers_import_no_higher_one(module, forbidden):
    names = _module_imports(PKG / module)
    bad = sorted(n for n in names for f in forbidden if n.startswith(f"vnode_dolfinx.{f}"))
    assert not bad, f"{module} imports {bad}"


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own process: serial only")
def test_a_volume_scene_imports_no_shell_module():
    code = (
        "import sys\n"
        "from mpi4py import MPI\n"  # before dolfinx (the PyPI stack loads libmpi so)
        "from vnode_dolfinx.dynamics import Scene\n"
        "import vnode_dolfinx.collisions, vnode_dolfinx.fracture\n"
        "print(sorted(m for m in sys.modules if m.startswith('vnode_dolfinx.shells')))\n"
    )
    out = subprocess.run(
        [_sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.strip() == "[]", out.stdout
