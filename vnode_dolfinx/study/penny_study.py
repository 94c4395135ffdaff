"""Error against run time of 3D penny cracks, embedded against conforming.

:func:`run_penny_ladder` runs one :class:`~vnode_dolfinx.study.penny.PennyCase` per
resolution ``a/h`` and method (the embedded crack on the graded Kuhn grid, the
conforming gmsh peer with the same cell size at the front), and
:func:`write_penny_report` writes ``<name>.csv`` (one row per run), ``<name>.md`` (the
table), ``<name>.json`` (the rows with the K of every station) and ``<name>.png``
(the largest error of each mode along the front against the wall time).

Errors are those of :meth:`~vnode_dolfinx.study.penny.PennyResult.errors`: per mode,
``max_k |K(k) - K_ref(k)| / max_k |K_ref|`` over the front stations (all stations:
the front of a penny crack has no ends).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from mpi4py import MPI

import numpy as np

from vnode_dolfinx._lazy import optional

from .penny import PennyCase, run_penny

__all__ = ["run_penny_ladder", "penny_markdown", "write_penny_report"]

MODES = ("K_I", "K_II", "K_III")


def run_penny_ladder(
    base: PennyCase,
    a_over_h: Sequence[float],
    methods: Sequence[str] = ("embedded", "conforming"),
    comm: MPI.Comm = MPI.COMM_WORLD,
    log=None,
) -> list[dict]:
    """Run ``base`` at ``h = a / (a/h)`` for each method (collective).

    Returns:
        One row per run (equal on every rank): ``method, a_over_h, h, dofs, cells,
        wall_time``, the stage times, and per mode ``err_<mode>`` (the largest error
        over the stations), ``err_<mode>_raw`` (the interaction integral unscaled)
        and for ``tilt = 0`` ``err_K_I_J`` (the G-theta ``sqrt(E' J)``).
    """
    rows = []
    for ah in a_over_h:
        for method in methods:
            case = replace(base, h=base.a / float(ah), method=method)
            r = run_penny(case, comm)
            err = r.errors()
            row = {
                "method": method,
                "a_over_h": float(ah),
                "h": case.h,
                "tilt": case.tilt,
                "side": case.side,
                "dofs": r.num_dofs,
                "cells": r.num_cells,
                "wall_time": r.wall_time,
                "mesh_time": r.timings["mesh_generation"],
                "body_time": r.timings["mesh_and_crack"] - r.timings["mesh_generation"],
                "solve_time": r.timings["solve"],
                "sif_time": r.timings["sif"],
                "ranks": comm.size,
            }
            for key, e in err.items():
                row[f"err_{key}"] = float(np.abs(e).max())
            row["stations"] = [
                {
                    k: s[k]
                    for k in (
                        "angle_deg",
                        "K_I",
                        "K_I_mixed",
                        "K_II",
                        "K_III",
                        "reference_K_I",
                        "reference_K_II",
                        "reference_K_III",
                    )
                }
                for s in r.stations
            ]
            rows.append(row)
            if log is not None and comm.rank == 0:
                errs = " ".join(
                    f"{k}={100 * row[f'err_{k}']:.2f}%" for k in MODES if f"err_{k}" in row
                )
                log(f"{method:10s} a/h={ah:5.2f} dofs={r.num_dofs:7d} t={r.wall_time:7.1f}s {errs}")
    return rows


def penny_markdown(rows: Sequence[dict], title: str) -> str:
    """The table of a ladder (percent errors, the largest over the front)."""
    modes = [m for m in (*MODES, "K_I_J") if f"err_{m}" in rows[0]]
    buf = io.StringIO()
    buf.write(f"### {title}\n\n")
    buf.write(
        "| method | a/h | dofs | wall time [s] | meshing | body + crack | solve | K | "
        + " | ".join(modes)
        + " |\n"
    )
    buf.write("|---|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * len(modes) + "\n")
    for r in rows:
        buf.write(
            f"| {r['method']} | {r['a_over_h']:g} | {r['dofs']} | {r['wall_time']:.1f} | "
            f"{r['mesh_time']:.1f} | {r['body_time']:.1f} | {r['solve_time']:.1f} | "
            f"{r['sif_time']:.1f} | "
            + " | ".join(f"{100 * r[f'err_{m}']:.2f} %" for m in modes)
            + " |\n"
        )
    return buf.getvalue()


def write_penny_report(rows: Sequence[dict], title: str, out: Path, name: str) -> dict:
    """Write CSV, markdown and PNG (call on one rank). Returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / f"{name}.csv", "md": out / f"{name}.md", "png": out / f"{name}.png"}
    if all("stations" in r for r in rows):
        paths["json"] = out / f"{name}.json"
        paths["json"].write_text(json.dumps(list(rows), indent=1) + "\n")
    keys = [k for k in rows[0] if k != "stations"]
    for r in rows:
        keys += [k for k in r if k not in keys and k != "stations"]
    with open(paths["csv"], "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    paths["md"].write_text(penny_markdown(rows, title))
    FigureCanvasAgg = optional("matplotlib.backends.backend_agg", needed_for="plot").FigureCanvasAgg
    Figure = optional("matplotlib.figure", needed_for="plot").Figure
    modes = [m for m in MODES if f"err_{m}" in rows[0]]
    fig = Figure(figsize=(5.0 * len(modes), 4.2))
    FigureCanvasAgg(fig)
    for j, m in enumerate(modes):
        ax = fig.add_subplot(1, len(modes), j + 1)
        for method, color, marker in (
            ("embedded", "tab:blue", "o"),
            ("conforming", "tab:red", "s"),
        ):
            rr = sorted((r for r in rows if r["method"] == method), key=lambda r: r["wall_time"])
            if rr:
                ax.loglog(
                    [r["wall_time"] for r in rr],
                    [max(r[f"err_{m}"], 1e-5) for r in rr],
                    marker=marker,
                    color=color,
                    label=method,
                )
                for r in rr:
                    ax.annotate(
                        f"a/h={r['a_over_h']:g}",
                        (r["wall_time"], r[f"err_{m}"]),
                        fontsize=6,
                        color=color,
                    )
        ax.axhline(0.02, color="0.6", lw=0.8, ls=":")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(f"max |{m} - ref| / max |ref|")
        ax.set_title(f"{title}: {m}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(str(paths["png"]), dpi=110)
    return paths
