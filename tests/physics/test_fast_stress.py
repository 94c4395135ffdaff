"""The fast stress paths (compiled kernels, blocked NumPy Jacobi SVD) against the reference.

The reference is the algorithm the package had before the fast paths: LAPACK's SVD for
every cell, the diagonal model of the material, and the dense diagonal-space tangent
``T`` rotated by ``U (T : (U^T dF V)) V^T``. The fast paths must give the same ``P``
and ``dP/dF`` to round-off on every kind of deformation gradient, in 2D and 3D, with
and without the definiteness projection, with the compiled kernels on and off.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zlib

import numpy as np
import pytest

from vnode_dolfinx.physics import kernels, tangent_with_plasticity
from vnode_dolfinx.physics.materials import (
    Corotated,
    FixedCorotated,
    NeoHookean,
    signed_svd,
)

ISOTROPIC = [Corotated, FixedCorotated, NeoHookean]
KINDS = [
    "generic",
    "rotation",
    "compressed",
    "inverted",
    "near_zero",
    "repeated",
    "huge_stretch",
    "mixed",
]


def rotations(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(n, d, d)))
    Q = Q * np.sign(np.diagonal(R, axis1=1, axis2=2))[:, None, :]
    Q[np.linalg.det(Q) < 0, :, 0] *= -1.0
    return Q


def sample_F(kind: str, n: int, d: int) -> np.ndarray:
    """``(n, d, d)`` deformation gradients of one kind (``mixed``: all kinds)."""
    rng = np.random.default_rng(zlib.crc32(f"{kind}{n}{d}".encode()))
    if kind == "mixed":
        return np.concatenate([sample_F(k, n // 7 + 1, d) for k in KINDS[:-1]])[:n]
    if kind == "generic":
        s = rng.uniform(0.4, 1.8, (n, d))
    elif kind == "rotation":
        s = np.ones((n, d))
    elif kind == "compressed":  # deep in neo-Hookean's extrapolated region too
        s = rng.uniform(0.02, 0.7, (n, d))
    elif kind == "inverted":
        s = rng.uniform(0.6, 1.5, (n, d))
        s[:, -1] = rng.uniform(-0.5, -0.01, n)
    elif kind == "near_zero":
        s = rng.uniform(0.5, 1.5, (n, d))
        s[:, -1] = rng.uniform(-1e-4, 1e-4, n)
    elif kind == "repeated":
        s = rng.uniform(0.4, 1.6, (n, d))
        s[:, 1] = s[:, 0] + np.where(np.arange(n) % 2 == 0, 0.0, 1e-9)
    elif kind == "huge_stretch":  # up to 1e3 apart: both sides of the fast-path limit
        s = np.exp(rng.uniform(-3.5, 3.5, (n, d)))
    else:  # pragma: no cover
        raise ValueError(kind)
    return rotations(rng, n, d) @ (s[:, :, None] * np.swapaxes(rotations(rng, n, d), 1, 2))


def reference_svd(F: np.ndarray):
    U, s, Vh = np.linalg.svd(F)
    V = np.swapaxes(Vh, 1, 2).copy()
    for R in (U, V):
        flip = np.linalg.det(R) < 0.0
        R[flip, :, -1] *= -1.0
        s[flip, -1] *= -1.0
    return U, s, V


def reference(material, F: np.ndarray, definite: bool):
    """``P`` and ``dP/dF`` by the pre-fast-path algorithm."""
    n, d = F.shape[0], F.shape[1]
    U, s, V = reference_svd(F)
    mu, lam = material.cellwise_lame(n, d)
    P = np.einsum("nia,na,nja->nij", U, material.P_hat(s, mu, lam), V)
    H = material.hessian_hat(s, mu, lam)
    A, B = material.pair_terms(s, mu, lam)
    if definite:
        w, Q = np.linalg.eigh(H)
        H = np.einsum("nik,nk,njk->nij", Q, np.maximum(w, 0.0), Q)
        A, B = np.maximum(A, 0.0), np.maximum(B, 0.0)
    T = np.zeros((n, d, d, d, d))
    for i in range(d):
        for k in range(d):
            T[:, i, i, k, k] = H[:, i, k]
    pairs = [(i, j) for i in range(d) for j in range(i + 1, d)]
    for p, (i, j) in enumerate(pairs):
        a, b = 0.5 * (A[:, p] + B[:, p]), 0.5 * (A[:, p] - B[:, p])
        T[:, i, j, i, j] = T[:, j, i, j, i] = a
        T[:, i, j, j, i] = T[:, j, i, i, j] = b
    C = np.einsum("nia,njb,nabce,nkc,nle->nijkl", U, V, T, U, V, optimize=True)
    return P, C


def relative_error(x: np.ndarray, ref: np.ndarray) -> float:
    """Largest per-cell error over the per-cell size of ``ref`` (floored at 1)."""
    n = ref.shape[0]
    err = np.abs(x - ref).reshape(n, -1).max(axis=1)
    size = np.maximum(np.abs(ref).reshape(n, -1).max(axis=1), 1.0)
    return float(np.max(err / size)) if n else 0.0


@pytest.fixture(params=[True, False], ids=["compiled", "numpy"])
def compiled(request):
    previous = kernels.use_compiled(request.param)
    yield request.param
    kernels.use_compiled(previous)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("model", ISOTROPIC)
def test_fast_paths_match_reference(compiled, model, d: int) -> None:
    F = sample_F("mixed", 140, d)  # 20 cells of every kind
    # Cellwise moduli exercise the recomputation of the cells the fast path leaves.
    E = np.linspace(1.0, 3.0, F.shape[0])
    material = model(E=E, nu=0.3)
    P_ref, C_ref = reference(material, F, definite=False)
    assert relative_error(material.P(F), P_ref) < 1e-12
    for definite in (False, True):
        if definite:
            P_ref, C_ref = reference(material, F, definite=True)
        P, C = material.stress_and_tangent(F, definite)
        assert relative_error(P, P_ref) < 1e-12
        assert relative_error(C, C_ref) < 1e-11
        assert relative_error(material.dPdF(F, definite), C_ref) < 1e-11


@pytest.mark.parametrize("d", [2, 3])
def test_fast_svd_matches_lapack(compiled, d: int) -> None:
    F = sample_F("mixed", 140, d)
    U, s, V = signed_svd(F)
    _, s_ref, _ = reference_svd(F)
    scale = np.abs(s_ref[:, :1])
    assert np.max(np.abs(s - s_ref) / scale) < 1e-12
    assert np.allclose(
        U @ (s[:, :, None] * np.swapaxes(V, 1, 2)), F, rtol=0, atol=1e-12 * scale.max()
    )
    for R in (U, V):
        assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(d), atol=1e-12)
        assert np.allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_kernels_build() -> None:
    previous = kernels.use_compiled(True)
    try:
        assert kernels.available()
        previous_off = kernels.use_compiled(False)
        assert previous_off is True and not kernels.available()
    finally:
        kernels.use_compiled(previous)


def test_blocks_and_empty_input(compiled) -> None:
    """More cells than one block of the NumPy path, and no cells at all."""
    F = sample_F("mixed", 17000, 3)
    material = NeoHookean(1.0, 0.3)
    P_ref, C_ref = reference(material, F[::97], definite=True)
    P, C = material.stress_and_tangent(F, True)
    assert relative_error(P[::97], P_ref) < 1e-12 and relative_error(C[::97], C_ref) < 1e-11
    P0, C0 = material.stress_and_tangent(np.zeros((0, 3, 3)), True)
    assert P0.shape == (0, 3, 3) and C0.shape == (0, 3, 3, 3, 3)


@pytest.mark.parametrize("d", [2, 3])
def test_tangent_with_plasticity_matches_einsum(compiled, d: int) -> None:
    F = sample_F("mixed", 60, d)
    Fp = np.eye(d) + 0.1 * sample_F("generic", 60, d)
    Fp *= (np.linalg.det(Fp) ** (-1.0 / d))[:, None, None]
    material = NeoHookean(1.0, 0.3)
    P, C = tangent_with_plasticity(material, F, Fp, True)
    G = np.linalg.inv(Fp)
    P_ref, C_ref = reference(material, F @ G, definite=True)
    assert relative_error(P, P_ref @ np.swapaxes(G, 1, 2)) < 1e-12
    assert relative_error(C, np.einsum("nbm,namcq,neq->nabce", G, C_ref, G)) < 1e-11


def test_each_cell_is_independent_of_the_others(compiled) -> None:
    """A cell's result does not depend on which cells share its call (or its rank)."""
    # Nearly converged cells (rotations: F^T F = I to round-off) next to cells that
    # need several Jacobi sweeps.
    near = sample_F("rotation", 200, 3)
    F = np.concatenate([sample_F("generic", 300, 3), near, sample_F("mixed", 200, 3)])
    material = FixedCorotated(1.0, 0.3)
    whole, part = signed_svd(F), signed_svd(near)
    assert all(np.array_equal(x[300:500], y) for x, y in zip(whole, part))
    whole = material.stress_and_tangent(F, True)
    part = material.stress_and_tangent(near, True)
    assert all(np.array_equal(x[300:500], y) for x, y in zip(whole, part))


def test_failed_build_falls_back_to_numpy(tmp_path) -> None:
    """If the kernels cannot be built, one warning, and the NumPy path gives the result."""
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("")
    code = (
        "import warnings, numpy as np\n"
        "from vnode_dolfinx.physics import NeoHookean, kernels\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    P = NeoHookean(1.0, 0.3).P(np.diag([1.2, 1.0, 0.9])[None])\n"
        "assert not kernels.available()\n"
        "assert [str(w.message).startswith('compiled stress kernels unavailable')"
        " for w in caught] == [True], caught\n"
        "print(repr(float(P[0, 0, 0])))\n"
    )
    env = {**os.environ, "VNODE_CACHE_DIR": str(blocker / "cache")}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    P_ref, _ = reference(NeoHookean(1.0, 0.3), np.diag([1.2, 1.0, 0.9])[None], False)
    assert float(out.stdout.split()[-1]) == pytest.approx(P_ref[0, 0, 0], rel=1e-13)
