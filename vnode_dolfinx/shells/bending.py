"""Discrete bending of triangle surfaces: hinge angles, energy, gradient, Hessian (NumPy).

A *hinge* is a pair of triangles sharing an edge. Its four nodes are numbered

    x0, x1: the shared edge, traversed x0 -> x1 by triangle A = (x0, x1, x2);
    x2: the flap of triangle A;  x3: the flap of triangle B = (x1, x0, x3),

so two consistently oriented triangles traverse their common edge in opposite
directions. With ``e = x1 - x0``, ``a = x2 - x0``, ``b = x3 - x0`` and the (unnormalised)
normals ``nA = e x a``, ``nB = b x e``, the signed dihedral angle is

    theta = atan2((nA x nB) . e / |e|, nA . nB)      in (-pi, pi],

zero for a flat hinge, invariant under rigid motions. The energy of a hinge is the
discrete-shell energy of Grinspun et al. 2003 (the conservative counterpart of the
bending force of Bridson et al. 2003, whose magnitude also grows with the angle and
with ``|e|^2 / (|nA| + |nB|)`` and acts along the same bending mode ``grad theta``):

    E_h = k_h (theta - theta_rest)^2,   k_h = k_b w_h |e_rest|^2 / (2 (A_A + A_B)),

with ``k_b`` the bending stiffness [J], ``w_h`` a weight (mass rule, see
:mod:`vnode_dolfinx.shells.mechanics`) and ``A_A, A_B`` the rest areas. The factor
1/2 makes ``k_b = D`` (the plate rigidity) reproduce the plate's energy ``D/2 kappa^2``
per area of a cylindrical bend on an equilateral mesh (tests/shells). Gradient and
Hessian of ``theta`` are exact: they are propagated through the formula above by a
small second-order forward differentiation over the 9 relative coordinates
``(e, a, b)``, vectorized over hinges (no per-hinge Python loop).

Arrays: ``x`` has shape ``(num_hinges, 4, 3)``; gradients ``(num_hinges, 12)`` and
Hessians ``(num_hinges, 12, 12)`` follow the node order above, 3 components per node.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "bending_energy",
    "bending_force_and_hessian",
    "dihedral_angle",
    "dihedral_angle_derivatives",
    "hinge_stiffness",
    "plastic_rest_angle",
]

FloatArray = npt.NDArray[np.float64]


class _Jet:
    """A scalar per hinge with its gradient ``(n, m)`` and Hessian ``(n, m, m)``."""

    __slots__ = ("g", "h", "v")

    def __init__(self, v: FloatArray, g: FloatArray, h: FloatArray | None):
        self.v, self.g, self.h = v, g, h

    def __add__(self, o: _Jet) -> _Jet:
        return _Jet(self.v + o.v, self.g + o.g, _hadd(self.h, o.h))

    def __sub__(self, o: _Jet) -> _Jet:
        return _Jet(self.v - o.v, self.g - o.g, _hadd(self.h, None if o.h is None else -o.h))

    def __mul__(self, o: _Jet) -> _Jet:
        ga, gb = self.g, o.g
        h = np.einsum("ni,nj->nij", ga, gb)
        h += np.swapaxes(h, 1, 2)
        if self.h is not None:
            h += o.v[:, None, None] * self.h
        if o.h is not None:
            h += self.v[:, None, None] * o.h
        return _Jet(self.v * o.v, self.v[:, None] * gb + o.v[:, None] * ga, h)


def _hadd(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def _unary(x: _Jet, f: FloatArray, df: FloatArray, ddf: FloatArray) -> _Jet:
    h = ddf[:, None, None] * np.einsum("ni,nj->nij", x.g, x.g)
    if x.h is not None:
        h += df[:, None, None] * x.h
    return _Jet(f, df[:, None] * x.g, h)


def _cross(p: list[_Jet], q: list[_Jet]) -> list[_Jet]:
    return [p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]]


def _dot(p: list[_Jet], q: list[_Jet]) -> _Jet:
    return p[0] * q[0] + p[1] * q[1] + p[2] * q[2]


# relative coordinates (e, a, b) = (x1 - x0, x2 - x0, x3 - x0) as a (9, 12) linear map
_L = np.zeros((9, 12))
for _k in range(3):
    for _i in range(3):
        _L[3 * _k + _i, 3 * (_k + 1) + _i] = 1.0
        _L[3 * _k + _i, _i] = -1.0


def _check_x(x: npt.ArrayLike) -> FloatArray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 3 or x.shape[1:] != (4, 3):
        raise ValueError(f"hinge positions must have shape (num_hinges, 4, 3), got {x.shape}")
    return x


def dihedral_angle(x: npt.ArrayLike) -> FloatArray:
    """Signed dihedral angle of each hinge.

    Args:
        x: ``(num_hinges, 4, 3)`` node positions (order: edge x0, x1; flaps x2, x3).

    Returns:
        ``(num_hinges,)`` angles in ``(-pi, pi]`` [rad], 0 for a flat hinge.
    """
    x = _check_x(x)
    e, a, b = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]
    nA, nB = np.cross(e, a), np.cross(b, e)
    le = np.linalg.norm(e, axis=1)
    s = np.einsum("ni,ni->n", np.cross(nA, nB), e) / np.where(le > 0, le, 1.0)
    return np.arctan2(s, np.einsum("ni,ni->n", nA, nB))


def dihedral_angle_derivatives(
    x: npt.ArrayLike, hessian: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Angle, its gradient and (optionally) its Hessian with respect to the 12 node
    coordinates.

    Args:
        x: ``(num_hinges, 4, 3)`` node positions.
        hessian: also return the Hessian.

    Returns:
        ``theta (n,)``, ``grad (n, 12)``, ``hess (n, 12, 12)`` or None.
    """
    x = _check_x(x)
    if not hessian:
        return _angle_gradient(x)
    n = x.shape[0]
    rel = np.concatenate([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]], axis=1)
    eye = np.eye(9)
    var = [_Jet(rel[:, i], np.broadcast_to(eye[i], (n, 9)).copy(), None) for i in range(9)]
    e, a, b = var[0:3], var[3:6], var[6:9]
    nA, nB = _cross(e, a), _cross(b, e)
    c = _dot(nA, nB)
    m = _dot(_cross(nA, nB), e)
    ee = _dot(e, e)
    le = np.sqrt(ee.v)
    inv_le = _unary(ee, 1.0 / le, -0.5 / le**3, 0.75 / le**5)
    s = m * inv_le
    r2 = s.v**2 + c.v**2
    th_s, th_c = c.v / r2, -s.v / r2
    th_ss, th_cc, th_sc = -2 * s.v * c.v / r2**2, 2 * s.v * c.v / r2**2, (s.v**2 - c.v**2) / r2**2
    g9 = th_s[:, None] * s.g + th_c[:, None] * c.g
    h9 = (
        th_s[:, None, None] * s.h
        + th_c[:, None, None] * c.h
        + th_ss[:, None, None] * np.einsum("ni,nj->nij", s.g, s.g)
        + th_cc[:, None, None] * np.einsum("ni,nj->nij", c.g, c.g)
        + th_sc[:, None, None]
        * (np.einsum("ni,nj->nij", s.g, c.g) + np.einsum("ni,nj->nij", c.g, s.g))
    )
    theta = np.arctan2(s.v, c.v)
    return theta, g9 @ _L, np.einsum("ia,nij,jb->nab", _L, h9, _L, optimize=True)


