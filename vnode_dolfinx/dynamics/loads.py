"""Loads and kinematic constraints for dynamics on a cut body.

- :class:`Gravity`: ``f_i = m_i g`` with the lumped mass of the mass rule (so a free
  body falls at exactly ``g`` whatever the rule).
- :class:`BodyForce`: a force per unit reference volume ``b`` [N/m^3], integrated
  with the stiffness weight of the mass rule, ``int w b . v dx``.
- :class:`Traction`: a surface load [Pa] on the material part of the parent
  boundary only (:func:`vnode_dolfinx.bridge.boundary.traction_load`): exact on partly
  material facets, and a piece that a cut separates from the loaded face carries none
  of it.
- :class:`Grip`: a kinematic (Dirichlet) condition on the *real* nodes whose rest
  position lies in a region, fixed or moving. Grips are defined in rest space, so
  after every topology change they are found again on the new mesh: a grip survives
  cuts (virtual copies of a gripped vertex are material of another piece and stay
  free).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["BodyForce", "Gravity", "Grip", "Traction", "fixed_grip", "moving_grip"]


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


@dataclass(frozen=True)
class Traction:
    """A traction on the material part of the parent boundary [Pa] (on a shell: on
    its boundary edges, over the edge length times the thickness).

    Attributes:
        where: dolfinx locator ``x (3, n) -> (n,) bool``: the parent boundary facets
            whose vertices are all marked are loaded (found again after every cut).
        value: ``(gdim,)`` constant traction, or a callable ``(t, X (n, gdim)) -> (n,
            gdim)`` of time and rest position (integrated exactly when linear in
            ``X``).
    """

    where: Callable
    value: npt.ArrayLike | Callable


@dataclass(frozen=True)
class Grip:
    """A kinematic condition on the real nodes of a rest-space region.

    Attributes:
        where: ``X (n, gdim) -> (n,) bool`` on rest positions.
        displacement: ``(gdim,)`` constant offset, or ``(t, X) -> (n, gdim)``.
        velocity: ``(gdim,)`` constant velocity added to a constant displacement
            (``u = displacement + velocity t``); ignored for a callable displacement.
        components: the held displacement components (e.g. ``(1,)``: a roller that
            holds ``u_y`` and lets ``u_x``, ``u_z`` slide), or None for all of them.
            Components that a grip does not hold keep their dynamics.
    """

    where: Callable[[npt.NDArray[np.float64]], npt.ArrayLike]
    displacement: npt.ArrayLike | Callable = 0.0
    velocity: npt.ArrayLike | None = None
    components: tuple[int, ...] | None = None

    def motion(self, t: float, X: npt.NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray]:
        """Prescribed displacement and velocity at time ``t``.

        Args:
            t: time [s].
            X: ``(n, gdim)`` rest positions of the gripped dofs.

        Returns:
            ``(u, v)``, each ``(n, gdim)``.
        """
        n, d = X.shape
        if callable(self.displacement):
            u = np.asarray(self.displacement(t, X), dtype=np.float64).reshape(n, d)
            h = 1e-6 * max(1.0, abs(t))
            up = np.asarray(self.displacement(t + h, X), dtype=np.float64).reshape(n, d)
            um = np.asarray(self.displacement(t - h, X), dtype=np.float64).reshape(n, d)
            return u, (up - um) / (2 * h)
        u0 = np.broadcast_to(np.asarray(self.displacement, dtype=np.float64), (n, d))
        vel = np.zeros(d) if self.velocity is None else np.asarray(self.velocity, float)
        v = np.broadcast_to(vel, (n, d))
        return u0 + t * v, v.copy()


def grip_components(grip: Grip, gdim: int, index: int = 0) -> tuple[int, ...]:
    """The sorted components that ``grip`` (number ``index``) holds in ``gdim``
    dimensions; ValueError naming the grip for a bad ``components``."""
    if grip.components is None:
        return tuple(range(gdim))
    try:
        comps = [int(c) for c in grip.components]
        exact = all(int(c) == c for c in grip.components)
    except (TypeError, ValueError):
        comps, exact = [], False
    if not exact or not comps or len(set(comps)) != len(comps):
        raise ValueError(
            f"grip {index}: components={grip.components!r} must be a non-empty tuple of "
            f"distinct integers in [0, {gdim})"
        )
    bad = [c for c in comps if not 0 <= c < gdim]
    if bad:
        raise ValueError(
            f"grip {index}: component {bad[0]} is outside [0, {gdim}) for a {gdim}D body"
        )
    return tuple(sorted(comps))


def fixed_grip(where: Callable) -> Grip:
    """A grip that holds its nodes at their rest positions."""
    return Grip(where)


def moving_grip(where: Callable, velocity: npt.ArrayLike) -> Grip:
    """A grip that moves its nodes at a constant velocity [m/s] from rest."""
    return Grip(where, 0.0, velocity=velocity)
