"""Compiled per-cell stress kernels: C compiled once through cffi (as FFCx does for forms).

The isotropic models of :mod:`vnode_dolfinx.physics.materials` (``Corotated``,
``FixedCorotated``, ``NeoHookean``) and :func:`~vnode_dolfinx.physics.materials.signed_svd`
evaluate well-conditioned cells (``det F > 0``, ``sigma_min >= 1e-2 sigma_max``) with one
C loop over cells: a cyclic Jacobi eigensolver of ``F^T F`` gives the rotation-variant
SVD, the diagonal model gives ``P_hat``, its Hessian and the pair terms ``A_ij, B_ij``
(the same closed forms as the NumPy methods), the definiteness projection clamps them,
and ``dP/dF = Z^T D Z`` is assembled in the frame of the SVD. Each cell the kernel
cannot handle is flagged and recomputed by the NumPy reference path (LAPACK's SVD), so
results are those of the NumPy implementation to round-off.

The C source is compiled with the system C compiler the first time it is needed (about
2 s) into ``$VNODE_CACHE_DIR`` (default ``~/.cache/vnode_dolfinx``), keyed by a hash of
the source, and loaded from there afterwards; concurrent ranks compile into private
temporary directories and move the library into place atomically. If compilation
fails, a warning is issued once and everything runs on the NumPy path. Setting
``VNODE_COMPILED_STRESS=0`` (or :func:`use_compiled` ``(False)``) forces the NumPy path.

Cells are the rows of the arrays passed in (whatever numbering the caller uses); nothing
here communicates.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import tempfile
import typing
import warnings
from pathlib import Path

import numpy as np
import numpy.typing as npt

try:
    import cffi
except ImportError:  # pragma: no cover - cffi comes with dolfinx's JIT
    cffi = None

__all__ = [
    "COROTATED",
    "FIXED_COROTATED",
    "NEO_HOOKEAN",
    "available",
    "congruence",
    "diagonal_stress",
    "signed_svd_compiled",
    "use_compiled",
]

FloatArray = npt.NDArray[np.float64]

COROTATED, FIXED_COROTATED, NEO_HOOKEAN = 1, 2, 3

_CDEF = """
int vn_svd(int d, long n, const double *F, double *U, double *s, double *V,
           unsigned char *ok);
int vn_stress(int model, int d, long n, const double *F, const double *mu,
              const double *lam, double c, double pair_tol, int tangent, int definite,
              double *P, double *C, unsigned char *ok);
int vn_congruence(int d, long n, const double *G, const double *Ce, double *C);
"""

_SOURCE = r"""
#include <math.h>

/* Cyclic Jacobi on a symmetric d x d matrix a (full storage); v (= I on entry)
   accumulates the rotations, so a_in = v diag(a_out) v^T. Returns 1 if converged. */
static int jacobi(int d, double a[3][3], double v[3][3])
{
    double scale = 0.0;
    for (int p = 0; p < d; ++p)
        for (int q = 0; q < d; ++q)
            scale += a[p][q] * a[p][q];
    scale = sqrt(scale);
    const double tiny = 1e-18 * scale;
    double off = 0.0;
    for (int sweep = 0; sweep < 8; ++sweep) {
        off = 0.0;
        for (int p = 0; p < d; ++p)
            for (int q = p + 1; q < d; ++q)
                off += a[p][q] * a[p][q];
        if (off <= (1e-15 * scale) * (1e-15 * scale))
            return 1;
        for (int p = 0; p < d; ++p)
            for (int q = p + 1; q < d; ++q) {
                const double apq = a[p][q];
                if (!(fabs(apq) > tiny))
                    continue;
                const double theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                const double at = fabs(theta);
                const double ta = at > 1e150 ? 0.5 / at : 1.0 / (at + sqrt(at * at + 1.0));
                const double t = copysign(ta, theta);
                const double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                a[p][p] -= t * apq;
                a[q][q] += t * apq;
                a[p][q] = a[q][p] = 0.0;
                for (int r = 0; r < d; ++r) {
                    if (r == p || r == q)
                        continue;
                    const double arp = a[r][p], arq = a[r][q];
                    a[r][p] = a[p][r] = c * arp - s * arq;
                    a[r][q] = a[q][r] = s * arp + c * arq;
                }
                for (int r = 0; r < d; ++r) {
                    const double vp = v[r][p], vq = v[r][q];
                    v[r][p] = c * vp - s * vq;
                    v[r][q] = s * vp + c * vq;
                }
            }
    }
    off = 0.0;
    for (int p = 0; p < d; ++p)
        for (int q = p + 1; q < d; ++q)
            off += a[p][q] * a[p][q];
    return off <= (1e-14 * scale) * (1e-14 * scale);
}

