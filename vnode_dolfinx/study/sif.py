"""Stress intensity factors from the domain interaction integral, on cut meshes.

The displacement ``u`` is P1 on the simulation mesh of a
:class:`~vnode_dolfinx.bridge.cutbody.CutBody`: a replica of a cut element carries
the field of one side of the crack, and its material is the union of sub-simplices
given by ``topology.cell_material`` (see :mod:`vnode_dolfinx.core.tables`). The
domain integrals below are evaluated over that material exactly (quadrature on each
material sub-simplex), so the same code serves embedded cracks (cut elements) and
conforming crack meshes (no cut: every replica is a whole element).

Domain form of the interaction integral around a tip, in the tip frame
(``x1`` ahead of the crack, ``x2`` normal to it; Yau, Wang, Corten 1980; Moran and
Shih 1987):

.. math::

    I = \\int_A \\left(\\sigma_{ij} u^{aux}_{i,1} + \\sigma^{aux}_{ij} u_{i,1}
        - \\sigma_{ik} \\varepsilon^{aux}_{ik} \\delta_{1j}\\right) q_{,j} \\, dA,
    \\qquad K = \\tfrac12 E' I,

with the Williams near-tip field of unit ``K_I`` (or ``K_II``) as the auxiliary
field, ``q = 1`` near the tip and ``0`` outside a disc of radius ``R``, smooth in the
ring between. ``E' = E`` (plane stress) or ``E / (1 - nu^2)`` (plane strain). The same
integral with the actual field twice (halved) is the J-integral, ``G = J``.

In 3D the crack front is sampled at stations; at each station the auxiliary field
is the plane-strain Williams field in the frozen frame of the front point, ``q`` is
localised in a tube around the front (``q = q_r(r) q_s(s)``), and the integral is
divided by ``int_front q (e_1 . n) ds`` (the G-theta normalisation; Nikishkov and
Atluri 1987). The curvature of the front adds an error of order ``R / rho`` (front
radius ``rho``), not corrected here.

All functions are collective over the body's communicator; every rank sums the
cells it owns and the sums are reduced, so results do not depend on the number of
ranks beyond round-off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

import dolfinx

from vnode_dolfinx import _compat
from vnode_dolfinx.core.quadrature import material_simplices, simplex_quadrature, simplex_rule
from vnode_dolfinx.physics.materials import lame_parameters

__all__ = [
    "CellFields",
    "MaterialQuadrature",
    "TipResult",
    "branch_angle",
    "center_crack_F",
    "circular_front_J",
    "circular_front_sif",
    "effective_modulus",
    "kolosov",
    "cell_fields",
    "front_interaction_integral",
    "interaction_integral",
    "material_quadrature",
    "body_material_simplices",
    "penny_K",
    "penny_shear_K",
    "q_function",
    "sent_F",
    "tip_frame",
    "williams_fields",
]

Array = npt.NDArray[np.float64]


# ------------------------------------------------------------------ handbook
def sent_F(a_over_w: npt.ArrayLike, formula: str = "tada") -> Array:
    """Geometry factor of the single edge notched tension strip, ``K = sigma sqrt(pi a) F``.

    Args:
        a_over_w: crack length over width, any shape.
        formula: ``"tada"`` (about 0.5 % for any a/W) or ``"brown_srawley"`` (the
            polynomial, a/W <= 0.6).

    Returns:
        ``F`` with the shape of ``a_over_w``.
    """
    r = np.asarray(a_over_w, dtype=np.float64)
    if formula == "tada":
        b = np.pi * r / 2
        return (
            np.sqrt(2 / (np.pi * r) * np.tan(b))
            * (0.752 + 2.02 * r + 0.37 * (1 - np.sin(b)) ** 3)
            / np.cos(b)
        )
    if formula == "brown_srawley":
        return 1.12 - 0.231 * r + 10.55 * r**2 - 21.72 * r**3 + 30.39 * r**4
    raise ValueError(f"formula must be 'tada' or 'brown_srawley', got {formula!r}")


def center_crack_F(two_a_over_w: npt.ArrayLike) -> Array:
    """Geometry factor of a centre crack of length ``2a`` in a strip of width ``W``
    (Tada/Feddersen), ``K = sigma sqrt(pi a) F``, ``l = 2a/W``."""
    ell = np.asarray(two_a_over_w, dtype=np.float64)
    return (1 - 0.025 * ell**2 + 0.06 * ell**4) * np.sqrt(1 / np.cos(np.pi * ell / 2))


def penny_K(sigma: float, a: float) -> float:
    """``K_I = 2 sigma sqrt(a / pi)`` of a penny-shaped crack of radius ``a`` in an
    infinite solid under remote tension ``sigma`` normal to it."""
    return 2.0 * sigma * np.sqrt(a / np.pi)


# ---------------------------------------------------------------- elasticity
def effective_modulus(E: float, nu: float, plane_stress: bool = False) -> float:
    """``E'`` of ``G = K^2 / E'``: ``E`` (plane stress) or ``E / (1 - nu^2)``."""
    return E if plane_stress else E / (1.0 - nu**2)


def kolosov(nu: float, plane_stress: bool = False) -> float:
    """Kolosov constant ``kappa``: ``3 - 4 nu`` (plane strain) or ``(3 - nu)/(1 + nu)``."""
    return (3.0 - nu) / (1.0 + nu) if plane_stress else 3.0 - 4.0 * nu


def _hooke(grad: Array, mu: float, lam: float) -> tuple[Array, Array]:
    """Strain and stress of displacement gradients ``(..., g, g)``."""
    eps = 0.5 * (grad + np.swapaxes(grad, -1, -2))
    tr = np.trace(eps, axis1=-2, axis2=-1)
    sig = 2 * mu * eps + lam * tr[..., None, None] * np.eye(grad.shape[-1])
    return eps, sig


def williams_fields(
    xi: Array,
    mode: int,
    E: float,
    nu: float,
    plane_stress: bool = False,
    theta: Array | None = None,
    gdim: int = 2,
) -> tuple[Array, Array, Array]:
    """The Williams near-tip field of unit ``K_I`` (``mode=1``) or ``K_II`` (``mode=2``).

    Args:
        xi: ``(..., 2+)`` points in the tip frame (``xi[..., 0]`` ahead of the tip,
            ``xi[..., 1]`` normal to the crack; further components are ignored).
        mode: 1 or 2.
        E, nu: elastic constants.
        plane_stress: 2D plane stress instead of plane strain (ignored in 3D, where
            the front is locally in plane strain).
        theta: ``(...)`` polar angles to use instead of ``atan2(xi_2, xi_1)`` (to
            pick the branch of the angle on one side of the crack).
        gdim: 2, or 3 for a 3D field (``u_3 = 0``, ``sigma_33 = nu (sigma_11 +
            sigma_22)``).

    Returns:
        ``u (..., gdim)``, ``grad u (..., gdim, gdim)`` (``[i, j] = du_i/dx_j``) and
        ``sigma (..., gdim, gdim)``, in the tip frame.
    """
    ps = plane_stress and gdim == 2
    mu, lam = (float(p) for p in lame_parameters(E, nu, ps))
    kap = kolosov(nu, ps)
    x1, x2 = xi[..., 0], xi[..., 1]
    r = np.hypot(x1, x2)
    th = np.arctan2(x2, x1) if theta is None else theta
    h = 0.5 * th
    s, c = np.sin(h), np.cos(h)
    if mode == 1:
        f1 = c * (kap - 1 + 2 * s**2)
        f2 = s * (kap + 1 - 2 * c**2)
        d1 = 0.5 * (-(kap - 1) * s - 2 * s**3 + 4 * c**2 * s)
        d2 = 0.5 * ((kap + 1) * c - 2 * c**3 + 4 * s**2 * c)
    elif mode == 2:
        f1 = s * (kap + 1 + 2 * c**2)
        f2 = -c * (kap - 1 - 2 * s**2)
        d1 = 0.5 * ((kap + 1) * c + 2 * c**3 - 4 * s**2 * c)
        d2 = 0.5 * ((kap - 1) * s - 2 * s**3 + 4 * c**2 * s)
    else:
        raise ValueError(f"mode must be 1 or 2, got {mode!r}")
    amp = 1.0 / (2 * mu * np.sqrt(2 * np.pi))
    sr = np.sqrt(r)
    u = np.zeros(xi.shape[:-1] + (gdim,))
    u[..., 0] = amp * sr * f1
    u[..., 1] = amp * sr * f2
    ur = np.stack([f1, f2], axis=-1) * (amp / (2 * sr))[..., None]  # du/dr
    ut = np.stack([d1, d2], axis=-1) * (amp / sr)[..., None]  # (1/r) du/dtheta
    ct, st = np.cos(th)[..., None], np.sin(th)[..., None]
    grad = np.zeros(xi.shape[:-1] + (gdim, gdim))
    grad[..., :2, 0] = ct * ur - st * ut
    grad[..., :2, 1] = st * ur + ct * ut
    _, sig = _hooke(grad, mu, lam)
    return u, grad, sig


# ----------------------------------------------------------------- quadrature
@dataclass(frozen=True)
class MaterialQuadrature:
    """Quadrature over the material of owned simulation cells (this rank), as flat
    arrays of points.

    Attributes:
        cells: ``(m,)`` local dolfinx cells (owned).
        points: ``(P, gdim)`` quadrature points.
        weights: ``(P,)`` weights.
        owner: ``(P,)`` position in ``cells`` of the cell each point belongs to.
        centroid: ``(m, gdim)`` centroid of each cell's material.
    """

    cells: npt.NDArray[np.int32]
    points: Array
    weights: Array
    owner: npt.NDArray[np.int64]
    centroid: Array


def material_quadrature(body, cells: npt.ArrayLike, n: int = 3) -> MaterialQuadrature:
    """Quadrature over the material part of simulation cells, exact for the material
    geometry: the rule of :func:`~vnode_dolfinx.core.quadrature.simplex_rule` on every
    simplex of :func:`body_material_simplices`.

    Args:
        body: a :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        cells: ``(m,)`` local (owned) dolfinx cells of ``body.mesh``.
        n: points per direction of the rule on each (sub-)simplex.

    Returns:
        The quadrature (rank-local).
    """
    cells = np.asarray(cells, dtype=np.int32)
    simp, own = body_material_simplices(body, cells)
    points, weights, owner, centroid = simplex_quadrature(simp, own, len(cells), n)
    return MaterialQuadrature(
        cells=cells, points=points, weights=weights, owner=owner, centroid=centroid
    )


def body_material_simplices(body, cells: npt.ArrayLike) -> tuple[Array, npt.NDArray[np.int64]]:
    """:func:`~vnode_dolfinx.core.quadrature.material_simplices` of dolfinx cells.

    Args:
        body: a :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        cells: ``(m,)`` local (owned) dolfinx cells of ``body.mesh``.

    Returns:
        ``simplices (S, k, gdim)`` (corner positions) and ``owner (S,)``, the position
        in ``cells`` of the cell each simplex belongs to.
    """
    rep = body.cell_replica[np.asarray(cells, dtype=np.int32)]
    return material_simplices(body.local.parent, body.state, body.topology, rep)


@dataclass(frozen=True)
class CellFields:
    """Displacement gradient and stress of a P1 solution, constant per cell.

    Attributes:
        cells: ``(m,)`` local dolfinx cells.
        grad: ``(m, gdim, gdim)`` ``du_i/dx_j``.
        sigma: ``(m, gdim, gdim)`` stress [Pa].
    """

    cells: npt.NDArray[np.int32]
    grad: Array
    sigma: Array


def cell_fields(
    u: dolfinx.fem.Function, cells: npt.ArrayLike, E: float, nu: float, plane_stress: bool = False
) -> CellFields:
    """Per-cell gradient and stress of a P1 vector Function (rank-local).

    Args:
        u: P1 displacement on ``body.mesh``.
        cells: ``(m,)`` local dolfinx cells.
        E, nu: elastic constants; ``plane_stress`` for 2D plane stress.

    Returns:
        The fields (gradients from the dof coordinates, so no assumption on the
        vertex order of cells).
    """
    cells = np.asarray(cells, dtype=np.int32)
    V = u.function_space
    gdim = V.mesh.geometry.dim
    dofs = _compat.dofmap_array(V)[cells]  # (m, k)
    xd = V.tabulate_dof_coordinates()[:, :gdim]
    X = xd[dofs]  # (m, k, gdim)
    U = u.x.array.reshape(-1, gdim)[dofs]  # (m, k, gdim)
    B = X[:, 1:, :] - X[:, :1, :]  # (m, tdim, gdim), rows = edge vectors
    dU = U[:, 1:, :] - U[:, :1, :]
    gradT = np.linalg.solve(B, dU)  # B grad^T = dU
    grad = np.swapaxes(gradT, 1, 2)
    mu, lam = (float(p) for p in lame_parameters(E, nu, plane_stress and gdim == 2))
    _, sig = _hooke(grad, mu, lam)
    return CellFields(cells=cells, grad=grad, sigma=sig)


# ------------------------------------------------------------- tip geometry
def tip_frame(direction: npt.ArrayLike, normal: npt.ArrayLike | None = None) -> Array:
    """Rotation ``R`` (rows ``e1, e2[, e3]``) of a tip frame.

    Args:
        direction: ``(gdim,)`` direction of crack growth (``e1``).
        normal: ``(3,)`` crack plane normal (3D only, ``e2``).

    Returns:
        ``(gdim, gdim)`` orthonormal, ``xi = R (x - tip)``.
    """
    e1 = np.asarray(direction, dtype=np.float64)
    e1 = e1 / np.linalg.norm(e1)
    if len(e1) == 2:
        return np.array([e1, [-e1[1], e1[0]]])
    n = np.asarray(normal, dtype=np.float64)
    e2 = n - (n @ e1) * e1
    e2 /= np.linalg.norm(e2)
    return np.array([e1, e2, np.cross(e1, e2)])


def q_function(r: Array, r_in: float, r_out: float) -> tuple[Array, Array]:
    """Smooth plateau: 1 for ``r <= r_in``, 0 for ``r >= r_out``, ``C^1`` cosine ramp.

    Returns:
        ``q(r)`` and ``dq/dr``, shapes of ``r``.
    """
    t = np.clip((r - r_in) / (r_out - r_in), 0.0, 1.0)
    q = 0.5 * (1 + np.cos(np.pi * t))
    dq = np.where((t > 0) & (t < 1), -0.5 * np.pi * np.sin(np.pi * t) / (r_out - r_in), 0.0)
    return q, dq


@dataclass
class TipResult:
    """Stress intensity factors at one crack tip (or front station).

    Attributes:
        tip: ``(gdim,)`` tip position.
        direction: ``(gdim,)`` direction of growth.
        K_I, K_II: stress intensity factors [Pa m^0.5].
        J: J-integral (energy release rate) [J/m^2].
        G_from_K: ``(K_I^2 + K_II^2) / E'``.
        radius: outer radius of the integration domain.
        cells: number of cells in the domain (global).
    """

    tip: Array
    direction: Array
    K_I: float
    K_II: float
    J: float
    G_from_K: float
    radius: float
    cells: int
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "tip": [float(v) for v in self.tip],
            "direction": [float(v) for v in self.direction],
            "K_I": self.K_I,
            "K_II": self.K_II,
            "J": self.J,
            "G_from_K": self.G_from_K,
            "domain_radius": self.radius,
            "domain_cells": self.cells,
            **self.extra,
        }


def branch_angle(xi: Array, xi_ref: Array) -> Array:
    """Polar angle of points ``xi (P, 2+)`` continuous with the angle of the reference
    points ``xi_ref (P, 2+)`` (the material centroid of each point's cell): material of
    the upper crack face sees angles near +pi, the lower face near -pi, and an uncut
    cell straddling the crack line (beyond the discrete tip) sees a smooth field."""
    th = np.arctan2(xi[..., 1], xi[..., 0])
    t0 = np.arctan2(xi_ref[..., 1], xi_ref[..., 0])
    return t0 + np.angle(np.exp(1j * (th - t0)))


def _domain_terms(
    F: CellFields,
    Q: MaterialQuadrature,
    R: Array,
    origin: Array,
    E: float,
    nu: float,
    plane_stress: bool,
    qfun,
    extra_grad: Array | None = None,
) -> tuple[Array, int]:
    """Local sums of the interaction integrals (modes I, II) and J at one tip/station.

    Args:
        F: per-cell fields of ``Q.cells`` (same order).
        Q: the quadrature.
        R: ``(gdim, gdim)`` tip frame; origin: ``(gdim,)`` the tip.
        qfun: ``xi (P, gdim) -> (q (P,), grad q (P, gdim))`` in the tip frame.
        extra_grad: ``(P, gdim, gdim)`` a displacement gradient added at each point
            of ``Q`` (the crack-tip enrichment), or None.

    Returns:
        ``(3,)`` local sums ``[I_1, I_2, J]`` (not yet normalised), and the number of
        local cells with a non-zero ``grad q``.
    """
    gdim = R.shape[0]
    xi = (Q.points - origin) @ R.T
    _, dq = qfun(xi)
    act = np.abs(dq).sum(axis=1) * Q.weights > 0
    if not act.any():
        return np.zeros(3), 0
    own = Q.owner[act]
    xi, dq, w = xi[act], dq[act], Q.weights[act]
    xi_ref = ((Q.centroid - origin) @ R.T)[own]
    if extra_grad is None:
        gc = np.einsum("ia,mab,jb->mij", R, F.grad, R)[own]  # local frame, per point
        sc = np.einsum("ia,mab,jb->mij", R, F.sigma, R)[own]
    else:
        mu, lam = (float(p) for p in lame_parameters(E, nu, plane_stress and gdim == 2))
        g = F.grad[own] + extra_grad[act]
        gc = np.einsum("ia,mab,jb->mij", R, g, R)
        sc = _hooke(gc, mu, lam)[1]
    out = np.zeros(3)
    # J: (sigma_ij u_i,1 - W delta_1j) q_,j
    Wd = 0.5 * np.einsum("mij,mij->m", sc, 0.5 * (gc + np.swapaxes(gc, 1, 2)))
    jv = np.einsum("mij,mi->mj", sc, gc[:, :, 0])
    jv[:, 0] -= Wd
    out[2] = np.einsum("pj,pj,p->", jv, dq, w)
    th = branch_angle(xi, xi_ref)
    s, g1 = sc, gc[:, :, 0]
    for k, mode in enumerate((1, 2)):
        _, ga, sa = williams_fields(xi, mode, E, nu, plane_stress, theta=th, gdim=gdim)
        ea = 0.5 * (ga + np.swapaxes(ga, -1, -2))
        W12 = np.einsum("pij,pij->p", s, ea)
        v = np.einsum("pij,pi->pj", s, ga[:, :, 0]) + np.einsum("pij,pi->pj", sa, g1)
        v[:, 0] -= W12
        out[k] = np.einsum("pj,pj,p->", v, dq, w)
    return out, int(len(np.unique(own)))


def interaction_integral(
    body,
    u: dolfinx.fem.Function,
    tips: Sequence[tuple],
    E: float,
    nu: float,
    *,
    plane_stress: bool = False,
    radius: float | Sequence[float],
    inner: float = 0.3,
    n_quad: int = 3,
    enrichment=None,
) -> list[TipResult]:
    """K_I, K_II and J at 2D crack tips from the domain interaction integral
    (collective).

    Args:
        body: the cut body ``u`` lives on.
        u: P1 displacement on ``body.mesh``.
        tips: ``[(tip (2,), direction (2,)), ...]``: position of each tip and the
            direction of crack growth there (from the crack into the material).
        E, nu, plane_stress: the material (as given to the solver).
        radius: outer radius ``R`` of the domain (one per tip, or one for all); the
            disc must hold only this tip's crack and no outer boundary.
        inner: ``q`` is 1 inside ``inner * R`` and ramps to 0 at ``R``.
        n_quad: points per direction of the rule on each material sub-simplex.
        enrichment: the :class:`~vnode_dolfinx.study.enrich.TipEnrichment` of the
            solve, whose branch-function gradients are added to ``grad u``, or None.

    Returns:
        One :class:`TipResult` per tip, equal on every rank.
    """
    comm = body.comm
    msh = body.mesh
    gdim = msh.geometry.dim
    if gdim != 2:
        raise ValueError("interaction_integral is 2D; use front_interaction_integral in 3D")
    radii = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(tips),))
    Ep = effective_modulus(E, nu, plane_stress)
    n_own = msh.topology.index_map(gdim).size_local
    gdm = _compat.geometry_dofmap(msh)[:n_own]
    xc = msh.geometry.x[gdm][:, :, :gdim]
    cen = xc.mean(axis=1)
    hc = np.linalg.norm(xc - cen[:, None, :], axis=2).max(axis=1)
    results = []
    for (tip, d), R0 in zip(tips, radii):
        tip = np.asarray(tip, dtype=np.float64)
        Rm = tip_frame(d)
        # only the ring inner * R0 < r < R0 has grad q != 0
        dist = np.linalg.norm(cen - tip, axis=1)
        near = np.flatnonzero((dist <= R0 + hc) & (dist >= inner * R0 - hc))
        Q = material_quadrature(body, near, n_quad)
        F = cell_fields(u, near, E, nu, plane_stress)

        def qfun(xi, R0=R0):
            r = np.linalg.norm(xi[..., :2], axis=-1)
            q, dqr = q_function(r, inner * R0, R0)
            with np.errstate(invalid="ignore", divide="ignore"):
                dq = np.where(r[..., None] > 0, dqr[..., None] * xi / r[..., None], 0.0)
            return q, dq

        extra = None
        if enrichment is not None:
            extra = enrichment.point_gradients(Q.cells, Q.points, Q.owner, Q.centroid)
        loc, ncell = _domain_terms(F, Q, Rm, tip, E, nu, plane_stress, qfun, extra)
        tot = comm.allreduce(loc, op=MPI.SUM)
        ncell = comm.allreduce(ncell, op=MPI.SUM)
        KI, KII = 0.5 * Ep * tot[0], 0.5 * Ep * tot[1]
        results.append(
            TipResult(
                tip=tip,
                direction=Rm[0],
                K_I=float(KI),
                K_II=float(KII),
                J=float(tot[2]),
                G_from_K=float((KI**2 + KII**2) / Ep),
                radius=float(R0),
                cells=int(ncell),
            )
        )
    return results


def front_interaction_integral(
    body,
    u: dolfinx.fem.Function,
    stations: Sequence[tuple],
    E: float,
    nu: float,
    *,
    radius: float,
    curve: npt.ArrayLike,
    curve_normal: npt.ArrayLike,
    curve_ds: npt.ArrayLike,
    inner: float = 0.3,
    n_quad: int = 2,
) -> list[TipResult]:
    """K_I, K_II and J at stations of a 3D crack front (collective).

    At each station the frame is frozen (``e1`` the growth direction, ``e2`` the crack
    normal), the auxiliary field is the plane-strain Williams field in ``(xi_1,
    xi_2)``, and the virtual crack extension is ``q e1`` with
    ``q = q_r(sqrt(xi_1^2 + xi_2^2)) q_r(|xi_3|)`` (a ball-like tube piece of radius
    ``radius`` around the station). Each integral is divided by
    ``int_front q (e1 . n) ds``, evaluated on the sampled front ``curve``.

    Args:
        body, u: the cut body and the P1 displacement on its mesh.
        stations: ``[(point (3,), e1 (3,), e2 (3,)), ...]``.
        E, nu: elastic constants.
        radius: domain radius ``R``.
        curve: ``(M, 3)`` points sampling the front; curve_normal: ``(M, 3)`` the
            in-plane outward normals of the front there; curve_ds: ``(M,)`` the arc
            length each point stands for.
        inner: ``q_r`` is 1 inside ``inner * R``.
        n_quad: points per direction of the rule on each material sub-simplex.

    Returns:
        One :class:`TipResult` per station, equal on every rank (``K_II`` is the
        in-plane shear mode; mode III is not extracted).
    """
    comm = body.comm
    msh = body.mesh
    gdim = msh.geometry.dim
    Ep = effective_modulus(E, nu, False)
    n_own = msh.topology.index_map(gdim).size_local
    gdm = _compat.geometry_dofmap(msh)[:n_own]
    xc = msh.geometry.x[gdm][:, :, :gdim]
    cen = xc.mean(axis=1)
    hc = np.linalg.norm(xc - cen[:, None, :], axis=2).max(axis=1)
    curve = np.asarray(curve, dtype=np.float64)
    cn = np.asarray(curve_normal, dtype=np.float64)
    ds = np.asarray(curve_ds, dtype=np.float64)
    R0 = float(radius)
    results = []
    for point, e1, e2 in stations:
        point = np.asarray(point, dtype=np.float64)
        Rm = tip_frame(e1, e2)

        def qfun(xi):
            rp = np.linalg.norm(xi[..., :2], axis=-1)
            qa, da = q_function(rp, inner * R0, R0)
            qb, db = q_function(np.abs(xi[..., 2]), inner * R0, R0)
            dq = np.zeros(xi.shape)
            with np.errstate(invalid="ignore", divide="ignore"):
                radial = np.where(rp[..., None] > 0, xi[..., :2] / rp[..., None], 0.0)
            dq[..., :2] = (da * qb)[..., None] * radial
            dq[..., 2] = qa * db * np.sign(xi[..., 2])
            return qa * qb, dq

        near = np.flatnonzero(np.linalg.norm(cen - point, axis=1) <= np.sqrt(2) * R0 + hc)
        Q = material_quadrature(body, near, n_quad)
        F = cell_fields(u, near, E, nu, False)
        loc, ncell = _domain_terms(F, Q, Rm, point, E, nu, False, qfun)
        tot = comm.allreduce(loc, op=MPI.SUM)
        ncell = comm.allreduce(ncell, op=MPI.SUM)
        xi_c = (curve - point) @ Rm.T
        qc, _ = qfun(xi_c)
        Lq = float((qc * (cn @ Rm[0]) * ds).sum())
        tot = tot / Lq
        KI, KII = 0.5 * Ep * tot[0], 0.5 * Ep * tot[1]
        results.append(
            TipResult(
                tip=point,
                direction=Rm[0],
                K_I=float(KI),
                K_II=float(KII),
                J=float(tot[2]),
                G_from_K=float((KI**2 + KII**2) / Ep),
                radius=R0,
                cells=int(ncell),
                extra={"front_weight": Lq},
            )
        )
    return results


def _circle_frame(body, centre, normal) -> tuple[Array, Array, Array, Array, Array, Array]:
    """The owned cells and the frame of a circular front.

    Returns:
        ``(cen, hc, c, nz, ea, eb)``: centroids ``(n_own, 3)`` and radii ``(n_own,)``
        of the owned cells of ``body.mesh`` (dolfinx local numbering), the centre
        ``c (3,)``, the unit normal ``nz (3,)`` and two in-plane unit axes ``ea, eb
        (3,)`` (``ea x eb = nz``).
    """
    msh = body.mesh
    n_own = msh.topology.index_map(3).size_local
    gdm = _compat.geometry_dofmap(msh)[:n_own]
    xc = msh.geometry.x[gdm][:, :, :3]
    cen = xc.mean(axis=1)
    hc = np.linalg.norm(xc - cen[:, None, :], axis=2).max(axis=1)
    c = np.asarray(centre, dtype=np.float64)
    nz = np.asarray(normal, dtype=np.float64)
    nz = nz / np.linalg.norm(nz)
    ea = np.cross(nz, [1.0, 0.0, 0.0])
    if np.linalg.norm(ea) < 1e-8:
        ea = np.cross(nz, [0.0, 1.0, 0.0])
    ea /= np.linalg.norm(ea)
    eb = np.cross(nz, ea)
    return cen, hc, c, nz, ea, eb


def _cylindrical(x: Array, c: Array, nz: Array) -> tuple[Array, Array, Array]:
    """Height ``z (...)`` above the plane through ``c`` with normal ``nz``, the
    in-plane offset ``p (..., 3)`` and its length ``rho (...)`` of points ``x (..., 3)``."""
    d = x - c
    z = d @ nz
    p = d - z[..., None] * nz
    return z, p, np.linalg.norm(p, axis=-1)


def circular_front_J(
    body,
    u: dolfinx.fem.Function,
    centre: npt.ArrayLike,
    normal: npt.ArrayLike,
    a: float,
    stations: int,
    E: float,
    nu: float,
    *,
    radius: float,
    inner: float = 0.0,
    n_quad: int = 2,
) -> list[TipResult]:
    """Energy release rate along a circular crack front by the domain (G-theta) form of
    the J-integral, with the exact virtual crack extension of a circle (collective).

    The extension field is ``theta = q(x) rho_hat(x)`` (``rho_hat`` the in-plane radial
    direction), ``q = q_r(r) w_k(psi)`` with ``r`` the distance to the front circle and
    ``w_k`` a ``cos^2`` window of half-width ``2 pi / stations`` about station ``k``
    (the windows sum to one). Then

    .. math::

        \\bar G_k = \\frac{\\int_V \\left(\\sigma_{ij} u_{i,k} \\theta_{k,j}
            - W \\theta_{k,k}\\right) dV}{\\int_{front} w_k\\, ds},
        \\qquad \\nabla\\theta = \\hat\\rho \\otimes \\nabla q
            + \\frac{q}{\\rho}\\, \\hat t \\otimes \\hat t,

    an identity for any such ``theta`` (no auxiliary field, so no curvature error);
    only the discretisation enters.

    Args:
        body, u: the cut body and the P1 displacement on its mesh.
        centre: ``(3,)`` centre of the circle; normal: ``(3,)`` crack plane normal.
        a: radius of the front.
        stations: number of stations (equally spaced, the first at angle ``pi/stations``
            from the first in-plane axis).
        E, nu: elastic constants.
        radius: ``q_r`` vanishes at this distance from the front.
        inner: ``q_r`` is 1 inside ``inner * radius``.
        n_quad: points per direction of the rule on each material sub-simplex.

    Returns:
        One :class:`TipResult` per station (``J`` is the windowed mean of G;
        ``K_I = sqrt(E' J)``, plane strain; ``K_II = nan``), equal on every rank.
    """
    comm = body.comm
    cen, hc, c, nz, ea, eb = _circle_frame(body, centre, normal)
    Ep = effective_modulus(E, nu, False)

    def polar(x):
        return _cylindrical(x, c, nz)

    z, p, rho = polar(cen)
    near = np.flatnonzero(np.hypot(rho - a, z) <= radius + hc)
    Q = material_quadrature(body, near, n_quad)
    F = cell_fields(u, near, E, nu, False)
    x = Q.points
    z, p, rho = polar(x)
    rh = p / rho[:, None]
    th = np.cross(nz, rh)
    xi1 = rho - a
    r = np.hypot(xi1, z)
    qr, dqr = q_function(r, inner * radius, radius)
    with np.errstate(invalid="ignore", divide="ignore"):
        grad_r = np.where(r[:, None] > 0, (xi1[:, None] * rh + z[:, None] * nz) / r[:, None], 0.0)
    psi = np.arctan2(p @ eb, p @ ea)
    half = 2 * np.pi / stations
    W = 0.5 * np.einsum("mij,mij->m", F.sigma, 0.5 * (F.grad + np.swapaxes(F.grad, 1, 2)))
    sgu = np.einsum("mij,mik->mjk", F.sigma, F.grad)  # sigma_ij u_i,k per cell (j, k)
    own = Q.owner
    # sigma_ij u_i,k theta_k,j - W theta_k,k with theta_k,j = rh_k dq_j + q/rho t_k t_j
    a_rq = np.einsum("pjk,pk->pj", sgu[own], rh)  # contracts with dq_j
    a_tt = np.einsum("pjk,pk,pj->p", sgu[own], th, th) / rho  # times q
    Wp = W[own]
    results = []
    for k in range(stations):
        pk = np.pi * (2 * k + 1) / stations
        dpsi = np.angle(np.exp(1j * (psi - pk)))
        inw = np.abs(dpsi) < half
        w = np.where(inw, np.cos(0.5 * np.pi * dpsi / half) ** 2, 0.0)
        dw = np.where(inw, -0.5 * np.pi / half * np.sin(np.pi * dpsi / half), 0.0)
        q = qr * w
        grad_q = (dqr * w)[:, None] * grad_r + (qr * dw / rho)[:, None] * th
        div = np.einsum("pk,pk->p", rh, grad_q) + q / rho
        integrand = np.einsum("pj,pj->p", a_rq, grad_q) + a_tt * q - Wp * div
        loc = float((integrand * Q.weights).sum())
        on = (np.abs(grad_q).sum(axis=1) + np.abs(q)) * Q.weights > 0
        ncell = int(len(np.unique(own[on])))
        tot = comm.allreduce(loc, op=MPI.SUM)
        ncell = comm.allreduce(ncell, op=MPI.SUM)
        Jk = tot / (a * half)
        point = c + a * (np.cos(pk) * ea + np.sin(pk) * eb)
        e1 = np.cos(pk) * ea + np.sin(pk) * eb
        KI = float(np.sign(Jk) * np.sqrt(abs(Jk) * Ep))
        results.append(
            TipResult(
                tip=point,
                direction=e1,
                K_I=KI,
                K_II=float("nan"),
                J=Jk,
                G_from_K=Jk,
                radius=float(radius),
                cells=ncell,
                extra={"angle_deg": float(np.rad2deg(pk))},
            )
        )
    return results


def penny_shear_K(tau: float, a: float, nu: float, phi: Array) -> tuple[Array, Array]:
    """K_II and K_III along a penny crack of radius ``a`` in an infinite solid under a
    remote shear ``tau`` (the traction on the crack plane, along the in-plane axis
    ``phi = 0``); Kassir and Sih (1966), Tada, Paris and Irwin, *The Stress Analysis of
    Cracks Handbook* (3rd ed.), penny-shaped crack under shear.

    .. math::

        K_{II} = \\frac{4}{2 - \\nu} \\tau \\sqrt{a / \\pi} \\cos\\varphi, \\qquad
        K_{III} = \\frac{4 (1 - \\nu)}{2 - \\nu} \\tau \\sqrt{a / \\pi} \\sin\\varphi,

    with the front frame of :func:`circular_front_sif` (``e1`` outward radial, ``e2`` the
    crack normal, ``e3 = e1 x e2``): the face on the ``+e2`` side slides along ``+e1``
    (mode II) and ``+e3`` (mode III) for positive values.

    Args:
        tau: remote shear [Pa]; a: crack radius; nu: Poisson's ratio.
        phi: ``(n,)`` angles of the front points from the shear direction.

    Returns:
        ``K_II (n,)`` and ``K_III (n,)``.
    """
    phi = np.asarray(phi, dtype=np.float64)
    k0 = 4.0 / (2.0 - nu) * tau * np.sqrt(a / np.pi)
    return k0 * np.cos(phi), (1.0 - nu) * k0 * np.sin(phi)


def _front_aux_displacement(
    x: Array, c: Array, nz: Array, a: float, theta0: Array, mode: int, mu: float, kap: float
) -> Array:
    """Auxiliary displacement of unit ``K`` (mode 1, 2 or 3) about a circular front, in
    the local frame of each point: the plane-strain (modes I, II) or antiplane (III)
    Williams field in the meridional half-plane ``(rho - a, z)``, on components
    ``e1 = rho_hat``, ``e2 = nz``, ``e3 = e1 x e2``.

    Args:
        x: ``(..., P, 3)`` points; theta0: ``(P,)`` the branch of the polar angle to
            follow (the angle of the unperturbed point).

    Returns:
        ``(..., P, 3)`` Cartesian displacement.
    """
    d = x - c
    z = d @ nz
    p = d - z[..., None] * nz
    rho = np.linalg.norm(p, axis=-1)
    e1 = p / rho[..., None]
    e3 = np.cross(e1, nz)
    x1 = rho - a
    r = np.hypot(x1, z)
    th = np.arctan2(z, x1)
    th = theta0 + np.angle(np.exp(1j * (th - theta0)))
    h = 0.5 * th
    s, co = np.sin(h), np.cos(h)
    sr = np.sqrt(r / (2 * np.pi))
    if mode == 3:
        u3 = 2.0 / mu * sr * s
        return u3[..., None] * e3
    amp = sr / (2 * mu)
    if mode == 1:
        f1, f2 = co * (kap - 1 + 2 * s**2), s * (kap + 1 - 2 * co**2)
    else:
        f1, f2 = s * (kap + 1 + 2 * co**2), -co * (kap - 1 - 2 * s**2)
    return (amp * f1)[..., None] * e1 + (amp * f2)[..., None] * nz


def _aux_derivatives(
    x: Array,
    c: Array,
    nz: Array,
    a: float,
    theta0: Array,
    mode: int,
    mu: float,
    lam: float,
    kap: float,
    step: Array,
) -> tuple[Array, Array, Array]:
    """Gradient, stress and divergence of the stress of the auxiliary field at points
    ``x (P, 3)`` by central differences (steps ``step (P,)``).

    Returns:
        ``grad (P, 3, 3)`` (``[i, j] = dU_i/dx_j``), ``sigma (P, 3, 3)`` (Hooke's law of
        ``sym grad``) and ``div sigma (P, 3)``.
    """
    eye = np.eye(3)
    hs = step[:, None]

    def U(y):
        return _front_aux_displacement(y, c, nz, a, theta0, mode, mu, kap)

    # values on the 3 x 3 x 3 stencil (offsets -1, 0, 1 per axis); 19 points needed
    vals = {}
    offsets = [(0, 0, 0)]
    for i in range(3):
        for s in (-1, 1):
            o = [0, 0, 0]
            o[i] = s
            offsets.append(tuple(o))
    for i in range(3):
        for j in range(i + 1, 3):
            for si in (-1, 1):
                for sj in (-1, 1):
                    o = [0, 0, 0]
                    o[i], o[j] = si, sj
                    offsets.append(tuple(o))
    ys = np.stack([x + hs * np.asarray(o, dtype=np.float64) for o in offsets])
    us = U(ys)
    for o, uo in zip(offsets, us):
        vals[o] = uo
    grad = np.zeros(x.shape + (3,))
    for j in range(3):
        op, om = tuple(eye[j].astype(int)), tuple(-eye[j].astype(int))
        grad[:, :, j] = (vals[op] - vals[om]) / (2 * hs)
    # second derivatives d2 U_i / dx_j dx_k
    d2 = np.zeros(x.shape + (3, 3))
    for j in range(3):
        op, om = tuple(eye[j].astype(int)), tuple(-eye[j].astype(int))
        d2[:, :, j, j] = (vals[op] - 2 * vals[(0, 0, 0)] + vals[om]) / hs**2
        for k in range(j + 1, 3):

            def v(sj, sk, j=j, k=k):
                o = [0, 0, 0]
                o[j], o[k] = sj, sk
                return vals[tuple(o)]

            m = (v(1, 1) - v(1, -1) - v(-1, 1) + v(-1, -1)) / (4 * hs**2)
            d2[:, :, j, k] = m
            d2[:, :, k, j] = m
    _, sig = _hooke(grad, mu, lam)
    lap = np.einsum("pijj->pi", d2)
    graddiv = np.einsum("pjji->pi", d2)
    div = mu * lap + (lam + mu) * graddiv
    return grad, sig, div


def circular_front_sif(
    body,
    u: dolfinx.fem.Function | Sequence[dolfinx.fem.Function],
    centre: npt.ArrayLike,
    normal: npt.ArrayLike,
    a: float,
    stations: int,
    E: float,
    nu: float,
    *,
    radius: float,
    inner: float = 0.3,
    n_quad: int = 2,
    plane_tol: float = 1e-9,
) -> list[TipResult]:
    """K_I, K_II and K_III along a plane circular crack front by the domain interaction
    integral with the curvature terms, with the exact virtual extension of a circle
    (collective).

    The extension is that of :func:`circular_front_J`, ``theta = q rho_hat`` windowed per
    station. The auxiliary field of unit ``K`` (mode I, II or III) is the plane-strain or
    antiplane Williams displacement in each point's own meridional half-plane (so it
    follows the front), ``U = u_1 e1 + u_2 e2 + u_3 e3`` with ``e1 = rho_hat``,
    ``e2 = n``, ``e3 = e1 x e2``; its strain is ``sym grad U`` and its stress Hooke's
    law of that, so it is compatible but, on a curved front, neither in equilibrium
    nor traction-free on the crack faces (the hoop strain ``u_1 / rho``). Both defects
    enter exactly:

    .. math::

        \\bar I_k \\int_{front} w_k ds = \\int_V M_{kj} \\theta_{k,j} dV
            + \\int_V \\sigma^{aux}_{ij,j} u_{i,k} \\theta_k dV
            - \\int_{faces} \\sigma^{aux}_{ij} n_j u_{i,k} \\theta_k dS,

    ``M_kj = sigma_ij U_i,k + sigma^aux_ij u_i,k - sigma_il eps^aux_il delta_kj`` (``n``
    the outward normal of the material), and
    ``K_I = E' I_I / 2``, ``K_II = E' I_II / 2``, ``K_III = mu I_III`` (plane-strain
    ``E'``). ``grad U`` and ``div sigma^aux`` are taken by central differences of the
    closed-form ``U`` (steps ``1e-3`` of the distance to the front). The crack faces are
    the faces of the material sub-simplices that lie in the crack plane inside the
    circle (the cut planes of an embedded crack, the split facets of a conforming one).

    Args:
        body, u: the cut body and the P1 displacement on its mesh, or a sequence of
            displacements (the auxiliary fields, which do not depend on ``u``, are
            then computed once).
        centre: ``(3,)`` centre of the circle; normal: ``(3,)`` crack plane normal.
        a: radius of the front.
        stations: number of stations (as in :func:`circular_front_J`).
        E, nu: elastic constants.
        radius: ``q_r`` vanishes at this distance from the front.
        inner: ``q_r`` is 1 inside ``inner * radius``.
        n_quad: points per direction of the rule on each material sub-simplex.
        plane_tol: a face lies in the crack plane when its corners are within
            ``plane_tol * a`` of it.

    Returns:
        One :class:`TipResult` per station, equal on every rank, with ``K_I``,
        ``K_II``, ``G_from_K = (K_I^2 + K_II^2) / E' + K_III^2 / (2 mu)`` and
        ``extra = {"K_III", "angle_deg"}`` (``J`` is ``G_from_K``); for a sequence
        ``u``, one such list per displacement.
    """
    comm = body.comm
    cen, hc, c, nz, ea, eb = _circle_frame(body, centre, normal)
    Ep = effective_modulus(E, nu, False)
    mu, lam = (float(p) for p in lame_parameters(E, nu, False))
    kap = kolosov(nu, False)

    def polar(x):
        return _cylindrical(x, c, nz)

    z, p, rho = polar(cen)
    near = np.flatnonzero(np.hypot(rho - a, z) <= radius + hc).astype(np.int32)
    simp, sown = body_material_simplices(body, near)
    pts, wts, own, centroid = simplex_quadrature(simp, sown, len(near), n_quad)
    many = not isinstance(u, dolfinx.fem.Function)
    us = list(u) if many else [u]
    # crack faces: faces of material sub-simplices in the plane, inside the circle
    dz = (simp - c) @ nz  # (S, 4)
    tri, town, tn = [], [], []
    tol = plane_tol * a
    for omit in range(4):
        keep = [i for i in range(4) if i != omit]
        on = (np.abs(dz[:, keep]) <= tol).all(axis=1) & (np.abs(dz[:, omit]) > tol)
        if on.any():
            t = simp[on][:, keep]
            _, _, rt = polar(t)
            ins = rt.min(axis=1) < a
            tri.append(t[ins])
            town.append(sown[on][ins])
            tn.append(-np.sign(dz[on, omit][ins])[:, None] * nz)
    if tri:
        tri = np.concatenate(tri)
        town = np.concatenate(town)
        tn = np.concatenate(tn)
    else:
        tri, town, tn = np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros((0, 3))
    bt, bw = simplex_rule(2, n_quad + 1)
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    nb = len(bw)
    fpts = np.einsum("qk,skd->sqd", bt, tri).reshape(-1, 3)
    fw = (area[:, None] * bw[None, :]).ravel()
    fown = np.repeat(town, nb)
    fn = np.repeat(tn, nb, axis=0)
    _, _, rf = polar(fpts)
    ins = rf < a  # the crack faces end at the front circle
    fpts, fw, fown, fn = fpts[ins], fw[ins], fown[ins], fn[ins]
    # geometry of volume points (index 0) and face points (index 1)
    geo = []
    for x_, o_ in ((pts, own), (fpts, fown)):
        z_, p_, rho_ = polar(x_)
        rh = p_ / rho_[:, None]
        th_ = np.cross(nz, rh)
        xi1 = rho_ - a
        r_ = np.hypot(xi1, z_)
        zr, _, rr = polar(centroid[o_]) if len(o_) else (z_, None, rho_)
        t0 = np.arctan2(zr, rr - a)
        tht = t0 + np.angle(np.exp(1j * (np.arctan2(z_, xi1) - t0)))
        qr, dqr = q_function(r_, inner * radius, radius)
        with np.errstate(invalid="ignore", divide="ignore"):
            grad_r = np.where(
                r_[:, None] > 0, (xi1[:, None] * rh + z_[:, None] * nz) / r_[:, None], 0.0
            )
        psi = np.arctan2(p_ @ eb, p_ @ ea)
        geo.append((x_, o_, rh, th_, rho_, r_, tht, qr, dqr, grad_r, psi))
    half = 2 * np.pi / stations
    # per-point terms, per mode: A_pj (contracts grad q_j), B_p (times q)
    (x0, o0, rh0, th0, rho0, r0, tht0, qr0, dqr0, gr0, psi0) = geo[0]
    (x1, o1, rh1, th1, rho1, r1, tht1, qr1, dqr1, gr1, psi1) = geo[1]
    act = (qr0 > 0) & (wts > 0)
    fa = qr1 > 0
    # the auxiliary fields do not depend on u: once per mode
    aux = []
    for mode in (1, 2, 3):
        vol = face = None
        if act.any():
            vol = _aux_derivatives(x0[act], c, nz, a, tht0[act], mode, mu, lam, kap, 1e-3 * r0[act])
        if fa.any():
            _, saf, _ = _aux_derivatives(
                x1[fa], c, nz, a, tht1[fa], mode, mu, lam, kap, 1e-3 * r1[fa]
            )
            face = np.einsum("pij,pj->pi", saf, fn[fa])  # sigma_aux n
        aux.append((vol, face))
    ncells = int(comm.allreduce(len(near), op=MPI.SUM))
    out = []
    for u_ in us:
        F = cell_fields(u_, near, E, nu, False)
        gu = F.grad[o0]  # (P, 3, 3)
        su = F.sigma[o0]
        gu_rh = np.einsum("pik,pk->pi", gu, rh0)
        gu1_rh = np.einsum("pik,pk->pi", F.grad[o1], rh1)
        terms = []
        for vol, face in aux:
            A = np.zeros((len(x0), 3))
            B = np.zeros(len(x0))
            if vol is not None:
                ga, sa, da = vol
                ea_ = 0.5 * (ga + np.swapaxes(ga, 1, 2))
                s_, g_ = su[act], gu[act]
                Gm = np.einsum("pij,pik->pjk", s_, ga) + np.einsum("pij,pik->pjk", sa, g_)
                Wm = np.einsum("pij,pij->p", s_, ea_)
                r_h, t_h, rr = rh0[act], th0[act], rho0[act]
                # G_jk theta_k,j - Wm div theta, theta_k,j = rh_k dq_j + q/rho t_k t_j
                A[act] = np.einsum("pjk,pk->pj", Gm, r_h) - Wm[:, None] * r_h
                B[act] = (
                    np.einsum("pjk,pk,pj->p", Gm, t_h, t_h) / rr
                    - Wm / rr
                    + np.einsum("pi,pi->p", da, gu_rh[act])
                )
            # face term: - (sigma_aux n) . (grad u rho_hat) q
            Bf = np.zeros(len(x1))
            if face is not None:
                Bf[fa] = -np.einsum("pi,pi->p", face, gu1_rh[fa])
            terms.append((A, B, Bf))
        results = []
        for k in range(stations):
            pk = np.pi * (2 * k + 1) / stations
            loc = np.zeros(3)
            for which, (_, _, _, th_, rho_, _, _, qr, dqr, grad_r, psi) in enumerate(geo):
                dpsi = np.angle(np.exp(1j * (psi - pk)))
                inw = np.abs(dpsi) < half
                w = np.where(inw, np.cos(0.5 * np.pi * dpsi / half) ** 2, 0.0)
                dw = np.where(inw, -0.5 * np.pi / half * np.sin(np.pi * dpsi / half), 0.0)
                q = qr * w
                for m in range(3):
                    A, B, Bf = terms[m]
                    if which == 0:
                        grad_q = (dqr * w)[:, None] * grad_r + (qr * dw / rho_)[:, None] * th_
                        val = np.einsum("pj,pj->p", A, grad_q) + B * q
                        loc[m] += float((val * wts).sum())
                    else:
                        loc[m] += float((Bf * q * fw).sum())
            tot = comm.allreduce(loc, op=MPI.SUM) / (a * half)
            KI, KII, KIII = 0.5 * Ep * tot[0], 0.5 * Ep * tot[1], mu * tot[2]
            G = (KI**2 + KII**2) / Ep + KIII**2 / (2 * mu)
            e1 = np.cos(pk) * ea + np.sin(pk) * eb
            results.append(
                TipResult(
                    tip=c + a * e1,
                    direction=e1,
                    K_I=float(KI),
                    K_II=float(KII),
                    J=float(G),
                    G_from_K=float(G),
                    radius=float(radius),
                    cells=ncells,
                    extra={"K_III": float(KIII), "angle_deg": float(np.rad2deg(pk))},
                )
            )
        out.append(results)
    return out if many else out[0]