def _angle_gradient(x: FloatArray) -> tuple[FloatArray, FloatArray, None]:
    """Closed-form gradient of the angle: the bending modes of Bridson et al. 2003,
    ``d theta/d x2 = -|e| nA / |nA|^2``, ``d theta/d x3 = -|e| nB / |nB|^2``, the edge
    nodes from the flaps' projections on the edge and translation invariance."""
    xt = np.ascontiguousarray(x.transpose(1, 2, 0))  # (4 nodes, 3, n): contiguous rows
    x0 = xt[0]
    e, a, b = xt[1] - x0, xt[2] - x0, xt[3] - x0
    nA, nB = _cross3(e, a), _cross3(b, e)
    ee = _dot3(e, e)
    le = np.sqrt(ee)
    d2 = nA * -(le / _dot3(nA, nA))
    d3 = nB * -(le / _dot3(nB, nB))
    # edge nodes: projections of the flaps on the edge (translation invariance fixes x0)
    d1 = -(d2 * (_dot3(a, e) / ee) + d3 * (_dot3(b, e) / ee))
    d0 = -(d1 + d2 + d3)
    g = np.concatenate([d0, d1, d2, d3], axis=0).T  # (n, 12)
    # the angle from the same normals (as dihedral_angle)
    sgn = _dot3(_cross3(nA, nB), e) / np.where(le > 0, le, 1.0)
    return np.arctan2(sgn, _dot3(nA, nB)), g, None


