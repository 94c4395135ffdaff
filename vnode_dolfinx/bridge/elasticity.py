"""Linear elasticity on a dolfinx mesh: the first end-to-end slice of the bridge.

Strong form, for the displacement :math:`u` on the body :math:`\\Omega`:

.. math::

    -\\nabla \\cdot \\sigma(u) = \\rho g \\quad \\text{in } \\Omega, \\qquad
    \\sigma(u) = 2 \\mu \\varepsilon(u) + \\lambda \\operatorname{tr}\\varepsilon(u) I, \\qquad
    \\varepsilon(u) = \\tfrac12 (\\nabla u + \\nabla u^T),

with :math:`u = 0` on the clamped face (the face :math:`x_0 = \\min x_0` by default)
and traction-free elsewhere. Weak form: find :math:`u \\in V` with
:math:`a(u, v) = \\int_\\Omega \\sigma(u) : \\varepsilon(v) \\, dx = \\int_\\Omega \\rho g
\\cdot v \\, dx = L(v)` for all :math:`v`. P1 (vector) elements; 2D is plane strain.

This module is the gravity-loaded clamped-beam set-up of that one solve:
:class:`LinearElasticity` is a :class:`~vnode_dolfinx.bridge.quasistatic.QuasiStaticElasticity`
on a plain dolfinx mesh with a clamp grip and gravity (CG + GAMG with the rigid body
modes of :mod:`~vnode_dolfinx.bridge.nullspace` as near-nullspace). The matrix and
preconditioner are built once; each :meth:`LinearElasticity.solve` scales the load,
so load steps are cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

from mpi4py import MPI

import numpy as np

import dolfinx.mesh

from vnode_dolfinx.physics.materials import lame_parameters

from .quasistatic import Grip, QuasiStaticElasticity, QuasiStaticResult

__all__ = [
    "ElasticityParameters",
    "ElasticitySolution",
    "LinearElasticity",
    "solve_elasticity",
]

#: The result of :meth:`LinearElasticity.solve` (``uh`` is its displacement).
ElasticitySolution = QuasiStaticResult


@dataclass(frozen=True)
class ElasticityParameters:
    """Material, load and solver parameters (SI units).

    Attributes:
        E: Young's modulus [Pa].
        nu: Poisson's ratio [-].
        density: Mass density [kg/m^3].
        gravity: Gravitational acceleration, acting along ``-e_{gdim-1}`` [m/s^2].
        clamp_axis: The face ``x[clamp_axis] == min`` is clamped.
        rtol: Relative residual tolerance of CG.
        max_it: Iteration limit of CG.

    Raises:
        ValueError: ``E <= 0``, ``nu`` outside (-1, 0.5) or not finite (naming the
            parameter).
    """

    E: float = 1.0e7
    nu: float = 0.3
    density: float = 1000.0
    gravity: float = 9.81
    clamp_axis: int = 0
    rtol: float = 1.0e-12
    max_it: int = 500

    def __post_init__(self) -> None:
        """Check ``E`` and ``nu`` up front (ValueError naming them, as
        :func:`~vnode_dolfinx.physics.materials.lame_parameters`)."""
        lame_parameters(self.E, self.nu)

    @property
    def lame(self) -> tuple[float, float]:
        """Lamé parameters ``(mu, lambda)`` [Pa]."""
        mu, lmbda = lame_parameters(self.E, self.nu)
        return float(mu), float(lmbda)


class LinearElasticity(QuasiStaticElasticity):
    """Linear elasticity under gravity, clamped on one face; CG + GAMG.

    A :class:`~vnode_dolfinx.bridge.quasistatic.QuasiStaticElasticity` on a plain mesh
    with one grip (the face ``x[clamp_axis] == min``, held at rest) and the body force
    ``-density * gravity * e_{gdim-1}``; ``solve(load_factor)`` scales the gravity.

    Args:
        msh: Triangle (2D, plane strain) or tetrahedron (3D) mesh.
        params: Material, load and solver parameters.

    Raises:
        ValueError: on every rank, for a bad ``clamp_axis`` or a mesh with nothing to
            clamp.

    Collective on ``msh.comm``.
    """

    def __init__(self, msh: dolfinx.mesh.Mesh, params: ElasticityParameters | None = None):
        self.params = params = params or ElasticityParameters()
        comm = msh.comm
        gdim = msh.geometry.dim
        axis = params.clamp_axis
        if not 0 <= axis < gdim:  # the same on every rank
            raise ValueError(f"clamp_axis must be in 0..{gdim - 1}, got {axis}")
        x = msh.geometry.x
        xmin = comm.allreduce(x[:, axis].min() if len(x) else np.inf, op=MPI.MIN)
        extent = comm.allreduce(np.ptp(x[:, axis]) if len(x) else 0.0, op=MPI.MAX)
        tol = 1e-10 * max(extent, 1.0)
        g = np.zeros(gdim)
        g[gdim - 1] = -params.density * params.gravity
        clamp = Grip(lambda X: np.abs(X[:, axis] - xmin) < tol)
        super().__init__(
            msh,
            params.E,
            params.nu,
            [clamp],
            body_force=g,
            rtol=params.rtol,
            max_it=params.max_it,
        )
        if len(self.free_fragments):
            self.destroy()
            raise ValueError(f"no boundary node at x[{axis}] = {xmin}: nothing is clamped")


def solve_elasticity(
    msh: dolfinx.mesh.Mesh, params: ElasticityParameters | None = None, load_factor: float = 1.0
) -> ElasticitySolution:
    """Set up and solve :class:`LinearElasticity` once (collective; the PETSc objects
    are freed, the displacement is kept).

    Args:
        msh: Triangle or tetrahedron mesh.
        params: Parameters (default :class:`ElasticityParameters`).
        load_factor: Scale of the body force.

    Returns:
        The solution.
    """
    problem = LinearElasticity(msh, params)
    try:
        return problem.solve(load_factor)
    finally:
        problem.destroy()
