"""Loads and kinematic constraints for dynamics on a cut body.

- :class:`Gravity`: ``f_i = m_i g`` with the lumped mass of the mass rule (so a free
  body falls at exactly ``g`` whatever the rule).
- :class:`BodyForce`: a force per unit reference volume ``b`` [N/m^3], integrated
  with the stiffness weight of the mass rule, ``int w b . v dx``.
- :class:`Traction`: a surface load [Pa] on the material part of the parent
  boundary only (:func:`vnode_dolfinx.bridge.boundary.traction_load`): exact on partly
  material facets, and a piece that a cut separates from the loaded face carries none
  of it. It is the bridge's :class:`vnode_dolfinx.bridge.boundary.Traction`,
  re-exported (one class for the quasi-static solves and the dynamics).
- :class:`Grip` (with :func:`fixed_grip`, :func:`moving_grip`): a kinematic
  (Dirichlet) condition on the *real* nodes whose rest position lies in a region,
  fixed or moving, some or all components. It is the bridge's
  :class:`vnode_dolfinx.bridge.quasistatic.Grip`, re-exported: one class for the
  quasi-static solves and the dynamics, with one callable convention
  (``where(X)``, ``displacement(t, X)``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vnode_dolfinx.bridge.boundary import Traction
from vnode_dolfinx.bridge.quasistatic import Grip, fixed_grip, grip_components, moving_grip

__all__ = [
    "BodyForce",
    "Gravity",
    "Grip",
    "Traction",
    "fixed_grip",
    "grip_components",
    "moving_grip",
]


@dataclass(frozen=True)
class Gravity:
    """Gravitational acceleration ``g`` [m/s^2], a ``(gdim,)`` vector."""

    g: npt.ArrayLike

    def vector(self, gdim: int) -> npt.NDArray[np.float64]:
        g = np.asarray(self.g, dtype=np.float64).ravel()
        if g.shape != (gdim,) or not np.isfinite(g).all():
            raise ValueError(f"gravity must be a finite ({gdim},) vector, got {self.g!r}")
        return g


@dataclass(frozen=True)
class BodyForce:
    """Force per unit reference volume [N/m^3]: a ``(gdim,)`` vector, or a callable
    ``(t, X (n, gdim)) -> (n, gdim)`` evaluated at the dof rest positions each step."""

    f: npt.ArrayLike | Callable
