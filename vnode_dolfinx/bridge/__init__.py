"""The dolfinx bridge: meshes in, physics solved, results out.

Submodules (import them directly; importing this package imports no dolfinx):

- :mod:`vnode_dolfinx.bridge.meshes`: dolfinx meshes from NumPy arrays, mesh files
  (meshio) and gmsh models, with collective validation.
- :mod:`vnode_dolfinx.bridge.elasticity`: linear elasticity with CG + GAMG (the first
  end-to-end slice).
- :mod:`vnode_dolfinx.bridge.output`: XDMF files and PNG pictures.
"""

from __future__ import annotations

__all__: list[str] = []
