"""In-plane (membrane) elasticity of triangles in 3D with the invertible volume models.

Each triangle has a rest tangent frame ``T`` (``3 x 2``, orthonormal, ``t1`` along its
first edge) and the rest edge matrix in that chart, ``Dm = T^T [X1 - X0, X2 - X0]``
(``2 x 2``). The deformation gradient is the ``3 x 2`` matrix ``F = Ds Dm^-1`` with
``Ds = [x1 - x0, x2 - x0]``. Its thin SVD ``F = U S V^T`` (``U`` a proper ``3 x 3``
rotation whose third column is the deformed normal, ``S = [diag(s1, s2); 0]``, ``V`` a
proper ``2 x 2`` rotation) gives the two stretches ``s1, s2 >= 0``, fed to the 2D
*plane stress* version of a :class:`~vnode_dolfinx.physics.materials.DiagonalizedMaterial`
(neo-Hookean with its invertible extrapolation, fixed corotated, corotated):

    psi(F) = psi_hat(s1, s2),   P = dpsi/dF = U[:, :2] diag(P_hat) V^T   (3 x 2).

A triangle in 3D cannot invert: passing through zero area it comes out rotated, so
``s2 >= 0`` and the models' extrapolation below their compression threshold keeps
``psi`` finite and restoring through collapse. The tangent ``dP/dF`` (``6 x 6``, row
``i*2 + j``, column ``k*2 + l``) is the 2D tangent of the model in the SVD frame plus
the out-of-plane (geometric) stiffness ``P_hat_j / s_j`` of the perturbations
``u3 v_j^T`` (the limit ``s3 = 0`` of the 3D divided differences: a stretched membrane
resists transverse motion, a compressed one does not); with ``definite`` every block is
clamped to positive semi-definite like the volume models (Teran et al. 2005).

Energy ``h w A psi``, forces and ``9 x 9`` element stiffnesses are returned per cell
(``h`` thickness, ``w`` stiffness weight, ``A`` rest area), vectorized over cells.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import numpy.typing as npt

from vnode_dolfinx.physics import materials as _materials

__all__ = ["MembraneFrame", "membrane_material", "membrane_stress", "membrane_stress_and_tangent"]

FloatArray = npt.NDArray[np.float64]


def membrane_material(material: _materials.Material) -> _materials.DiagonalizedMaterial:
    """The plane-stress copy of a diagonalized material (ValueError for others)."""
    if not isinstance(material, _materials.DiagonalizedMaterial):
        raise ValueError(
            f"shells need an isotropic DiagonalizedMaterial (NeoHookean, "
            f"FixedCorotated, Corotated), got {type(material).__name__}"
        )
    for name in ("E", "nu", "density"):
        if np.ndim(getattr(material, name)) != 0:
            raise ValueError(f"shells need a scalar {name}")
    return dataclasses.replace(material, plane_stress=True)


class MembraneFrame:
    """Rest geometry of triangles in 3D.

    Args:
        X: ``(num_cells, 3, 3)`` rest corner positions (corner, coordinate).

    Attributes:
        T: ``(num_cells, 3, 2)`` rest tangent frame.
        normal: ``(num_cells, 3)`` rest unit normal ``(X1 - X0) x (X2 - X0)``.
        Dm_inv: ``(num_cells, 2, 2)`` inverse rest edge matrix in the chart.
        area: ``(num_cells,)`` rest areas.
        grad_N: ``(num_cells, 3, 2)`` chart gradients of the P1 shape functions.
    """

    def __init__(self, X: npt.ArrayLike):
        X = np.asarray(X, dtype=np.float64)
        d1, d2 = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]
        n = np.cross(d1, d2)
        nn = np.linalg.norm(n, axis=1)
        bad = nn <= 1e-14 * np.maximum(np.einsum("ni,ni->n", d1, d1), 1e-300)
        if bad.any():
            raise ValueError(
                f"degenerate rest triangle (zero area) in cell {int(np.flatnonzero(bad)[0])}"
            )
        self.normal = n / nn[:, None]
        t1 = d1 / np.linalg.norm(d1, axis=1)[:, None]
        t2 = np.cross(self.normal, t1)
        self.T = np.stack([t1, t2], axis=2)
        Dm = np.einsum("nia,nib->nab", self.T, np.stack([d1, d2], axis=2))
        self.Dm_inv = np.linalg.inv(Dm)
        self.area = 0.5 * nn
        gN = np.empty((len(X), 3, 2))
        gN[:, 1:, :] = self.Dm_inv
        gN[:, 0, :] = -self.Dm_inv.sum(axis=1)
        self.grad_N = gN

    def F(self, x: npt.ArrayLike) -> FloatArray:
        """``(num_cells, 3, 2)`` deformation gradients of corner positions ``x``
        ``(num_cells, 3, 3)``."""
        x = np.asarray(x, dtype=np.float64)
        d1, d2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
        Di = self.Dm_inv
        F = np.empty((len(x), 3, 2))
        F[:, :, 0] = d1 * Di[:, 0, 0, None] + d2 * Di[:, 1, 0, None]
        F[:, :, 1] = d1 * Di[:, 0, 1, None] + d2 * Di[:, 1, 1, None]
        return F


def _unit_perpendicular(u: FloatArray) -> FloatArray:
    """``(n, 3)`` unit vectors perpendicular to the unit vectors ``u (n, 3)``."""
    k = np.argmin(np.abs(u), axis=1)
    w = np.cross(u, np.eye(3)[k])
    return w / np.linalg.norm(w, axis=1)[:, None]


def _svd(F: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``F (n, 3, 2) = U[:, :, :2] diag(s) V^T`` with proper rotations ``U (n, 3, 3)``,
    ``V (n, 2, 2)`` and ``s >= 0`` sorted decreasing.

    Closed form (about 5 times faster than LAPACK's batched SVD on ``3 x 2``
    matrices): ``V`` rotates by the angle that diagonalises the ``2 x 2`` Gram matrix
    ``F^T F = [[a, b], [b, c]]``, ``phi = atan2(2 b, a - c) / 2``; ``y_j = F v_j`` with
    ``y_2`` re-orthogonalised against ``u_1 = y_1 / |y_1|``, ``s_j = |y_j|`` (no square
    root of a difference, so a small ``s_2`` keeps its relative accuracy); ``u_3 = u_1
    x u_2``. A zero ``y_j`` (a collapsed triangle) takes any unit vector perpendicular
    to the ones before.
    """
    F = np.asarray(F, dtype=np.float64)
    f1, f2 = F[:, :, 0], F[:, :, 1]
    a = np.einsum("ni,ni->n", f1, f1)
    c = np.einsum("ni,ni->n", f2, f2)
    b = np.einsum("ni,ni->n", f1, f2)
    phi = 0.5 * np.arctan2(2.0 * b, a - c)
    cs, sn = np.cos(phi), np.sin(phi)
    V = np.empty((len(F), 2, 2))
    V[:, 0, 0], V[:, 1, 0] = cs, sn
    V[:, 0, 1], V[:, 1, 1] = -sn, cs
    y1 = f1 * cs[:, None] + f2 * sn[:, None]
    y2 = f2 * cs[:, None] - f1 * sn[:, None]
    s1 = np.linalg.norm(y1, axis=1)
    scale = np.maximum(np.sqrt(a + c), 1e-300)
    tiny = 1e-14 * scale
    ok1 = s1 > tiny
    u1 = y1 / np.where(ok1, s1, 1.0)[:, None]
    if not ok1.all():
        u1[~ok1] = np.array([1.0, 0.0, 0.0])
    y2 = y2 - np.einsum("ni,ni->n", u1, y2)[:, None] * u1
    s2 = np.linalg.norm(y2, axis=1)
    ok2 = s2 > tiny
    u2 = y2 / np.where(ok2, s2, 1.0)[:, None]
    if not ok2.all():
        u2[~ok2] = _unit_perpendicular(u1[~ok2])
    s = np.column_stack([s1, s2])
    U = np.stack([u1, u2, np.cross(u1, u2)], axis=2)
    # phi picks the larger eigenvalue of F^T F first; round-off may swap near-equal ones
    swap = s2 > s1
    if swap.any():
        s[swap] = s[swap][:, ::-1]
        U[swap, :, 0], U[swap, :, 1] = U[swap, :, 1].copy(), -U[swap, :, 0]
        V[swap, :, 0], V[swap, :, 1] = V[swap, :, 1].copy(), -V[swap, :, 0]
    return U, s, V