static double det(int d, const double *F)
{
    if (d == 2)
        return F[0] * F[3] - F[1] * F[2];
    return F[0] * (F[4] * F[8] - F[5] * F[7]) - F[1] * (F[3] * F[8] - F[5] * F[6])
           + F[2] * (F[3] * F[7] - F[4] * F[6]);
}

/* Signed SVD of a well-conditioned F (row major d x d). Returns 0 if F is not. */
static int svd(int d, const double *F, double U[3][3], double s[3], double V[3][3])
{
    double a[3][3];
    for (int p = 0; p < d; ++p)
        for (int q = 0; q < d; ++q) {
            double acc = 0.0;
            for (int k = 0; k < d; ++k)
                acc += F[k * d + p] * F[k * d + q];
            a[p][q] = acc;
            V[p][q] = p == q ? 1.0 : 0.0;
        }
    const int conv = jacobi(d, a, V);
    for (int p = 0; p < d; ++p)
        s[p] = sqrt(a[p][p] > 0.0 ? a[p][p] : 0.0);
    static const int net3[3][2] = {{0, 1}, {1, 2}, {0, 1}};
    const int nswap = d == 3 ? 3 : 1;
    for (int k = 0; k < nswap; ++k) {
        const int p = net3[k][0], q = net3[k][1];
        if (s[p] < s[q]) {
            const double t = s[p];
            s[p] = s[q];
            s[q] = t;
            for (int r = 0; r < d; ++r) {
                const double vp = V[r][p];
                V[r][p] = V[r][q];
                V[r][q] = -vp;
            }
        }
    }
    if (!(conv && det(d, F) > 0.0 && s[d - 1] >= 1e-2 * s[0]))
        return 0;
    for (int b = 0; b < d; ++b)
        for (int i = 0; i < d; ++i) {
            double acc = 0.0;
            for (int k = 0; k < d; ++k)
                acc += F[i * d + k] * V[k][b];
            U[i][b] = acc / s[b];
        }
    return 1;
}

int vn_svd(int d, long n, const double *F, double *U, double *s, double *V, unsigned char *ok)
{
    const int dd = d * d;
    for (long c = 0; c < n; ++c) {
        double u[3][3], v[3][3], sg[3];
        ok[c] = (unsigned char)svd(d, F + c * dd, u, sg, v);
        if (!ok[c])
            continue;
        for (int i = 0; i < d; ++i) {
            s[c * d + i] = sg[i];
            for (int j = 0; j < d; ++j) {
                U[c * dd + i * d + j] = u[i][j];
                V[c * dd + i * d + j] = v[i][j];
            }
        }
    }
    return 0;
}

static const int PI[3] = {0, 0, 1}, PJ[3] = {1, 2, 2}; /* pairs (0,1), (0,2), (1,2) */

