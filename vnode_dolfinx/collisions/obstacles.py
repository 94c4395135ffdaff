"""Rigid obstacles as signed distance functions, and the contact response on them.

Every obstacle is vectorized over points ``x (n, 3)`` and gives

- ``phi(x, t)`` ``(n,)``: signed distance, negative inside (exact for the analytic
  shapes, trilinear for :class:`SDFGrid`);
- ``normal(x, t)`` ``(n, 3)``: unit outward normal (the gradient of ``phi``; where it
  is not unique, e.g. at a centre or on an axis, a fixed choice);
- ``velocity(x, t)`` ``(n, 3)``: velocity of the obstacle's material at ``x`` (zero
  for static obstacles, the rigid motion for :class:`Moving`).

:func:`contact_response` turns points and velocities into position and velocity
corrections: projection out to ``phi = thickness``, restitution of the approaching
normal relative velocity, Coulomb friction on the tangential one (paper section 6.1,
after Bridson, Fedkiw, Anderson 2002). The obstacles of a scene are collided through
:class:`~vnode_dolfinx.collisions.rigid.RigidCollider`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "Box",
    "Capsule",
    "Cylinder",
    "Moving",
    "Obstacle",
    "Plane",
    "SDFGrid",
    "Sphere",
    "ContactResult",
    "contact_response",
    "contact_response_unchecked",
    "linear_motion",
    "spin_motion",
]

_TINY = 1e-300


# ------------------------------------------------------------------ checks
def _vec(value, name: str, size: int = 3) -> npt.NDArray[np.float64]:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a vector of {size} numbers, got {value!r}") from None
    if a.shape != (size,):
        raise ValueError(f"{name} must have {size} components, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def _unit(value, name: str) -> npt.NDArray[np.float64]:
    a = _vec(value, name)
    n = float(np.linalg.norm(a))
    if n < 1e-300:
        raise ValueError(f"{name} must not be the zero vector")
    return a / n


def _rotation(value, name: str = "rotation") -> npt.NDArray[np.float64]:
    R = np.asarray(value, dtype=np.float64)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise ValueError(f"{name} must be a finite 3x3 matrix, got shape {R.shape}")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise ValueError(f"{name} must be a rotation (orthonormal, determinant +1)")
    return R


def _points(x) -> npt.NDArray[np.float64]:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {a.shape}")
    bad = ~np.isfinite(a).all(axis=1)
    if bad.any():
        raise ValueError(f"point {int(np.flatnonzero(bad)[0])} is NaN or inf")
    return a


def _normalize(v: npt.NDArray[np.float64], fallback: npt.NDArray[np.float64]) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    ok = n > 1e-14 * np.maximum(1.0, np.abs(v).max(axis=1, keepdims=True))
    return np.where(ok, v / np.maximum(n, _TINY), fallback)


def _perpendicular(a: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """A unit vector perpendicular to the unit vector ``a`` (3,)."""
    e = np.eye(3)[int(np.argmin(np.abs(a)))]
    p = np.cross(a, e)
    return p / np.linalg.norm(p)


# ------------------------------------------------------------------ obstacles
class Obstacle:
    """Base class: subclasses implement ``_phi_normal(x) -> (phi (n,), normal (n, 3))``
    of a static shape; :class:`Moving` adds a rigid motion."""

    def _phi_normal(self, x: npt.NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _eval(self, x: npt.NDArray[np.float64], t: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`phi_normal` on checked points (the hot path)."""
        return self._phi_normal(x)

    def _vel(self, x: npt.NDArray[np.float64], t: float) -> npt.NDArray[np.float64]:
        """:meth:`velocity` on checked points."""
        return np.zeros_like(x)

    def phi_normal(self, x: npt.ArrayLike, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """``phi (n,)`` and ``normal (n, 3)`` together (one evaluation)."""
        return self._eval(_points(x), t)

    def phi(self, x: npt.ArrayLike, t: float = 0.0) -> npt.NDArray[np.float64]:
        """``(n,)`` signed distance at time ``t`` (negative inside)."""
        return self.phi_normal(x, t)[0]

    def normal(self, x: npt.ArrayLike, t: float = 0.0) -> npt.NDArray[np.float64]:
        """``(n, 3)`` unit outward normal at time ``t``."""
        return self.phi_normal(x, t)[1]

    def velocity(self, x: npt.ArrayLike, t: float = 0.0) -> npt.NDArray[np.float64]:
        """``(n, 3)`` velocity of the obstacle at ``x`` (static: zero)."""
        return self._vel(_points(x), t)


class Plane(Obstacle):
    """The half space below a plane: ``phi = (x - point) . n``, ``n`` the unit normal
    pointing out of the obstacle (e.g. ``(0, 0, 1)`` for a ground at ``point``)."""

    def __init__(self, point: npt.ArrayLike, normal: npt.ArrayLike):
        self.point = _vec(point, "point")
        self.n = _unit(normal, "normal")

    def _phi_normal(self, x):
        return (x - self.point) @ self.n, np.broadcast_to(self.n, x.shape).copy()


class Sphere(Obstacle):
    """A ball: ``phi = |x - centre| - radius``."""

    def __init__(self, centre: npt.ArrayLike, radius: float):
        self.centre = _vec(centre, "centre")
        self.radius = _positive(radius, "radius")

    def _phi_normal(self, x):
        d = x - self.centre
        r = np.linalg.norm(d, axis=1)
        return r - self.radius, _normalize(d, np.array([0.0, 0.0, 1.0]))


class Box(Obstacle):
    """A box ``lo <= R^T (x - c) + c <= hi`` (``c`` its centre), optionally rotated by
    ``rotation`` (3, 3) about its centre. Exact signed distance, also inside."""

    def __init__(self, lo: npt.ArrayLike, hi: npt.ArrayLike, rotation: npt.ArrayLike | None = None):
        lo, hi = _vec(lo, "lo"), _vec(hi, "hi")
        if (hi <= lo).any():
            i = int(np.flatnonzero(hi <= lo)[0])
            raise ValueError(f"hi must exceed lo on every axis (axis {i}: lo {lo[i]}, hi {hi[i]})")
        self.centre = 0.5 * (lo + hi)
        self.half = 0.5 * (hi - lo)
        self.R = np.eye(3) if rotation is None else _rotation(rotation)

    @classmethod
    def from_centre(
        cls, centre: npt.ArrayLike, half_sizes: npt.ArrayLike, rotation: npt.ArrayLike | None = None
    ) -> Box:
        """A box from its centre and positive half sizes ``(3,)``."""
        c = _vec(centre, "centre")
        h = _vec(half_sizes, "half_sizes")
        if (h <= 0).any():
            raise ValueError(f"half_sizes must be positive, got {h.tolist()}")
        return cls(c - h, c + h, rotation)

    def _phi_normal(self, x):
        p = (x - self.centre) @ self.R  # local coordinates, (n, 3)
        s = np.where(p < 0, -1.0, 1.0)
        q = np.abs(p) - self.half
        out = np.maximum(q, 0.0)
        dist_out = np.linalg.norm(out, axis=1)
        qmax = q.max(axis=1)
        phi = np.where(qmax > 0, dist_out, qmax)
        n_out = out * s / np.maximum(dist_out, _TINY)[:, None]
        n_in = np.eye(3)[np.argmax(q, axis=1)] * s
        n_loc = np.where((qmax > 0)[:, None], n_out, n_in)
        return phi, n_loc @ self.R.T


class Cylinder(Obstacle):
    """A capped cylinder of ``radius`` around the segment ``p0 -> p1`` (flat caps).
    Exact signed distance, also inside."""

    def __init__(self, p0: npt.ArrayLike, p1: npt.ArrayLike, radius: float):
        self.p0, self.p1 = _vec(p0, "p0"), _vec(p1, "p1")
        self.radius = _positive(radius, "radius")
        axis = self.p1 - self.p0
        self.length = float(np.linalg.norm(axis))
        if self.length <= 0:
            raise ValueError("p0 and p1 must differ (a cylinder of zero length)")
        self.axis = axis / self.length
        self._perp = _perpendicular(self.axis)

    def _phi_normal(self, x):
        d = x - self.p0
        h = d @ self.axis
        radial = d - h[:, None] * self.axis
        r = np.linalg.norm(radial, axis=1)
        e_r = _normalize(radial, self._perp)
        half = 0.5 * self.length
        a = h - half  # axial coordinate from the middle
        q = np.column_stack([r - self.radius, np.abs(a) - half])
        s_a = np.where(a < 0, -1.0, 1.0)
        out = np.maximum(q, 0.0)
        dist_out = np.linalg.norm(out, axis=1)
        qmax = q.max(axis=1)
        phi = np.where(qmax > 0, dist_out, qmax)
        w = np.where(
            (qmax > 0)[:, None],
            out / np.maximum(dist_out, _TINY)[:, None],
            np.eye(2)[np.argmax(q, axis=1)],
        )
        n = w[:, :1] * e_r + (w[:, 1] * s_a)[:, None] * self.axis
        return phi, n


class Capsule(Obstacle):
    """All points within ``radius`` of the segment ``p0 -> p1``."""

    def __init__(self, p0: npt.ArrayLike, p1: npt.ArrayLike, radius: float):
        self.p0, self.p1 = _vec(p0, "p0"), _vec(p1, "p1")
        self.radius = _positive(radius, "radius")
        seg = self.p1 - self.p0
        self._len2 = float(seg @ seg)
        self._seg = seg
        self._perp = (
            _perpendicular(seg / np.sqrt(self._len2))
            if self._len2 > 0
            else np.array([0.0, 0.0, 1.0])
        )

    def _phi_normal(self, x):
        d = x - self.p0
        s = np.clip(d @ self._seg / self._len2, 0.0, 1.0) if self._len2 > 0 else np.zeros(len(x))
        v = d - s[:, None] * self._seg
        return np.linalg.norm(v, axis=1) - self.radius, _normalize(v, self._perp)


class SDFGrid(Obstacle):
    """A signed distance sampled on a regular grid, interpolated trilinearly.

    Args:
        origin: ``(3,)`` position of sample ``values[0, 0, 0]``.
        spacing: ``(3,)`` positive grid spacing (or one number).
        values: ``(nx, ny, nz)`` samples, at least 2 per axis, negative inside.

    Outside the grid, ``phi`` is the value at the nearest grid point plus the distance to
    it (the points are outside the obstacle as long as the grid encloses it). The normal
    is the normalized gradient of the interpolant.
    """

    def __init__(
        self, origin: npt.ArrayLike, spacing: npt.ArrayLike | float, values: npt.ArrayLike
    ):
        self.origin = _vec(origin, "origin")
        sp_ = (
            np.broadcast_to(np.asarray(spacing, dtype=np.float64), (3,)).copy()
            if np.ndim(spacing) == 0
            else _vec(spacing, "spacing")
        )
        if not (np.isfinite(sp_).all() and (sp_ > 0).all()):
            raise ValueError(f"spacing must be positive and finite, got {sp_.tolist()}")
        self.spacing = sp_
        v = np.asarray(values, dtype=np.float64)
        if v.ndim != 3 or min(v.shape) < 2:
            raise ValueError(
                f"values must have shape (nx, ny, nz) with at least 2 samples per "
                f"axis, got {v.shape}"
            )
        if not np.isfinite(v).all():
            i = np.argwhere(~np.isfinite(v))[0]
            raise ValueError(f"values has a NaN or inf at sample {tuple(int(j) for j in i)}")
        self.values = v
        self.shape = np.array(v.shape)
        self.upper = self.origin + (self.shape - 1) * self.spacing

    @classmethod
    def from_function(
        cls,
        f: Callable[[np.ndarray], np.ndarray],
        lo: npt.ArrayLike,
        hi: npt.ArrayLike,
        shape: tuple[int, int, int],
    ) -> SDFGrid:
        """Sample ``f(points (n, 3)) -> (n,)`` (e.g. another obstacle's ``phi``) on a grid of
        ``shape`` samples spanning the box ``[lo, hi]``."""
        lo, hi = _vec(lo, "lo"), _vec(hi, "hi")
        shape = tuple(int(s) for s in shape)
        if len(shape) != 3 or min(shape) < 2:
            raise ValueError(f"shape must be 3 numbers >= 2, got {shape}")
        if (hi <= lo).any():
            raise ValueError("hi must exceed lo on every axis")
        axes = [np.linspace(lo[i], hi[i], shape[i]) for i in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        vals = np.asarray(f(pts), dtype=np.float64).reshape(shape)
        return cls(lo, (hi - lo) / (np.array(shape) - 1), vals)

    def _phi_normal(self, x):
        xc = np.clip(x, self.origin, self.upper)
        g = (xc - self.origin) / self.spacing
        i0 = np.clip(np.floor(g).astype(np.int64), 0, self.shape - 2)
        f = g - i0  # (n, 3) in [0, 1]
        V = self.values
        i, j, k = i0[:, 0], i0[:, 1], i0[:, 2]
        c = np.empty((len(x), 2, 2, 2))
        for a in (0, 1):
            for b in (0, 1):
                for d in (0, 1):
                    c[:, a, b, d] = V[i + a, j + b, k + d]
        fx, fy, fz = f[:, 0:1, None], f[:, 1:2], f[:, 2]
        cx = c[:, 0] * (1 - fx) + c[:, 1] * fx  # (n, 2, 2)
        cxy = cx[:, 0] * (1 - fy) + cx[:, 1] * fy  # (n, 2)
        phi = cxy[:, 0] * (1 - fz) + cxy[:, 1] * fz
        # gradient of the trilinear interpolant
        dx_ = c[:, 1] - c[:, 0]  # (n, 2, 2) over (y, z)
        dxy = dx_[:, 0] * (1 - fy) + dx_[:, 1] * fy
        gx = dxy[:, 0] * (1 - fz) + dxy[:, 1] * fz
        dy_ = cx[:, 1] - cx[:, 0]  # (n, 2) over z
        gy = dy_[:, 0] * (1 - fz) + dy_[:, 1] * fz
        gz = cxy[:, 1] - cxy[:, 0]
        grad = np.column_stack([gx, gy, gz]) / self.spacing
        n = _normalize(grad, np.array([0.0, 0.0, 1.0]))
        off = x - xc
        dist = np.linalg.norm(off, axis=1)
        outside = dist > 0
        if outside.any():
            phi = phi + dist
            n = np.where(outside[:, None], _normalize(off + dist[:, None] * n, n), n)
        return phi, n


# ------------------------------------------------------------------ motion
Motion = Callable[[float], tuple]


def linear_motion(velocity: npt.ArrayLike, offset: npt.ArrayLike = (0.0, 0.0, 0.0)) -> Motion:
    """A translation ``c(t) = offset + velocity t`` (no rotation), exact velocity."""
    vel, off = _vec(velocity, "velocity"), _vec(offset, "offset")

    def motion(t: float):
        return np.eye(3), off + vel * t, np.zeros(3), vel

    return motion


def spin_motion(
    centre: npt.ArrayLike,
    axis: npt.ArrayLike,
    rate: float,
    velocity: npt.ArrayLike = (0.0, 0.0, 0.0),
) -> Motion:
    """A rotation by ``rate t`` [rad] about ``axis`` through ``centre`` (which itself moves
    with ``velocity``); the obstacle is given in its position at ``t = 0``."""
    c0, a = _vec(centre, "centre"), _unit(axis, "axis")
    vel = _vec(velocity, "velocity")
    w = float(rate)
    if not np.isfinite(w):
        raise ValueError(f"rate must be finite, got {rate!r}")
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])

    def motion(t: float):
        th = w * t
        R = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)
        c = c0 + vel * t
        # x = R (X - c0) + c: translation part c - R c0
        return R, c - R @ c0, w * a, vel, c

    return motion


