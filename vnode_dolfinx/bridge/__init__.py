"""The dolfinx bridge: a cut topology handed to dolfinx, meshes in, results out.

- :mod:`vnode_dolfinx.bridge.cutbody`: :class:`CutBody`, a cut body distributed over
  MPI as a dolfinx mesh, rebuilt after every cut with an exact state transfer.
- :mod:`vnode_dolfinx.bridge.meshes`: dolfinx meshes from NumPy arrays, mesh files
  (meshio) and gmsh models, with collective validation.
- :mod:`vnode_dolfinx.bridge.quasistatic`: the one linear (quasi-static) elasticity
  solve, on cut bodies or plain meshes, and :class:`~.quasistatic.Grip`.
- :mod:`vnode_dolfinx.bridge.nullspace`: rigid body modes (whole space, per fragment)
  and the shared elasticity solver set-up.
- :mod:`vnode_dolfinx.bridge.elasticity`: the clamped beam under gravity on that solve
  (the first end-to-end slice).
- :mod:`vnode_dolfinx.bridge.frames`: the material surface gathered per frame,
  written as VTU and PNG (:class:`FrameWriter`), and the whole simulation mesh with
  every field in one meshio-readable VTU per frame (:class:`VolumeWriter`).
- :mod:`vnode_dolfinx.bridge.output`: XDMF files and PNG pictures.

Importing this package imports no dolfinx: the names below load on first use.
"""

from __future__ import annotations

from vnode_dolfinx._lazy import lazy_attributes

__all__ = [
    "CutBody",
    "Transfer",
    "FrameWriter",
    "VolumeWriter",
    "box_simplices",
    "mesh_from_arrays",
    "mesh_from_file",
    "mesh_from_gmsh",
]

__getattr__, __dir__ = lazy_attributes(
    __name__,
    {
        "CutBody": f"{__name__}.cutbody",
        "Transfer": f"{__name__}.cutbody",
        "FrameWriter": f"{__name__}.frames",
        "VolumeWriter": f"{__name__}.frames",
        "box_simplices": f"{__name__}.meshes",
        "mesh_from_arrays": f"{__name__}.meshes",
        "mesh_from_file": f"{__name__}.meshes",
        "mesh_from_gmsh": f"{__name__}.meshes",
    },
)