/* The diagonal model: P_hat g, Hessian H, pair terms A, B (see materials.py). */
static void diagonal(int model, int d, const double *s, double mu, double lam, double c,
                     double tol, double *g, double H[3][3], double *A, double *B)
{
    const int np = d == 3 ? 3 : 1;
    if (model == 1) { /* Corotated */
        double tr = 0.0;
        for (int i = 0; i < d; ++i)
            tr += s[i];
        for (int i = 0; i < d; ++i) {
            g[i] = 2.0 * mu * (s[i] - 1.0) + lam * (tr - d);
            for (int j = 0; j < d; ++j)
                H[i][j] = lam + (i == j ? 2.0 * mu : 0.0);
        }
        const double excess = 2.0 * lam * (tr - d) - 4.0 * mu;
        for (int p = 0; p < np; ++p) {
            const double sum = s[PI[p]] + s[PJ[p]];
            A[p] = 2.0 * mu;
            B[p] = 2.0 * mu + excess / (sum > tol ? sum : tol);
        }
    } else if (model == 2) { /* FixedCorotated */
        double J = 1.0, Ji[3], Jij[3];
        for (int i = 0; i < d; ++i)
            J *= s[i];
        for (int i = 0; i < d; ++i) {
            Ji[i] = 1.0;
            for (int k = 0; k < d; ++k)
                if (k != i)
                    Ji[i] *= s[k];
        }
        for (int p = 0; p < np; ++p) {
            Jij[p] = 1.0;
            for (int k = 0; k < d; ++k)
                if (k != PI[p] && k != PJ[p])
                    Jij[p] *= s[k];
        }
        for (int i = 0; i < d; ++i) {
            g[i] = 2.0 * mu * (s[i] - 1.0) + lam * (J - 1.0) * Ji[i];
            for (int j = 0; j < d; ++j)
                H[i][j] = lam * Ji[i] * Ji[j] + (i == j ? 2.0 * mu : 0.0);
        }
        for (int p = 0; p < np; ++p) {
            const double t = lam * (J - 1.0) * Jij[p];
            const double sum = s[PI[p]] + s[PJ[p]];
            H[PI[p]][PJ[p]] += t;
            H[PJ[p]][PI[p]] += t;
            A[p] = 2.0 * mu - t;
            B[p] = 2.0 * mu + t - 4.0 * mu / (sum > tol ? sum : tol);
        }
    } else { /* NeoHookean with the extrapolation below c */
        double cl[3], L = 0.0;
        for (int i = 0; i < d; ++i) {
            cl[i] = s[i] > c ? s[i] : c;
            L += log(cl[i]) + (s[i] - cl[i]) / c;
        }
        const double k = lam * L - mu;
        for (int i = 0; i < d; ++i) {
            g[i] = mu * s[i] + k / cl[i];
            for (int j = 0; j < d; ++j)
                H[i][j] = lam / (cl[i] * cl[j]) + (i == j ? mu : 0.0);
            if (s[i] >= c)
                H[i][i] -= k / (cl[i] * cl[i]);
        }
        for (int p = 0; p < np; ++p) {
            const double si = s[PI[p]], sj = s[PJ[p]], ci = cl[PI[p]], cj = cl[PJ[p]];
            const double diff = si - sj;
            const double w = diff == 0.0 ? (si >= c ? 1.0 : 0.0) : (ci - cj) / diff;
            const double sum = si + sj;
            A[p] = mu - k * w / (ci * cj);
            B[p] = mu + k * (ci + cj) / (ci * cj * (sum > tol ? sum : tol));
        }
    }
}

static void project_psd(int d, double H[3][3])
{
    int pd = H[0][0] > 0.0 && H[0][0] * H[1][1] - H[0][1] * H[1][0] > 0.0;
    if (pd && d == 3) {
        const double dt = H[0][0] * (H[1][1] * H[2][2] - H[1][2] * H[2][1])
                          - H[0][1] * (H[1][0] * H[2][2] - H[1][2] * H[2][0])
                          + H[0][2] * (H[1][0] * H[2][1] - H[1][1] * H[2][0]);
        pd = dt > 0.0;
    }
    if (pd)
        return;
    double a[3][3], Q[3][3];
    for (int i = 0; i < d; ++i)
        for (int j = 0; j < d; ++j) {
            a[i][j] = H[i][j];
            Q[i][j] = i == j ? 1.0 : 0.0;
        }
    jacobi(d, a, Q);
    for (int i = 0; i < d; ++i)
        for (int j = 0; j < d; ++j) {
            double acc = 0.0;
            for (int k = 0; k < d; ++k)
                acc += Q[i][k] * (a[k][k] > 0.0 ? a[k][k] : 0.0) * Q[j][k];
            H[i][j] = acc;
        }
}

