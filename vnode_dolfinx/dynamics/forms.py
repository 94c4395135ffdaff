"""Elastic forces and tangents as dolfinx forms, from NumPy materials or from UFL.

Linear simplices have a constant deformation gradient per cell, so the constitutive
work is done per cell in NumPy (:mod:`vnode_dolfinx.physics.materials`, batched SVD)
and handed to dolfinx as DG0 coefficients; dolfinx assembles:

.. math::

    r(v) = \\int_\\Omega w\\, P : \\nabla v \\, dx, \\qquad
    a(\\delta u, v) = \\int_\\Omega w\\, (\\mathbb{C} : \\nabla \\delta u) : \\nabla v \\, dx,

with ``P`` a DG0 ``(d, d)`` tensor, ``C = dP/dF`` a DG0 ``(d*d, d*d)`` tensor (row
``i*d + j``, column ``k*d + l``), and ``w`` the DG0 stiffness weight of the mass rule
(:mod:`.mass`). :class:`UFLMaterial` instead takes an energy density ``psi(F)``
written in UFL; UFL differentiates it (``P = dpsi/dF``, tangent by
:func:`ufl.derivative`) and dolfinx compiles and assembles the same two forms.

Numbering: every array here is per *local dolfinx cell* of the simulation mesh (rows
of ``dofmap``), or per local dof block of the P1 vector space ``V``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.fem
import ufl

from vnode_dolfinx import _compat
from vnode_dolfinx.physics import materials as _materials
from vnode_dolfinx.physics import plasticity as _plasticity

__all__ = ["CellForms", "Kinematics", "UFLForms", "UFLMaterial", "make_forms"]


@dataclass(frozen=True, eq=False)
class UFLMaterial:
    """A hyperelastic material given by its energy density in UFL.

    Attributes:
        psi: ``F -> psi(F)``, a UFL expression of the deformation gradient (a
            ``(d, d)`` UFL tensor) in J/m^3 of reference volume; UFL differentiates it.
        E, nu: small-strain Young's modulus [Pa] and Poisson's ratio, used only for
            time-step (CFL) estimates and input checks.
        density: reference mass density [kg/m^3].

    Raises:
        ValueError: non-positive ``E`` or ``density``, ``nu`` outside (-1, 0.5).
    """

    psi: Callable[[ufl.core.expr.Expr], ufl.core.expr.Expr]
    E: float
    nu: float
    density: float = 1.0
    plane_stress: bool = False

    def __post_init__(self) -> None:
        if not callable(self.psi):
            raise ValueError("psi must be a callable F -> UFL energy density")
        _materials.lame_parameters(self.E, self.nu)
        if not (np.isfinite(self.density) and self.density > 0):
            raise ValueError(f"density must be positive, got {self.density!r}")

    @property
    def mu(self) -> float:
        return float(_materials.lame_parameters(self.E, self.nu)[0])

    @property
    def lam(self) -> float:
        return float(_materials.lame_parameters(self.E, self.nu, plane_stress=self.plane_stress)[1])


class Kinematics:
    """Per-cell P1 kinematics of a simulation mesh at rest.

    Args:
        V: the blocked P1 vector space on the (rest-geometry) simulation mesh.

    Attributes:
        dofs: ``(num_local_cells, k)`` dof block of each cell corner.
        X: ``(num_local_blocks, d)`` rest position of each dof block.
        Dm_inv: ``(num_local_cells, d, d)`` inverse of the rest edge matrix.
        volume: ``(num_local_cells,)`` rest volume (area) of each cell.
        grad_N: ``(num_local_cells, k, d)`` gradients of the P1 shape functions.
    """

    def __init__(self, V: dolfinx.fem.FunctionSpace):
        msh = V.mesh
        d = msh.geometry.dim
        if msh.topology.dim != d:
            raise ValueError(
                "dynamics needs a volumetric mesh (tdim == gdim); shells are not supported here"
            )
        self.d = d
        self.dofs = _compat.dofmap_array(V).astype(np.int64)
        self.X = V.tabulate_dof_coordinates()[:, :d].copy()
        Dm = np.swapaxes(self.X[self.dofs[:, 1:]] - self.X[self.dofs[:, :1]], 1, 2)
        self.Dm_inv = np.linalg.inv(Dm)
        self.volume = np.abs(np.linalg.det(Dm)) / math.factorial(d)
        gN = np.empty((len(self.dofs), d + 1, d))
        gN[:, 1:, :] = self.Dm_inv  # row a-1 of Dm^-1 is grad N_a
        gN[:, 0, :] = -self.Dm_inv.sum(axis=1)
        self.grad_N = gN
        self.num_owned_cells = msh.topology.index_map(msh.topology.dim).size_local
        self._last = None  # (u, F) of the last call to F

    def F(self, u: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Deformation gradients ``I + grad u``.

        Args:
            u: ``(num_local_blocks, d)`` displacement (owned and ghost blocks).

        Returns:
            ``(num_local_cells, d, d)`` (a new array). The last result is kept: a
            step asks for ``F`` at the same ``u`` more than once (the return mapping,
            then the forces), and a repeated ``u`` costs a comparison and a copy.
        """
        u = np.asarray(u)
        last = self._last
        if last is not None and last[0].shape == u.shape and np.array_equal(last[0], u):
            return last[1].copy()
        Du = np.swapaxes(u[self.dofs[:, 1:]] - u[self.dofs[:, :1]], 1, 2)
        F = np.eye(self.d) + Du @ self.Dm_inv
        self._last = (np.array(u, dtype=np.float64, copy=True), F)
        return F.copy()


