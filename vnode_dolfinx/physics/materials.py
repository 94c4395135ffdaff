"""Invertible hyperelastic materials, vectorized over cells (NumPy and compiled kernels).

Linear simplices have a constant deformation gradient ``F`` per cell, so every
function here takes a stack ``F`` of shape ``(num_cells, d, d)`` (``d`` = 2 or 3) and
returns one value per cell: the energy density ``psi`` (per reference volume), the
first Piola-Kirchhoff stress ``P = dpsi/dF`` and its tangent ``dP/dF``. These are
what the dolfinx bridge hands to forms as DG0 coefficients.

The isotropic models follow the *diagonalized* form of Irving, Teran and Fedkiw,
"Invertible finite elements for robust simulation of large deformation" (SCA 2004):

1. A rotation-variant SVD ``F = U diag(sigma) V^T`` with ``det U = det V = +1``
   (:func:`signed_svd`). An inverted cell has exactly one negative ``sigma``, the one
   of smallest magnitude.
2. The energy ``psi_hat(sigma)`` and its gradient ``P_hat(sigma)`` are evaluated on the
   diagonal and rotated back: ``P = U diag(P_hat) V^T``.
3. Where the energy is singular (``log`` terms of neo-Hookean), it is extended below a
   compression threshold ``c`` so that it is C1 in ``sigma`` and the stress is
   linear in ``sigma`` there: finite for ``sigma <= 0`` and pointing back toward the
   uninverted state.

The tangent ``dP/dF`` is assembled from the same diagonal quantities (Teran, Sifakis,
Irving, Fedkiw 2005, "Robust quasistatic finite elements and flesh simulation"): the
Hessian of ``psi_hat`` plus, for each pair ``i < j``, the two divided differences

    A_ij = (P_i - P_j) / (sigma_i - sigma_j)     B_ij = (P_i + P_j) / (sigma_i + sigma_j)

which every model here evaluates in closed form, so repeated singular values are no
special case. ``B_ij`` has a genuine singularity at ``sigma_i + sigma_j = 0`` (an
inverted cell whose two smallest singular values have equal magnitude, where the
rotations of the SVD are not determined and ``P`` itself is discontinuous); there the
denominator is clamped at ``pair_tolerance``. With ``enforce_definiteness`` the
diagonal-space blocks are projected to positive semi-definite (Teran et al. 2005,
section 5), which keeps implicit Newton solves well posed.

Speed: well-conditioned cells of the three isotropic models are evaluated by the C
kernels of :mod:`vnode_dolfinx.physics.kernels` (Jacobi SVD, or neo-Hookean's classical
closed form where it coincides with the invertible model); the other cells, and every
cell when the kernels are unavailable, take the NumPy path (a blocked
structure-of-arrays Jacobi SVD, LAPACK's SVD for inverted or degenerate cells). All
paths agree to round-off (docs/materials.md, "Stress at compiled speed").

Cells are always the rows of the arrays passed in (whatever numbering the caller
uses, typically dolfinx local cells on this rank); errors name the first offending row.
Nothing here communicates, so every rank raises for its own bad cells only.
"""

from __future__ import annotations

import abc
import dataclasses

import numpy as np
import numpy.typing as npt

from vnode_dolfinx.physics import kernels

__all__ = [
    "Corotated",
    "DiagonalizedMaterial",
    "FixedCorotated",
    "LinearElastic",
    "Material",
    "NeoHookean",
    "RayleighDamping",
    "check_deformation_gradient",
    "lame_parameters",
    "signed_singular_values",
    "signed_svd",
]

FloatArray = npt.NDArray[np.float64]


# --------------------------------------------------------------------------- input checks