class Moving(Obstacle):
    """A rigid, kinematic obstacle: ``obstacle`` (given at its rest placement) moved by
    ``motion(t)``.

    ``motion(t)`` returns ``(R, d)`` (rotation ``(3, 3)``, translation ``(3,)``: the
    placement ``x = R X + d``), or ``(R, d, omega, vel)`` or ``(R, d, omega, vel, c)``
    with the angular velocity, the velocity of the point ``c`` (default ``d``): then the
    obstacle's velocity is exact, ``vel + omega x (x - c)``. With two values it is a
    central difference over ``fd_step`` [s]. See :func:`linear_motion`,
    :func:`spin_motion`.
    """

    def __init__(self, obstacle: Obstacle, motion: Motion, fd_step: float = 1e-6):
        if not isinstance(obstacle, Obstacle):
            raise ValueError(f"obstacle must be an Obstacle, got {type(obstacle).__name__}")
        if not callable(motion):
            raise ValueError("motion must be a callable t -> (R, d[, omega, vel[, c]])")
        self.obstacle = obstacle
        self.motion = motion
        self.fd_step = _positive(fd_step, "fd_step")
        self._cache: dict = {}
        self._placement(0.0)

    def _placement(self, t: float):
        t = float(t)
        hit = self._cache.get(t)
        if hit is not None:
            return hit
        out = self.motion(t)
        if not isinstance(out, tuple) or len(out) not in (2, 4, 5):
            raise ValueError(
                "motion(t) must return (R, d), (R, d, omega, vel) or (R, d, omega, vel, c)"
            )
        R = _rotation(out[0], "the rotation of motion(t)")
        d = _vec(out[1], "the translation of motion(t)")
        if len(out) >= 4:
            w = _vec(out[2], "omega of motion(t)")
            vel = _vec(out[3], "vel of motion(t)")
            c = d if len(out) == 4 else _vec(out[4], "c of motion(t)")
            out = (R, d, w, vel, c)
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[t] = (R, d, out)
        return R, d, out

    def _eval(self, x, t):
        R, d, _ = self._placement(t)
        phi, n = self.obstacle._eval((x - d) @ R, t)
        return phi, n @ R.T

    def _vel(self, x, t):
        R, d, out = self._placement(t)
        if len(out) == 5:
            v = out[3] + np.cross(out[2], x - out[4])
        else:
            h = self.fd_step
            Rp, dp, _ = self._placement(t + h)
            Rm, dm, _ = self._placement(t - h)
            X = (x - d) @ R
            v = (X @ Rp.T + dp - (X @ Rm.T + dm)) / (2 * h)
        inner = self.obstacle._vel((x - d) @ R, t)
        return v + inner @ R.T


