"""Broad-phase primitives per second per core, next to ipctk's and brute force.

    python benchmarks/bench_broadphase.py [--quick] [--ipctk-python PATH]

Scene: two interlocked tori (``2 * nu * nv * 2`` triangles) whose vertices move by a
random step of about a third of an edge length. Value: primitives (vertices + edges +
triangles) per CPU second of :func:`vnode_dolfinx.collisions.broadphase.candidates`
(vertex-face and edge-edge candidates from swept boxes), best of a few repeats; one
NumPy thread. Baseline, in the same run on the same scene: ipctk's ``HashGrid``
broad phase with one thread (``build`` + vertex-face + edge-edge candidates), if ipctk
imports here or through ``--ipctk-python`` (default ``$VNODE_IPCTK_PYTHON`` or
``/tmp/venv-ipc/bin/python``); otherwise brute force timed on a subset and scaled
quadratically. The goal of at least 1e6 primitives/s per core is in ``params``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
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

GOAL = 1.0e6

IPCTK_SCRIPT = r"""
import json, sys, time
import numpy as np
import ipctk
if hasattr(ipctk, "set_num_threads"):
    ipctk.set_num_threads(1)
d = np.load(sys.argv[1])
x0, x1 = np.asfortranarray(d["x0"]), np.asfortranarray(d["x1"])
e = np.asfortranarray(d["edges"].astype(np.int32))
f = np.asfortranarray(d["faces"].astype(np.int32))
out = {"version": getattr(ipctk, "__version__", "?")}
for name in ("HashGrid", "LBVH", "SweepAndPrune"):
    if not hasattr(ipctk, name):
        continue
    best = None
    for _ in range(int(sys.argv[2])):
        b = getattr(ipctk, name)()
        t = time.process_time()
        b.build(x0, x1, e, f, 0.0)
        vf = b.detect_face_vertex_candidates()
        ee = b.detect_edge_edge_candidates()
        dt = time.process_time() - t
        best = dt if best is None else min(best, dt)
    out[name] = {"cpu": best, "vf": len(vf), "ee": len(ee)}
print(json.dumps(out))
"""


def ipctk_python(arg: str | None) -> str | None:
    """An interpreter that can import ipctk, or ``None``."""
    try:
        import ipctk  # noqa: F401

        return sys.executable
    except ImportError:
        pass
    for cand in (arg, os.environ.get("VNODE_IPCTK_PYTHON"), "/tmp/venv-ipc/bin/python"):
        if cand and Path(cand).exists():
            if subprocess.run([cand, "-c", "import ipctk"], capture_output=True).returncode == 0:
                return cand
    return None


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
    parser.add_argument("--quick", action="store_true", help="small scene, no ipctk")
    parser.add_argument("--ipctk-python", default=None, help="interpreter with ipctk")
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

    py = None if args.quick else ipctk_python(args.ipctk_python)
    baseline, base_name = brute, "brute force on a subset, scaled as n^2"
    if py is not None:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "scene.npz"
            np.savez(path, x0=x0, x1=x1, edges=edges, faces=faces)
            res = subprocess.run(
                [py, "-c", IPCTK_SCRIPT, str(path), str(repeats)],
                capture_output=True,
                text=True,
                check=True,
            )
        out = json.loads(res.stdout.strip().splitlines()[-1])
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