def membrane_stress(
    material: _materials.DiagonalizedMaterial, F: npt.ArrayLike, energy: bool = True
) -> tuple[FloatArray | None, FloatArray]:
    """Energy density and stress of a plane-stress material on ``3 x 2`` gradients.

    Args:
        material: from :func:`membrane_material`.
        F: ``(num_cells, 3, 2)``.
        energy: also the energy density (False: None in its place; the forces of a
            time step do not need it).

    Returns:
        ``psi (n,)`` [J/m^3] (or None) and ``P (n, 3, 2)`` [Pa].
    """
    F = np.asarray(F, dtype=np.float64)
    U, s, V = _svd(F)
    mu, lam = material.cellwise_lame(len(s), 2)
    psi = material.psi_hat(s, mu, lam) if energy else None
    Ph = material.P_hat(s, mu, lam)
    # P = U[:, :, :2] diag(Ph) V^T, written out (2 x 2 V)
    a, b = U[:, :, 0] * Ph[:, 0, None], U[:, :, 1] * Ph[:, 1, None]
    P = np.empty((len(s), 3, 2))
    P[:, :, 0] = a * V[:, 0, 0, None] + b * V[:, 0, 1, None]
    P[:, :, 1] = a * V[:, 1, 0, None] + b * V[:, 1, 1, None]
    return psi, P


