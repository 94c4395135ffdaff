"""Multiplicative plasticity ``F = Fe Fp``, vectorized over cells (NumPy).

Irving, Teran and Fedkiw 2004 (section 6) store a plastic deformation ``Fp`` per cell,
compute the elastic part ``Fe = F Fp^{-1}``, and when ``Fe`` leaves the elastic range
project it back in diagonal space and move the excess into ``Fp``. The rule here is
von Mises on the elastic Hencky (logarithmic) strain:

- ``Fe_trial = F Fp^{-1} = U diag(s) V^T`` (:func:`~vnode_dolfinx.physics.materials.signed_svd`),
  principal Hencky strains ``e = log s``, deviator ``e_dev = e - mean(e)``.
- Equivalent strain ``eps_eq = sqrt((d-1)/d) |e_dev|``, normalized so that a
  volume-preserving uniaxial stretch ``exp(eps)`` has ``eps_eq = eps``.
- Yield radius with linear isotropic hardening ``r(alpha) = yield_strain + hardening *
  alpha``, ``alpha`` the accumulated equivalent plastic strain.
- If ``eps_eq > r(alpha)``: ``d_alpha = (eps_eq - r(alpha)) / (1 + hardening)``, the
  deviator is scaled so that the new ``eps_eq`` equals ``r(alpha + d_alpha)`` (the
  elastic strain lands exactly on the hardened yield surface), ``alpha += d_alpha``,
  and ``Fp <- V diag(exp(e - e_new)) V^T Fp``.

The flow is deviatoric (``sum(e_new) = sum(e)``) so ``det Fp`` stays 1; it is
renormalized to exactly 1 after each update. Cells whose trial elastic stretch is
inverted or nearly so (smallest signed singular value ``<= min_stretch``) take no plastic
step: there the invertible elastic model does the recovering, and flowing would put a
reflection into ``Fp``.

The state is two plain arrays (:class:`PlasticState`) indexed by cell, so moving it to a
new mesh after cutting is ``state.take(parent_of_new_cell)``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from vnode_dolfinx.physics import kernels
from vnode_dolfinx.physics.materials import (
    Material,
    check_deformation_gradient,
    signed_singular_values,
    signed_svd,
)

__all__ = [
    "HenckyPlasticity",
    "PlasticState",
    "PlasticUpdate",
    "energy_density_with_plasticity",
    "stress_with_plasticity",
    "tangent_with_plasticity",
]

FloatArray = npt.NDArray[np.float64]


def _first_bad(mask: npt.NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def _det(A: FloatArray) -> FloatArray:
    """Determinants of ``(n, d, d)`` blocks, ``(n,)`` (closed form, d = 2 or 3)."""
    if A.shape[1] == 2:
        return A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    return (
        A[:, 0, 0] * (A[:, 1, 1] * A[:, 2, 2] - A[:, 1, 2] * A[:, 2, 1])
        - A[:, 0, 1] * (A[:, 1, 0] * A[:, 2, 2] - A[:, 1, 2] * A[:, 2, 0])
        + A[:, 0, 2] * (A[:, 1, 0] * A[:, 2, 1] - A[:, 1, 1] * A[:, 2, 0])
    )


def _inverse(A: FloatArray) -> FloatArray:
    """Inverses of invertible ``(n, d, d)`` blocks by the adjugate (d = 2 or 3).

    Used for plastic parts (``det Fp > 0``, well conditioned by construction); several
    times faster than LAPACK's batched inverse on 3x3 blocks.
    """
    n, d = A.shape[0], A.shape[1]
    out = np.empty((n, d, d))
    if d == 2:
        out[:, 0, 0], out[:, 1, 1] = A[:, 1, 1], A[:, 0, 0]
        out[:, 0, 1], out[:, 1, 0] = -A[:, 0, 1], -A[:, 1, 0]
    else:
        for i in range(3):
            for j in range(3):
                # adj(A)[i, j] = cofactor(A)[j, i]
                r0, r1 = (j + 1) % 3, (j + 2) % 3
                c0, c1 = (i + 1) % 3, (i + 2) % 3
                out[:, i, j] = A[:, r0, c0] * A[:, r1, c1] - A[:, r0, c1] * A[:, r1, c0]
    out /= _det(A)[:, None, None]
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class PlasticState:
    """Per-cell plastic state.

    Attributes:
        Fp: Plastic deformation gradients, shape ``(num_cells, d, d)``, ``det Fp > 0``
            (1 for states produced by :class:`HenckyPlasticity`).
        plastic_strain: Accumulated equivalent plastic strain ``alpha >= 0``, shape
            ``(num_cells,)``; drives isotropic hardening.

    Raises:
        ValueError: At construction, on wrong shapes or naming the first cell with a
            non-finite entry, ``det Fp <= 0`` or a negative ``plastic_strain``.
    """

    Fp: FloatArray
    plastic_strain: FloatArray

    def __post_init__(self) -> None:
        Fp = check_deformation_gradient(self.Fp, name="Fp")
        alpha = np.ascontiguousarray(self.plastic_strain, dtype=np.float64)
        if alpha.shape != (Fp.shape[0],):
            raise ValueError(f"plastic_strain must have shape ({Fp.shape[0]},), got {alpha.shape}")
        bad = ~(np.isfinite(alpha) & (alpha >= 0))
        if bad.any():
            i = _first_bad(bad)
            raise ValueError(f"plastic_strain must be finite and >= 0; cell {i} has {alpha[i]!r}")
        bad = ~(_det(Fp) > 0)
        if bad.any():
            raise ValueError(f"Fp must have a positive determinant; cell {_first_bad(bad)} has not")
        object.__setattr__(self, "Fp", Fp)
        object.__setattr__(self, "plastic_strain", alpha)

    @classmethod
    def identity(cls, num_cells: int, dim: int) -> PlasticState:
        """The virgin state: ``Fp = I``, ``plastic_strain = 0``.

        Args:
            num_cells: Number of cells.
            dim: Spatial dimension ``d`` (2 or 3).

        Returns:
            A :class:`PlasticState` with ``Fp`` of shape ``(num_cells, dim, dim)``.
        """
        Fp = np.broadcast_to(np.eye(dim), (num_cells, dim, dim)).copy()
        return cls(Fp=Fp, plastic_strain=np.zeros(num_cells))

    @property
    def num_cells(self) -> int:
        """Number of cells."""
        return self.Fp.shape[0]

    @property
    def dim(self) -> int:
        """Spatial dimension ``d``."""
        return self.Fp.shape[1]

    def copy(self) -> PlasticState:
        """A deep copy (new arrays)."""
        return PlasticState(Fp=self.Fp.copy(), plastic_strain=self.plastic_strain.copy())

    def take(self, cells: npt.ArrayLike) -> PlasticState:
        """The state of other cells, copied: row ``k`` of the result is cell ``cells[k]``.

        After cutting, a new cell inherits the state of the cell it replicates:
        ``new_state = state.take(parent_of_new_cell)``.

        Args:
            cells: Indices into this state, shape ``(num_new_cells,)``, integer.

        Returns:
            A new :class:`PlasticState` with ``num_new_cells`` cells.
        """
        idx = np.asarray(cells)
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"cells must be a 1D integer array, got {idx.dtype} {idx.shape}")
        bad = (idx < 0) | (idx >= self.num_cells)
        if bad.any():
            k = _first_bad(bad)
            raise ValueError(f"cells[{k}] = {idx[k]} is outside [0, {self.num_cells})")
        return PlasticState(Fp=self.Fp[idx], plastic_strain=self.plastic_strain[idx])

    def Fp_inverse(self) -> FloatArray:
        """``Fp^{-1}``, shape ``(num_cells, d, d)``."""
        return _inverse(self.Fp)

    def _check_against(self, F: FloatArray) -> None:
        if F.shape != self.Fp.shape:
            raise ValueError(f"F has shape {F.shape} but the plastic state has {self.Fp.shape}")


class PlasticUpdate(NamedTuple):
    """Result of :meth:`HenckyPlasticity.return_mapping`.

    Attributes:
        state: The updated :class:`PlasticState` (new arrays; the input is untouched).
        Fe: Elastic deformation gradient ``F Fp^{-1}`` after the return, shape
            ``(num_cells, d, d)``.
        yielded: Cells that flowed plastically, shape ``(num_cells,)``, bool.
    """

    state: PlasticState
    Fe: FloatArray
    yielded: npt.NDArray[np.bool_]


def _equivalent(dev: FloatArray) -> FloatArray:
    d = dev.shape[1]
    return np.sqrt((d - 1.0) / d) * np.linalg.norm(dev, axis=1)


def _isochoric(Fp: FloatArray) -> FloatArray:
    d = Fp.shape[1]
    return Fp * (_det(Fp) ** (-1.0 / d))[:, None, None]


@dataclasses.dataclass(frozen=True)
class HenckyPlasticity:
    """Von Mises plasticity on the elastic Hencky strain, isotropic hardening.

    Attributes:
        yield_strain: Equivalent elastic Hencky strain at first yield, ``>= 0``
            (for a metal, roughly yield stress / Young's modulus).
        hardening: Linear isotropic hardening, ``>= 0``: the yield radius grows by
            ``hardening`` per unit of accumulated plastic strain (0: perfect plasticity).
        plastic_strain_limit: Optional bound on the equivalent Hencky strain of ``Fp``
            itself (as PhysBAM's plastic clamp ratio): once reached, further
            deformation is elastic, which keeps ``Fp`` well conditioned. ``None``:
            unbounded.
        min_stretch: Cells whose smallest signed trial singular value is
            ``<= min_stretch`` (inverted or crushed) do not flow this step.

    Raises:
        ValueError: At construction, naming the parameter that is out of range.
    """

    yield_strain: float
    hardening: float = 0.0
    plastic_strain_limit: float | None = None
    min_stretch: float = 1e-2

    def __post_init__(self) -> None:
        for name in ("yield_strain", "hardening"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        lim = self.plastic_strain_limit
        if lim is not None and not (np.isfinite(lim) and lim > 0):
            raise ValueError(f"plastic_strain_limit must be positive or None, got {lim!r}")
        if not (np.isfinite(self.min_stretch) and 0 < self.min_stretch < 1):
            raise ValueError(f"min_stretch must be in (0, 1), got {self.min_stretch!r}")

    def yield_radius(self, plastic_strain: npt.ArrayLike) -> FloatArray:
        """``yield_strain + hardening * alpha``, shape of ``plastic_strain``."""
        return self.yield_strain + self.hardening * np.asarray(plastic_strain, dtype=np.float64)

    @staticmethod
    def equivalent_strain(Fe: npt.ArrayLike) -> FloatArray:
        """Von Mises equivalent Hencky strain ``sqrt((d-1)/d) |dev log s|`` of ``Fe``.

        Args:
            Fe: Elastic deformation gradients, shape ``(num_cells, d, d)``, not inverted.

        Returns:
            ``eps_eq``, shape ``(num_cells,)``; ``inf`` for cells with ``det Fe <= 0``.
        """
        s = signed_singular_values(Fe)
        ok = s[:, -1] > 0
        e = np.log(np.where(ok[:, None], s, 1.0))
        eq = _equivalent(e - e.mean(axis=1, keepdims=True))
        return np.where(ok, eq, np.inf)

    def yield_function(self, F: npt.ArrayLike, state: PlasticState) -> FloatArray:
        """``eps_eq(F Fp^{-1}) - r(alpha)``: positive where the trial state is plastic.

        Args:
            F: Deformation gradients, shape ``(num_cells, d, d)``.
            state: Plastic state of the same cells.

        Returns:
            Yield function values, shape ``(num_cells,)`` (``inf`` for inverted trial
            states, which :meth:`return_mapping` leaves elastic).
        """
        F = check_deformation_gradient(F)
        state._check_against(F)
        Fe = F @ state.Fp_inverse()
        return self.equivalent_strain(Fe) - self.yield_radius(state.plastic_strain)

    def return_mapping(self, F: npt.ArrayLike, state: PlasticState) -> PlasticUpdate:
        """Project the elastic strain onto the yield surface and update ``Fp``.

        All input is validated before anything is computed; the input state is never
        modified.

        Args:
            F: Total deformation gradients, shape ``(num_cells, d, d)``.
            state: Plastic state of the same cells (from the previous step).

        Returns:
            :class:`PlasticUpdate` with the new state, the elastic part ``Fe`` and the
            mask of cells that yielded.

        Raises:
            ValueError: Naming the first cell with a NaN/inf in ``F``, or on a shape
                mismatch with ``state``.
        """
        F = check_deformation_gradient(F)
        state._check_against(F)
        Fp = state.Fp
        alpha = state.plastic_strain
        Fe_trial = F @ _inverse(Fp)
        U, s, V = signed_svd(Fe_trial)

        ok = s[:, -1] > self.min_stretch
        e = np.log(np.where(ok[:, None], s, 1.0))
        mean = e.mean(axis=1, keepdims=True)
        dev = e - mean
        eq = _equivalent(dev)
        f = eq - self.yield_radius(alpha)
        yielded = ok & (f > 0.0)

        d_alpha = np.where(yielded, f / (1.0 + self.hardening), 0.0)
        scale = np.where(yielded, (eq - d_alpha) / np.where(yielded, eq, 1.0), 1.0)
        e_new = mean + dev * scale[:, None]
        # The update touches the yielded cells only.
        y = np.flatnonzero(yielded)
        Fp_new, Fe = Fp.copy(), Fe_trial
        if y.size:
            Vy = V[y]
            Vt = np.swapaxes(Vy, 1, 2)
            increment = (Vy * np.exp(e[y] - e_new[y])[:, None, :]) @ Vt  # V diag(s/s_new) V^T
            Fp_new[y] = _isochoric(increment @ Fp[y])
            Fe[y] = (U[y] * np.exp(e_new[y])[:, None, :]) @ Vt

        if self.plastic_strain_limit is not None:
            Fp_new, clamped = self._clamp(Fp_new)
            Fe = np.where(clamped[:, None, None], F @ _inverse(Fp_new), Fe)

        new_state = PlasticState(Fp=Fp_new, plastic_strain=alpha + d_alpha)
        return PlasticUpdate(state=new_state, Fe=Fe, yielded=yielded)

    def _clamp(self, Fp: FloatArray) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Scale the deviatoric log-stretch of ``Fp`` down to ``plastic_strain_limit``."""
        U, s, V = signed_svd(Fp)
        e = np.log(np.maximum(s, 1e-300))  # det Fp > 0 so every s > 0
        mean = e.mean(axis=1, keepdims=True)
        dev = e - mean
        eq = _equivalent(dev)
        clamped = eq > self.plastic_strain_limit
        scale = np.where(clamped, self.plastic_strain_limit / np.where(clamped, eq, 1.0), 1.0)
        e_new = mean + dev * scale[:, None]
        Fp_c = (U * np.exp(e_new)[:, None, :]) @ np.swapaxes(V, 1, 2)
        return np.where(clamped[:, None, None], Fp_c, Fp), clamped


# --------------------------------------------------------------------------- stress with Fp


def _split(F: npt.ArrayLike, Fp: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    F = check_deformation_gradient(F)
    Fp = check_deformation_gradient(Fp, name="Fp")
    if F.shape != Fp.shape:
        raise ValueError(f"F has shape {F.shape} but Fp has {Fp.shape}")
    G = _inverse(Fp)
    return F @ G, G


def energy_density_with_plasticity(
    material: Material, F: npt.ArrayLike, Fp: npt.ArrayLike
) -> FloatArray:
    """Elastic energy ``psi(F Fp^{-1})`` per reference volume (``det Fp = 1``).

    Args:
        material: Elastic model.
        F: Total deformation gradients, shape ``(num_cells, d, d)``.
        Fp: Plastic parts, shape ``(num_cells, d, d)`` (``state.Fp``).

    Returns:
        Energy density, shape ``(num_cells,)``.
    """
    Fe, _ = _split(F, Fp)
    return material.energy_density(Fe)


def stress_with_plasticity(material: Material, F: npt.ArrayLike, Fp: npt.ArrayLike) -> FloatArray:
    """First Piola-Kirchhoff stress at fixed ``Fp``: ``P = P_e(F Fp^{-1}) Fp^{-T}``.

    Args:
        material: Elastic model.
        F: Total deformation gradients, shape ``(num_cells, d, d)``.
        Fp: Plastic parts, shape ``(num_cells, d, d)``.

    Returns:
        ``dpsi/dF``, shape ``(num_cells, d, d)``.
    """
    Fe, G = _split(F, Fp)
    return material.P(Fe) @ np.swapaxes(G, 1, 2)


def tangent_with_plasticity(
    material: Material,
    F: npt.ArrayLike,
    Fp: npt.ArrayLike,
    enforce_definiteness: bool | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``P`` and ``dP/dF`` at fixed ``Fp`` (the tangent of a Newton step within a step).

    ``dP_ab/dF_ce = sum_{m,q} G_bm (dP_e/dFe)_{amcq} G_eq`` with ``G = Fp^{-1}``.

    Args:
        material: Elastic model.
        F: Total deformation gradients, shape ``(num_cells, d, d)``.
        Fp: Plastic parts, shape ``(num_cells, d, d)``.
        enforce_definiteness: Passed to the material (``None``: its default). The
            congruence by ``G`` preserves semi-definiteness.

    Returns:
        ``(P, dPdF)``, shapes ``(num_cells, d, d)`` and ``(num_cells, d, d, d, d)``.
    """
    Fe, G = _split(F, Fp)
    Pe, Ce = material.stress_and_tangent(Fe, enforce_definiteness)
    P = Pe @ np.swapaxes(G, 1, 2)
    C = kernels.congruence(np.ascontiguousarray(G), np.ascontiguousarray(Ce))
    if C is not None:
        return P, C
    n, d = G.shape[0], G.shape[1]
    # X[n, a, m, c, e] = sum_q Ce[n, a, m, c, q] G[n, e, q], then C = G_bm X[a, m, (c e)].
    X = (Ce.reshape(n, d * d * d, d) @ np.swapaxes(G, 1, 2)).reshape(n, d, d, d * d)
    C = (G[:, None] @ X).reshape(n, d, d, d, d)
    return P, C