def _dg0_dofs(f: dolfinx.fem.Function) -> npt.NDArray[np.int64]:
    return _compat.dofmap_array(f.function_space)[:, 0].astype(np.int64)


class CellForms:
    """Residual and tangent of a NumPy material, assembled by dolfinx from DG0 data.

    Args:
        V: P1 vector space of the simulation mesh.
        material: a :class:`~vnode_dolfinx.physics.materials.Material`.
        weight: DG0 stiffness weight per cell (see :mod:`.mass`).
        definite: project the tangent to positive semi-definite (Teran et al. 2005);
            keeps Newton steps descending through inversion.
    """

    kind = "numpy"

    def __init__(self, V, material, weight: dolfinx.fem.Function, definite: bool = True):
        self.V = V
        self.material = material
        self.weight = weight
        self.definite = definite
        self.kin = Kinematics(V)
        msh = V.mesh
        d = self.kin.d
        self.P_fun = dolfinx.fem.Function(_compat.tensor_function_space(msh, "DG", 0), name="P")
        self.C_fun = dolfinx.fem.Function(
            _compat.tensor_function_space(msh, "DG", 0, shape=(d * d, d * d)), name="dPdF"
        )
        self._pd = _dg0_dofs(self.P_fun)
        self._cd = _dg0_dofs(self.C_fun)
        self._wd = _dg0_dofs(weight)
        v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
        w = weight
        flat = lambda g: ufl.as_vector([g[i, j] for i in range(d) for j in range(d)])  # noqa: E731
        self.residual_form = _compat.form(w * ufl.inner(self.P_fun, ufl.grad(v)) * ufl.dx)
        self.tangent_form = _compat.form(
            w * ufl.inner(ufl.dot(self.C_fun, flat(ufl.grad(du))), flat(ufl.grad(v))) * ufl.dx
        )

    def cell_weight(self) -> npt.NDArray[np.float64]:
        """``(num_local_cells,)`` stiffness weight."""
        return self.weight.x.array[self._wd]

    def update(
        self,
        u: npt.NDArray[np.float64],
        Fp: npt.NDArray[np.float64] | None = None,
        tangent: bool = False,
    ) -> npt.NDArray[np.float64]:
        """Evaluate ``P`` (and ``dP/dF``) at displacement ``u`` into the DG0 coefficients.

        Args:
            u: ``(num_local_blocks, d)`` displacement.
            Fp: ``(num_local_cells, d, d)`` plastic parts, or None (elastic).
            tangent: also evaluate the tangent.

        Returns:
            ``F``, ``(num_local_cells, d, d)``.
        """
        F = self.kin.F(u)
        n, d = F.shape[0], self.kin.d
        if tangent:
            if Fp is None:
                P, C = self.material.stress_and_tangent(F, self.definite)
            else:
                P, C = _plasticity.tangent_with_plasticity(self.material, F, Fp, self.definite)
            self.C_fun.x.array.reshape(-1, d**4)[self._cd] = C.reshape(n, d**4)
        else:
            P = (
                self.material.P(F)
                if Fp is None
                else _plasticity.stress_with_plasticity(self.material, F, Fp)
            )
        self.P_fun.x.array.reshape(-1, d * d)[self._pd] = P.reshape(n, d * d)
        return F

    def first_piola(self) -> npt.NDArray[np.float64]:
        """``(num_local_cells, d, d)`` the stress ``P`` of the last :meth:`update`
        (a copy of the DG0 coefficient; ``P_e(F Fp^-1) Fp^-T`` with plasticity)."""
        n, d = len(self.kin.dofs), self.kin.d
        return self.P_fun.x.array.reshape(-1, d * d)[self._pd].reshape(n, d, d)

    def strain_energy(self, F: npt.NDArray[np.float64], Fp=None) -> float:
        """This rank's strain energy ``sum w psi vol`` over owned cells [J]."""
        n = self.kin.num_owned_cells
        psi = (
            self.material.energy_density(F[:n])
            if Fp is None
            else _plasticity.energy_density_with_plasticity(self.material, F[:n], Fp[:n])
        )
        return float(np.sum(self.cell_weight()[:n] * psi * self.kin.volume[:n]))

    def small_strain_tangent(self, F: npt.NDArray[np.float64] | None = None):
        """``(num_local_cells, d*d, d*d)`` tangent at ``F`` (default: the rest state)."""
        n, d = len(self.kin.dofs), self.kin.d
        if F is None:
            F = np.broadcast_to(np.eye(d), (n, d, d))
        C = self.material.dPdF(F, True)
        return C.reshape(n, d * d, d * d)


