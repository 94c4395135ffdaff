"""Narrow-phase CCD throughput on the 7,279 sample queries, next to ipctk's.

    python benchmarks/bench_ccd.py [--quick]

Value: queries per CPU second of :func:`vnode_dolfinx.collisions.ccd.vertex_face` and
``edge_edge`` over all sample queries (both kinds, one batch each), best of a few
repeats. Baseline, measured in the same run on the same queries: ipctk's
``TightInclusionCCD`` (tolerance 1e-6, max_iterations 1e6, one query per call, one
thread, through :func:`vnode_dolfinx.collisions.ipc_backend.ipc_vertex_face` and
``ipc_edge_edge``) if ipctk imports; without ipctk (the JSON says so) and with
``--quick``, this solver called once per query on a subset. A vectorised plain
floating-point cubic solver (the classic coplanarity-cubic CCD, which misses
collisions) is measured too. False
negatives and positives of all are recorded in ``params``.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

from _harness import emit  # noqa: E402

from vnode_dolfinx.collisions import ccd  # noqa: E402
from vnode_dolfinx.collisions.ipc_backend import (  # noqa: E402
    ipc_edge_edge,
    ipc_vertex_face,
    ipctk_available,
    ipctk_version,
)
from vnode_dolfinx.collisions.samples import load_sample_queries  # noqa: E402

SAMPLES = ROOT / ".." / "shared" / "data" / "ccd-sample-queries"
TOLERANCE = 1e-6
#: Tight-Inclusion's published default (ipctk defaults to 1e7, ~5x slower here, same answers).
IPCTK_MAX_ITERATIONS = 1_000_000


def cubic_ccd(x0: np.ndarray, x1: np.ndarray, vertex_face: bool) -> np.ndarray:
    """Plain floating-point CCD: real roots of the coplanarity cubic, then an inside test.

    The textbook method (Provot 1997; Bridson et al. 2002) with no tolerance: the
    baseline that misses collisions on degenerate queries.
    """
    d = x1 - x0

    def lin(i, j):  # x_i - x_j as a linear polynomial (value at t = 0, slope)
        return x0[:, i] - x0[:, j], d[:, i] - d[:, j]

    if vertex_face:  # det(f1 - f0, f2 - f0, p - f0)
        a, b, c = lin(2, 1), lin(3, 1), lin(0, 1)
    else:  # det(ea1 - ea0, eb1 - eb0, eb0 - ea0)
        a, b, c = lin(1, 0), lin(3, 2), lin(2, 0)
    # (a0 + t a1) x (b0 + t b1) . (c0 + t c1): cubic coefficients, highest first
    k0 = np.cross(a[0], b[0])
    k1 = np.cross(a[0], b[1]) + np.cross(a[1], b[0])
    k2 = np.cross(a[1], b[1])
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
    coef = np.stack(
        (
            dot(k2, c[1]),
            dot(k2, c[0]) + dot(k1, c[1]),
            dot(k1, c[0]) + dot(k0, c[1]),
            dot(k0, c[0]),
        ),
        axis=1,
    )
    n = x0.shape[0]
    hit = np.zeros(n, dtype=bool)
    roots = np.full((n, 3), np.nan)
    lead = np.abs(coef).max(axis=1)
    for deg in (3, 2, 1):  # companion matrices, degree dropping where leading terms vanish
        top = 3 - deg
        sel = np.flatnonzero((np.abs(coef[:, top]) > 1e-14 * lead) & np.isnan(roots[:, 0]))
        if top:
            sel = sel[(np.abs(coef[sel, :top]) <= 1e-14 * lead[sel, None]).all(axis=1)]
        if sel.size == 0:
            continue
        cm = np.zeros((sel.size, deg, deg))
        cm[:, 0, :] = -coef[sel, top + 1 :] / coef[sel, top, None]
        if deg > 1:
            cm[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
        ev = np.linalg.eigvals(cm)
        real = np.where(np.abs(ev.imag) < 1e-12, ev.real, np.nan)
        roots[sel, :deg] = real
    for r in roots.T:
        ok = (r >= 0.0) & (r <= 1.0)
        t = np.where(ok, r, 0.0)[:, None, None]
        x = x0 + t * d
        if vertex_face:
            e1, e2, w = x[:, 2] - x[:, 1], x[:, 3] - x[:, 1], x[:, 0] - x[:, 1]
            d11, d12, d22 = dot(e1, e1), dot(e1, e2), dot(e2, e2)
            w1, w2 = dot(w, e1), dot(w, e2)
            den = d11 * d22 - d12 * d12
            with np.errstate(divide="ignore", invalid="ignore"):
                u = (d22 * w1 - d12 * w2) / den
                v = (d11 * w2 - d12 * w1) / den
            inside = (u >= 0) & (v >= 0) & (u + v <= 1)
        else:
            e1, e2, w = x[:, 1] - x[:, 0], x[:, 3] - x[:, 2], x[:, 2] - x[:, 0]
            d11, d12, d22 = dot(e1, e1), dot(e1, e2), dot(e2, e2)
            w1, w2 = dot(w, e1), dot(w, e2)
            den = d11 * d22 - d12 * d12
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (d22 * w1 - d12 * w2) / den
                q = (d12 * w1 - d11 * w2) / den
            inside = (s >= 0) & (s <= 1) & (q >= 0) & (q <= 1)
        hit |= ok & inside
    return hit


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="one repeat, no ipctk")
    args = parser.parse_args()
    if not SAMPLES.is_dir():
        print(f"bench_ccd: no sample queries at {SAMPLES.resolve()}; skipped")
        return
    data = {k: load_sample_queries(SAMPLES, k) for k in ("vertex-face", "edge-edge")}
    n_total = sum(d.truth.size for d in data.values())
    fns = {"vertex-face": ccd.vertex_face, "edge-edge": ccd.edge_edge}
    repeats = 1 if args.quick else 3
    params: dict = {
        "queries": n_total,
        "tolerance": TOLERANCE,
        "timer": "process_time (CPU s)",
        "load_average": os.getloadavg()[0],
    }

    ours_cpu = 0.0
    ours_wall = 0.0
    for kind, d in data.items():
        fns[kind](d.x0[:16], d.x1[:16])  # warm up
        best, best_wall = np.inf, np.inf
        for _ in range(repeats):
            t, w = time.process_time(), time.perf_counter()
            res = fns[kind](d.x0, d.x1, TOLERANCE)
            best = min(best, time.process_time() - t)
            best_wall = min(best_wall, time.perf_counter() - w)
        stats = ccd.ccd_stats()
        ours_cpu += best
        ours_wall += best_wall
        params[f"ours_{kind}"] = {
            "queries": int(d.truth.size),
            "collisions": int(d.truth.sum()),
            "false_negatives": int((d.truth & ~res.hit).sum()),
            "false_positives": int((~d.truth & res.hit).sum()),
            "queries_per_s": d.truth.size / best,
            "box_checks": int(stats.checks.sum()),
            "rounds": stats.rounds,
        }
    value = n_total / ours_cpu
    params["ours_queries_per_wall_s"] = n_total / ours_wall

    # plain floating-point cubic (always measured: it shows why robustness matters)
    cubic_cpu = 0.0
    for kind, d in data.items():
        t = time.process_time()
        hit = cubic_ccd(d.x0, d.x1, kind == "vertex-face")
        cubic_cpu += time.process_time() - t
        params[f"cubic_{kind}"] = {
            "false_negatives": int((d.truth & ~hit).sum()),
            "false_positives": int((~d.truth & hit).sum()),
        }
    params["cubic_queries_per_s"] = n_total / cubic_cpu

    if not ipctk_available():
        params["ipctk"] = "not importable here (pip install ipctk)"
    if ipctk_available() and not args.quick:
        import ipctk

        if hasattr(ipctk, "set_num_threads"):
            ipctk.set_num_threads(1)
        ipc_fns = {"vertex-face": ipc_vertex_face, "edge-edge": ipc_edge_edge}
        cpu = 0.0
        for kind, d in data.items():
            t = time.process_time()
            theirs = ipc_fns[kind](d.x0, d.x1, TOLERANCE, IPCTK_MAX_ITERATIONS)
            dt = time.process_time() - t
            cpu += dt
            ours = fns[kind](d.x0, d.x1, TOLERANCE)
            both = ours.hit & theirs.hit
            params[f"ipctk_{kind}"] = {
                "false_negatives": int((d.truth & ~theirs.hit).sum()),
                "false_positives": int((~d.truth & theirs.hit).sum()),
                "queries_per_s": d.truth.size / dt,
                "same_answers": int((ours.hit == theirs.hit).sum()),
                "median_toi_ours_minus_ipctk": float(np.median(ours.toi[both] - theirs.toi[both]))
                if both.any()
                else None,
            }
        baseline = n_total / cpu
        params["baseline"] = (
            f"ipctk {ipctk_version()} TightInclusionCCD (tolerance {TOLERANCE:g}, max_iterations "
            f"{IPCTK_MAX_ITERATIONS}, one query per call, 1 thread)"
        )
    else:
        # our own solver called once per query (how a scalar CCD library is used), on
        # every 20th query
        cpu, count = 0.0, 0
        for kind, d in data.items():
            t = time.process_time()
            for i in range(0, d.truth.size, 20):
                fns[kind](d.x0[i : i + 1], d.x1[i : i + 1], TOLERANCE)
            cpu += time.process_time() - t
            count += len(range(0, d.truth.size, 20))
        baseline = count / cpu
        params["baseline"] = "this solver, one query per call (every 20th query); no ipctk"
    emit(
        "ccd_throughput",
        value=value,
        baseline=baseline,
        target=1.0,
        params=params,
        better="higher",
        unit="queries/s",
        notes="CCD queries per CPU second on all sample queries; baseline as in params.",
    )


if __name__ == "__main__":
    main()