# ------------------------------------------------------------------ response
@dataclass(frozen=True)
class ContactResult:
    """Corrections of one contact pass.

    Attributes:
        dx: ``(n, 3)`` position corrections (zero where no contact).
        dv: ``(n, 3)`` velocity corrections.
        hit: ``(n,)`` points that were inside ``phi < thickness``.
        phi: ``(n,)`` signed distance before the correction.
    """

    dx: npt.NDArray[np.float64]
    dv: npt.NDArray[np.float64]
    hit: npt.NDArray[np.bool_]
    phi: npt.NDArray[np.float64]


def contact_response(
    obstacle: Obstacle,
    x: npt.ArrayLike,
    v: npt.ArrayLike,
    t: float = 0.0,
    *,
    thickness: float = 0.0,
    friction: float = 0.0,
    restitution: float = 0.0,
    iterations: int = 8,
    tol_x: float = 0.0,
    tol_v: float = 0.0,
) -> ContactResult:
    """Project points out of an obstacle and respond with restitution and friction.

    For points with ``phi < thickness - tol_x``: the position moves along the normal to
    ``phi = thickness`` (repeated up to ``iterations`` times for non-exact distances);
    the relative velocity ``v_rel = v - v_obstacle`` splits into ``v_n = (v_rel . n) n``
    and ``v_t``; if approaching (``v_rel . n < -tol_v``) the normal part becomes
    ``-restitution v_n`` (a change ``dv_n``), and the tangential part shrinks by
    ``friction |dv_n|``, clamped at zero (Coulomb).

    Args:
        x, v: ``(n, 3)`` positions and velocities.
        tol_x, tol_v: dead bands [m], [m/s]: penetrations and approach speeds below them
            are not corrected. A point just projected sits at ``phi = thickness`` up to
            round-off; the bands keep such round-off from deciding whether it collides
            again (which would make results depend on the rounding, and so on the
            number of ranks).

    Returns:
        :class:`ContactResult`.
    """
    for name, val in (
        ("thickness", thickness),
        ("friction", friction),
        ("restitution", restitution),
        ("tol_x", tol_x),
        ("tol_v", tol_v),
    ):
        if not (np.isfinite(val) and val >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")
    if restitution > 1:
        raise ValueError(f"restitution must lie in [0, 1], got {restitution!r}")
    x = _points(x)
    v = np.asarray(v, dtype=np.float64)
    if v.shape != x.shape:
        raise ValueError(f"velocities must have the shape of the points {x.shape}, got {v.shape}")
    return contact_response_unchecked(
        obstacle,
        x,
        v,
        float(t),
        float(thickness),
        float(friction),
        float(restitution),
        int(iterations),
        float(tol_x),
        float(tol_v),
    )


def contact_response_unchecked(
    obstacle: Obstacle,
    x: npt.NDArray[np.float64],
    v: npt.NDArray[np.float64],
    t: float,
    thickness: float,
    friction: float,
    restitution: float,
    iterations: int,
    tol_x: float,
    tol_v: float,
) -> ContactResult:
    """:func:`contact_response` without its argument checks, all arguments positional:
    the hot path of callers that checked them once (``RigidCollider``).

    ``x``, ``v`` must be ``(n, 3)`` float64 arrays and the scalars valid as
    :func:`contact_response` requires.
    """
    phi, n = obstacle._eval(x, t)
    hit = phi < thickness - tol_x
    dx = np.zeros_like(x)
    dv = np.zeros_like(x)
    idx = np.flatnonzero(hit)
    if not len(idx):
        return ContactResult(dx, dv, hit, phi)
    xi, ph, ni = x[idx].copy(), phi[idx], n[idx]
    slope = np.ones(len(idx))  # d phi / d s along the normal: 1 for exact distances
    tol = 1e-12 * max(1.0, thickness)
    for _ in range(max(1, int(iterations))):
        step = (thickness - ph) / slope
        xi = xi + step[:, None] * ni
        ph_new, ni = obstacle._eval(xi, t)
        moved = np.abs(step) > 0
        slope = np.where(
            moved, np.clip((ph_new - ph) / np.where(moved, step, 1.0), 0.2, 5.0), slope
        )
        ph = ph_new
        if (ph >= thickness - tol).all():
            break
    dx[idx] = xi - x[idx]
    nrm = ni  # the normal at the projected points
    vrel = v[idx] - obstacle._vel(xi, t)
    vn = np.einsum("ij,ij->i", vrel, nrm)
    appr = vn < -tol_v
    dvn = np.where(appr, -(1.0 + restitution) * vn, 0.0)  # >= 0
    vt = vrel - vn[:, None] * nrm
    vt_len = np.linalg.norm(vt, axis=1)
    scale = np.where(
        vt_len > 0, np.maximum(0.0, 1.0 - friction * dvn / np.maximum(vt_len, _TINY)), 1.0
    )
    dv[idx] = dvn[:, None] * nrm + (scale - 1.0)[:, None] * vt
    return ContactResult(dx, dv, hit, phi)
