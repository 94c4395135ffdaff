"""Tests of vnode_dolfinx.physics.materials: gradients, invariance, inversion, input checks."""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vnode_dolfinx.physics.materials import (
    Corotated,
    DiagonalizedMaterial,
    FixedCorotated,
    LinearElastic,
    NeoHookean,
    RayleighDamping,
    check_deformation_gradient,
    lame_parameters,
    signed_singular_values,
    signed_svd,
)

ISOTROPIC = [Corotated, FixedCorotated, NeoHookean]
ALL_MODELS = [LinearElastic, *ISOTROPIC]
KINDS = ["generic", "compressed", "inverted", "near_zero", "repeated", "all_equal"]
THRESHOLD = 0.2  # NeoHookean's default extrapolation_threshold


# --------------------------------------------------------------------------- helpers


def seed(*key: object) -> int:
    """A reproducible seed from a test's parameters (``hash`` is salted per process)."""
    return zlib.crc32(repr(key).encode())


def rotations(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """``n`` random proper rotations ``(n, d, d)``."""
    Q, R = np.linalg.qr(rng.normal(size=(n, d, d)))
    Q = Q * np.sign(np.diagonal(R, axis1=1, axis2=2))[:, None, :]
    Q[np.linalg.det(Q) < 0, :, 0] *= -1.0
    return Q


def from_sigma(rng: np.random.Generator, sigma: np.ndarray) -> np.ndarray:
    """``F = R1 diag(sigma) R2^T`` with random rotations, ``(n, d, d)``."""
    n, d = sigma.shape
    return rotations(rng, n, d) @ (sigma[:, :, None] * np.swapaxes(rotations(rng, n, d), 1, 2))


def sample_sigma(rng: np.random.Generator, kind: str, n: int, d: int) -> np.ndarray:
    """Signed singular values of a given kind, canonical (negative one smallest)."""
    if kind == "generic":
        s = rng.uniform(0.4, 1.8, (n, d))
    elif kind == "compressed":  # uninverted, deep in neo-Hookean's extrapolated region too
        s = rng.uniform(0.02, 0.7, (n, d))
    elif kind == "inverted":  # one negative, s_i + s_last >= 0.1 (away from the P jump)
        s = rng.uniform(0.6, 1.5, (n, d))
        s[:, -1] = rng.uniform(-0.5, -0.01, n)
    elif kind == "near_zero":
        s = rng.uniform(0.5, 1.5, (n, d))
        s[:, -1] = rng.uniform(-1e-4, 1e-4, n)
    elif kind == "repeated":  # exactly and nearly repeated pairs
        s = rng.uniform(0.4, 1.6, (n, d))
        s[:, 1] = s[:, 0] + np.where(np.arange(n) % 2 == 0, 0.0, 1e-9)
    elif kind == "all_equal":
        s = np.repeat(rng.uniform(0.3, 1.6, (n, 1)), d, axis=1)
    else:  # pragma: no cover
        raise ValueError(kind)
    # Keep clear of neo-Hookean's kink at the threshold (finite differences straddle it).
    near = np.abs(s - THRESHOLD) < 3e-3
    return np.where(near, s + 6e-3, s)


def fd_stress(material, F: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the energy density, ``(n, d, d)``."""
    n, d, _ = F.shape
    E = np.eye(d * d).reshape(d * d, d, d) * h
    plus = (F[:, None] + E[None]).reshape(-1, d, d)
    minus = (F[:, None] - E[None]).reshape(-1, d, d)
    dpsi = material.energy_density(plus) - material.energy_density(minus)
    return (dpsi / (2 * h)).reshape(n, d, d)


def fd_tangent(material, F: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of P, ``(n, d, d, d, d)`` with ``[.., i, j, k, l] = dP_ij/dF_kl``."""
    n, d, _ = F.shape
    E = np.eye(d * d).reshape(d * d, d, d) * h
    plus = (F[:, None] + E[None]).reshape(-1, d, d)
    minus = (F[:, None] - E[None]).reshape(-1, d, d)
    dP = (material.P(plus) - material.P(minus)).reshape(n, d, d, d, d) / (2 * h)
    return np.moveaxis(dP, (1, 2), (3, 4))  # perturbation index (k, l) goes last


def hooke(mu: float, lam: float, d: int) -> np.ndarray:
    I = np.eye(d)
    return mu * (np.einsum("ik,jl->ijkl", I, I) + np.einsum("il,jk->ijkl", I, I)) + lam * np.einsum(
        "ij,kl->ijkl", I, I
    )


# --------------------------------------------------------------------------- signed SVD


@pytest.mark.parametrize("d", [2, 3])
def test_signed_svd_reconstructs_with_rotations(d: int) -> None:
    rng = np.random.default_rng(1)
    F = rng.normal(size=(200, d, d))
    U, s, V = signed_svd(F)
    assert np.allclose(U @ (s[:, :, None] * np.swapaxes(V, 1, 2)), F, atol=1e-12)
    assert np.allclose(np.linalg.det(U), 1.0) and np.allclose(np.linalg.det(V), 1.0)
    assert np.all(s[:, :-1] >= 0)
    assert np.array_equal(s[:, -1] < 0, np.linalg.det(F) < 0)
    assert np.all(np.abs(s[:, :-1]) >= np.abs(s[:, -1:]) - 1e-15)
    assert np.allclose(signed_singular_values(F), s, atol=1e-12)


def test_empty_input() -> None:
    for model in ALL_MODELS:
        m = model(1.0, 0.3)
        F = np.zeros((0, 3, 3))
        assert m.energy_density(F).shape == (0,)
        assert m.P(F).shape == (0, 3, 3)
        assert m.dPdF(F).shape == (0, 3, 3, 3, 3)


# --------------------------------------------------------------------------- gradients


@pytest.mark.parametrize("model", ALL_MODELS)
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("kind", KINDS)
def test_stress_is_gradient_of_energy(model, d: int, kind: str) -> None:
    rng = np.random.default_rng(seed(model.__name__, d, kind))
    m = model(2.0, 0.35)
    F = from_sigma(rng, sample_sigma(rng, kind, 40, d))
    P = m.P(F)
    scale = max(np.abs(P).max(), m.mu)
    assert np.abs(P - fd_stress(m, F)).max() <= 1e-6 * scale


@pytest.mark.parametrize("model", ALL_MODELS)
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("kind", KINDS)
def test_tangent_is_derivative_of_stress(model, d: int, kind: str) -> None:
    rng = np.random.default_rng(seed(model.__name__, d, kind, 2))
    m = model(2.0, 0.35)
    F = from_sigma(rng, sample_sigma(rng, kind, 40, d))
    P, C = m.stress_and_tangent(F)
    # P() may take another fast path than stress_and_tangent (polar vs SVD): round-off.
    assert np.allclose(P, m.P(F), rtol=0, atol=1e-13 * max(1.0, np.abs(P).max()))
    scale = max(np.abs(C).max(), m.mu)
    assert np.abs(C - fd_tangent(m, F)).max() <= 1e-5 * scale
    # Hyperelastic: major symmetry, C as a (d*d, d*d) matrix is symmetric.
    Cm = C.reshape(-1, d * d, d * d)
    assert np.allclose(Cm, np.swapaxes(Cm, 1, 2), atol=1e-12 * scale)


@pytest.mark.parametrize("model", ISOTROPIC)
def test_cellwise_parameters(model) -> None:
    rng = np.random.default_rng(7)
    F = from_sigma(rng, sample_sigma(rng, "inverted", 5, 3))
    E = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    nu = np.array([0.1, 0.2, 0.3, 0.4, 0.45])
    m = model(E, nu)
    for c in range(5):
        single = model(E[c], nu[c])
        assert np.allclose(m.P(F)[c], single.P(F[c : c + 1])[0])
        assert np.allclose(m.dPdF(F)[c], single.dPdF(F[c : c + 1])[0])
    with pytest.raises(ValueError, match="4 cellwise"):
        model(E[:4], 0.3).P(F)


@dataclasses.dataclass(frozen=True, eq=False)
class _GenericPairs(NeoHookean):
    """A user-style model that relies on the base class's generic divided differences."""

    def pair_terms(self, sigma, mu, lam):
        return DiagonalizedMaterial.pair_terms(self, sigma, mu, lam)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("kind", ["generic", "repeated", "all_equal", "inverted"])
def test_generic_pair_terms_fallback(d: int, kind: str) -> None:
    rng = np.random.default_rng(seed("generic", d, kind))
    F = from_sigma(rng, sample_sigma(rng, kind, 30, d))
    exact = NeoHookean(1.0, 0.3).dPdF(F)
    generic = _GenericPairs(1.0, 0.3).dPdF(F)
    assert np.abs(generic - exact).max() <= 1e-6 * np.abs(exact).max()


# --------------------------------------------------------------------------- rest state


@pytest.mark.parametrize("model", ALL_MODELS)
@pytest.mark.parametrize("d", [2, 3])
def test_zero_energy_and_stress_at_identity(model, d: int) -> None:
    m = model(3.0, 0.3)
    F = np.broadcast_to(np.eye(d), (3, d, d))
    assert np.allclose(m.energy_density(F), 0.0, atol=1e-15)
    assert np.allclose(m.P(F), 0.0, atol=1e-15)
    assert np.allclose(m.cauchy_stress(F), 0.0, atol=1e-15)


@pytest.mark.parametrize("model", ISOTROPIC)
@pytest.mark.parametrize("d", [2, 3])
def test_zero_stress_at_rotations(model, d: int) -> None:
    rng = np.random.default_rng(3)
    m = model(3.0, 0.3)
    R = rotations(rng, 20, d)
    assert np.allclose(m.energy_density(R), 0.0, atol=1e-12)
    assert np.allclose(m.P(R), 0.0, atol=1e-12)


@pytest.mark.parametrize("model", ALL_MODELS)
@pytest.mark.parametrize("d", [2, 3])
def test_small_strain_limit_is_hooke(model, d: int) -> None:
    E, nu = 5.0, 0.3
    mu, lam = lame_parameters(E, nu)
    m = model(E, nu)
    C0 = m.dPdF(np.eye(d)[None])[0]
    assert np.allclose(C0, hooke(float(mu), float(lam), d), atol=1e-12)
    rng = np.random.default_rng(4)
    eps = 1e-6
    F = np.eye(d) + eps * rng.normal(size=(20, d, d))
    P_lin = LinearElastic(E, nu).P(F)
    assert np.abs(m.P(F) - P_lin).max() <= 1e-4 * np.abs(P_lin).max()


# --------------------------------------------------------------------------- invariance


@pytest.mark.parametrize("model", ISOTROPIC)
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("kind", ["generic", "inverted", "compressed"])
def test_rotation_invariance(model, d: int, kind: str) -> None:
    rng = np.random.default_rng(5)
    m = model(1.0, 0.4)
    F = from_sigma(rng, sample_sigma(rng, kind, 30, d))
    R = rotations(rng, 30, d)
    psi = m.energy_density(F)
    assert np.allclose(m.energy_density(R @ F), psi, atol=1e-12)
    assert np.allclose(m.energy_density(F @ R), psi, atol=1e-12)
    assert np.allclose(m.P(R @ F), R @ m.P(F), atol=1e-10)
    C = m.dPdF(F)
    CR = m.dPdF(R @ F)
    assert np.allclose(CR, np.einsum("nai,nck,nibkl->nabcl", R, R, C), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    angle=st.floats(-np.pi, np.pi),
    s1=st.floats(0.05, 3.0),
    s2=st.floats(-3.0, 3.0),
)
def test_energy_depends_only_on_signed_singular_values(angle: float, s1: float, s2: float) -> None:
    s1, s2 = max(s1, abs(s2)), min(s1, abs(s2)) * np.sign(s2)
    c, s = np.cos(angle), np.sin(angle)
    F = np.array([[c, -s], [s, c]]) @ np.diag([s1, s2])
    for model in ISOTROPIC:
        m = model(1.0, 0.3)
        expected = m.psi_hat(np.array([[s1, s2]]), np.array([m.mu]), np.array([m.lam]))
        assert np.allclose(m.energy_density(F[None]), expected, rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- inversion


@pytest.mark.parametrize("model", ISOTROPIC)
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("nu", [0.0, 0.3, 0.45, 0.49])
def test_inverted_element_is_pushed_back(model, d: int, nu: float) -> None:
    """The stress on the inverted direction points back toward det F > 0."""
    rng = np.random.default_rng(6)
    m = model(1.0, nu)
    a = np.linspace(0.0, 3.0, 13)  # up to badly inverted (magnitude above the others)
    sigma = np.ones((a.size, d))
    sigma[:, -1] = -a
    F = from_sigma(rng, sigma)
    U, s, V = signed_svd(F)
    P_hat = np.einsum("nai,nab,nbi->ni", U, m.P(F), V)
    inverted = s[:, -1] < 0
    assert np.all(P_hat[inverted, -1] < 0)  # the force -P_hat pushes the negative sigma up
    assert np.all(np.isfinite(m.dPdF(F)))
    assert np.all(np.isfinite(m.energy_density(F)))


@pytest.mark.parametrize("model", ISOTROPIC)
@pytest.mark.parametrize("d", [2, 3])
def test_gradient_flow_uninverts(model, d: int) -> None:
    """Descending the energy from random inverted cells ends with det F > 0."""
    rng = np.random.default_rng(8)
    m = model(1.0, 0.3)
    s = rng.uniform(0.2, 1.5, (50, d))
    s[:, -1] = -rng.uniform(0.05, 0.9, 50) * s[:, -2]
    F = from_sigma(rng, s)
    psi = m.energy_density(F)
    step = 0.05 / float(m.lam + 2 * m.mu)
    for _ in range(600):
        F = F - step * m.P(F)
        psi_new = m.energy_density(F)
        assert np.all(psi_new <= psi + 1e-12)
        psi = psi_new
        if np.all(np.linalg.det(F) > 0):
            break
    assert np.all(np.linalg.det(F) > 0)


def test_extreme_configurations_are_finite() -> None:
    for d in (2, 3):
        F = np.stack(
            [
                np.zeros((d, d)),
                -np.eye(d),
                np.diag([1.0] * (d - 1) + [-1.0]),  # reflection: the tie of B_ij
                1e6 * np.eye(d),
                np.diag([1e-12] * d),
            ]
        )
        for model in ALL_MODELS:
            m = model(1e9, 0.49)
            for enforce in (False, True):
                P, C = m.stress_and_tangent(F, enforce_definiteness=enforce)
                assert np.all(np.isfinite(P)) and np.all(np.isfinite(C))
            assert np.all(np.isfinite(m.energy_density(F)))
            assert np.all(np.isfinite(m.cauchy_stress(F)))


@pytest.mark.parametrize("model", ISOTROPIC)
def test_tie_regularization_is_bounded(model) -> None:
    """At sigma_i + sigma_j = 0 the tangent is clamped by pair_tolerance, not infinite."""
    m = model(1.0, 0.3, pair_tolerance=1e-3)
    F = np.diag([1.0, 0.5, -0.5])[None]
    C = m.dPdF(F)
    P = m.P(F)
    assert np.all(np.isfinite(C))
    assert np.abs(C).max() <= 10.0 * (np.abs(P).max() + m.mu + m.lam) / 1e-3


# --------------------------------------------------------------------------- definiteness


@pytest.mark.parametrize("model", ISOTROPIC)
@pytest.mark.parametrize("d", [2, 3])
def test_definiteness_fix(model, d: int) -> None:
    rng = np.random.default_rng(9)
    m = model(1.0, 0.45)
    sigma = np.concatenate(
        [sample_sigma(rng, k, 30, d) for k in ("generic", "compressed", "inverted", "near_zero")]
    )
    F = from_sigma(rng, sigma)
    C = m.dPdF(F).reshape(-1, d * d, d * d)
    Cp = m.dPdF(F, enforce_definiteness=True).reshape(-1, d * d, d * d)
    scale = np.abs(C).max(axis=(1, 2))
    w = np.linalg.eigvalsh(C)
    wp = np.linalg.eigvalsh(Cp)
    assert np.all(wp >= -1e-10 * scale[:, None])
    already = np.all(w >= -1e-12 * scale[:, None], axis=1)
    assert already.any() and not already.all()  # both cases are exercised
    assert np.allclose(Cp[already], C[already], atol=1e-10)
    # The material-level default is honoured.
    mp = model(1.0, 0.45, enforce_definiteness=True)
    assert np.allclose(mp.dPdF(F).reshape(-1, d * d, d * d), Cp)


# --------------------------------------------------------------------------- Cauchy stress


@pytest.mark.parametrize("model", ALL_MODELS)
def test_cauchy_stress(model) -> None:
    rng = np.random.default_rng(10)
    m = model(1.0, 0.3)
    F = from_sigma(rng, sample_sigma(rng, "generic", 20, 3))
    sig = m.cauchy_stress(F)
    assert np.allclose(sig, np.swapaxes(sig, 1, 2), atol=1e-12)
    if model is not LinearElastic:
        J = np.linalg.det(F)
        assert np.allclose(sig, m.P(F) @ np.swapaxes(F, 1, 2) / J[:, None, None])
    Finv = from_sigma(rng, sample_sigma(rng, "inverted", 20, 3))
    assert np.all(np.isfinite(m.cauchy_stress(Finv)))
    with pytest.raises(ValueError, match="j_min"):
        m.cauchy_stress(F, j_min=0.0)


# --------------------------------------------------------------------------- input checks


@pytest.mark.parametrize("model", ALL_MODELS)
def test_bad_parameters(model) -> None:
    with pytest.raises(ValueError, match="Young"):
        model(-1.0, 0.3)
    with pytest.raises(ValueError, match="Young"):
        model(0.0, 0.3)
    with pytest.raises(ValueError, match=r"Young.*cell 2"):
        model(np.array([1.0, 2.0, -3.0]), 0.3)
    with pytest.raises(ValueError, match="Young"):
        model(float("nan"), 0.3)
    for nu in (0.5, -1.0, 0.7, -1.5):
        with pytest.raises(ValueError, match="Poisson"):
            model(1.0, nu)
    with pytest.raises(ValueError, match=r"Poisson.*cell 1"):
        model(1.0, [0.3, 0.5])
    with pytest.raises(ValueError, match="density"):
        model(1.0, 0.3, density=-1.0)
    with pytest.raises(ValueError, match="disagree"):
        model([1.0, 2.0], [0.3, 0.3, 0.3])
    with pytest.raises(ValueError, match="plane_stress"):
        model(1.0, 0.3, plane_stress=True).P(np.eye(3)[None])


def test_model_specific_parameters() -> None:
    with pytest.raises(ValueError, match="extrapolation_threshold"):
        NeoHookean(1.0, 0.3, extrapolation_threshold=0.0)
    with pytest.raises(ValueError, match="extrapolation_threshold"):
        NeoHookean(1.0, 0.3, extrapolation_threshold=1.5)
    with pytest.raises(ValueError, match="pair_tolerance"):
        Corotated(1.0, 0.3, pair_tolerance=-1.0)


@pytest.mark.parametrize("model", ALL_MODELS)
def test_bad_deformation_gradient(model) -> None:
    m = model(1.0, 0.3)
    F = np.broadcast_to(np.eye(3), (5, 3, 3)).copy()
    F[3, 1, 2] = np.nan
    for method in (m.energy_density, m.P, m.dPdF, m.cauchy_stress):
        with pytest.raises(ValueError, match="cell 3"):
            method(F)
    with pytest.raises(ValueError, match="shape"):
        m.P(np.eye(3))
    with pytest.raises(ValueError, match="shape"):
        m.P(np.zeros((2, 4, 4)))
    with pytest.raises(ValueError, match="inf"):
        check_deformation_gradient(np.full((1, 2, 2), np.inf))


def test_lame_parameters() -> None:
    mu, lam = lame_parameters(210e9, 0.3)
    assert np.isclose(mu, 210e9 / 2.6) and np.isclose(lam, 210e9 * 0.3 / (1.3 * 0.4))
    mu_s, lam_s = lame_parameters(210e9, 0.3, plane_stress=True)
    assert np.isclose(lam_s, 210e9 * 0.3 / (1 - 0.09)) and np.isclose(mu_s, mu)
    m = NeoHookean(1.0, 0.3, density=2.0)
    cp, cs = m.wave_speeds(3)
    assert np.isclose(cp, np.sqrt((m.lam + 2 * m.mu) / 2.0)) and np.isclose(cs, np.sqrt(m.mu / 2.0))


# --------------------------------------------------------------------------- damping


def test_rayleigh_damping() -> None:
    r = RayleighDamping.from_damping_ratio(0.05, 10.0, 100.0)
    assert np.allclose(r.damping_ratio([10.0, 100.0]), 0.05)
    M, K = np.eye(2), np.array([[2.0, -1.0], [-1.0, 2.0]])
    assert np.allclose(r.damping_matrix(M, K), r.alpha * M + r.beta * K)
    assert RayleighDamping().damping_matrix(M, K).sum() == 0.0
    with pytest.raises(ValueError, match="alpha"):
        RayleighDamping(alpha=-1.0)
    with pytest.raises(ValueError, match="beta"):
        RayleighDamping(beta=float("nan"))
    with pytest.raises(ValueError, match="frequencies"):
        RayleighDamping.from_damping_ratio(0.05, 0.0, 1.0)
