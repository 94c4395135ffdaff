"""Tests of vnode_dolfinx.physics.plasticity: yield, return mapping, state, stress with Fp."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.physics.materials import Corotated, NeoHookean
from vnode_dolfinx.physics.plasticity import (
    HenckyPlasticity,
    PlasticState,
    energy_density_with_plasticity,
    stress_with_plasticity,
    tangent_with_plasticity,
)


def rotations(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(n, d, d)))
    Q = Q * np.sign(np.diagonal(R, axis1=1, axis2=2))[:, None, :]
    Q[np.linalg.det(Q) < 0, :, 0] *= -1.0
    return Q


def stretch(rng: np.random.Generator, log_strain: np.ndarray) -> np.ndarray:
    """``F = R1 exp(diag(e)) R2^T``, ``(n, d, d)``."""
    n, d = log_strain.shape
    R1, R2 = rotations(rng, n, d), rotations(rng, n, d)
    return R1 @ (np.exp(log_strain)[:, :, None] * np.swapaxes(R2, 1, 2))


def uniaxial(eps: np.ndarray, d: int) -> np.ndarray:
    """Volume-preserving uniaxial Hencky strain ``(eps, -eps/(d-1), ...)``, ``(n, d)``."""
    e = np.repeat(-np.asarray(eps)[:, None] / (d - 1), d, axis=1)
    e[:, 0] = eps
    return e


def random_deviatoric(rng: np.random.Generator, n: int, d: int, size: np.ndarray) -> np.ndarray:
    """Log strains with random directions, equivalent deviatoric strain ``size`` and a
    random volumetric part."""
    e = rng.normal(size=(n, d))
    dev = e - e.mean(axis=1, keepdims=True)
    dev *= (size / (np.sqrt((d - 1) / d) * np.linalg.norm(dev, axis=1)))[:, None]
    return dev + rng.uniform(-0.1, 0.1, (n, 1))


@pytest.mark.parametrize("d", [2, 3])
def test_below_yield_is_elastic(d: int) -> None:
    rng = np.random.default_rng(1)
    plast = HenckyPlasticity(yield_strain=0.02, hardening=0.3)
    F = stretch(rng, random_deviatoric(rng, 50, d, rng.uniform(0.0, 0.0199, 50)))
    state = PlasticState.identity(50, d)
    up = plast.return_mapping(F, state)
    assert not up.yielded.any()
    assert np.array_equal(up.state.Fp, state.Fp)
    assert np.array_equal(up.state.plastic_strain, state.plastic_strain)
    assert np.allclose(up.Fe, F, atol=1e-14)
    assert np.all(plast.yield_function(F, state) < 0)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("hardening", [0.0, 0.5])
def test_above_yield_returns_to_surface(d: int, hardening: float) -> None:
    rng = np.random.default_rng(2)
    n = 60
    plast = HenckyPlasticity(yield_strain=0.01, hardening=hardening)
    alpha0 = rng.uniform(0.0, 0.05, n)
    Fp0 = stretch(rng, random_deviatoric(rng, n, d, rng.uniform(0.0, 0.1, n)))
    Fp0 *= (np.linalg.det(Fp0) ** (-1.0 / d))[:, None, None]
    state = PlasticState(Fp=Fp0, plastic_strain=alpha0)
    Fe_trial = stretch(rng, random_deviatoric(rng, n, d, plast.yield_radius(alpha0) + 0.2))
    F = Fe_trial @ Fp0
    f_trial = plast.yield_function(F, state)
    assert np.all(f_trial > 0)

    up = plast.return_mapping(F, state)
    assert up.yielded.all()
    new_alpha = up.state.plastic_strain
    assert np.allclose(new_alpha - alpha0, f_trial / (1.0 + hardening))
    # On the (hardened) yield surface, and a consistent split F = Fe Fp with det Fp = 1.
    assert np.allclose(plast.equivalent_strain(up.Fe), plast.yield_radius(new_alpha), atol=1e-12)
    assert np.allclose(np.abs(plast.yield_function(F, up.state)), 0.0, atol=1e-12)
    assert np.allclose(up.Fe @ up.state.Fp, F, atol=1e-12)
    assert np.allclose(np.linalg.det(up.state.Fp), 1.0, atol=1e-13)
    # Plastic flow is deviatoric: the elastic volume change is untouched.
    assert np.allclose(np.linalg.det(up.Fe), np.linalg.det(Fe_trial), rtol=1e-12)
    # Idempotent: a second projection at the same F does (almost) nothing.
    again = plast.return_mapping(F, up.state)
    assert np.allclose(again.state.Fp, up.state.Fp, atol=1e-12)
    assert np.allclose(again.state.plastic_strain, new_alpha, atol=1e-12)


@pytest.mark.parametrize("d", [2, 3])
def test_monotonic_uniaxial_loading(d: int) -> None:
    """Perfect plasticity: elastic strain saturates at the yield strain, the rest is plastic."""
    rng = np.random.default_rng(3)
    plast = HenckyPlasticity(yield_strain=0.02)
    R1, R2 = rotations(rng, 1, d), rotations(rng, 1, d)
    state = PlasticState.identity(1, d)
    for eps in np.linspace(0.0, 0.5, 51)[1:]:
        F = R1 @ np.diag(np.exp(uniaxial(np.array([eps]), d)[0]))[None] @ np.swapaxes(R2, 1, 2)
        up = plast.return_mapping(F, state)
        state = up.state
        expected_elastic = min(eps, 0.02)
        assert np.isclose(plast.equivalent_strain(up.Fe)[0], expected_elastic, atol=1e-12)
        assert np.isclose(state.plastic_strain[0], max(eps - 0.02, 0.0), atol=1e-12)
    # Unloading by less than twice the yield strain is elastic.
    F = R1 @ np.diag(np.exp(uniaxial(np.array([0.5 - 0.03]), d)[0]))[None] @ np.swapaxes(R2, 1, 2)
    up = plast.return_mapping(F, state)
    assert not up.yielded.any()


@pytest.mark.parametrize("d", [2, 3])
def test_volumetric_and_inverted_states_do_not_flow(d: int) -> None:
    plast = HenckyPlasticity(yield_strain=1e-3)
    F = np.stack(
        [
            1.5 * np.eye(d),
            0.5 * np.eye(d),
            np.diag([2.0] * (d - 1) + [-0.3]),
            np.diag([1.0] * (d - 1) + [1e-3]),
        ]
    )
    state = PlasticState.identity(4, d)
    up = plast.return_mapping(F, state)
    assert not up.yielded.any()
    assert np.array_equal(up.state.Fp, state.Fp)
    assert np.array_equal(up.Fe, F)
    f = plast.yield_function(F, state)
    assert f[0] < 0 and f[1] < 0 and np.isinf(f[2])


@pytest.mark.parametrize("d", [2, 3])
def test_frame_indifference(d: int) -> None:
    rng = np.random.default_rng(4)
    plast = HenckyPlasticity(yield_strain=0.01, hardening=0.2)
    F = stretch(rng, random_deviatoric(rng, 30, d, rng.uniform(0.0, 0.3, 30)))
    R = rotations(rng, 30, d)
    state = PlasticState.identity(30, d)
    a = plast.return_mapping(F, state)
    b = plast.return_mapping(R @ F, state)
    assert np.array_equal(a.yielded, b.yielded)
    assert np.allclose(b.state.Fp, a.state.Fp, atol=1e-12)
    assert np.allclose(b.Fe, R @ a.Fe, atol=1e-12)
    assert np.allclose(b.state.plastic_strain, a.state.plastic_strain, atol=1e-14)


@pytest.mark.parametrize("d", [2, 3])
def test_random_loading_keeps_det_fp_one(d: int) -> None:
    rng = np.random.default_rng(5)
    n = 40
    plast = HenckyPlasticity(yield_strain=0.01, hardening=0.1, plastic_strain_limit=0.6)
    state = PlasticState.identity(n, d)
    F = np.broadcast_to(np.eye(d), (n, d, d)).copy()
    for _ in range(100):
        F = F @ (np.eye(d) + 0.03 * rng.normal(size=(n, d, d)))
        F *= (np.abs(np.linalg.det(F)) ** (-1.0 / d))[:, None, None]  # keep volumes sane
        F[np.linalg.det(F) < 0, :, 0] *= -1.0
        before = state.copy()
        up = plast.return_mapping(F, state)
        assert np.array_equal(state.Fp, before.Fp)  # input untouched
        state = up.state
        assert np.allclose(np.linalg.det(state.Fp), 1.0, atol=1e-12)
        assert np.all(np.diff([before.plastic_strain, state.plastic_strain], axis=0) >= 0)
        assert np.allclose(up.Fe @ state.Fp, F, atol=1e-10)
        assert np.all(plast.equivalent_strain(state.Fp) <= 0.6 + 1e-12)
        assert np.all(plast.yield_function(F, state)[~up.yielded] <= 1e-12)


def test_state_copy_take_and_validation() -> None:
    state = PlasticState.identity(4, 3)
    assert state.num_cells == 4 and state.dim == 3
    c = state.copy()
    c.Fp[0, 0, 0] = 2.0
    assert state.Fp[0, 0, 0] == 1.0
    child = state.take(np.array([3, 3, 0]))
    assert child.num_cells == 3
    child.plastic_strain[0] = 1.0
    assert state.plastic_strain[3] == 0.0
    with pytest.raises(ValueError, match=r"cells\[1\] = 4"):
        state.take(np.array([0, 4]))
    with pytest.raises(ValueError, match="integer"):
        state.take(np.array([0.0]))
    bad = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    bad[2] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match="positive determinant; cell 2"):
        PlasticState(Fp=bad, plastic_strain=np.zeros(3))
    with pytest.raises(ValueError, match=r"plastic_strain.*cell 1"):
        PlasticState(Fp=np.broadcast_to(np.eye(2), (2, 2, 2)), plastic_strain=[0.0, -1.0])
    with pytest.raises(ValueError, match="shape"):
        PlasticState(Fp=np.broadcast_to(np.eye(2), (2, 2, 2)), plastic_strain=[0.0])


def test_bad_input() -> None:
    for kwargs, name in (
        ({"yield_strain": -0.1}, "yield_strain"),
        ({"yield_strain": np.nan}, "yield_strain"),
        ({"yield_strain": 0.1, "hardening": -1.0}, "hardening"),
        ({"yield_strain": 0.1, "plastic_strain_limit": 0.0}, "plastic_strain_limit"),
        ({"yield_strain": 0.1, "min_stretch": 0.0}, "min_stretch"),
    ):
        with pytest.raises(ValueError, match=name):
            HenckyPlasticity(**kwargs)
    plast = HenckyPlasticity(0.01)
    state = PlasticState.identity(3, 3)
    F = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    F[1, 0, 0] = np.nan
    with pytest.raises(ValueError, match="cell 1"):
        plast.return_mapping(F, state)
    with pytest.raises(ValueError, match="plastic state"):
        plast.return_mapping(np.broadcast_to(np.eye(3), (2, 3, 3)), state)


@pytest.mark.parametrize("material", [NeoHookean(1.0, 0.3), Corotated(2.0, 0.4)])
@pytest.mark.parametrize("d", [2, 3])
def test_stress_and_tangent_at_fixed_fp(material, d: int) -> None:
    rng = np.random.default_rng(6)
    n = 20
    Fp = stretch(rng, random_deviatoric(rng, n, d, rng.uniform(0.0, 0.3, n)))
    Fp *= (np.linalg.det(Fp) ** (-1.0 / d))[:, None, None]
    F = stretch(rng, rng.uniform(-0.3, 0.3, (n, d))) @ Fp
    P = stress_with_plasticity(material, F, Fp)
    P2, C = tangent_with_plasticity(material, F, Fp)
    assert np.allclose(P, P2)
    h = 1e-6
    E = np.eye(d * d).reshape(d * d, d, d) * h
    Fpp = np.repeat(Fp, d * d, axis=0)
    plus = (F[:, None] + E[None]).reshape(-1, d, d)
    minus = (F[:, None] - E[None]).reshape(-1, d, d)
    dpsi = energy_density_with_plasticity(material, plus, Fpp) - energy_density_with_plasticity(
        material, minus, Fpp
    )
    assert np.abs(dpsi.reshape(n, d, d) / (2 * h) - P).max() <= 1e-6 * np.abs(P).max()
    dP = stress_with_plasticity(material, plus, Fpp) - stress_with_plasticity(material, minus, Fpp)
    C_fd = np.moveaxis(dP.reshape(n, d, d, d, d) / (2 * h), (1, 2), (3, 4))
    assert np.abs(C_fd - C).max() <= 1e-5 * np.abs(C).max()
    # Definiteness survives the congruence by Fp^{-1}.
    _, Cp = tangent_with_plasticity(material, F, Fp, enforce_definiteness=True)
    w = np.linalg.eigvalsh(Cp.reshape(n, d * d, d * d))
    assert np.all(w >= -1e-10 * np.abs(Cp).max())
