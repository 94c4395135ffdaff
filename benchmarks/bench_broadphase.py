"""Broad-phase primitives per second per core, next to ipctk's and brute force.

    python benchmarks/bench_broadphase.py [--quick]

Scene: two interlocked tori (``2 * nu * nv * 2`` triangles) whose vertices move by a
random step of about a third of an edge length. Value: primitives (vertices + edges +
triangles) per CPU second of :func:`vnode_dolfinx.collisions.broadphase.candidates`
(vertex-face and edge-edge candidates from swept boxes), best of a few repeats; one
NumPy thread. Baseline, in the same run on the same scene: ipctk's ``HashGrid``
broad phase with one thread (``build`` + vertex-face + edge-edge candidates; its
``LBVH`` and ``SweepAndPrune`` are recorded too) if ipctk imports (the JSON says so
when it does not; then the baseline is brute force timed on a subset and scaled
quadratically). The previous implementation's figure on this machine is not rerun:
see docs/collisions.md. The goal of at least 1e6 primitives/s per core is in
``params``.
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

from vnode_dolfinx.collisions import broadphase as bp  # noqa: E402
from vnode_dolfinx.collisions._meshes import torus  # noqa: E402
from vnode_dolfinx.collisions.ipc_backend import ipctk_available  # noqa: E402

GOAL = 1.0e6


def run_ipctk(x0, x1, edges, faces, repeats: int) -> dict:
    """ipctk's broad phases (one thread) on the scene: CPU seconds and candidate counts."""
    import ipctk

    if hasattr(ipctk, "set_num_threads"):
        ipctk.set_num_threads(1)
    a, b = np.asfortranarray(x0), np.asfortranarray(x1)
    e = np.asfortranarray(edges.astype(np.int32))
    f = np.asfortranarray(faces.astype(np.int32))
    out = {"version": getattr(ipctk, "__version__", "?")}
    for name in ("HashGrid", "LBVH", "SweepAndPrune"):
        if not hasattr(ipctk, name):
            continue
        best = np.inf
        for _ in range(repeats):
            bp_ = getattr(ipctk, name)()
            t = time.process_time()
            bp_.build(a, b, e, f, 0.0)
            vf = bp_.detect_face_vertex_candidates()
            ee = bp_.detect_edge_edge_candidates()
            best = min(best, time.process_time() - t)
        out[name] = {"cpu": best, "vf": len(vf), "ee": len(ee)}
    return out


def scene(nu: int, nv: int, seed: int = 0):
    """Two interlocked tori moving by a random step; ``(faces, x0, x1)``."""
    xa, fa = torus(nu, nv)
    xb, fb = torus(nu, nv, center=(1.0, 0.0, 0.0))
    xb = xb[:, [0, 2, 1]]  # in the xz plane, through the first one's hole
    x0 = np.vstack([xa, xb])
    faces = np.vstack([fa, fb + len(xa)])
    step = 2.0 * np.pi / nu / 3.0
    x1 = x0 + step * np.random.default_rng(seed).standard_normal(x0.shape)
    return faces, x0, x1


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small scene, one repeat")
    args = parser.parse_args()
    nu, nv = (60, 30) if args.quick else (300, 150)
    repeats = 1 if args.quick else 3
    faces, x0, x1 = scene(nu, nv)
    edges = bp.surface_edges(faces)
    n_prim = len(x0) + len(edges) + len(faces)
    params: dict = {
        "scene": f"two interlocked tori {nu}x{nv}",
        "vertices": len(x0),
        "edges": len(edges),
        "faces": len(faces),
        "primitives": n_prim,
        "timer": "process_time (CPU s)",
        "goal_primitives_per_s": GOAL,
        "load_average": os.getloadavg()[0],
    }

    bp.candidates(faces[:100], x0, x1)  # warm up
    best, best_wall = np.inf, np.inf
    for _ in range(repeats):
        t, w = time.process_time(), time.perf_counter()
        cand = bp.candidates(faces, x0, x1, edges=edges)
        best = min(best, time.process_time() - t)
        best_wall = min(best_wall, time.perf_counter() - w)
    value = n_prim / best
    params.update(
        {
            "ours_seconds": best,
            "ours_primitives_per_wall_s": n_prim / best_wall,
            "ours_vf_candidates": len(cand.vf),
            "ours_ee_candidates": len(cand.ee),
            "goal_met": bool(value >= GOAL),
        }
    )

    # brute force on a subset (first faces of the first torus), scaled quadratically
    sub = faces[: max(len(faces) // 64, 200)]
    used = np.unique(sub)
    remap = np.full(len(x0), -1)
    remap[used] = np.arange(len(used))
    t = time.process_time()
    ref = bp.brute_force_candidates(remap[sub], x0[used], x1[used])
    dt = time.process_time() - t
    sub_prim = len(used) + len(ref.edges) + len(sub)
    brute = n_prim / (dt * (n_prim / sub_prim) ** 2)
    mine = bp.candidates(remap[sub], x0[used], x1[used])
    params["brute_force_primitives_per_s_scaled"] = brute
    params["brute_force_subset_primitives"] = sub_prim
    params["brute_force_subset_agrees"] = bool(
        len(mine.vf) == len(ref.vf) and len(mine.ee) == len(ref.ee)
    )

    baseline, base_name = brute, "brute force on a subset, scaled as n^2"
    if ipctk_available():
        out = run_ipctk(x0, x1, edges, faces, repeats)
        params["ipctk"] = f"ipctk {out['version']}, 1 thread"
        for name in ("HashGrid", "LBVH", "SweepAndPrune"):
            if name in out:
                r = out[name]
                params[f"ipctk_{name}"] = {
                    "primitives_per_s": n_prim / r["cpu"],
                    "vf_candidates": r["vf"],
                    "ee_candidates": r["ee"],
                }
        if "HashGrid" in out:
            baseline = n_prim / out["HashGrid"]["cpu"]
            base_name = f"ipctk {out['version']} HashGrid, 1 thread"
    else:
        params["ipctk"] = "not importable here (pip install ipctk)"
    params["baseline"] = base_name
    emit(
        "broadphase_throughput",
        value=value,
        baseline=baseline,
        target=1.0,
        params=params,
        better="higher",
        unit="primitives/s",
        notes="Broad-phase primitives per CPU second (one core); goal 1e6 in params.",
    )


if __name__ == "__main__":
    main()