/* C[ab,ce] = sum_{m,q} G[b,m] Ce[am,cq] G[e,q] per cell (the tangent at fixed Fp). */
int vn_congruence(int d, long n, const double *G, const double *Ce, double *C)
{
    const int dd = d * d, d4 = dd * dd;
    for (long cell = 0; cell < n; ++cell) {
        const double *g = G + cell * dd, *ce = Ce + cell * d4;
        double *out = C + cell * d4, X[81];
        /* X[a,m,c,e] = sum_q Ce[a,m,c,q] G[e,q] */
        for (int amc = 0; amc < dd * d; ++amc)
            for (int e = 0; e < d; ++e) {
                double acc = 0.0;
                for (int q = 0; q < d; ++q)
                    acc += ce[amc * d + q] * g[e * d + q];
                X[amc * d + e] = acc;
            }
        /* out[a,b,c,e] = sum_m G[b,m] X[a,m,c,e] */
        for (int a = 0; a < d; ++a)
            for (int b = 0; b < d; ++b)
                for (int ce2 = 0; ce2 < dd; ++ce2) {
                    double acc = 0.0;
                    for (int m = 0; m < d; ++m)
                        acc += g[b * d + m] * X[(a * d + m) * dd + ce2];
                    out[(a * d + b) * dd + ce2] = acc;
                }
    }
    return 0;
}

/* Neo-Hookean without the SVD where every singular value is >= c, so that the
   invertible model is the classical one: P = mu (F - F^-T) + lam log J F^-T and
   dP_ij/dF_kl = mu d_ik d_jl + (mu - lam log J) G_il G_kj + lam G_ij G_kl, G = F^-T.
   The test sigma_min >= det F / |cof F|_F >= c (as sigma_1 sigma_2 <= |cof F|) is
   conservative. Returns 0 (nothing written) when it fails. */
static int neo_hookean_classical(int d, const double *F, double mu, double lam, double c,
                                 int tangent, double *P, double *C)
{
    double G[9]; /* cof(F) = det(F) F^-T */
    if (d == 2) {
        G[0] = F[3], G[1] = -F[2], G[2] = -F[1], G[3] = F[0];
    } else {
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) {
                const int r0 = (i + 1) % 3, r1 = (i + 2) % 3, c0 = (j + 1) % 3, c1 = (j + 2) % 3;
                G[i * 3 + j] = F[r0 * 3 + c0] * F[r1 * 3 + c1] - F[r0 * 3 + c1] * F[r1 * 3 + c0];
            }
    }
    const int dd = d * d;
    const double J = det(d, F);
    double cof2 = 0.0;
    for (int k = 0; k < dd; ++k)
        cof2 += G[k] * G[k];
    /* 2D: sigma_min = J / sigma_max and sigma_max <= |F|_F = |cof F|_F. */
    if (!(J > 0.0 && J * J >= c * c * cof2))
        return 0;
    for (int k = 0; k < dd; ++k)
        G[k] /= J;
    const double logJ = log(J), k1 = lam * logJ - mu;
    for (int k = 0; k < dd; ++k)
        P[k] = mu * F[k] + k1 * G[k];
    if (!tangent)
        return 1;
    for (int i = 0; i < d; ++i)
        for (int j = 0; j < d; ++j)
            for (int k = 0; k < d; ++k)
                for (int l = 0; l < d; ++l)
                    C[((i * d + j) * d + k) * d + l] = (i == k && j == l ? mu : 0.0)
                                                       - k1 * G[i * d + l] * G[k * d + j]
                                                       + lam * G[i * d + j] * G[k * d + l];
    return 1;
}

/* cof(X) (so X^-T = cof(X) / det X), row major; returns det X. */
static double cofactor(int d, const double *X, double *G)
{
    if (d == 2) {
        G[0] = X[3], G[1] = -X[2], G[2] = -X[1], G[3] = X[0];
        return X[0] * X[3] - X[1] * X[2];
    }
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            const int r0 = (i + 1) % 3, r1 = (i + 2) % 3, c0 = (j + 1) % 3, c1 = (j + 2) % 3;
            G[i * 3 + j] = X[r0 * 3 + c0] * X[r1 * 3 + c1] - X[r0 * 3 + c1] * X[r1 * 3 + c0];
        }
    return X[0] * G[0] + X[1] * G[1] + X[2] * G[2];
}

