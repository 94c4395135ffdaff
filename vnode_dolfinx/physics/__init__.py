"""Physics: constitutive models and plasticity (NumPy and cffi kernels, no dolfinx import).

- :mod:`vnode_dolfinx.physics.materials`: linear, corotated and neo-Hookean models in
  the invertible diagonalized form of Irving, Teran and Fedkiw 2004, with ``P`` and
  ``dP/dF`` per cell; Rayleigh damping (the membrane kinematics of triangles in 3D
  is :mod:`vnode_dolfinx.shells.membrane`).
- :mod:`vnode_dolfinx.physics.plasticity`: multiplicative plasticity ``F = Fe Fp``.
- :mod:`vnode_dolfinx.physics.kernels`: the compiled per-cell kernels behind both.

See docs/materials.md.
"""

from __future__ import annotations

from .materials import (
    Corotated,
    DiagonalizedMaterial,
    FixedCorotated,
    LinearElastic,
    Material,
    NeoHookean,
    RayleighDamping,
    check_deformation_gradient,
    lame_parameters,
    signed_singular_values,
    signed_svd,
)
from .plasticity import (
    HenckyPlasticity,
    PlasticState,
    PlasticUpdate,
    energy_density_with_plasticity,
    stress_with_plasticity,
    tangent_with_plasticity,
)

__all__ = [
    "Corotated",
    "DiagonalizedMaterial",
    "FixedCorotated",
    "HenckyPlasticity",
    "LinearElastic",
    "Material",
    "NeoHookean",
    "PlasticState",
    "PlasticUpdate",
    "RayleighDamping",
    "check_deformation_gradient",
    "energy_density_with_plasticity",
    "lame_parameters",
    "signed_singular_values",
    "signed_svd",
    "stress_with_plasticity",
    "tangent_with_plasticity",
]
