"""Error against run time: ladders of mesh sizes for embedded and conforming cracks.

:func:`run_ladder` runs one :class:`~vnode_dolfinx.study.plates.SifCase` per mesh
size, method, mesh kind and tip placement, on a plate with a handbook K (REFERENCE.md
section 5), and :func:`write_report` writes

- ``<name>.csv``: one row per run,
- ``<name>.md``: the table, and the run time at which each curve first reaches 2 % and
  1 % error,
- ``<name>.png``: relative error of K_I against wall time, one curve per method.

The wall time of a run is the whole computation (mesh generation, crack, solve, K),
after one untimed warm-up run per curve (form compilation, imports); the minimum over
``repeat`` runs is kept.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from mpi4py import MPI

import numpy as np

from vnode_dolfinx._lazy import optional

from .plates import SifCase, edge_crack, interior_crack, run_sif

__all__ = [
    "CASES",
    "curve_label",
    "enrich_label",
    "equal_time_ratios",
    "error_at",
    "make_case",
    "read_rows",
    "richardson",
    "reach_times",
    "run_ladder",
    "write_report",
]

#: Plates with a handbook K_I: single edge notch (H = 2W) and centre crack (H = 2W).
CASES = ("sent", "centre")


def make_case(name: str, ratio: float | None = None, **kwargs) -> SifCase:
    """A study case: ``"sent"`` (edge crack, ``ratio = a/W``, default 0.3) or
    ``"centre"`` (centre crack, ``ratio = 2a/W``, default 0.4), in a plate of width 1
    and height 2; ``kwargs`` go to :class:`SifCase`."""
    W, H = 1.0, 2.0
    if name == "sent":
        plate = edge_crack(W, H, (0.3 if ratio is None else ratio) * W)
    elif name == "centre":
        a = 0.5 * (0.4 if ratio is None else ratio) * W
        plate = interior_crack(W, H, (0.5 * W - a, 0.5 * H), (0.5 * W + a, 0.5 * H))
    else:
        raise ValueError(f"case must be one of {CASES}, got {name!r}")
    return SifCase(plate=plate, **kwargs)


def enrich_label(enrich) -> str:
    """``""`` (none), ``"+tip"`` or ``"+r0.02"`` (geometric radius)."""
    if enrich in (None, "none"):
        return ""
    return "+tip" if enrich == "tip" else f"+r{float(enrich):g}"


def curve_label(
    method: str, mesh: str, placement: str = "mesh", refine: float = 1.0, enrich="none"
) -> str:
    """``"embedded, structured"``, ``"embedded[inside], unstructured"``,
    ``"conforming, structured, graded 16"``, ``"embedded+tip, structured"``, ..."""
    m = method if (method == "conforming" or placement == "mesh") else f"{method}[{placement}]"
    m += enrich_label(enrich)
    return f"{m}, {mesh}" + (f", graded {refine:g}" if refine != 1 else "")


def run_ladder(
    base: SifCase,
    ns: Sequence[int],
    *,
    methods=("embedded", "conforming"),
    meshes=("structured", "unstructured"),
    placements=("mesh",),
    refines=(1.0,),
    enrich=("none",),
    conforming_enrich=("none",),
    repeat: int = 1,
    comm: MPI.Comm = MPI.COMM_WORLD,
    log=None,
) -> list[dict]:
    """Run a case over mesh sizes ``h = W / n`` (collective).

    Args:
        base: the case (its ``h``, ``method``, ``mesh``, ``tip_placement`` are varied).
        ns: cells across the width.
        methods, meshes: which curves.
        placements: tip placements of the embedded method.
        refines: mesh gradings (``SifCase.refine``), the same for both methods.
        enrich: crack-tip enrichments of the embedded curves (``SifCase.enrich``:
            ``"none"``, ``"tip"`` or a radius), one curve each.
        conforming_enrich: the same for the conforming curves.
        repeat: runs per point; the fastest is kept. The curves run interleaved
            (all curves at one size, then the next size).
        log: optional ``callable(str)`` for progress (rank 0).

    Returns:
        One row (dict) per run, equal on every rank.
    """
    W = base.plate.width
    rows = []
    curves = [
        (refine, mesh, method, placement, e)
        for refine in refines
        for mesh in meshes
        for method in methods
        for placement in (placements if method == "embedded" else ("mesh",))
        for e in (enrich if method == "embedded" else conforming_enrich)
    ]
    bases = []
    for refine, mesh, method, placement, e in curves:
        c0 = replace(
            base,
            h=W / min(ns),
            mesh=mesh,
            method=method,
            tip_placement=placement,
            refine=float(refine),
            enrich=e,
        )
        run_sif(c0, comm)  # warm-up: JIT, gmsh, imports
        bases.append(c0)
    best: dict = {}
    # interleaved: every curve runs at each size (and repeat) before the next, so load
    # changes on a shared machine hit all curves alike
    for n in ns:
        for _ in range(max(1, repeat)):
            for i, c0 in enumerate(bases):
                r = run_sif(replace(c0, h=W / n), comm)
                if (i, n) not in best or r.wall_time < best[i, n].wall_time:
                    best[i, n] = r
    for i, (refine, mesh, method, placement, e) in enumerate(curves):
        label = curve_label(method, mesh, placement, refine, e)
        for n in ns:
            b = best[i, n]
            errs = [t.get("error_K_I", np.nan) for t in b.tips]
            enr = b.info.get("enrichment", {})
            row = {
                "curve": label,
                "method": method,
                "mesh": mesh,
                "tip_placement": placement,
                "refine": float(refine),
                "enrich": str(e),
                "n": int(n),
                "h": W / n,
                "dofs": b.num_dofs + enr.get("enrichment_dofs", 0),
                "enrichment_dofs": enr.get("enrichment_dofs", 0),
                "wall_time": b.wall_time,
                "solve_time": b.timings["solve"],
                "mesh_time": b.timings["mesh_generation"],
                "body_time": b.timings["mesh_and_crack"] - b.timings["mesh_generation"],
                "sif_time": b.timings["sif"],
                "K_I": float(np.mean([t["K_I"] for t in b.tips])),
                "K_ref": b.tips[0].get("reference_K_I", np.nan),
                "error": float(np.max(np.abs(errs))),
                "signed_error": float(errs[int(np.argmax(np.abs(errs)))]),
                "K_II": float(np.max(np.abs([t["K_II"] for t in b.tips]))),
                "J_over_G": float(np.mean([t["J"] / t["G_from_K"] for t in b.tips])),
                "ranks": comm.size,
            }
            rows.append(row)
            if log is not None and comm.rank == 0:
                log(
                    f"{label:40s} n={n:4d} dofs={row['dofs']:7d} "
                    f"t={row['wall_time']:7.2f}s error={row['signed_error']:+.4f}"
                )
    return rows


def richardson(
    hs: Sequence[float],
    values: Sequence,
    order: float | None = None,
    *,
    order_bounds: tuple[float, float] | None = None,
    fallback_order: float = 2.0,
) -> dict:
    """Richardson extrapolation of ``values (m, k)`` on mesh sizes ``hs (m,)`` to
    ``h = 0`` from the three finest (or two, with a given ``order``).

    With three sizes the observed order ``p = log(|f_2 - f_1| / |f_1 - f_0|) /
    log(h_2 / h_1)`` (``h_0 < h_1 < h_2``) is estimated per column; the extrapolation
    is ``f_0 + (f_0 - f_1) / ((h_1 / h_0)^p - 1)``; its error is estimated by the
    difference to the extrapolation with the order rounded to the nearest integer (at
    least the distance of ``f_0`` to the extrapolated value times 1e-3).

    Args:
        hs: ``(m,)`` mesh sizes, any order.
        values: ``(m,)`` or ``(m, k)`` values, row ``i`` on ``hs[i]``.
        order: the convergence order, if known (then two sizes suffice).
        order_bounds: ``(lo, hi)``: an estimated order outside these bounds, or one
            from differences of opposite signs (a ladder that is not monotone), is
            replaced by ``fallback_order``.
        fallback_order: the order used where the estimate is not finite (or rejected
            by ``order_bounds``).

    Returns:
        ``{"value": (k,), "order": (k,), "error_estimate": (k,) relative}``.

    Raises:
        ValueError: too few sizes, or ``values`` not matching ``hs``.
    """
    hs = np.asarray(hs, dtype=np.float64)
    f = np.atleast_2d(np.asarray(values, dtype=np.float64).T).T
    if len(hs) < 2 or (order is None and len(hs) < 3):
        raise ValueError(
            f"Richardson extrapolation needs 3 mesh sizes (2 with an order), got {len(hs)}"
        )
    if f.shape[0] != len(hs):
        raise ValueError(f"{f.shape[0]} rows of values for {len(hs)} mesh sizes")
    o = np.argsort(hs)
    hs, f = hs[o], f[o]
    r = hs[1] / hs[0]
    if order is None:
        d_fine, d_coarse = f[0] - f[1], f[1] - f[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            p = np.log(np.abs(d_coarse) / np.abs(d_fine)) / np.log(hs[2] / hs[1])
        ok = np.isfinite(p)
        if order_bounds is not None:
            lo, hi = order_bounds
            ok &= (d_fine * d_coarse > 0) & (p >= lo) & (p <= hi)
        p = np.where(ok, p, float(fallback_order))
    else:
        p = np.full(f.shape[1], float(order))
    val = f[0] + (f[0] - f[1]) / (r**p - 1.0)
    pr = np.maximum(np.round(p), 1.0)
    alt = f[0] + (f[0] - f[1]) / (r**pr - 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.maximum(np.abs(val - alt), 1e-3 * np.abs(f[0] - val)) / np.abs(val)
    return {"value": val, "order": p, "error_estimate": err}


def reach_times(rows: Sequence[dict], tol: float) -> dict[str, dict]:
    """Per curve, the run time at which the error first drops to ``tol``.

    Returns:
        ``{curve: {"first_point": t or None, "interpolated": t or None}}``: the wall
        time of the first ladder point with ``error <= tol``, and a log-log
        interpolation between the last point above and the first below it.
    """
    out = {}
    for label in dict.fromkeys(r["curve"] for r in rows):
        pts = sorted((r["wall_time"], r["error"]) for r in rows if r["curve"] == label)
        first = interp = None
        for i, (t, e) in enumerate(pts):
            if e <= tol:
                first = t
                if i > 0 and pts[i - 1][1] > tol:
                    (t0, e0), (t1, e1) = pts[i - 1], pts[i]
                    s = (np.log(tol) - np.log(e0)) / (np.log(e1) - np.log(e0))
                    interp = float(np.exp(np.log(t0) + s * (np.log(t1) - np.log(t0))))
                else:
                    interp = t
                break
        out[label] = {"first_point": first, "interpolated": interp}
    return out


def error_at(rows: Sequence[dict], wall_time: float) -> float:
    """|error| of one curve at a given run time: log-log interpolation along the ladder
    (in the order of n), extrapolated from the two end points outside it."""
    rr = sorted(rows, key=lambda r: r["n"])
    t = np.log([r["wall_time"] for r in rr])
    e = np.log([r["error"] for r in rr])
    x = np.log(wall_time)
    for i in range(1, len(rr)):
        if min(t[i - 1], t[i]) <= x <= max(t[i - 1], t[i]) and t[i] != t[i - 1]:
            s = (x - t[i - 1]) / (t[i] - t[i - 1])
            return float(np.exp(e[i - 1] + s * (e[i] - e[i - 1])))
    i0, i1 = (0, 1) if x < t[0] else (-2, -1)
    slope = (e[i1] - e[i0]) / (t[i1] - t[i0]) if t[i1] != t[i0] else 0.0
    return float(np.exp(e[i1] + slope * (x - t[i1])))


def _peers(rows: Sequence[dict]) -> list[tuple[str, str]]:
    """``(embedded curve, conforming curve)`` pairs to compare: same mesh kind and
    grading, tip placement ``"mesh"``; every embedded curve against the plain
    conforming one, and an enriched embedded curve also against the conforming curve
    with the same enrichment."""
    info = {}
    for r in rows:
        info.setdefault(
            r["curve"],
            (
                r["method"],
                r["mesh"],
                r.get("refine", 1.0),
                r["tip_placement"],
                r.get("enrich", "none"),
            ),
        )
    pairs = []
    for ce, (m, mesh, ref, _, e) in info.items():
        if m != "embedded" or info[ce][3] != "mesh":
            continue
        for cc, (m2, mesh2, ref2, _, e2) in info.items():
            if m2 == "conforming" and mesh2 == mesh and ref2 == ref and e2 in ("none", e):
                pairs.append((ce, cc))
    return pairs


def equal_time_ratios(
    rows: Sequence[dict], min_error: float = 0.005
) -> dict[tuple[str, str], list[tuple[float, float]]]:
    """Embedded against conforming at equal run time: for each pair of
    :func:`_peers`, the embedded curve evaluated (:func:`error_at`) at the run time
    of each conforming ladder point whose error is at least ``min_error`` (default
    0.5 %, the accuracy of the handbook formulas: smaller errors against them mean
    nothing).

    Returns:
        ``{(embedded curve, conforming curve): [(wall time, embedded error /
        conforming error), ...]}``.
    """
    out = {}
    for ce, cc in _peers(rows):
        emb = [q for q in rows if q["curve"] == ce]
        if len(emb) < 2:
            continue
        pts = [
            (r["wall_time"], error_at(emb, r["wall_time"]) / r["error"])
            for r in rows
            if r["curve"] == cc and r["error"] >= min_error
        ]
        if pts:
            out[ce, cc] = pts
    return out


def reach_table(buf: io.StringIO, rows: Sequence[dict], tols: Sequence[float]) -> None:
    """Write the markdown table of :func:`reach_times`: one row per curve, one column
    per error in ``tols``."""
    buf.write("| curve | " + " | ".join(f"{100 * t:g} %" for t in tols) + " |\n")
    buf.write("|---|" + "---:|" * len(tols) + "\n")
    reach = {t: reach_times(rows, t) for t in tols}
    for label in reach[tols[0]]:
        cells = []
        for t in tols:
            r = reach[t][label]
            cells.append(
                _fmt_t(r["first_point"])
                + (f" ({r['interpolated']:.2f} s)" if r["interpolated"] is not None else "")
            )
        buf.write(f"| {label} | " + " | ".join(cells) + " |\n")


def _fmt_t(t) -> str:
    return "not reached" if t is None else f"{t:.2f} s"


def markdown(
    rows: Sequence[dict],
    title: str,
    tols=(0.02, 0.01),
    min_error: float = 0.005,
    reference: str = "",
) -> str:
    """The markdown table of a ladder and its reach times (``min_error``: the
    equal-time comparison ignores conforming points below it; ``reference``: a note on
    where ``K_ref`` comes from)."""
    buf = io.StringIO()
    buf.write(f"### {title}\n\n")
    buf.write(
        "| curve | n = W/h | dofs | wall time [s] | meshing | body + crack | solve | K "
        "| K_I | error |\n"
    )
    buf.write("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    for r in rows:
        buf.write(
            f"| {r['curve']} | {r['n']} | {r['dofs']} | {r['wall_time']:.3f} | "
            f"{r['mesh_time']:.3f} | {r.get('body_time', np.nan):.3f} | "
            f"{r['solve_time']:.3f} | {r.get('sif_time', np.nan):.3f} | "
            f"{r['K_I']:.5f} | {100 * r['signed_error']:+.2f} % |\n"
        )
    buf.write(
        f"\nReference K_I = {rows[0]['K_ref']:.5f}{reference}. Run time at which each curve "
        "first reaches the error (first ladder point; log-log interpolation in "
        "brackets):\n\n"
    )
    reach_table(buf, rows, tols)
    pairs = {}
    for ce, cc in _peers(rows):
        for r in rows:
            if r["curve"] != ce:
                continue
            for q in rows:
                if q["curve"] == cc and q["n"] == r["n"]:
                    pairs.setdefault((ce, cc), []).append((r, q))
    if pairs:
        buf.write(
            "\nAt equal n, embedded over conforming: error ratio / run time ratio per "
            "ladder point:\n\n"
        )
        for (ce, cc), pp in pairs.items():
            txt = ", ".join(
                f"n={r['n']}: {r['error'] / q['error']:.2f} / {r['wall_time'] / q['wall_time']:.2f}"
                for r, q in pp
            )
            buf.write(f"- {ce} / {cc}: {txt}\n")
    ratios = equal_time_ratios(rows, min_error)
    if ratios:
        buf.write(
            "\nAt equal run time: embedded error / conforming error, the embedded curve "
            "interpolated (log-log) at the run time of each conforming point with an "
            f"error of at least {100 * min_error:g} % (< 1: the embedded crack is more "
            "accurate):\n\n"
        )
        for (ce, cc), pts in ratios.items():
            txt = ", ".join(f"{v:.2f} at {t:.2f} s" for t, v in pts)
            med = float(np.median([v for _, v in pts]))
            buf.write(f"- {ce} / {cc}: {txt} (median {med:.2f})\n")
    return buf.getvalue()


def _style(r: dict) -> tuple[str, str, str]:
    """Colour, marker and line style of a curve: colour by method and enrichment,
    line by mesh kind."""
    e = r.get("enrich", "none")
    if r["method"] == "embedded":
        color = {"none": "tab:blue", "tip": "tab:green"}.get(e, "tab:purple")
        marker = "o"
    else:
        color = {"none": "tab:red", "tip": "tab:orange"}.get(e, "tab:brown")
        marker = "s"
    if r["tip_placement"] != "mesh":
        color = "tab:cyan"
    return color, marker, "-" if r["mesh"] == "structured" else "--"


def plot(
    panels: Sequence[tuple[str, Sequence[dict]]],
    path: Path,
    band: float = 0.005,
    band_label: str = "below the handbook's accuracy (0.5 %)",
    tols=(0.02, 0.01),
) -> None:
    """Log-log plot of error against wall time: one row of panels per case, one
    panel per mesh grading, one curve per method, mesh kind and enrichment; the band
    below ``band`` (the reference's accuracy) greyed."""
    FigureCanvasAgg = optional("matplotlib.backends.backend_agg", needed_for="plot").FigureCanvasAgg
    Figure = optional("matplotlib.figure", needed_for="plot").Figure
    grid = []
    for title, rows in panels:
        refs = list(dict.fromkeys(r.get("refine", 1.0) for r in rows))
        grid.append(
            [(title, ref, [r for r in rows if r.get("refine", 1.0) == ref]) for ref in refs]
        )
    ncol = max(len(g) for g in grid)
    fig = Figure(figsize=(5.4 * ncol, 4.4 * len(grid)))
    FigureCanvasAgg(fig)
    for i, row_panels in enumerate(grid):
        for j, (title, ref, rows) in enumerate(row_panels):
            ax = fig.add_subplot(len(grid), ncol, i * ncol + j + 1)
            for label in dict.fromkeys(r["curve"] for r in rows):
                rr = sorted((r for r in rows if r["curve"] == label), key=lambda r: r["wall_time"])
                color, marker, ls = _style(rr[0])
                ax.loglog(
                    [r["wall_time"] for r in rr],
                    [max(r["error"], 1e-5) for r in rr],
                    ls=ls,
                    marker=marker,
                    color=color,
                    label=label,
                    ms=4,
                )
            # below about 0.5 % the handbook formulas themselves are not more accurate
            ylim = ax.get_ylim()
            if ylim[0] < band:
                ax.axhspan(ylim[0], band, color="0.92", zorder=0)
                ax.set_ylim(ylim)
                ax.annotate(
                    band_label,
                    (0.99, 0.9 * band),
                    xycoords=("axes fraction", "data"),
                    fontsize=7,
                    color="0.4",
                    ha="right",
                    va="top",
                )
            for tol in tols:
                ax.axhline(tol, color="0.6", lw=0.8, ls=":")
                ax.annotate(
                    f"{100 * tol:g} %",
                    (0.01, tol),
                    xycoords=("axes fraction", "data"),
                    fontsize=7,
                    color="0.4",
                    va="bottom",
                )
            ax.set_xlabel("wall time [s]")
            ax.set_ylabel("|K_I / K_ref - 1|")
            grading = "uniform" if ref == 1 else f"graded {ref:g}"
            ax.set_title(f"{title}, {grading}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(str(path), dpi=110)


def read_rows(path: str | Path) -> list[tuple[str, list[dict]]]:
    """The rows of a CSV written by :func:`write_report`, grouped by case:
    ``[(case, rows), ...]`` (numbers parsed)."""
    groups: dict[str, list[dict]] = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row = {}
            for k, v in r.items():
                if k in ("case", "curve", "method", "mesh", "tip_placement", "enrich"):
                    row[k] = v
                elif k in ("n", "dofs", "enrichment_dofs", "ranks"):
                    row[k] = int(float(v))
                else:
                    row[k] = float(v)
            groups.setdefault(row.pop("case"), []).append(row)
    return list(groups.items())


def write_report(
    panels: Sequence[tuple[str, str, Sequence[dict]]],
    out: Path,
    name: str = "sif_convergence",
    *,
    tols=(0.02, 0.01),
    min_error: float = 0.005,
    band_label: str = "below the handbook's accuracy (0.5 %)",
    reference: str = "",
) -> dict[str, Path]:
    """Write CSV, markdown and PNG of one or more ladders (call on one rank).

    Args:
        panels: ``(case name, title, rows)`` per case.
        out: output directory.
        name: file stem.
        tols: the errors whose reach times are tabulated.
        min_error: the reference's accuracy (equal-time comparisons and the plot's
            grey band stop there); band_label: its label.
        reference: a note on the reference (markdown).

    Returns:
        The paths written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / f"{name}.csv", "md": out / f"{name}.md", "png": out / f"{name}.png"}
    keys = ["case", *panels[0][2][0].keys()]
    with open(paths["csv"], "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for case, _, rows in panels:
            for r in rows:
                w.writerow({"case": case, **r})
    text = "".join(
        markdown(rows, title, tols, min_error, reference) + "\n" for _, title, rows in panels
    )
    paths["md"].write_text(text)
    plot(
        [(title, rows) for _, title, rows in panels],
        paths["png"],
        band=min_error,
        band_label=band_label,
        tols=tols,
    )
    return paths