def membrane_stress_and_tangent(
    material: _materials.DiagonalizedMaterial, F: npt.ArrayLike, definite: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Energy density, stress and tangent on ``3 x 2`` gradients.

    Returns:
        ``psi (n,)``, ``P (n, 3, 2)`` and ``C (n, 6, 6)`` with
        ``C[c, i*2 + j, k*2 + l] = dP_ij / dF_kl``.
    """
    F = np.asarray(F, dtype=np.float64)
    n = F.shape[0]
    U, s, V = _svd(F)
    mu, lam = material.cellwise_lame(n, 2)
    psi = material.psi_hat(s, mu, lam)
    Ph = material.P_hat(s, mu, lam)
    P = (U[:, :, :2] * Ph[:, None, :]) @ np.swapaxes(V, 1, 2)
    H = material.hessian_hat(s, mu, lam)
    A, B = material.pair_terms(s, mu, lam)
    A, B = A[:, 0], B[:, 0]
    # out of plane: the s3 = 0 limit of the 3D divided differences, P_hat_j / s_j
    tiny = 1e-12
    kout = Ph / np.maximum(s, tiny)
    if definite:
        w, Q = np.linalg.eigh(H)
        H = (Q * np.maximum(w, 0.0)[:, None, :]) @ np.swapaxes(Q, 1, 2)
        A, B, kout = np.maximum(A, 0.0), np.maximum(B, 0.0), np.maximum(kout, 0.0)
    T = np.zeros((n, 3, 2, 3, 2))
    for i in range(2):
        for k in range(2):
            T[:, i, i, k, k] = H[:, i, k]
    a, b = 0.5 * (A + B), 0.5 * (A - B)
    T[:, 0, 1, 0, 1] = a
    T[:, 1, 0, 1, 0] = a
    T[:, 0, 1, 1, 0] = b
    T[:, 1, 0, 0, 1] = b
    T[:, 2, 0, 2, 0] = kout[:, 0]
    T[:, 2, 1, 2, 1] = kout[:, 1]
    # M[c, (i, j), (p, q)] = U[c, p, i] V[c, q, j]: the SVD-frame basis u_i v_j^T
    M = np.einsum("npi,nqj->nijpq", U, V).reshape(n, 6, 6)
    C = np.swapaxes(M, 1, 2) @ T.reshape(n, 6, 6) @ M
    return psi, P, C


def element_force(P: FloatArray, grad_N: FloatArray, scale: FloatArray) -> FloatArray:
    """Nodal internal forces ``scale * P @ grad N_a``, ``(num_cells, 3 nodes, 3)``."""
    return scale[:, None, None] * (grad_N @ np.swapaxes(P, 1, 2))  # matmul: 3x einsum


def element_stiffness(C: FloatArray, grad_N: FloatArray, scale: FloatArray) -> FloatArray:
    """Element stiffness ``(num_cells, 9, 9)``, rows ``3 a + i``, columns ``3 b + k``."""
    n = C.shape[0]
    C4 = C.reshape(n, 3, 2, 3, 2)
    K = np.einsum("nijkl,naj,nbl->naibk", C4, grad_N, grad_N, optimize=True)
    return scale[:, None, None] * K.reshape(n, 9, 9)


def scaled_element_eigenvalue(
    C: FloatArray, grad_N: FloatArray, scale: FloatArray, inv_mass: FloatArray
) -> FloatArray:
    """Largest eigenvalue of ``S K_e S`` per cell, ``K_e`` the :func:`element_stiffness`
    and ``S = diag(inv_mass)^(1/2)`` (per node, the same for its 3 components).

    Without the ``9 x 9`` matrices: ``K_e = scale B^T C B`` with ``B = G^T (x) I_3``
    (``G = grad_N``, ``3 x 2``), so the nonzero eigenvalues of ``S K_e S`` are those of
    ``scale R C R`` with ``R = (G^T S^2 G)^(1/2) (x) I_3`` (``6 x 6``; the ``2 x 2``
    square root in closed form).

    Args:
        C: ``(n, 6, 6)`` tangents; grad_N: ``(n, 3, 2)``; scale: ``(n,)``;
        inv_mass: ``(n, 3)`` per-node factors ``S^2`` (0 for a node that does not count).

    Returns:
        ``(n,)`` largest eigenvalues.
    """
    A = np.swapaxes(grad_N * inv_mass[:, :, None], 1, 2) @ grad_N  # (n, 2, 2), PSD
    # sqrt of a 2 x 2 PSD matrix: (A + sqrt(det) I) / sqrt(tr + 2 sqrt(det))
    det = np.maximum(A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0], 0.0)
    r = np.sqrt(det)
    t = np.sqrt(np.maximum(A[:, 0, 0] + A[:, 1, 1] + 2.0 * r, 0.0))
    R2 = (A + r[:, None, None] * np.eye(2)) / np.where(t > 0, t, 1.0)[:, None, None]
    R = np.zeros((len(C), 6, 6))
    for i in range(3):  # the 3 world components (rows i*2 + j of C)
        R[:, 2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = R2
    Ms = R @ C @ R
    return scale * np.linalg.eigvalsh(0.5 * (Ms + np.swapaxes(Ms, 1, 2)))[:, -1]
