"""vnode_dolfinx: the virtual node algorithm (Molino, Bao, Fedkiw 2004) for dolfinx.

The names a user starts from, one import away::

    import vnode_dolfinx as vn

    body = vn.CutBody.from_arrays(comm, x, cells)        # x (n, gdim), cells (m, k)
    body.cut_plane((0.5, 0.0, 0.0), (1.0, 0.0, 0.0))     # point, normal
    scene = vn.Scene(body, vn.NeoHookean(E=2.0e5, nu=0.3, density=1000.0),
                     vn.PaperNewmark(), loads=[vn.Gravity((0.0, 0.0, -9.81))])

They load on first use, package by package (PEP 562): ``import vnode_dolfinx`` imports
none of dolfinx, PETSc or MPI, ``vn.cut_plane`` only the NumPy core, ``vn.CutBody``
the dolfinx bridge. Every name is resolved from its package's public namespace
(``vn.Grip`` is ``vnode_dolfinx.dynamics.Grip``).

The package is split into tiers that only depend downstream (docs/architecture.md):

- arrays: :mod:`vnode_dolfinx.core` (the virtual node algorithm),
  :mod:`vnode_dolfinx.physics` (materials, plasticity), the array modules of
  :mod:`vnode_dolfinx.collisions`;
- bridge: :mod:`vnode_dolfinx.bridge` (dolfinx meshes, numbering, transfer, output);
- composition: :mod:`vnode_dolfinx.dynamics`, :mod:`vnode_dolfinx.fracture`,
  :mod:`vnode_dolfinx.shells`, :mod:`vnode_dolfinx.study` and the scene adapters of
  collisions.

:func:`configure_logging` is for applications (demos, ``vnode-study``, scripts): it
shows the package's log records of a chosen level on rank 0, and the form compiler's
only at DEBUG; the library itself never configures logging.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from vnode_dolfinx._lazy import lazy_attributes

try:
    __version__ = version("vnode_dolfinx")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

#: Top-level name -> the package that exports it (the one table to edit).
_NAMES: dict[str, str] = {
    # the body and its cut sources
    "CutBody": "vnode_dolfinx.bridge",
    "ParentMesh": "vnode_dolfinx.core",
    "CutState": "vnode_dolfinx.core",
    "CutError": "vnode_dolfinx.core",
    "Blade": "vnode_dolfinx.core",
    "Scalpel": "vnode_dolfinx.core",
    "cut_plane": "vnode_dolfinx.core",
    "cut_level_set": "vnode_dolfinx.core",
    "cut_blade": "vnode_dolfinx.core",
    "cut_elements": "vnode_dolfinx.core",
    "sculpt": "vnode_dolfinx.core",
    # scene, integrators, loads
    "Scene": "vnode_dolfinx.dynamics",
    "Mechanics": "vnode_dolfinx.dynamics",
    "PaperNewmark": "vnode_dolfinx.dynamics",
    "ImplicitNewmark": "vnode_dolfinx.dynamics",
    "BackwardEuler": "vnode_dolfinx.dynamics",
    "QuasiStatic": "vnode_dolfinx.dynamics",
    "Grip": "vnode_dolfinx.dynamics",
    "Gravity": "vnode_dolfinx.dynamics",
    "BodyForce": "vnode_dolfinx.dynamics",
    "FrameWriter": "vnode_dolfinx.bridge",
    # restarts and faults
    "PeriodicCheckpoints": "vnode_dolfinx.dynamics",
    "FaultPolicy": "vnode_dolfinx.dynamics",
    "SimulationFault": "vnode_dolfinx.dynamics",
    "CheckpointError": "vnode_dolfinx.dynamics",
    # materials
    "LinearElastic": "vnode_dolfinx.physics",
    "Corotated": "vnode_dolfinx.physics",
    "FixedCorotated": "vnode_dolfinx.physics",
    "NeoHookean": "vnode_dolfinx.physics",
    "RayleighDamping": "vnode_dolfinx.physics",
    "HenckyPlasticity": "vnode_dolfinx.physics",
    # fracture
    "Fracture": "vnode_dolfinx.fracture",
    "SceneFracture": "vnode_dolfinx.fracture",
    # shells
    "ShellModel": "vnode_dolfinx.shells",
    "ShellMechanics": "vnode_dolfinx.shells",
    "CrackPerturbation": "vnode_dolfinx.shells",
    # collisions
    "RigidCollider": "vnode_dolfinx.collisions",
    "SelfCollider": "vnode_dolfinx.collisions",
    "Plane": "vnode_dolfinx.collisions",
    "Sphere": "vnode_dolfinx.collisions",
    "Box": "vnode_dolfinx.collisions",
    "Cylinder": "vnode_dolfinx.collisions",
    "Capsule": "vnode_dolfinx.collisions",
    "Moving": "vnode_dolfinx.collisions",
    # logging: the package logger, a rank filter for handlers, stage timing
    "logger": "vnode_dolfinx._log",
    "rank_filter": "vnode_dolfinx._log",
    "timed": "vnode_dolfinx._log",
    "configure_logging": "vnode_dolfinx._log",
}

__all__ = ["__version__", *_NAMES]

__getattr__, __dir__ = lazy_attributes(
    __name__,
    _NAMES,
    submodules=(
        "bridge",
        "collisions",
        "core",
        "dynamics",
        "fracture",
        "physics",
        "shells",
        "study",
    ),
)