class UFLForms:
    """Residual and tangent of a :class:`UFLMaterial`: UFL differentiates ``psi(F)``.

    With plasticity, ``psi`` acts on ``Fe = F Fp^{-1}`` where ``Fp^{-1}`` is a DG0
    tensor coefficient updated from NumPy.
    """

    kind = "ufl"

    def __init__(
        self, V, material: UFLMaterial, weight: dolfinx.fem.Function, definite: bool = True
    ):
        self.V = V
        self.material = material
        self.weight = weight
        self.kin = Kinematics(V)
        msh = V.mesh
        d = self.kin.d
        self.u = dolfinx.fem.Function(V, name="u")
        self.Gp = dolfinx.fem.Function(_compat.tensor_function_space(msh, "DG", 0), name="Fp_inv")
        self._gd = _dg0_dofs(self.Gp)
        self._wd = _dg0_dofs(weight)
        self.Gp.x.array.reshape(-1, d * d)[:] = np.eye(d).ravel()
        v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
        F = ufl.variable(ufl.Identity(d) + ufl.grad(self.u))
        psi = material.psi(F * self.Gp)
        P = ufl.diff(psi, F)
        residual = weight * ufl.inner(P, ufl.grad(v)) * ufl.dx
        self.residual_form = _compat.form(residual)
        self.tangent_form = _compat.form(ufl.derivative(residual, self.u, du))
        self.energy_form = _compat.form(weight * psi * ufl.dx)
        self._mu, self._lam = material.mu, material.lam

    def cell_weight(self) -> npt.NDArray[np.float64]:
        return self.weight.x.array[self._wd]

    def update(self, u, Fp=None, tangent: bool = False):
        d = self.kin.d
        self.u.x.array[:] = u.ravel()
        if Fp is not None:
            self.Gp.x.array.reshape(-1, d * d)[self._gd] = np.linalg.inv(Fp).reshape(-1, d * d)
        return self.kin.F(u)

    def strain_energy(self, F, Fp=None) -> float:
        return float(dolfinx.fem.assemble_scalar(self.energy_form))

    def small_strain_tangent(self, F=None):
        n, d = len(self.kin.dofs), self.kin.d
        I = np.eye(d)
        C = self._mu * (
            np.einsum("ik,jl->ijkl", I, I) + np.einsum("il,jk->ijkl", I, I)
        ) + self._lam * np.einsum("ij,kl->ijkl", I, I)
        return np.broadcast_to(C.reshape(d * d, d * d), (n, d * d, d * d))


def make_forms(V, material, weight, definite: bool = True):
    """:class:`UFLForms` for a :class:`UFLMaterial`, else :class:`CellForms`."""
    if isinstance(material, UFLMaterial):
        return UFLForms(V, material, weight, definite)
    if not isinstance(material, _materials.Material):
        raise ValueError(
            f"material must be a physics Material or a UFLMaterial, got {type(material).__name__}"
        )
    return CellForms(V, material, weight, definite)