def _first_bad(mask: npt.NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def _as_parameter(name: str, value: npt.ArrayLike) -> FloatArray:
    """A scalar or ``(num_cells,)`` float64 array, finite."""
    arr = np.array(value, dtype=np.float64)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a (num_cells,) array, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        if arr.ndim == 0:
            raise ValueError(f"{name} must be finite, got {arr.item()!r}")
        i = _first_bad(bad)
        raise ValueError(f"{name} must be finite; cell {i} has {arr[i]!r}")
    return arr


def _check_range(name: str, arr: FloatArray, bad: npt.NDArray[np.bool_], what: str) -> None:
    if np.any(bad):
        if arr.ndim == 0:
            raise ValueError(f"{name} must be {what}, got {arr.item()!r}")
        i = _first_bad(bad)
        raise ValueError(f"{name} must be {what}; cell {i} has {arr[i]!r}")


def check_deformation_gradient(F: npt.ArrayLike, name: str = "F") -> FloatArray:
    """Validate a stack of deformation gradients.

    Args:
        F: Deformation gradients, shape ``(num_cells, d, d)`` with ``d`` in (2, 3).
        name: Name used in error messages.

    Returns:
        ``F`` as a C-contiguous float64 array of shape ``(num_cells, d, d)`` (a copy
        only when a conversion was needed).

    Raises:
        ValueError: On a wrong shape, or naming the first cell whose entries are not
            finite (NaN or inf).
    """
    arr = np.ascontiguousarray(F, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1] != arr.shape[2] or arr.shape[1] not in (2, 3):
        raise ValueError(
            f"{name} must have shape (num_cells, d, d) with d in (2, 3), got {arr.shape}"
        )
    bad = ~np.isfinite(arr).all(axis=(1, 2))
    if bad.any():
        raise ValueError(f"{name} has a NaN or inf entry in cell {_first_bad(bad)}")
    return arr


def lame_parameters(
    E: npt.ArrayLike, nu: npt.ArrayLike, plane_stress: bool = False
) -> tuple[FloatArray, FloatArray]:
    """Lame parameters from Young's modulus and Poisson's ratio.

    Args:
        E: Young's modulus (Pa), positive; a scalar or shape ``(num_cells,)``.
        nu: Poisson's ratio in the open interval (-1, 0.5); a scalar or shape
            ``(num_cells,)``.
        plane_stress: Return the plane-stress ``lambda* = 2 mu lambda / (lambda + 2 mu)``
            used by 2D models of thin sheets and membranes.

    Returns:
        ``(mu, lambda)`` as float64 arrays of the broadcast shape of ``E`` and ``nu``
        (0-d for scalars).

    Raises:
        ValueError: Naming the parameter (and the first offending cell) when
            ``E <= 0`` or ``nu`` is outside (-1, 0.5) or either is not finite.
    """
    E = _as_parameter("E (Young's modulus)", E)
    nu = _as_parameter("nu (Poisson's ratio)", nu)
    _check_range("E (Young's modulus)", E, E <= 0, "positive")
    _check_range("nu (Poisson's ratio)", nu, (nu <= -1) | (nu >= 0.5), "in (-1, 0.5)")
    mu = E / (2.0 * (1.0 + nu))
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    if plane_stress:
        lam = 2.0 * mu * lam / (lam + 2.0 * mu)
    return mu, lam


# --------------------------------------------------------------------------- the SVD


# Cells per block of the vectorized kernels: the working set of one block (a few dozen
# (block,) float64 arrays) stays in cache, which makes every NumPy pass about twice as
# fast as on whole 384K-cell arrays.
_BLOCK = 16384

# The fast SVD handles cells with ``det F > 0`` and ``sigma_min >= _WELL_CONDITIONED *
# sigma_max``; there ``U = F V diag(1/sigma)`` is orthogonal to ``eps / 1e-2``. Other cells
# (inverted, degenerate, or not converged) take LAPACK's SVD.
_WELL_CONDITIONED = 1e-2
_JACOBI_SWEEPS = 8


def _reference_signed_svd(F: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`signed_svd` through LAPACK's batched SVD (any ``F``, validated)."""
    U, sigma, Vh = np.linalg.svd(F)
    V = np.ascontiguousarray(np.swapaxes(Vh, 1, 2))
    for R in (U, V):
        flip = np.linalg.det(R) < 0.0
        R[flip, :, -1] *= -1.0
        sigma[flip, -1] *= -1.0
    return U, sigma, V


def _soa_det(f: list[list[FloatArray]]) -> FloatArray:
    """Determinant of ``F`` given as its ``d x d`` component arrays ``f[i][j]``, ``(n,)``."""
    if len(f) == 2:
        return f[0][0] * f[1][1] - f[0][1] * f[1][0]
    return (
        f[0][0] * (f[1][1] * f[2][2] - f[1][2] * f[2][1])
        - f[0][1] * (f[1][0] * f[2][2] - f[1][2] * f[2][0])
        + f[0][2] * (f[1][0] * f[2][1] - f[1][1] * f[2][0])
    )


def _jacobi_svd_block(
    F: FloatArray, U: FloatArray, sigma: FloatArray, V: FloatArray
) -> npt.NDArray[np.bool_]:
    """Signed SVD of one block by cyclic Jacobi on ``F^T F``, structure of arrays.

    Works on the ``d*d`` component arrays of ``F`` (shape ``(n,)`` each): Jacobi
    rotations diagonalize ``C = F^T F = V diag(sigma^2) V^T`` (a product of proper
    rotations, so ``det V = 1``), a sorting network orders ``sigma`` by decreasing size
    (negating the swapped column of both ``U`` and ``V`` keeps them proper), and
    ``U = F V diag(1/sigma)``.

    Args:
        F: Deformation gradients of the block, ``(n, d, d)``.
        U, sigma, V: Output rows for the block, ``(n, d, d)``, ``(n, d)``, ``(n, d, d)``;
            written for every cell, valid where the returned mask is True.

    Returns:
        ``(n,)`` mask of the cells whose result is valid: ``det F > 0``,
        ``sigma_min >= _WELL_CONDITIONED * sigma_max`` and Jacobi converged.
    """
    n, d = F.shape[0], F.shape[1]
    f = [[np.ascontiguousarray(F[:, i, j]) for j in range(d)] for i in range(d)]
    a = {}
    for p in range(d):
        for q in range(p, d):
            a[p, q] = sum(f[k][p] * f[k][q] for k in range(d))
    zero = np.zeros(n)
    v = [[np.ones(n) if i == j else zero for j in range(d)] for i in range(d)]
    pairs = _pairs(d)
    scale = sum(a[p, p] for p in range(d))
    tiny = 1e-18 * scale
    for _ in range(_JACOBI_SWEEPS):
        # A converged cell is left alone, so each cell's result is independent of the
        # other cells of its block (and so of the partition).
        active = sum(a[pq] ** 2 for pq in pairs) > (1e-15 * scale) ** 2
        if not active.any():
            break
        for p, q in pairs:
            apq = a[p, q]
            rotate = (np.abs(apq) > tiny) & active
            theta = (a[q, q] - a[p, p]) / (2.0 * np.where(rotate, apq, 1.0))
            t = np.copysign(1.0, theta) / (np.abs(theta) + np.hypot(theta, 1.0))
            t = np.where(rotate, t, 0.0)
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            a[p, p] = a[p, p] - t * apq
            a[q, q] = a[q, q] + t * apq
            a[p, q] = zero
            for r in range(d):
                if r != p and r != q:
                    rp, rq = (min(r, p), max(r, p)), (min(r, q), max(r, q))
                    a[rp], a[rq] = c * a[rp] - s * a[rq], s * a[rp] + c * a[rq]
            for row in v:
                row[p], row[q] = c * row[p] - s * row[q], s * row[p] + c * row[q]
    converged = sum(a[pq] ** 2 for pq in pairs) <= (1e-14 * scale) ** 2
    sig = [np.sqrt(np.maximum(a[p, p], 0.0)) for p in range(d)]
    # Sorting network (decreasing); a swap negates the new column b of V.
    for p, q in [(0, 1), (1, 2), (0, 1)] if d == 3 else [(0, 1)]:
        swap = sig[p] < sig[q]
        sig[p], sig[q] = np.where(swap, sig[q], sig[p]), np.where(swap, sig[p], sig[q])
        for row in v:
            row[p], row[q] = np.where(swap, row[q], row[p]), np.where(swap, -row[p], row[q])
    ok = (_soa_det(f) > 0.0) & (sig[-1] >= _WELL_CONDITIONED * sig[0]) & converged
    for b in range(d):
        inv = 1.0 / np.where(ok, sig[b], 1.0)
        sigma[:, b] = sig[b]
        for i in range(d):
            V[:, i, b] = v[i][b]
            U[:, i, b] = sum(f[i][k] * v[k][b] for k in range(d)) * inv
    return ok


def signed_svd(F: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rotation-variant SVD ``F = U diag(sigma) V^T`` of Irving et al. 2004.

    ``U`` and ``V`` are proper rotations (determinant +1). If ``det F < 0`` the sign is
    carried by the last (smallest in magnitude) singular value, so an inverted cell has
    exactly one negative ``sigma``. ``|sigma|`` is sorted in decreasing order.

    Cells with ``det F > 0`` and ``sigma_min >= 1e-2 sigma_max`` go through a
    vectorized Jacobi eigensolver of ``F^T F`` (structure of arrays, blocks of cells);
    the others (inverted, nearly degenerate) through LAPACK's batched SVD. Both agree
    to round-off wherever the singular vectors are determined.

    Args:
        F: Deformation gradients, shape ``(num_cells, d, d)``.

    Returns:
        ``(U, sigma, V)`` with shapes ``(num_cells, d, d)``, ``(num_cells, d)``,
        ``(num_cells, d, d)`` such that ``F[c] = U[c] @ diag(sigma[c]) @ V[c].T``.

    Raises:
        ValueError: See :func:`check_deformation_gradient`.
    """
    F = check_deformation_gradient(F)
    n, d = F.shape[0], F.shape[1]
    compiled = kernels.signed_svd_compiled(F)
    if compiled is not None:
        U, sigma, V, ok = compiled
    else:
        U, V, sigma = np.empty_like(F), np.empty_like(F), np.empty((n, d))
        ok = np.empty(n, dtype=bool)
        for start in range(0, n, _BLOCK):
            b = slice(start, start + _BLOCK)
            ok[b] = _jacobi_svd_block(F[b], U[b], sigma[b], V[b])
    slow = np.flatnonzero(~ok)
    if slow.size:
        U[slow], sigma[slow], V[slow] = _reference_signed_svd(F[slow])
    return U, sigma, V


def signed_singular_values(F: npt.ArrayLike) -> FloatArray:
    """The ``sigma`` of :func:`signed_svd` without the rotations (cheaper).

    Args:
        F: Deformation gradients, shape ``(num_cells, d, d)``.

    Returns:
        Signed singular values, shape ``(num_cells, d)``; the last one carries the sign
        of ``det F``.
    """
    F = check_deformation_gradient(F)
    sigma = np.linalg.svd(F, compute_uv=False)
    sigma[:, -1] *= np.where(np.linalg.det(F) < 0.0, -1.0, 1.0)
    return sigma


def _pairs(d: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(d) for j in range(i + 1, d)]


def _project_psd(H: FloatArray) -> FloatArray:
    """Clamp the eigenvalues of symmetric ``(n, d, d)`` blocks at zero.

    Blocks that are positive definite (all leading principal minors positive, Sylvester)
    are returned unchanged; only the others go through ``eigh``.
    """
    d = H.shape[1]
    minor = H[:, 0, 0] > 0.0
    minor &= H[:, 0, 0] * H[:, 1, 1] - H[:, 0, 1] * H[:, 1, 0] > 0.0
    if d == 3:
        minor &= _soa_det([[H[:, i, j] for j in range(3)] for i in range(3)]) > 0.0
    out = H.copy()
    rest = np.flatnonzero(~minor)
    if rest.size:
        w, Q = np.linalg.eigh(H[rest])
        out[rest] = (Q * np.maximum(w, 0.0)[:, None, :]) @ np.swapaxes(Q, 1, 2)
    return out


def _rotate_tangent(
    U: FloatArray, V: FloatArray, H: FloatArray, A: FloatArray, B: FloatArray
) -> FloatArray:
    """Assemble ``dP/dF`` from its diagonal-space blocks and rotate it back.

    In the frame of the SVD the only nonzero entries of ``dP_hat/dF_hat`` are
    ``[i,i,k,k] = H_ik``, ``[i,j,i,j] = (A_ij + B_ij)/2`` and ``[i,j,j,i] =
    (A_ij - B_ij)/2`` (``i != j``); then ``dP = U (T : (U^T dF V)) V^T``. With the
    frame basis ``m_ab = u_a v_b^T`` (flattened to ``d*d``), each pair block is
    ``A/2 p p^T + B/2 q q^T`` with ``p, q = m_ij +- m_ji``, so
    ``dP/dF = Z^T D Z`` with the rows ``Z = [m_ii; p_ij; q_ij]`` and ``D =
    blockdiag(H, A/2, B/2)``: one batched ``(d*d) x (d*d)`` product per cell.
    """
    n, d = H.shape[0], H.shape[1]
    I, J = np.array(_pairs(d)).T
    ii = np.arange(d)
    # M[c, a, b, (i, j)] = U[c, i, a] V[c, j, b].
    M = np.swapaxes(U, 1, 2)[:, :, None, :, None] * np.swapaxes(V, 1, 2)[:, None, :, None, :]
    M = M.reshape(n, d, d, d * d)
    Mij, Mji = M[:, I, J], M[:, J, I]
    Z = np.concatenate([M[:, ii, ii], Mij + Mji, Mij - Mji], axis=1)
    DZ = np.concatenate(
        [
            H @ Z[:, :d],
            0.5 * A[:, :, None] * Z[:, d : d + len(I)],
            0.5 * B[:, :, None] * Z[:, d + len(I) :],
        ],
        axis=1,
    )
    return (np.swapaxes(Z, 1, 2) @ DZ).reshape(n, d, d, d, d)


# --------------------------------------------------------------------------- materials


@dataclasses.dataclass(frozen=True, eq=False)
class Material(abc.ABC):
    """Base class of the cellwise constitutive models.

    Attributes:
        E: Young's modulus (Pa), a positive scalar or an array of shape
            ``(num_cells,)`` for heterogeneous bodies.
        nu: Poisson's ratio in (-1, 0.5), a scalar or shape ``(num_cells,)``.
        density: Mass density (kg/m^3) of the reference configuration, positive,
            scalar or ``(num_cells,)``; used by the mass matrix and time-step estimates,
            not by the stress.
        plane_stress: For ``d = 2`` only: use the plane-stress ``lambda*`` (thin sheets,
            membranes); otherwise 2D is plane strain.
        enforce_definiteness: Default for :meth:`dPdF`: project the diagonal-space
            blocks of the tangent to positive semi-definite.

    Raises:
        ValueError: At construction, naming the parameter (and the first offending
            cell) for non-positive ``E`` or ``density``, or ``nu`` outside (-1, 0.5).
    """

    E: npt.ArrayLike
    nu: npt.ArrayLike
    density: npt.ArrayLike = 1.0
    plane_stress: bool = False
    enforce_definiteness: bool = False

    def __post_init__(self) -> None:
        E = _as_parameter("E (Young's modulus)", self.E)
        nu = _as_parameter("nu (Poisson's ratio)", self.nu)
        rho = _as_parameter("density", self.density)
        sizes = {a.shape[0] for a in (E, nu, rho) if a.ndim == 1}
        if len(sizes) > 1:
            raise ValueError(f"cellwise E, nu and density disagree in length: {sorted(sizes)}")
        lame_parameters(E, nu)  # range checks of E and nu
        _check_range("density", rho, rho <= 0, "positive")
        object.__setattr__(self, "E", E)
        object.__setattr__(self, "nu", nu)
        object.__setattr__(self, "density", rho)

    # ---- parameters

    @property
    def mu(self) -> FloatArray:
        """Shear modulus ``mu = E / (2 (1 + nu))``, scalar or ``(num_cells,)``."""
        return lame_parameters(self.E, self.nu)[0]

    @property
    def lam(self) -> FloatArray:
        """First Lame parameter ``lambda`` (plane strain / 3D), scalar or ``(num_cells,)``."""
        return lame_parameters(self.E, self.nu)[1]

    def cellwise_lame(self, n: int, d: int) -> tuple[FloatArray, FloatArray]:
        """``(mu, lambda)`` broadcast to shape ``(n,)`` for ``d``-dimensional ``F``."""
        if self.plane_stress and d != 2:
            raise ValueError(f"plane_stress applies to 2D deformation gradients, got d = {d}")
        mu, lam = lame_parameters(self.E, self.nu, plane_stress=self.plane_stress)
        if mu.ndim == 1 and mu.shape[0] != n:
            raise ValueError(f"material has {mu.shape[0]} cellwise parameters but F has {n} cells")
        return np.broadcast_to(mu, (n,)), np.broadcast_to(lam, (n,))

    def wave_speeds(self, d: int) -> tuple[FloatArray, FloatArray]:
        """Small-strain wave speeds, for explicit time-step (CFL) estimates.

        Args:
            d: Spatial dimension of the model (2 or 3).

        Returns:
            ``(c_p, c_s)`` = ``(sqrt((lambda + 2 mu) / rho), sqrt(mu / rho))`` in m/s,
            scalars or shape ``(num_cells,)``.
        """
        if self.plane_stress and d != 2:
            raise ValueError(f"plane_stress applies to d = 2, got d = {d}")
        mu, lam = lame_parameters(self.E, self.nu, plane_stress=self.plane_stress)
        rho = np.asarray(self.density)
        return np.sqrt((lam + 2.0 * mu) / rho), np.sqrt(mu / rho)

    # ---- the model

    @abc.abstractmethod
    def energy_density(self, F: npt.ArrayLike) -> FloatArray:
        """Strain energy per unit reference volume.

        Args:
            F: Deformation gradients, shape ``(num_cells, d, d)``.

        Returns:
            ``psi(F)``, shape ``(num_cells,)`` (J/m^3).
        """

    @abc.abstractmethod
    def P(self, F: npt.ArrayLike) -> FloatArray:
        """First Piola-Kirchhoff stress ``P = dpsi/dF``.

        Args:
            F: Deformation gradients, shape ``(num_cells, d, d)``.

        Returns:
            ``P``, shape ``(num_cells, d, d)`` (Pa).
        """

    @abc.abstractmethod
    def stress_and_tangent(
        self, F: npt.ArrayLike, enforce_definiteness: bool | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """``P`` and ``dP/dF`` sharing one SVD.

        Args:
            F: Deformation gradients, shape ``(num_cells, d, d)``.
            enforce_definiteness: Project the tangent to positive semi-definite;
                ``None`` uses the material's ``enforce_definiteness``.

        Returns:
            ``(P, dPdF)`` with shapes ``(num_cells, d, d)`` and
            ``(num_cells, d, d, d, d)``, ``dPdF[c, i, j, k, l] = dP_ij / dF_kl``.
        """

    def dPdF(self, F: npt.ArrayLike, enforce_definiteness: bool | None = None) -> FloatArray:
        """Tangent ``dP/dF``; see :meth:`stress_and_tangent`.

        Returns:
            ``dPdF``, shape ``(num_cells, d, d, d, d)``, ``[c, i, j, k, l] = dP_ij/dF_kl``.
            Reshaped to ``(num_cells, d*d, d*d)`` it is symmetric.
        """
        return self.stress_and_tangent(F, enforce_definiteness)[1]

    def cauchy_stress(self, F: npt.ArrayLike, j_min: float = 1e-6) -> FloatArray:
        """Cauchy stress ``sigma = P F^T / J``.

        The Cauchy stress of an inverted or collapsed cell has no physical meaning; to
        keep output finite, ``J`` is replaced by ``max(J, j_min)``. Cells with
        ``det F <= j_min`` therefore report ``P F^T / j_min`` (finite, large): flag them
        with ``np.linalg.det(F) <= j_min`` rather than trusting the value.

        Args:
            F: Deformation gradients, shape ``(num_cells, d, d)``.
            j_min: Positive guard on the volume ratio ``J = det F``.

        Returns:
            Symmetric Cauchy stress, shape ``(num_cells, d, d)`` (Pa).
        """
        if not j_min > 0:
            raise ValueError(f"j_min must be positive, got {j_min!r}")
        F = check_deformation_gradient(F)
        J = np.maximum(np.linalg.det(F), j_min)
        return self.P(F) @ np.swapaxes(F, 1, 2) / J[:, None, None]

    def _definite(self, enforce_definiteness: bool | None) -> bool:
        return self.enforce_definiteness if enforce_definiteness is None else enforce_definiteness


@dataclasses.dataclass(frozen=True, eq=False)
class LinearElastic(Material):
    """Small-strain (geometrically linear) isotropic elasticity, Hooke's law.

    ``eps = (F + F^T)/2 - I``, ``psi = mu eps:eps + lambda/2 tr(eps)^2``,
    ``P = 2 mu eps + lambda tr(eps) I`` and the constant tangent
    ``dP_ij/dF_kl = mu (d_ik d_jl + d_il d_jk) + lambda d_ij d_kl``.

    It is a quadratic function of ``F`` (not of the singular values): it is not
    rotation invariant, so it is only valid for small displacements and rotations,
    but it is defined, smooth and finite for every ``F`` (inversion included). Its
    tangent is positive semi-definite for valid parameters, so
    ``enforce_definiteness`` has nothing to do.
    """

    def energy_density(self, F: npt.ArrayLike) -> FloatArray:
        F = check_deformation_gradient(F)
        n, d = F.shape[0], F.shape[1]
        mu, lam = self.cellwise_lame(n, d)
        eps = 0.5 * (F + np.swapaxes(F, 1, 2)) - np.eye(d)
        tr = np.trace(eps, axis1=1, axis2=2)
        return mu * np.einsum("nij,nij->n", eps, eps) + 0.5 * lam * tr**2

    def P(self, F: npt.ArrayLike) -> FloatArray:
        F = check_deformation_gradient(F)
        n, d = F.shape[0], F.shape[1]
        mu, lam = self.cellwise_lame(n, d)
        eps = 0.5 * (F + np.swapaxes(F, 1, 2)) - np.eye(d)
        tr = np.trace(eps, axis1=1, axis2=2)
        return 2.0 * mu[:, None, None] * eps + (lam * tr)[:, None, None] * np.eye(d)

    def stress_and_tangent(
        self, F: npt.ArrayLike, enforce_definiteness: bool | None = None
    ) -> tuple[FloatArray, FloatArray]:
        F = check_deformation_gradient(F)
        n, d = F.shape[0], F.shape[1]
        mu, lam = self.cellwise_lame(n, d)
        I = np.eye(d)
        c_mu = np.einsum("ik,jl->ijkl", I, I) + np.einsum("il,jk->ijkl", I, I)
        c_lam = np.einsum("ij,kl->ijkl", I, I)
        if np.ndim(self.E) == 0 and np.ndim(self.nu) == 0:
            # Uniform moduli: one constant tensor, copied into every cell (one pass).
            C = np.empty((n, d, d, d, d))
            C[...] = mu[0] * c_mu + lam[0] * c_lam if n else 0.0
        else:
            C = np.multiply.outer(mu, c_mu)
            C += np.multiply.outer(lam, c_lam)
        return self.P(F), C

    def cauchy_stress(self, F: npt.ArrayLike, j_min: float = 1e-6) -> FloatArray:
        """Small-strain stress ``2 mu eps + lambda tr(eps) I`` (equal to ``P`` here).

        Args:
            F: Deformation gradients, shape ``(num_cells, d, d)``.
            j_min: Unused (kept for a uniform signature), must still be positive.

        Returns:
            Symmetric stress, shape ``(num_cells, d, d)`` (Pa).
        """
        if not j_min > 0:
            raise ValueError(f"j_min must be positive, got {j_min!r}")
        return self.P(F)


@dataclasses.dataclass(frozen=True, eq=False)
class DiagonalizedMaterial(Material):
    """An isotropic model written on the signed singular values (Irving et al. 2004).

    Subclasses give ``psi_hat(sigma)`` (:meth:`psi_hat`), its gradient
    (:meth:`P_hat`), its Hessian (:meth:`hessian_hat`) and, ideally, the divided
    differences ``A_ij, B_ij`` in closed form (:meth:`pair_terms`; the default falls
    back to finite quotients with the Hessian limit at repeated singular values).
    ``psi_hat`` must be symmetric under permutations of ``sigma``.

    Attributes:
        pair_tolerance: Floor of ``sigma_i + sigma_j`` in ``B_ij``; only reached by
            inverted cells whose two smallest singular values have (nearly) equal
            magnitude, where ``P`` is discontinuous and the tangent is regularized.
    """

    pair_tolerance: float = 1e-6

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.pair_tolerance) and self.pair_tolerance > 0):
            raise ValueError(f"pair_tolerance must be positive, got {self.pair_tolerance!r}")

    # ---- the diagonal model (``sigma`` has shape (n, d); mu, lam have shape (n,))

    @abc.abstractmethod
    def psi_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        """Energy density on the signed singular values.

        Args:
            sigma: Signed singular values, shape ``(num_cells, d)``.
            mu: Shear modulus per cell, shape ``(num_cells,)``.
            lam: Lame's lambda per cell, shape ``(num_cells,)``.

        Returns:
            ``psi_hat``, shape ``(num_cells,)``.
        """

    @abc.abstractmethod
    def P_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        """Gradient ``dpsi_hat/dsigma``, shape ``(num_cells, d)`` (the diagonal of P)."""

    @abc.abstractmethod
    def hessian_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        """Hessian ``d^2 psi_hat / dsigma^2``, shape ``(num_cells, d, d)``."""

    def pair_terms(
        self, sigma: FloatArray, mu: FloatArray, lam: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Divided differences ``A_ij`` and ``B_ij`` for the pairs ``i < j``.

        Generic fallback: finite quotients, with ``A_ij -> H_ii - H_ij`` where
        ``sigma_i`` and ``sigma_j`` (nearly) coincide. Subclasses override it with
        exact closed forms.

        Args:
            sigma: Signed singular values, shape ``(num_cells, d)``.
            mu: Shear modulus per cell, shape ``(num_cells,)``.
            lam: Lame's lambda per cell, shape ``(num_cells,)``.

        Returns:
            ``(A, B)``, each of shape ``(num_cells, num_pairs)`` with the pairs in the
            order ``(0,1)`` (2D) or ``(0,1), (0,2), (1,2)`` (3D).
        """
        g = self.P_hat(sigma, mu, lam)
        H = self.hessian_hat(sigma, mu, lam)
        A, B = [], []
        for i, j in _pairs(sigma.shape[1]):
            diff = sigma[:, i] - sigma[:, j]
            close = np.abs(diff) <= 1e-7 * np.maximum(1.0, np.abs(sigma[:, i]))
            quotient = (g[:, i] - g[:, j]) / np.where(close, 1.0, diff)
            A.append(np.where(close, H[:, i, i] - H[:, i, j], quotient))
            B.append((g[:, i] + g[:, j]) / self._sum_floor(sigma[:, i] + sigma[:, j]))
        return np.stack(A, axis=1), np.stack(B, axis=1)

    def _sum_floor(self, s: FloatArray) -> FloatArray:
        return np.maximum(s, self.pair_tolerance)

    # ---- the public API on F

    def energy_density(self, F: npt.ArrayLike) -> FloatArray:
        sigma = signed_singular_values(F)
        mu, lam = self.cellwise_lame(*sigma.shape)
        return self.psi_hat(sigma, mu, lam)

    def _compiled(
        self, F: FloatArray, tangent: bool, definite: bool
    ) -> tuple[FloatArray, FloatArray | None, npt.NDArray[np.int64]] | None:
        """The compiled kernel's ``(P, dPdF, rows it did not handle)``, or ``None``."""
        model = _KERNEL_MODELS.get(type(self))
        if model is None or F.shape[0] == 0:
            return None
        mu, lam = self.cellwise_lame(F.shape[0], F.shape[1])
        c = getattr(self, "extrapolation_threshold", 1.0)
        out = kernels.diagonal_stress(model, F, mu, lam, c, self.pair_tolerance, tangent, definite)
        if out is None:
            return None
        P, C, ok = out
        return P, C, np.flatnonzero(~ok)

    def P(self, F: npt.ArrayLike) -> FloatArray:
        F = check_deformation_gradient(F)
        out = self._compiled(F, tangent=False, definite=False)
        if out is None:
            return self._P_numpy(F)
        P, _, rest = out
        if rest.size:
            P[rest] = self._on_rows(rest, "_P_numpy", F)
        return P

    def _on_rows(self, rows: npt.NDArray[np.int64], method: str, F: FloatArray, *args):
        """``method`` of this material restricted to the cells ``rows`` (cellwise E, nu)."""
        sub = self
        if np.ndim(self.E) or np.ndim(self.nu) or np.ndim(self.density):
            pick = {
                k: (v[rows] if np.ndim(v) else v)
                for k, v in (("E", self.E), ("nu", self.nu), ("density", self.density))
            }
            sub = dataclasses.replace(self, **pick)
        return getattr(sub, method)(F[rows], *args)

    def _P_numpy(self, F: FloatArray) -> FloatArray:
        U, sigma, V = signed_svd(F)
        mu, lam = self.cellwise_lame(*sigma.shape)
        return (U * self.P_hat(sigma, mu, lam)[:, None, :]) @ np.swapaxes(V, 1, 2)

    def stress_and_tangent(
        self, F: npt.ArrayLike, enforce_definiteness: bool | None = None
    ) -> tuple[FloatArray, FloatArray]:
        F = check_deformation_gradient(F)
        definite = self._definite(enforce_definiteness)
        out = self._compiled(F, tangent=True, definite=definite)
        if out is None:
            return self._stress_and_tangent_numpy(F, definite)
        P, C, rest = out
        if rest.size:
            P[rest], C[rest] = self._on_rows(rest, "_stress_and_tangent_numpy", F, definite)
        return P, C

    def _stress_and_tangent_numpy(
        self, F: FloatArray, definite: bool
    ) -> tuple[FloatArray, FloatArray]:
        U, sigma, V = signed_svd(F)
        n, d = sigma.shape
        mu, lam = self.cellwise_lame(n, d)
        P = (U * self.P_hat(sigma, mu, lam)[:, None, :]) @ np.swapaxes(V, 1, 2)
        C = np.empty((n, d, d, d, d))
        for start in range(0, n, _BLOCK):
            b = slice(start, start + _BLOCK)
            H = self.hessian_hat(sigma[b], mu[b], lam[b])
            A, B = self.pair_terms(sigma[b], mu[b], lam[b])
            if definite:
                # Each 2x2 block [[a, b], [b, a]] on (F_ij, F_ji) has eigenvalues a+b = A, a-b = B.
                H, A, B = _project_psd(H), np.maximum(A, 0.0), np.maximum(B, 0.0)
            C[b] = _rotate_tangent(U[b], V[b], H, A, B)
        return P, C


@dataclasses.dataclass(frozen=True, eq=False)
class Corotated(DiagonalizedMaterial):
    """Corotated linear elasticity ("rotated linear", Irving et al. 2004).

    Hooke's law in the rotated frame of the SVD:
    ``psi_hat = mu sum_i (sigma_i - 1)^2 + lambda/2 (sum_i sigma_i - d)^2``, so
    ``P_hat_i = 2 mu (sigma_i - 1) + lambda (tr sigma - d)``. It is a polynomial in
    ``sigma``, finite and smooth through ``sigma = 0``, so it needs no extrapolation;
    it matches :class:`LinearElastic` to first order at ``F = I``.
    """

    def psi_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        d = sigma.shape[1]
        return mu * np.sum((sigma - 1.0) ** 2, axis=1) + 0.5 * lam * (sigma.sum(axis=1) - d) ** 2

    def P_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        d = sigma.shape[1]
        return 2.0 * mu[:, None] * (sigma - 1.0) + (lam * (sigma.sum(axis=1) - d))[:, None]

    def hessian_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        d = sigma.shape[1]
        return 2.0 * mu[:, None, None] * np.eye(d) + lam[:, None, None] * np.ones((d, d))

    def pair_terms(
        self, sigma: FloatArray, mu: FloatArray, lam: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        d = sigma.shape[1]
        excess = 2.0 * lam * (sigma.sum(axis=1) - d) - 4.0 * mu
        A, B = [], []
        for i, j in _pairs(d):
            A.append(2.0 * mu)
            B.append(2.0 * mu + excess / self._sum_floor(sigma[:, i] + sigma[:, j]))
        return np.stack(A, axis=1), np.stack(B, axis=1)


def _cofactors(sigma: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``J_i = prod_{k != i} sigma_k`` ``(n, d)`` and ``J_ij = prod_{k != i, j}`` ``(n, pairs)``."""
    d = sigma.shape[1]
    Ji = np.stack([np.prod(np.delete(sigma, i, axis=1), axis=1) for i in range(d)], axis=1)
    Jij = np.stack(
        [np.prod(np.delete(sigma, [i, j], axis=1), axis=1) for i, j in _pairs(d)], axis=1
    )
    return Ji, Jij


@dataclasses.dataclass(frozen=True, eq=False)
class FixedCorotated(DiagonalizedMaterial):
    """Fixed corotated elasticity (Stomakhin, Howes, Schroeder, Teran 2012).

    ``psi_hat = mu sum_i (sigma_i - 1)^2 + lambda/2 (J - 1)^2`` with
    ``J = prod_i sigma_i``: the volume term acts on the true volume ratio, so it
    resists inversion more strongly than :class:`Corotated` at large compression. A
    polynomial in ``sigma``: finite for all ``F``, no extrapolation needed.
    """

    def psi_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        J = np.prod(sigma, axis=1)
        return mu * np.sum((sigma - 1.0) ** 2, axis=1) + 0.5 * lam * (J - 1.0) ** 2

    def P_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        J = np.prod(sigma, axis=1)
        Ji, _ = _cofactors(sigma)
        return 2.0 * mu[:, None] * (sigma - 1.0) + (lam * (J - 1.0))[:, None] * Ji

    def hessian_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        d = sigma.shape[1]
        J = np.prod(sigma, axis=1)
        Ji, Jij = _cofactors(sigma)
        H = lam[:, None, None] * Ji[:, :, None] * Ji[:, None, :]
        H += 2.0 * mu[:, None, None] * np.eye(d)
        for p, (i, j) in enumerate(_pairs(d)):
            extra = lam * (J - 1.0) * Jij[:, p]
            H[:, i, j] += extra
            H[:, j, i] += extra
        return H

    def pair_terms(
        self, sigma: FloatArray, mu: FloatArray, lam: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        J = np.prod(sigma, axis=1)
        _, Jij = _cofactors(sigma)
        A, B = [], []
        for p, (i, j) in enumerate(_pairs(sigma.shape[1])):
            # J_i - J_j = -J_ij (sigma_i - sigma_j) and J_i + J_j = J_ij (sigma_i + sigma_j).
            t = lam * (J - 1.0) * Jij[:, p]
            A.append(2.0 * mu - t)
            B.append(2.0 * mu + t - 4.0 * mu / self._sum_floor(sigma[:, i] + sigma[:, j]))
        return np.stack(A, axis=1), np.stack(B, axis=1)


@dataclasses.dataclass(frozen=True, eq=False)
class NeoHookean(DiagonalizedMaterial):
    """Compressible neo-Hookean elasticity with the invertible extrapolation.

    ``psi = mu/2 (tr(F^T F) - d) - mu log J + lambda/2 (log J)^2``. On the signed
    singular values ``log J = sum_i log sigma_i``; each ``log sigma_i`` is replaced by

        l(s) = log s                      for s >= c
        l(s) = log c + (s - c) / c        for s <  c   (its tangent line at c)

    with ``c = extrapolation_threshold``, giving

        psi_hat = mu/2 sum_i (sigma_i^2 - 1) - mu L + lambda/2 L^2,   L = sum_i l(sigma_i).

    ``psi_hat`` is unchanged for ``sigma >= c``, C1 everywhere, and below ``c`` each
    singular value enters linearly through ``L``, so ``P_hat`` is affine in it: finite
    at ``sigma <= 0`` and, since ``lambda L - mu < 0`` there, pushing ``sigma`` back up.
    (The Hessian jumps at ``sigma = c``; Newton does not mind.)

    Attributes:
        extrapolation_threshold: ``c`` in (0, 1]; Irving et al. suggest 0.1 to 0.3.
    """

    extrapolation_threshold: float = 0.2

    def __post_init__(self) -> None:
        super().__post_init__()
        c = self.extrapolation_threshold
        if not (np.isfinite(c) and 0.0 < c <= 1.0):
            raise ValueError(f"extrapolation_threshold must be in (0, 1], got {c!r}")

    def _log_terms(self, sigma: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``l(sigma)``, ``clamped = max(sigma, c)`` (so ``l' = 1/clamped``), and ``L``."""
        c = self.extrapolation_threshold
        clamped = np.maximum(sigma, c)
        ell = np.log(clamped) + (sigma - clamped) / c
        return ell, clamped, ell.sum(axis=1)

    def psi_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        _, _, L = self._log_terms(sigma)
        return 0.5 * mu * np.sum(sigma**2 - 1.0, axis=1) - mu * L + 0.5 * lam * L**2

    def P_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        _, clamped, L = self._log_terms(sigma)
        return mu[:, None] * sigma + (lam * L - mu)[:, None] / clamped

    def hessian_hat(self, sigma: FloatArray, mu: FloatArray, lam: FloatArray) -> FloatArray:
        d = sigma.shape[1]
        _, clamped, L = self._log_terms(sigma)
        dl = 1.0 / clamped
        ddl = np.where(sigma >= self.extrapolation_threshold, -(dl**2), 0.0)
        H = lam[:, None, None] * dl[:, :, None] * dl[:, None, :]
        H += mu[:, None, None] * np.eye(d)
        ii = np.arange(d)
        H[:, ii, ii] += (lam * L - mu)[:, None] * ddl
        return H

    def pair_terms(
        self, sigma: FloatArray, mu: FloatArray, lam: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        c = self.extrapolation_threshold
        _, clamped, L = self._log_terms(sigma)
        k = lam * L - mu
        A, B = [], []
        for i, j in _pairs(sigma.shape[1]):
            si, sj, ci, cj = sigma[:, i], sigma[:, j], clamped[:, i], clamped[:, j]
            # (l'_i - l'_j)/(s_i - s_j) = -w/(c_i c_j), w the divided difference of
            # max(s, c): in [0, 1] and free of cancellation (exactly 1 when both s >= c).
            diff = si - sj
            same = diff == 0.0
            w = np.where(same, (si >= c).astype(np.float64), (ci - cj) / np.where(same, 1.0, diff))
            A.append(mu - k * w / (ci * cj))
            # (l'_i + l'_j)/(s_i + s_j) = (c_i + c_j)/(c_i c_j (s_i + s_j)).
            B.append(mu + k * (ci + cj) / (ci * cj * self._sum_floor(si + sj)))
        return np.stack(A, axis=1), np.stack(B, axis=1)


# The models with a compiled kernel (exact classes: a subclass may change the model).
_KERNEL_MODELS = {
    Corotated: kernels.COROTATED,
    FixedCorotated: kernels.FIXED_COROTATED,
    NeoHookean: kernels.NEO_HOOKEAN,
}


# --------------------------------------------------------------------------- damping


@dataclasses.dataclass(frozen=True)
class RayleighDamping:
    """Rayleigh (proportional) damping ``C = alpha M + beta K``.

    Attributes:
        alpha: Mass-proportional coefficient (1/s), non-negative.
        beta: Stiffness-proportional coefficient (s), non-negative.
    """

    alpha: float = 0.0
    beta: float = 0.0

    def __post_init__(self) -> None:
        for name in ("alpha", "beta"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"Rayleigh damping {name} must be finite and >= 0, got {value!r}")

    @classmethod
    def from_damping_ratio(cls, zeta: float, omega1: float, omega2: float) -> RayleighDamping:
        """Coefficients giving damping ratio ``zeta`` at two angular frequencies.

        Args:
            zeta: Target damping ratio (fraction of critical), >= 0.
            omega1: First angular frequency (rad/s), > 0.
            omega2: Second angular frequency (rad/s), > 0.

        Returns:
            ``RayleighDamping(alpha=2 zeta w1 w2/(w1+w2), beta=2 zeta/(w1+w2))``.
        """
        if not (omega1 > 0 and omega2 > 0):
            raise ValueError(f"frequencies must be positive, got {omega1!r}, {omega2!r}")
        if not zeta >= 0:
            raise ValueError(f"damping ratio zeta must be >= 0, got {zeta!r}")
        s = omega1 + omega2
        return cls(alpha=2.0 * zeta * omega1 * omega2 / s, beta=2.0 * zeta / s)

    def damping_ratio(self, omega: npt.ArrayLike) -> FloatArray:
        """Modal damping ratio ``alpha / (2 omega) + beta omega / 2`` at ``omega`` (rad/s)."""
        omega = np.asarray(omega, dtype=np.float64)
        return self.alpha / (2.0 * omega) + 0.5 * self.beta * omega

    def damping_matrix(self, M, K):
        """``alpha M + beta K`` for NumPy arrays, SciPy sparse matrices (or anything with
        ``*`` by a float and ``+``)."""
        return self.alpha * M + self.beta * K