/* P of the corotated models without the SVD: the rotation R of the polar decomposition
   F = R S by Higham's scaled Newton iteration X <- (g X + X^-T / g) / 2, then
   Corotated: P = 2 mu (F - R) + lam (tr(R^T F) - d) R;
   FixedCorotated: P = 2 mu (F - R) + lam (J - 1) cof F.
   Only for det F > 0 and s_min / s_max >= det / (|cof F| |F|) >= 1e-2, where this
   equals the diagonalized form. Returns 0 (nothing written) otherwise. */
static int corotated_polar(int model, int d, const double *F, double mu, double lam, double *P)
{
    const int dd = d * d;
    double X[9], G[9], cof[9];
    const double J = cofactor(d, F, cof);
    double nf = 0.0, nc = 0.0;
    for (int k = 0; k < dd; ++k) {
        X[k] = F[k];
        nf += F[k] * F[k];
        nc += cof[k] * cof[k];
    }
    if (!(J > 0.0 && J * J >= 1e-4 * nf * nc))
        return 0;
    int converged = 0;
    for (int it = 0; it < 30 && !converged; ++it) {
        const double det = cofactor(d, X, G);
        double nx = 0.0, ni = 0.0;
        for (int k = 0; k < dd; ++k) {
            G[k] /= det; /* X^-T */
            nx += X[k] * X[k];
            ni += G[k] * G[k];
        }
        const double g = sqrt(sqrt(ni / nx));
        double change = 0.0;
        for (int k = 0; k < dd; ++k) {
            const double x = 0.5 * (g * X[k] + G[k] / g);
            change += (x - X[k]) * (x - X[k]);
            X[k] = x;
        }
        converged = change <= 1e-30 * d; /* quadratic: the next step would be ~1e-30 */
    }
    if (!converged)
        return 0;
    double k2;
    if (model == 1) {
        double tr = 0.0;
        for (int k = 0; k < dd; ++k)
            tr += X[k] * F[k];
        k2 = lam * (tr - d);
        for (int k = 0; k < dd; ++k)
            P[k] = 2.0 * mu * (F[k] - X[k]) + k2 * X[k];
    } else {
        k2 = lam * (J - 1.0);
        for (int k = 0; k < dd; ++k)
            P[k] = 2.0 * mu * (F[k] - X[k]) + k2 * cof[k];
    }
    return 1;
}

