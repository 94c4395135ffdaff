"""Membrane elasticity of triangles in 3D (pure NumPy): invariance and exact tangents."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.physics import Corotated, FixedCorotated, LinearElastic, NeoHookean
from vnode_dolfinx.shells import (
    MembraneFrame,
    membrane_material,
    membrane_stress,
    membrane_stress_and_tangent,
)
from vnode_dolfinx.shells.membrane import (
    element_force,
    element_stiffness,
    scaled_element_eigenvalue,
)

MATERIALS = [NeoHookean(E=2e3, nu=0.3), FixedCorotated(E=2e3, nu=0.3), Corotated(E=2e3, nu=0.2)]


def triangles(n, seed=0):
    rng = np.random.default_rng(seed)
    X = np.zeros((n, 3, 3))
    X[:, 1] = [1.0, 0.0, 0.0]
    X[:, 2] = np.column_stack([rng.uniform(0.2, 0.8, n), rng.uniform(0.6, 1.0, n), np.zeros(n)])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return X @ Q.T + rng.normal(size=3)


def rotation(seed):
    Q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return Q * np.sign(np.linalg.det(Q))


@pytest.mark.parametrize("material", MATERIALS, ids=lambda m: type(m).__name__)
def test_rigid_motion_has_zero_energy_and_force(material):
    mm = membrane_material(material)
    X = triangles(8)
    fr = MembraneFrame(X)
    for seed in range(3):
        x = X @ rotation(seed).T + np.array([0.3, -1.0, 2.0])
        psi, P = membrane_stress(mm, fr.F(x))
        assert np.abs(psi).max() < 1e-10 and np.abs(P).max() < 1e-9
    # also flipped over (a rotation by pi about an in-plane axis): no "inversion"
    flip = np.diag([1.0, -1.0, -1.0])
    psi, _ = membrane_stress(mm, fr.F((X - X.mean(axis=1, keepdims=True)) @ flip))
    assert np.abs(psi).max() < 1e-10


@pytest.mark.parametrize("material", MATERIALS, ids=lambda m: type(m).__name__)
def test_force_and_tangent_match_finite_differences(material):
    mm = membrane_material(material)
    n, h = 6, 1e-6
    X = triangles(n, seed=1)
    fr = MembraneFrame(X)
    rng = np.random.default_rng(2)
    x = X + 0.25 * rng.normal(size=X.shape)
    scale = 0.01 * fr.area  # thickness times area

    def energy(xx):
        return scale * membrane_stress(mm, fr.F(xx))[0]

    _, P, C = membrane_stress_and_tangent(mm, fr.F(x), definite=False)
    f = element_force(P, fr.grad_N, scale).reshape(n, 9)
    K = element_stiffness(C, fr.grad_N, scale)
    flat = x.reshape(n, 9)
    f_fd = np.empty_like(f)
    K_fd = np.empty_like(K)
    for i in range(9):
        dp, dm = flat.copy(), flat.copy()
        dp[:, i] += h
        dm[:, i] -= h
        xp, xm = dp.reshape(n, 3, 3), dm.reshape(n, 3, 3)
        f_fd[:, i] = (energy(xp) - energy(xm)) / (2 * h)
        Pp = membrane_stress(mm, fr.F(xp))[1]
        Pm = membrane_stress(mm, fr.F(xm))[1]
        K_fd[:, :, i] = (
            element_force(Pp, fr.grad_N, scale) - element_force(Pm, fr.grad_N, scale)
        ).reshape(n, 9) / (2 * h)
    assert np.abs(f - f_fd).max() <= 1e-7 * np.abs(f).max()
    assert np.abs(K - K_fd).max() <= 1e-6 * np.abs(K).max()


def test_definite_tangent_is_psd_and_collapse_stays_finite():
    mm = membrane_material(NeoHookean(E=1e3, nu=0.3))
    X = triangles(5, seed=4)
    fr = MembraneFrame(X)
    x = X.copy()
    x[:, 2] = 0.5 * (x[:, 0] + x[:, 1])  # collapsed onto the first edge: zero area
    psi, P, C = membrane_stress_and_tangent(mm, fr.F(x), definite=True)
    assert np.isfinite(psi).all() and np.isfinite(P).all() and np.isfinite(C).all()
    assert (psi > 0).all()
    assert np.linalg.eigvalsh(C).min() >= -1e-9 * np.abs(C).max()
    # the force pushes the collapsed triangle open again: its flap moves off the edge
    f = element_force(P, fr.grad_N, fr.area)
    assert (np.linalg.norm(f[:, 2], axis=1) > 0).all()


def test_a_stretched_membrane_resists_transverse_motion():
    """The out-of-plane (geometric) stiffness is the tension over the stretch."""
    mm = membrane_material(FixedCorotated(E=1e3, nu=0.0))
    F = np.zeros((1, 3, 2))
    F[0, 0, 0], F[0, 1, 1] = 1.2, 1.0
    _, P, C = membrane_stress_and_tangent(mm, F, definite=False)
    # dP_20 / dF_20 = P_00 / F_00
    assert C[0, 4, 4] == pytest.approx(P[0, 0, 0] / 1.2, rel=1e-12)


def test_bad_material_and_geometry():
    with pytest.raises(ValueError, match="DiagonalizedMaterial"):
        membrane_material(LinearElastic(E=1.0, nu=0.3))
    X = triangles(3)
    X[1, 2] = X[1, 0] + 2.0 * (X[1, 1] - X[1, 0])  # collinear
    with pytest.raises(ValueError, match="cell 1"):
        MembraneFrame(X)


@pytest.mark.parametrize("seed", [0, 1])
def test_deformation_gradient_carries_the_edge_metric(seed):
    # F = Ds Dm^-1 in the rest chart: the deformed edges' Gram matrix Ds^T Ds is
    # Dm^T (F^T F) Dm, and the rest chart is isometric (Dm^T Dm = rest Gram matrix)
    X = triangles(12, seed)
    fr = MembraneFrame(X)
    rng = np.random.default_rng(seed + 10)
    x = X + 0.2 * rng.normal(size=X.shape)
    F = fr.F(x)
    Ds = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]], axis=2)
    D0 = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]], axis=2)
    Dm = np.linalg.inv(fr.Dm_inv)
    C = np.swapaxes(F, 1, 2) @ F
    assert np.allclose(np.swapaxes(Dm, 1, 2) @ C @ Dm, np.swapaxes(Ds, 1, 2) @ Ds, atol=1e-12)
    assert np.allclose(np.swapaxes(Dm, 1, 2) @ Dm, np.swapaxes(D0, 1, 2) @ D0, atol=1e-12)
    assert np.allclose(np.einsum("nia,ni->na", fr.T, fr.normal), 0.0, atol=1e-12)


def _lapack_stress(mm, F):
    """Energy and stress through numpy's SVD (the reference of the closed form)."""
    s = np.linalg.svd(F, compute_uv=False)
    U, _, Vh = np.linalg.svd(F, full_matrices=False)
    mu, lam = mm.cellwise_lame(len(s), 2)
    return mm.psi_hat(s, mu, lam), (U * mm.P_hat(s, mu, lam)[:, None, :]) @ Vh


