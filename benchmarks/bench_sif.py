"""Stress intensity factors: error against run time, embedded cracks vs conforming meshes.

Ladders of mesh sizes ``h = W/n`` on the single edge notch plate (a/W = 0.3, H = 2W,
plane strain; Tada's K_I as the reference) for three curves on the same mesh kind:
the embedded crack with crack-tip enrichment (``enrich="tip"``), the plain embedded
crack and the plain conforming mesh (the usual peer), uniform and graded towards the
tip (``refine = 16``: cells of h/16 at the tip, the same grading for all), side by
side in one run (one untimed warm-up per curve; the curves run interleaved per size,
fastest of ``repeat`` runs). Records, per mesh kind and grading (``<tag>`` =
``structured``, ``structured_graded``, ...), for ``<m>`` = ``enriched`` (the
enriched embedded crack) and ``plain`` (the plain one), each against the conforming
mesh:

1. ``sif_<m>_time_to_2pct_<tag>``: value = wall time at which the embedded method reaches
   2 % error in K_I, baseline = the same for the conforming mesh (log-log
   interpolation between ladder points, extrapolation from the last two when not
   reached). Target: ratio <= 1 (the issue's goal).
2. ``sif_<m>_error_at_equal_time_<tag>``: value = embedded |error| at the run time of the
   conforming mesh's finest point with an error of at least 0.5 % (below it the
   handbook formula is not more accurate; log-log interpolation on the embedded
   curve), baseline = the conforming |error| there. Target: ratio <= 1 (at equal run time the
   embedded method is at least as accurate).
3. ``sif_<m>_error_finest_<tag>``: value = embedded |error| at the finest mesh, baseline =
   conforming |error| there (informative; equal n, not equal time).

``params`` hold the whole ladder (n, dofs, wall time, K_I, error per method).

Run: ``python benchmarks/bench_sif.py [--quick]`` (``--quick``: graded structured only,
n = 10, 20, one run per point: a smoke run; its times sit at the fixed-cost floor, so
its ratios mean little).
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import emit, parse_args

from vnode_dolfinx.study.convergence import error_at, make_case, run_ladder


def time_to(rows: list[dict], tol: float) -> float:
    """Wall time at which a curve reaches ``tol`` (log-log interpolation, or
    extrapolation from its last two points)."""
    pts = sorted((r["wall_time"], r["error"]) for r in rows)
    t, e = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    for i in range(1, len(pts)):
        if e[i] <= np.log(tol) < e[i - 1]:
            s = (np.log(tol) - e[i - 1]) / (e[i] - e[i - 1])
            return float(np.exp(t[i - 1] + s * (t[i] - t[i - 1])))
    if e[0] <= np.log(tol):
        return float(np.exp(t[0]))
    slope = (e[-1] - e[-2]) / (t[-1] - t[-2])
    return float(np.exp(t[-1] + (np.log(tol) - e[-1]) / slope)) if slope < 0 else float("inf")


def main() -> None:
    args = parse_args(__doc__.split("\n")[0])
    comm = MPI.COMM_WORLD
    if args.quick:
        plan = [("structured", 16.0, [10, 20])]
    else:
        plan = [
            (mesh, refine, ns)
            for mesh in ("structured", "unstructured")
            for refine, ns in ((1.0, [20, 40, 80, 160]), (16.0, [5, 10, 20, 40, 80]))
        ]
    base = make_case("sent", 0.3)
    for mesh, refine, ns in plan:
        tag = mesh + ("_graded" if refine != 1 else "")
        rows = run_ladder(
            base,
            ns,
            methods=("embedded", "conforming"),
            meshes=(mesh,),
            refines=(refine,),
            enrich=("tip", "none"),
            repeat=1 if args.quick else 3,
            comm=comm,
        )
        con = [r for r in rows if r["method"] == "conforming"]
        curves = {
            "enriched": [r for r in rows if r["method"] == "embedded" and r["enrich"] == "tip"],
            "plain": [r for r in rows if r["method"] == "embedded" and r["enrich"] == "none"],
        }
        ladder = {
            m: [{k: r[k] for k in ("n", "dofs", "wall_time", "K_I", "signed_error")} for r in rr]
            for m, rr in (*curves.items(), ("conforming", con))
        }
        params = {
            "case": "SENT a/W = 0.3, H = 2W, plane strain",
            "mesh": mesh,
            "refine": refine,
            "n": ns,
            "K_ref": con[0]["K_ref"],
            "ladder": ladder,
        }
        # the finest conforming point still above the handbook's accuracy (0.5 %)
        ref = ([r for r in con if r["error"] >= 0.005] or con[:1])[-1]
        t_ref = ref["wall_time"]
        for m, emb in curves.items():
            what = "enriched embedded" if m == "enriched" else "plain embedded"
            emit(
                f"sif_{m}_time_to_2pct_{tag}",
                value=time_to(emb, 0.02),
                baseline=time_to(con, 0.02),
                target=1.0,
                params=params,
                notes=f"value: wall time [s] at which the {what} crack reaches 2 % error "
                "in K_I; baseline: the same for the conforming crack mesh",
            )
            emit(
                f"sif_{m}_error_at_equal_time_{tag}",
                value=error_at(emb, t_ref),
                baseline=ref["error"],
                target=1.0,
                unit="1",
                params={**params, "wall_time": t_ref},
                notes=f"value: {what} |K_I error| at the conforming mesh's run time at "
                f"n = {ref['n']} ({t_ref:.3g} s, its finest point with an error >= 0.5 %, "
                "the handbook's accuracy); baseline: conforming |error| there",
            )
            emit(
                f"sif_{m}_error_finest_{tag}",
                value=emb[-1]["error"],
                baseline=con[-1]["error"],
                target=1.5,
                unit="1",
                params=params,
                notes=f"value: {what} |K_I error| at n = {ns[-1]}; baseline: conforming",
            )


if __name__ == "__main__":
    main()
