"""Constitutive models against compiled UFL: P and dP/dF per cell over one residual assembly.

value: the worst, over every material the package offers (LinearElastic, Corotated,
FixedCorotated, NeoHookean, and NeoHookean through HenckyPlasticity's return mapping
plus the stress and tangent at fixed ``Fp``), of the wall time of ``P(F)`` and of
``stress_and_tangent(F)`` (with and without the definiteness projection) on every cell
of a Kuhn box mesh; baseline: the wall time of dolfinx's compiled assembly of the UFL
neo-Hookean residual ``inner(P(I + grad u), grad v) dx`` on the same mesh (forms
compiled beforehand, JIT excluded), in the same run. ``F`` comes from a smooth random
deformation with a few inverted cells. Every per-material ratio is in ``params``.
Times are CPU times of this process (best of three), so the ratio does not depend on
what else the machine runs.
Paper scale: 384 K tetrahedra (``--quick``: 20 K).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import emit, parse_args

import dolfinx
import ufl

from vnode_dolfinx.bridge import meshes, spaces
from vnode_dolfinx.physics import (
    Corotated,
    FixedCorotated,
    HenckyPlasticity,
    LinearElastic,
    NeoHookean,
    PlasticState,
    stress_with_plasticity,
    tangent_with_plasticity,
)


def best_of(fn, repeats: int) -> float:
    """Smallest CPU time of this process over ``repeats`` calls of ``fn`` [s].

    CPU time, not wall time: on a machine shared with other jobs the wall time of each
    side depends on the load at that moment, the CPU time much less. Both sides are
    single-threaded (the batched LAPACK calls and dolfinx's assembly alike).
    """
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def deformation_gradients(n: int, seed: int = 0) -> np.ndarray:
    """``(n, 3, 3)`` gradients of a smooth random deformation, 0.2 % of cells inverted.

    Rows follow a pseudo-position ``t`` in [0, 1]: a random rotation field, a stretch
    of up to 30 % and a shear of up to 20 % varying smoothly along ``t``.
    """
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    k = rng.uniform(1.0, 3.0, size=(3, 3))
    phase = rng.uniform(0.0, 2 * np.pi, size=(3, 3))
    G = np.eye(3) + 0.25 * np.sin(2 * np.pi * k * t[:, None, None] + phase)
    angle = 2.0 * np.pi * t
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((n, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    F = R @ G
    flip = rng.choice(n, size=max(1, n // 500), replace=False)
    F[flip, :, 2] *= -0.5
    return F


def main() -> None:
    args = parse_args(__doc__.split("\n")[0])
    comm = MPI.COMM_SELF
    n = (15, 15, 15) if args.quick else (40, 40, 40)
    repeats = 3
    x, cells = meshes.box_simplices(n)
    msh = meshes.mesh_from_arrays(comm, x, cells, validate=False)
    num_cells = msh.topology.index_map(3).size_local

    # The baseline: compiled UFL neo-Hookean residual, F and P included.
    V = spaces.function_space(msh, "Lagrange", 1, shape=(3,))
    u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
    u.interpolate(lambda p: np.stack([0.1 * np.sin(p[1]), 0.05 * p[0] * p[2], 0.1 * p[2]]))
    mu_c, lam_c = 3.8e5, 5.7e5
    F = ufl.Identity(3) + ufl.grad(u)
    Finv_T = ufl.inv(F).T
    P_ufl = mu_c * (F - Finv_T) + lam_c * ufl.ln(ufl.det(F)) * Finv_T
    residual = dolfinx.fem.form(ufl.inner(P_ufl, ufl.grad(v)) * ufl.dx)
    b = dolfinx.fem.assemble_vector(residual)  # warm-up (JIT done above)
    t_ufl = best_of(lambda: dolfinx.fem.assemble_vector(residual), repeats)
    del b

    F = deformation_gradients(num_cells)
    E, nu = 1e6, 0.3
    materials = {
        "LinearElastic": LinearElastic(E, nu),
        "Corotated": Corotated(E, nu),
        "FixedCorotated": FixedCorotated(E, nu),
        "NeoHookean": NeoHookean(E, nu),
    }
    ratios: dict[str, float] = {}
    for name, mat in materials.items():
        ratios[f"{name}.P"] = best_of(lambda: mat.P(F), repeats) / t_ufl
        for definite in (False, True):
            key = f"{name}.stress_and_tangent(definite={definite})"
            ratios[key] = best_of(lambda: mat.stress_and_tangent(F, definite), repeats) / t_ufl
    # Plasticity: one return mapping from a state that yields in some cells, then P at Fp.
    plastic = HenckyPlasticity(yield_strain=0.15)
    state = PlasticState.identity(num_cells, 3)
    ratios["HenckyPlasticity.return_mapping"] = (
        best_of(lambda: plastic.return_mapping(F, state), repeats) / t_ufl
    )
    Fp = plastic.return_mapping(F, state).state.Fp
    nh = materials["NeoHookean"]
    ratios["stress_with_plasticity(NeoHookean)"] = (
        best_of(lambda: stress_with_plasticity(nh, F, Fp), repeats) / t_ufl
    )
    ratios["tangent_with_plasticity(NeoHookean, definite=True)"] = (
        best_of(lambda: tangent_with_plasticity(nh, F, Fp, True), repeats) / t_ufl
    )

    worst = max(ratios, key=ratios.get)
    for key, r in ratios.items():
        print(f"  {key:55s} {r:8.2f} x UFL  ({r * t_ufl / num_cells * 1e6:.3f} us/cell)")
    emit(
        "constitutive_vs_ufl",
        value=ratios[worst] * t_ufl,
        baseline=t_ufl,
        target=2.0,
        params={
            "cells": int(num_cells),
            "inverted_cells": int(np.sum(np.linalg.det(F) < 0)),
            "worst": worst,
            "ufl_us_per_cell": t_ufl / num_cells * 1e6,
            "ratios": {k: round(r, 3) for k, r in ratios.items()},
        },
        notes=(
            "value: slowest of P / stress_and_tangent / plasticity over the materials [s]; "
            "baseline: compiled UFL neo-Hookean residual assembly on the same mesh [s]"
        ),
    )


if __name__ == "__main__":
    main()