def _cross3(p: FloatArray, q: FloatArray) -> FloatArray:
    """Cross product of ``(3, n)`` arrays (component rows; contiguous, faster than
    ``np.cross`` on ``(n, 3)``)."""
    return np.stack(
        [p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]]
    )


def _dot3(p: FloatArray, q: FloatArray) -> FloatArray:
    """Dot product of ``(3, n)`` arrays, ``(n,)``."""
    return p[0] * q[0] + p[1] * q[1] + p[2] * q[2]


def hinge_stiffness(
    X: npt.ArrayLike, bending_stiffness: npt.ArrayLike, weight: npt.ArrayLike = 1.0
) -> FloatArray:
    """``k_h = k_b w_h |e|^2 / (2 (A_A + A_B))`` from rest positions.

    Args:
        X: ``(num_hinges, 4, 3)`` rest positions.
        bending_stiffness: ``k_b`` [J], scalar or ``(num_hinges,)``.
        weight: ``w_h``, scalar or ``(num_hinges,)``.

    Returns:
        ``(num_hinges,)`` [J/rad^2].
    """
    X = _check_x(X)
    e = X[:, 1] - X[:, 0]
    aA = 0.5 * np.linalg.norm(np.cross(e, X[:, 2] - X[:, 0]), axis=1)
    aB = 0.5 * np.linalg.norm(np.cross(X[:, 3] - X[:, 0], e), axis=1)
    ee = np.einsum("ni,ni->n", e, e)
    return 0.5 * np.asarray(bending_stiffness) * np.asarray(weight) * ee / (aA + aB)


def _wrap(a: FloatArray) -> FloatArray:
    """Angle differences wrapped to ``(-pi, pi]``."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def bending_energy(x: npt.ArrayLike, k: npt.ArrayLike, theta_rest: npt.ArrayLike) -> FloatArray:
    """``k (theta - theta_rest)^2`` per hinge, ``(num_hinges,)`` [J]."""
    d = _wrap(dihedral_angle(x) - np.asarray(theta_rest))
    return np.asarray(k) * d * d


def bending_force_and_hessian(
    x: npt.ArrayLike,
    k: npt.ArrayLike,
    theta_rest: npt.ArrayLike,
    hessian: bool = True,
    definite: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Energy, gradient and Hessian of ``k (theta - theta_rest)^2`` per hinge.

    Args:
        x: ``(num_hinges, 4, 3)`` positions.
        k: ``(num_hinges,)`` hinge stiffness (:func:`hinge_stiffness`).
        theta_rest: ``(num_hinges,)`` rest angles [rad].
        hessian: also the Hessian.
        definite: project each ``12 x 12`` Hessian to positive semi-definite (clamps
            the negative eigenvalues of ``2 k (theta - theta_rest) d2theta``).

    Returns:
        ``energy (n,)``, ``grad (n, 12)`` (the internal force ``dE/dx``), ``hess
        (n, 12, 12)`` or None.
    """
    k = np.asarray(k, dtype=np.float64)
    theta, g, H = dihedral_angle_derivatives(x, hessian)
    d = _wrap(theta - np.asarray(theta_rest))
    energy = k * d * d
    grad = (2 * k * d)[:, None] * g
    if not hessian:
        return energy, grad, None
    hess = (2 * k)[:, None, None] * (np.einsum("ni,nj->nij", g, g) + d[:, None, None] * H)
    if definite and len(hess):
        w, Q = np.linalg.eigh(hess)
        hess = (Q * np.maximum(w, 0.0)[:, None, :]) @ np.swapaxes(Q, 1, 2)
    return energy, grad, hess


def plastic_rest_angle(
    theta: npt.ArrayLike, theta_rest: npt.ArrayLike, yield_angle: float
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Perfectly plastic hinges: the rest angle follows the angle past ``yield_angle``.

    ``theta_rest <- theta - yield_angle sign(theta - theta_rest)`` where
    ``|theta - theta_rest| > yield_angle``, else unchanged.

    Returns:
        ``(new_rest (n,), yielded (n,) bool)``.
    """
    theta = np.asarray(theta, dtype=np.float64)
    rest = np.asarray(theta_rest, dtype=np.float64)
    d = _wrap(theta - rest)
    yielded = np.abs(d) > yield_angle
    new = np.where(yielded, _wrap(theta - yield_angle * np.sign(d)), rest)
    return new, yielded
