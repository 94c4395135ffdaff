"""Hinge bending (pure NumPy): zero for flat and rigid motions, exact derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.shells import (
    bending_energy,
    bending_force_and_hessian,
    dihedral_angle,
    dihedral_angle_derivatives,
    hinge_stiffness,
    plastic_rest_angle,
)


def random_hinges(n, seed=0, fold=0.6):
    """Well-shaped hinges: edge along x, flaps on either side, folded by up to
    ``fold`` rad, then moved rigidly."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 4, 3))
    x[:, 1, 0] = 1.0 + 0.3 * rng.random(n)
    x[:, 2] = np.column_stack([rng.uniform(0.2, 0.8, n), rng.uniform(0.5, 1.0, n), np.zeros(n)])
    x[:, 3] = np.column_stack([rng.uniform(0.2, 0.8, n), -rng.uniform(0.5, 1.0, n), np.zeros(n)])
    a = rng.uniform(-fold, fold, n)
    c, s = np.cos(a), np.sin(a)
    y, z = x[:, 3, 1].copy(), x[:, 3, 2].copy()
    x[:, 3, 1], x[:, 3, 2] = c * y - s * z, s * y + c * z
    return rigid(x, seed + 1)


def rigid(x, seed):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    return x @ Q.T + rng.normal(size=3)


def test_flat_hinges_have_zero_angle_energy_and_force():
    x = random_hinges(20, fold=0.0)
    assert np.abs(dihedral_angle(x)).max() < 1e-12
    k = hinge_stiffness(x, 2.0)
    e, g, _ = bending_force_and_hessian(x, k, np.zeros(20))
    assert np.abs(e).max() < 1e-24 and np.abs(g).max() < 1e-12


def test_rigid_motions_of_a_curved_rest_shape_cost_nothing():
    X = random_hinges(30, seed=3)
    k = hinge_stiffness(X, 1.5)
    rest = dihedral_angle(X)
    assert np.abs(rest).max() > 0.1  # really curved
    x = rigid(X, 11)
    e, g, H = bending_force_and_hessian(x, k, rest)
    assert np.abs(e).max() < 1e-20
    assert np.abs(g).max() < 1e-9
    # the Hessian's null space holds the 6 rigid modes: translations and rotations
    for ax in np.eye(3):
        t = np.broadcast_to(ax, (30, 4, 3)).reshape(30, 12)
        r = np.cross(ax, x - x.mean(axis=1, keepdims=True)).reshape(30, 12)
        assert np.abs(np.einsum("nij,nj->ni", H, t)).max() < 1e-8
        assert np.abs(np.einsum("nij,nj->ni", H, r)).max() < 1e-8


def test_the_angle_is_signed_and_symmetric_in_the_edge_direction():
    x = random_hinges(10, seed=5)
    th = dihedral_angle(x)
    swapped = x[:, [1, 0, 3, 2]]  # the same hinge seen from triangle B
    assert np.allclose(dihedral_angle(swapped), th, atol=1e-12)
    assert np.abs(th).min() > 1e-3
    mirrored = x * np.array([1.0, 1.0, -1.0])  # a mirror flips the sign
    assert np.allclose(dihedral_angle(mirrored), -th, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gradient_and_hessian_match_finite_differences(seed):
    n, h = 12, 1e-6
    x = random_hinges(n, seed=seed, fold=2.5)  # up to 2.5 rad: far from flat
    k = hinge_stiffness(x, 0.7)
    rest = dihedral_angle(random_hinges(n, seed=seed + 7))
    e, g, H = bending_force_and_hessian(x, k, rest)
    th, gt, Ht = dihedral_angle_derivatives(x)
    _, gt_closed, none = dihedral_angle_derivatives(x, hessian=False)
    assert none is None and np.allclose(gt_closed, gt, atol=1e-12)
    flat = x.reshape(n, 12)
    g_fd = np.empty_like(g)
    H_fd = np.empty_like(H)
    for i in range(12):
        dp, dm = flat.copy(), flat.copy()
        dp[:, i] += h
        dm[:, i] -= h
        xp, xm = dp.reshape(n, 4, 3), dm.reshape(n, 4, 3)
        g_fd[:, i] = (bending_energy(xp, k, rest) - bending_energy(xm, k, rest)) / (2 * h)
        H_fd[:, :, i] = (
            bending_force_and_hessian(xp, k, rest, hessian=False)[1]
            - bending_force_and_hessian(xm, k, rest, hessian=False)[1]
        ) / (2 * h)
    assert np.abs(g - g_fd).max() <= 1e-7 * np.abs(g).max()
    assert np.abs(H - H_fd).max() <= 1e-6 * np.abs(H).max()
    assert np.allclose(H, np.swapaxes(H, 1, 2), atol=1e-10 * np.abs(H).max())


def test_definite_hessian_is_positive_semidefinite():
    x = random_hinges(15, seed=4, fold=2.0)
    k = hinge_stiffness(x, 1.0)
    _, _, H = bending_force_and_hessian(x, k, np.zeros(15), definite=True)
    assert np.linalg.eigvalsh(H).min() >= -1e-10 * np.abs(H).max()
    _, _, H_exact = bending_force_and_hessian(x, k, np.zeros(15))
    assert np.linalg.eigvalsh(H_exact).min() < 0  # the exact one is indefinite here


def test_cylinder_energy_matches_the_plate_on_an_equilateral_mesh():
    """Wrap a flat equilateral mesh around a cylinder of radius R: the hinge energy per
    area approaches D/2 kappa^2 with k_b = D (the default calibration)."""
    R, L = 5.0, 0.05
    hinges = []
    # the 3 edge directions of an equilateral mesh, one hinge each
    for phi in (0.0, np.pi / 3, 2 * np.pi / 3):
        t = np.array([np.cos(phi), np.sin(phi)])
        m = np.array([-t[1], t[0]])
        hgt = L * np.sqrt(3) / 2
        flat = np.array([-0.5 * L * t, 0.5 * L * t, hgt * m, -hgt * m])
        s, y = flat[:, 0], flat[:, 1]  # wrap x onto the cylinder (axis along y)
        hinges.append(np.column_stack([R * np.sin(s / R), y, R * (1 - np.cos(s / R))]))
    x = np.array(hinges)
    D = 1.0
    e = bending_energy(x, hinge_stiffness(x, D), np.zeros(3))
    # each orientation carries 1/(2A) hinges per unit area (A: triangle area)
    area = np.sqrt(3) / 4 * L**2
    density = e.sum() / (2 * area)
    assert density == pytest.approx(0.5 * D / R**2, rel=2e-2)


def test_plastic_rest_angle_follows_past_the_yield_angle():
    theta = np.array([0.05, 0.5, -0.5, 3.1])
    rest = np.array([0.0, 0.0, 0.0, -3.1])  # the last one across the +-pi seam
    new, yielded = plastic_rest_angle(theta, rest, 0.1)
    assert yielded.tolist() == [False, True, True, False]
    assert np.allclose(new[:3], [0.0, 0.4, -0.4])
    assert new[3] == -3.1