@pytest.mark.parametrize("material", MATERIALS, ids=lambda m: type(m).__name__)
def test_closed_form_svd_stress_matches_lapack_also_on_degenerate_gradients(material):
    """The closed-form 3 x 2 SVD gives LAPACK's energy and stress on random, rotated,
    equal-stretch, nearly collapsed and tiny gradients; on rank-one ones (where the
    second left singular vector is any normal of the first) the parts of ``P`` that do
    not depend on that choice, ``P^T P`` and ``F^T P``. The energy flag only drops the
    energy."""
    mm = membrane_material(material)
    rng = np.random.default_rng(3)
    F = rng.normal(size=(400, 3, 2)) * 0.4 + np.eye(3)[:, :2]
    F[:40] = np.einsum("nij,jk->nik", np.stack([rotation(k) for k in range(40)]), np.eye(3)[:, :2])
    F[40:80, :, 1] = 0.7 * F[40:80, :, 0]  # rank one
    F[80:100] = 1.3 * np.eye(3)[:, :2]  # equal stretches
    F[100:110, :, 1] = 1e-9 * F[100:110, :, 1]  # nearly collapsed
    F[110:120] *= 1e-3
    psi, P = membrane_stress(mm, F)
    psi_ref, P_ref = _lapack_stress(mm, F)
    scale = np.abs(P_ref).max()
    assert np.allclose(psi, psi_ref, rtol=1e-9, atol=1e-12 * np.abs(psi_ref).max())
    unique = np.ones(len(F), bool)
    unique[40:80] = False
    assert np.abs(P - P_ref)[unique].max() < 1e-9 * scale
    for left in (P, F):
        a = np.swapaxes(left, 1, 2) @ P
        b = np.swapaxes(left if left is F else P_ref, 1, 2) @ P_ref
        assert np.abs(a - b)[~unique].max() < 1e-9 * np.abs(b).max()
    none, P2 = membrane_stress(mm, F, energy=False)
    assert none is None and np.array_equal(P, P2)


def test_scaled_element_eigenvalue_is_that_of_the_scaled_9x9_stiffness():
    """The 6 x 6 form gives the largest eigenvalue of ``S K_e S`` (a node with a zero
    factor, a grip node, included)."""
    rng = np.random.default_rng(5)
    fr = MembraneFrame(triangles(30))
    mm = membrane_material(MATERIALS[0])
    F = rng.normal(size=(30, 3, 2)) * 0.3 + np.eye(3)[:, :2]
    _, _, C = membrane_stress_and_tangent(mm, F)
    scale = rng.uniform(0.5, 2.0, 30)
    inv_mass = rng.uniform(0.2, 3.0, (30, 3))
    inv_mass[:5, 1] = 0.0
    K = element_stiffness(C, fr.grad_N, scale)
    s = np.repeat(np.sqrt(inv_mass), 3, axis=1)
    ref = np.linalg.eigvalsh(s[:, :, None] * K * s[:, None, :])[:, -1]
    got = scaled_element_eigenvalue(C, fr.grad_N, scale, inv_mass)
    assert np.allclose(got, ref, rtol=1e-10)