int vn_stress(int model, int d, long n, const double *F, const double *mu, const double *lam,
              double c, double tol, int tangent, int definite, double *P, double *C,
              unsigned char *ok)
{
    const int dd = d * d, np = d == 3 ? 3 : 1;
    for (long cell = 0; cell < n; ++cell) {
        double U[3][3], V[3][3], s[3], g[3], H[3][3], A[3], B[3];
        if (model == 3 && !(tangent && definite)
            && neo_hookean_classical(d, F + cell * dd, mu[cell], lam[cell], c, tangent,
                                     P + cell * dd, C + cell * dd * dd)) {
            ok[cell] = 1;
            continue;
        }
        if ((model == 1 || model == 2) && !tangent
            && corotated_polar(model, d, F + cell * dd, mu[cell], lam[cell], P + cell * dd)) {
            ok[cell] = 1;
            continue;
        }
        ok[cell] = (unsigned char)svd(d, F + cell * dd, U, s, V);
        if (!ok[cell])
            continue;
        diagonal(model, d, s, mu[cell], lam[cell], c, tol, g, H, A, B);
        double *Pc = P + cell * dd;
        for (int i = 0; i < d; ++i)
            for (int j = 0; j < d; ++j) {
                double acc = 0.0;
                for (int a = 0; a < d; ++a)
                    acc += U[i][a] * g[a] * V[j][a];
                Pc[i * d + j] = acc;
            }
        if (!tangent)
            continue;
        if (definite) {
            project_psd(d, H);
            for (int p = 0; p < np; ++p) {
                A[p] = A[p] > 0.0 ? A[p] : 0.0;
                B[p] = B[p] > 0.0 ? B[p] : 0.0;
            }
        }
        /* Rows of Z: m_aa, then m_ij + m_ji, then m_ij - m_ji, m_ab = u_a v_b^T. */
        double Z[9][9], DZ[9][9];
        for (int i = 0; i < d; ++i)
            for (int j = 0; j < d; ++j) {
                const int col = i * d + j;
                for (int a = 0; a < d; ++a)
                    Z[a][col] = U[i][a] * V[j][a];
                for (int p = 0; p < np; ++p) {
                    const double mij = U[i][PI[p]] * V[j][PJ[p]];
                    const double mji = U[i][PJ[p]] * V[j][PI[p]];
                    Z[d + p][col] = mij + mji;
                    Z[d + np + p][col] = mij - mji;
                }
            }
        for (int col = 0; col < dd; ++col) {
            for (int a = 0; a < d; ++a) {
                double acc = 0.0;
                for (int b = 0; b < d; ++b)
                    acc += H[a][b] * Z[b][col];
                DZ[a][col] = acc;
            }
            for (int p = 0; p < np; ++p) {
                DZ[d + p][col] = 0.5 * A[p] * Z[d + p][col];
                DZ[d + np + p][col] = 0.5 * B[p] * Z[d + np + p][col];
            }
        }
        double *Cc = C + cell * dd * dd;
        for (int r = 0; r < dd; ++r)
            for (int q = r; q < dd; ++q) {
                double acc = 0.0;
                for (int k = 0; k < dd; ++k)
                    acc += Z[k][r] * DZ[k][q];
                Cc[r * dd + q] = acc;
                Cc[q * dd + r] = acc;
            }
    }
    return 0;
}
"""

_state: dict[str, typing.Any] = {"lib": None, "ffi": None, "tried": False}
_enabled = [os.environ.get("VNODE_COMPILED_STRESS", "1") != "0"]


def _cache_dir() -> Path:
    return Path(os.environ.get("VNODE_CACHE_DIR", Path.home() / ".cache" / "vnode_dolfinx"))


def _compile_and_load() -> tuple[typing.Any, typing.Any]:
    key = hashlib.sha256(f"{_CDEF}{_SOURCE}{cffi.__version__}{sys.version}".encode()).hexdigest()
    name = f"_vnode_stress_{key[:16]}"
    target = _cache_dir() / f"{name}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
    if not target.exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            ffi = cffi.FFI()
            ffi.cdef(_CDEF)
            ffi.set_source(name, _SOURCE, extra_compile_args=["-O3", "-fno-math-errno"])
            built = ffi.compile(tmpdir=tmp)
            os.replace(built, target)
    spec = importlib.util.spec_from_file_location(name, target)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.ffi, module.lib


def _library() -> tuple[typing.Any, typing.Any] | None:
    if not _enabled[0]:
        return None
    if not _state["tried"]:
        _state["tried"] = True
        try:
            if cffi is None:
                raise ImportError("cffi is not installed")
            _state["ffi"], _state["lib"] = _compile_and_load()
        except Exception as err:  # any build failure means: use NumPy
            warnings.warn(
                f"compiled stress kernels unavailable ({err}); using the NumPy path",
                RuntimeWarning,
                stacklevel=3,
            )
    if _state["lib"] is None:
        return None
    return _state["ffi"], _state["lib"]


def use_compiled(flag: bool) -> bool:
    """Switch the compiled kernels on or off (process-wide).

    Args:
        flag: ``True`` to use them where available, ``False`` for the NumPy path.

    Returns:
        The previous setting.
    """
    previous = _enabled[0]
    _enabled[0] = bool(flag)
    return previous


def available() -> bool:
    """Whether the compiled kernels are enabled and built (builds them on first call)."""
    return _library() is not None


def _ptr(ffi: typing.Any, arr: np.ndarray, ctype: str) -> typing.Any:
    return ffi.cast(ctype, ffi.from_buffer(arr))


def signed_svd_compiled(
    F: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.bool_]] | None:
    """Signed SVD of the well-conditioned cells of a validated ``F``.

    Args:
        F: C-contiguous float64 deformation gradients, ``(n, d, d)``.

    Returns:
        ``(U, sigma, V, ok)`` (shapes ``(n, d, d)``, ``(n, d)``, ``(n, d, d)``, ``(n,)``),
        rows valid where ``ok``; ``None`` when the kernels are not available.
    """
    lib = _library()
    if lib is None:
        return None
    ffi, lib = lib
    n, d = F.shape[0], F.shape[1]
    U, V, s = np.empty_like(F), np.empty_like(F), np.empty((n, d))
    ok = np.zeros(n, dtype=np.uint8)
    dp = "double *"
    lib.vn_svd(
        d,
        n,
        _ptr(ffi, F, dp),
        _ptr(ffi, U, dp),
        _ptr(ffi, s, dp),
        _ptr(ffi, V, dp),
        _ptr(ffi, ok, "unsigned char *"),
    )
    return U, s, V, ok.view(bool)


def diagonal_stress(
    model: int,
    F: FloatArray,
    mu: FloatArray,
    lam: FloatArray,
    threshold: float,
    pair_tolerance: float,
    tangent: bool,
    definite: bool,
) -> tuple[FloatArray, FloatArray | None, npt.NDArray[np.bool_]] | None:
    """``P`` (and ``dP/dF``) of a diagonalized model on the well-conditioned cells.

    Args:
        model: :data:`COROTATED`, :data:`FIXED_COROTATED` or :data:`NEO_HOOKEAN`.
        F: C-contiguous float64 deformation gradients, ``(n, d, d)``.
        mu, lam: Lame parameters per cell, ``(n,)``.
        threshold: Neo-Hookean's ``extrapolation_threshold`` (unused otherwise).
        pair_tolerance: Floor of ``sigma_i + sigma_j`` in ``B_ij``.
        tangent: Also compute ``dP/dF``.
        definite: Project the diagonal-space blocks of the tangent to PSD.

    Returns:
        ``(P, dPdF, ok)`` with shapes ``(n, d, d)``, ``(n, d, d, d, d)`` (``None``
        without ``tangent``) and ``(n,)``; rows valid where ``ok``. ``None`` when the
        kernels are not available.
    """
    lib = _library()
    if lib is None:
        return None
    ffi, lib = lib
    n, d = F.shape[0], F.shape[1]
    mu = np.ascontiguousarray(np.broadcast_to(mu, (n,)), dtype=np.float64)
    lam = np.ascontiguousarray(np.broadcast_to(lam, (n,)), dtype=np.float64)
    P = np.empty_like(F)
    C = np.empty((n, d, d, d, d)) if tangent else np.empty((1, 1))
    ok = np.zeros(n, dtype=np.uint8)
    dp = "double *"
    lib.vn_stress(
        model,
        d,
        n,
        _ptr(ffi, F, dp),
        _ptr(ffi, mu, dp),
        _ptr(ffi, lam, dp),
        float(threshold),
        float(pair_tolerance),
        int(tangent),
        int(definite),
        _ptr(ffi, P, dp),
        _ptr(ffi, C, dp),
        _ptr(ffi, ok, "unsigned char *"),
    )
    return P, (C if tangent else None), ok.view(bool)


def congruence(G: FloatArray, Ce: FloatArray) -> FloatArray | None:
    """``C_abce = sum_mq G_bm Ce_amcq G_eq`` per cell (the tangent at fixed ``Fp``).

    Args:
        G: ``Fp^{-1}``, C-contiguous float64, ``(n, d, d)``.
        Ce: Elastic tangent, C-contiguous float64, ``(n, d, d, d, d)``.

    Returns:
        ``(n, d, d, d, d)``; ``None`` when the kernels are not available.
    """
    lib = _library()
    if lib is None:
        return None
    ffi, lib = lib
    n, d = G.shape[0], G.shape[1]
    C = np.empty((n, d, d, d, d))
    dp = "double *"
    lib.vn_congruence(d, n, _ptr(ffi, G, dp), _ptr(ffi, Ce, dp), _ptr(ffi, C, dp))
    return C
