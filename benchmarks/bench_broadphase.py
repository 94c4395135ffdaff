"""Broad-phase primitives per second per core, next to ipctk's and brute force.

    python benchmarks/bench_broadphase.py [--quick]

Scene: two interlocked tori (``2 * nu * nv * 2`` triangles) whose vertices move by a
random step of about a third of an edge length. Value: primitives (vertices + edges +
triangles) per CPU second of :func:`vnode_dolfinx.collisions.broadphase.candidates`
(vertex-face and edge-edge candidates from swept boxes), best of a few repeats (the
median is recorded too); one NumPy thread. Baseline, in the same run on the same
scene: ipctk's ``HashGrid`` broad phase with one thread (``build`` + vertex-face +
edge-edge candidates; its ``LBVH`` and ``SweepAndPrune`` are recorded too) if ipctk
imports (the JSON says so when it does not; then the baseline is brute force timed on
a subset and scaled quadratically). Ours and ipctk's run interleaved, repeat by
repeat, so a change of load on the machine hits both alike. A second scene, reported
in ``params["rigid"]`` only, moves the second torus rigidly (a small rotation and a
shift of half an edge) plus noise of a twentieth of an edge. The previous
implementation's figure on this machine is not rerun: see docs/collisions.md. The goal
of at least 1e6 primitives/s per core is in ``params``.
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
from vnode_dolfinx.collisions.ipc_backend import ipctk_available  # noqa: E402
from vnode_dolfinx.core.meshgen import torus_triangles  # noqa: E402

GOAL = 1.0e6


def ipctk_phases(x0, x1, edges, faces) -> dict:
    """ipctk's broad phases (one thread) on the scene, as ``{name: run()}``.

    Each ``run()`` builds and queries once and returns ``(cpu_seconds, vf, ee)``.
    """
    import ipctk

    if hasattr(ipctk, "set_num_threads"):
        ipctk.set_num_threads(1)
    a, b = np.asfortranarray(x0), np.asfortranarray(x1)
    e = np.asfortranarray(edges.astype(np.int32))
    f = np.asfortranarray(faces.astype(np.int32))

    def runner(cls):
        def run():
            bp_ = cls()
            t = time.process_time()
            bp_.build(a, b, e, f, 0.0)
            vf = bp_.detect_face_vertex_candidates()
            ee = bp_.detect_edge_edge_candidates()
            return time.process_time() - t, len(vf), len(ee)

        return run

    names = ("HashGrid", "LBVH", "SweepAndPrune")
    return {name: runner(getattr(ipctk, name)) for name in names if hasattr(ipctk, name)}


def measure(faces, x0, x1, edges, repeats: int, with_ipctk: bool) -> dict:
    """Ours and ipctk's broad phases interleaved, repeat by repeat, on one scene.

    Returns:
        Per method ``{"cpu": [s, ...], "vf": k, "ee": l}``; ``SweepAndPrune`` (slow)
        runs at most twice.
    """
    runs = {}

    def ours():
        t = time.process_time()
        cand = bp.candidates(faces, x0, x1, edges=edges)
        return time.process_time() - t, len(cand.vf), len(cand.ee)

    runs["ours"] = ours
    if with_ipctk:
        runs.update(ipctk_phases(x0, x1, edges, faces))
    out = {name: {"cpu": []} for name in runs}
    for r in range(repeats):
        for name, run in runs.items():
            if name == "SweepAndPrune" and r >= 2:
                continue
            cpu, vf, ee = run()
            out[name].update(vf=vf, ee=ee)
            out[name]["cpu"].append(cpu)
    return out


def rates(n_prim: int, cpu: list) -> dict:
    """Best and median primitives per CPU second."""
    return {
        "primitives_per_s": n_prim / min(cpu),
        "primitives_per_s_median": n_prim / float(np.median(cpu)),
    }


def scene(nu: int, nv: int, seed: int = 0):
    """Two interlocked tori moving by a random step; ``(faces, x0, x1)``."""
    xa, fa = torus_triangles(nu, nv)
    xb, fb = torus_triangles(nu, nv, center=(1.0, 0.0, 0.0))
    xb = xb[:, [0, 2, 1]]  # in the xz plane, through the first one's hole
    x0 = np.vstack([xa, xb])
    faces = np.vstack([fa, fb + len(xa)])
    step = 2.0 * np.pi / nu / 3.0
    x1 = x0 + step * np.random.default_rng(seed).standard_normal(x0.shape)
    return faces, x0, x1


def rigid_scene(nu: int, nv: int, seed: int = 1):
    """The tori, the second one moved rigidly plus small noise; ``(faces, x0, x1)``."""
    faces, x0, _ = scene(nu, nv, seed)
    half = len(x0) // 2
    edge = 2.0 * np.pi / nu
    angle = edge / 2.0  # about half an edge at unit radius
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x1 = x0.copy()
    centre = x0[half:].mean(axis=0)
    x1[half:] = (x0[half:] - centre) @ rot.T + centre + np.array([0.0, 0.0, edge / 2.0])
    x1 += edge / 20.0 * np.random.default_rng(seed).standard_normal(x0.shape)
    return faces, x0, x1


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small scene, one repeat")
    args = parser.parse_args()
    nu, nv = (60, 30) if args.quick else (300, 150)
    repeats = 1 if args.quick else 7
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
        "repeats": repeats,
        "goal_primitives_per_s": GOAL,
        "load_average": os.getloadavg()[0],
    }
    bp.candidates(faces[:100], x0, x1)  # warm up
    with_ipctk = ipctk_available()
    res = measure(faces, x0, x1, edges, repeats, with_ipctk)
    ours = rates(n_prim, res["ours"]["cpu"])
    value = ours["primitives_per_s"]
    params.update(
        {
            "ours_seconds": min(res["ours"]["cpu"]),
            "ours_primitives_per_s_median": ours["primitives_per_s_median"],
            "ours_vf_candidates": res["ours"]["vf"],
            "ours_ee_candidates": res["ours"]["ee"],
            "goal_met": bool(value >= GOAL),
            "goal_met_median": bool(ours["primitives_per_s_median"] >= GOAL),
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
        np.array_equal(mine.vf[np.lexsort(mine.vf.T[::-1])], ref.vf)
        and np.array_equal(mine.ee[np.lexsort(mine.ee.T[::-1])], ref.ee)
    )

    baseline, base_name = brute, "brute force on a subset, scaled as n^2"
    if with_ipctk:
        import ipctk

        version = getattr(ipctk, "__version__", "?")
        params["ipctk"] = f"ipctk {version}, 1 thread"
        for name, r in res.items():
            if name != "ours":
                params[f"ipctk_{name}"] = {
                    **rates(n_prim, r["cpu"]),
                    "vf_candidates": r["vf"],
                    "ee_candidates": r["ee"],
                }
        if "HashGrid" in res:
            baseline = n_prim / min(res["HashGrid"]["cpu"])
            base_name = f"ipctk {version} HashGrid, 1 thread"
    else:
        params["ipctk"] = "not importable here (pip install ipctk)"
    params["baseline"] = base_name

    # the second scene: a rigid motion plus small noise (reported here only)
    faces_r, x0_r, x1_r = rigid_scene(nu, nv)
    res_r = measure(faces_r, x0_r, x1_r, edges, repeats, with_ipctk)
    rigid = {"scene": "the tori, the second rotated by half an edge and shifted, noise 1/20"}
    for name, r in res_r.items():
        rigid[name] = {
            **rates(n_prim, r["cpu"]),
            "vf_candidates": r["vf"],
            "ee_candidates": r["ee"],
        }
    params["rigid"] = rigid
    emit(
        "broadphase_throughput",
        value=value,
        baseline=baseline,
        target=1.0,
        params=params,
        better="higher",
        unit="primitives/s",
        notes="Broad-phase primitives per CPU second (one core), best of the repeats; "
        "goal 1e6 in params.",
    )


if __name__ == "__main__":
    main()
