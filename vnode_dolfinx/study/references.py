"""Sharper references for the SENT and centre-crack plates than the handbook formulas.

Tada's SENT formula and Feddersen's centre-crack formula are good to about 0.5 %
(REFERENCE.md), which hides every difference between the methods below that. The
reference here is computed (:func:`sharp_reference`): two independent ladders of
crack-tip enriched P1 on meshes graded towards the tips (``refine``, default 16), the
conforming crack and the embedded crack (structured meshes, the same grading),
``n = W/h`` doubling, each extrapolated by Richardson from its last three points
(order ``p`` from their ratio of differences, kept in ``[0.5, 3]``; 1 otherwise).
Its error is estimated as the largest of: the difference between the two
extrapolations, and, per ladder, the change of its extrapolation from the previous
triple of points. The result is cached as JSON (:func:`write_references`,
``docs/sif/reference.json``) with how it was computed, so the studies and the docs
reuse it (:func:`load_reference`, :func:`rescore`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from mpi4py import MPI

import numpy as np

from .convergence import make_case, richardson
from .plates import run_sif

__all__ = [
    "load_reference",
    "rescore",
    "doubling_limit",
    "sharp_reference",
    "write_references",
]


def doubling_limit(ns: Sequence[int], K: Sequence[float]) -> tuple[float, float]:
    """The limit of a ladder with ``n`` doubling, by :func:`~.convergence.richardson`
    on its last three values, the order estimated within ``[0.5, 3]`` (first order
    outside that range or on a ladder that is not monotone).

    Args:
        ns: ``(m,)`` cells across the width (each twice the previous), ``m >= 3``.
        K: ``(m,)`` values.

    Returns:
        ``(K_inf, p)``: the extrapolated value and the order used.

    Raises:
        ValueError: fewer than three points, or ``n`` not doubling.
    """
    ns = np.asarray(ns, dtype=np.float64)
    if len(ns) < 3 or len(K) != len(ns):
        raise ValueError(f"Richardson needs three or more points, got {len(ns)}")
    if not np.allclose(ns[1:] / ns[:-1], 2.0):
        raise ValueError(f"n must double along the ladder, got {ns.tolist()}")
    r = richardson(
        1.0 / ns[-3:],
        np.asarray(K, dtype=np.float64)[-3:],
        order_bounds=(0.5, 3.0),
        fallback_order=1.0,
    )
    return float(r["value"][0]), float(r["order"][0])


def sharp_reference(
    name: str,
    ratio: float | None = None,
    ns: Sequence[int] = (20, 40, 80, 160, 320),
    refine: float = 16.0,
    nu: float = 0.3,
    comm: MPI.Comm = MPI.COMM_WORLD,
    log=None,
) -> dict:
    """The extrapolated K_I of a study plate (collective).

    Args:
        name: ``"sent"`` or ``"centre"`` (:func:`~vnode_dolfinx.study.convergence.make_case`).
        ratio: a/W or 2a/W (default the study's).
        ns: the ladder (doubling, at least four points for the error estimate).
        refine: the grading towards the tips.
        nu: Poisson's ratio (plane strain).
        log: optional ``callable(str)`` (rank 0).

    Returns:
        ``{"K_ref", "error_estimate", "relative_error_estimate", "handbook_K",
        "ladders": {label: {"n", "K_I", "wall_time", "K_inf", "order",
        "K_inf_previous"}}, "how"}``.
    """
    base = make_case(name, ratio, nu=nu)
    W = base.plate.width
    ladders = {}
    handbook = None
    for method in ("conforming", "embedded"):
        c0 = replace(base, method=method, mesh="structured", refine=float(refine), enrich="tip")
        Ks, ts = [], []
        for n in ns:
            r = run_sif(replace(c0, h=W / n), comm)
            Ks.append(float(np.mean([t["K_I"] for t in r.tips])))
            ts.append(r.wall_time)
            handbook = r.tips[0].get("reference_K_I", handbook)
            if log is not None and comm.rank == 0:
                log(
                    f"{name} {method}+tip graded {refine:g} n={n} K_I={Ks[-1]:.7f} "
                    f"t={r.wall_time:.1f}s"
                )
        K_inf, p = doubling_limit(ns, Ks)
        prev = doubling_limit(ns[:-1], Ks[:-1])[0] if len(ns) >= 4 else np.nan
        ladders[f"{method}+tip, structured, graded {refine:g}"] = {
            "n": [int(n) for n in ns],
            "K_I": Ks,
            "wall_time": ts,
            "K_inf": K_inf,
            "order": p,
            "K_inf_previous": float(prev),
        }
    vals = [v["K_inf"] for v in ladders.values()]
    K_ref = float(np.mean(vals))
    est = [abs(vals[0] - vals[1])]
    est += [
        abs(v["K_inf"] - v["K_inf_previous"])
        for v in ladders.values()
        if np.isfinite(v["K_inf_previous"])
    ]
    err = float(max(est))
    return {
        "case": name,
        "ratio": ratio,
        "nu": nu,
        "K_ref": K_ref,
        "error_estimate": err,
        "relative_error_estimate": err / K_ref,
        "handbook_K": handbook,
        "handbook_over_reference": None if handbook is None else handbook / K_ref,
        "ladders": ladders,
        "how": "mean of the Richardson extrapolations (last three points, n doubling) of "
        "two ladders of crack-tip enriched P1 (conforming and embedded crack), structured "
        f"meshes graded {refine:g} towards the tips; error estimate: the largest of their "
        "difference and each extrapolation's change from the previous triple",
    }


def write_references(refs: Sequence[dict], path: str | Path) -> Path:
    """Cache references as JSON (call on one rank): ``{case: reference}``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    old = json.loads(path.read_text()) if path.is_file() else {}
    old.update({r["case"]: r for r in refs})
    path.write_text(json.dumps(old, indent=1) + "\n")
    return path


def load_reference(path: str | Path, name: str) -> dict:
    """The cached reference of a case.

    Raises:
        ValueError: the file or the case is missing.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no reference file {str(path)!r} (run vnode-study reference)")
    refs = json.loads(path.read_text())
    if name not in refs:
        raise ValueError(f"reference file {str(path)!r} has no case {name!r}")
    return refs[name]


def rescore(rows: Sequence[dict], K_ref: float) -> list[dict]:
    """Rows of a convergence ladder with ``error``, ``signed_error`` and ``K_ref``
    recomputed against another reference (from the mean ``K_I`` of each row)."""
    out = []
    for r in rows:
        e = float(r["K_I"]) / K_ref - 1.0
        out.append({**r, "K_ref": K_ref, "error": abs(e), "signed_error": e})
    return out
