"""The dolfinx bridge: meshes in, physics solved, results out.

Submodules (import them directly; importing this package imports no dolfinx):

- :mod:`vnode_dolfinx.bridge.meshes`: dolfinx meshes from NumPy arrays, mesh files
  (meshio) and gmsh models, with collective validation.
- :mod:`vnode_dolfinx.bridge.quasistatic`: the one linear (quasi-static) elasticity
  solve, on cut bodies or plain meshes, and :class:`~.quasistatic.Grip`.
- :mod:`vnode_dolfinx.bridge.nullspace`: rigid body modes (whole space, per fragment)
  and the shared elasticity solver set-up.
- :mod:`vnode_dolfinx.bridge.elasticity`: the clamped beam under gravity on that solve
  (the first end-to-end slice).
- :mod:`vnode_dolfinx.bridge.output`: XDMF files and PNG pictures.
"""

from __future__ import annotations

__all__: list[str] = []
