"""``vnode-study fracture``: the Kalthoff-Winkler experiment at several resolutions
(:mod:`vnode_dolfinx.study.kalthoff`) and a brittle block dropped on the ground with
fracture and self-collision (:mod:`vnode_dolfinx.study.block_drop`).

Checks (exit status 1 if one fails): the crack angle within 60-75 degrees and the
peak crack speed below the Rayleigh wave speed at every resolution; for the drop, no
intersecting pair in the saved collision surface at any step and no step below half
of the first (uncut) step.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from vnode_dolfinx._lazy import module

from .cli import UsageError

__all__ = ["CASES", "HELP", "add_arguments", "format_table", "parse_sizes", "run"]

HELP = (
    "dynamic fracture: Kalthoff-Winkler crack angle and crack speed at three resolutions, "
    "a brittle block dropped on the ground (intersections, steps, stage times); table, "
    "CSV, markdown"
)

CASES = ("kalthoff", "drop")

ANGLE_RANGE = (60.0, 75.0)  # degrees: the experiment's ~70 and phase-field 60-70


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out_fracture"),
        help="directory for fracture.csv, fracture.md, fracture.json and the PNGs",
    )
    parser.add_argument(
        "--sizes",
        default="8,6,4",
        help="comma-separated mesh sizes h [mm], one run each (the notch tip gets h / 4; "
        "default 8,6,4)",
    )
    parser.add_argument("--t-end", type=float, default=80.0, help="end time [us] (default 80)")
    parser.add_argument(
        "--threshold", type=float, default=300.0, help="Rankine threshold [MPa] (default 300)"
    )
    parser.add_argument(
        "--cases", default="all", help="comma-separated subset of: kalthoff, drop (default all)"
    )
    parser.add_argument(
        "--drop-steps", type=int, default=60, help="time steps of the block drop (default 60)"
    )
    parser.add_argument(
        "--drop-thresholds",
        default="15000",
        help="comma-separated Rankine thresholds [Pa] of the block drop, one run each "
        "(default 15000)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="coarse and short (tests): sizes 16,12,8, 35 us; 5 drop steps",
    )


def parse_sizes(text: str, option: str = "--sizes", unit: str = "mm") -> list[float]:
    """``"8,6,4"`` -> ``[8.0, 6.0, 4.0]``: positive finite numbers.

    Raises:
        UsageError: an entry is not a positive number, or there is none; the message
            names ``option`` and the entry.
    """
    values = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise UsageError(f"{option}: {part.strip()!r} is not a number ({unit})") from None
        if not v > 0 or v == float("inf"):
            raise UsageError(f"{option}: {part.strip()!r} must be a positive number ({unit})")
        values.append(v)
    return values


def _rows(results, c_r: float) -> list[dict]:
    lo, hi = ANGLE_RANGE
    rows = []
    for r in results:
        s = r.summary()
        angle_ok = lo <= s["angle_deg"] <= hi
        speed_ok = s["peak_speed"] < c_r if s["peak_speed"] == s["peak_speed"] else False
        rows.append(
            dict(
                h_mm=s["h_mm"],
                h_tip_mm=s["h_tip_mm"],
                cells=s["cells"],
                steps=s["steps"],
                dt_ns=s["dt_s"] * 1e9,
                initiation_us=s["initiation_us"],
                angle_deg=s["angle_deg"],
                chord_angle_deg=s["chord_angle_deg"],
                crack_mm=s["crack_length_mm"],
                mean_speed=s["mean_speed"],
                peak_speed=s["peak_speed"],
                peak_over_rayleigh=s["peak_speed"] / c_r,
                seconds=s["seconds"],
                angle_ok=angle_ok,
                speed_ok=speed_ok,
            )
        )
    return rows


_HEAD = [
    ("h_mm", "h [mm]", "{:g}"),
    ("h_tip_mm", "tip [mm]", "{:g}"),
    ("cells", "cells", "{}"),
    ("steps", "steps", "{}"),
    ("dt_ns", "dt [ns]", "{:.1f}"),
    ("initiation_us", "start [us]", "{:.1f}"),
    ("angle_deg", "angle [deg]", "{:.1f}"),
    ("chord_angle_deg", "chord [deg]", "{:.1f}"),
    ("crack_mm", "crack [mm]", "{:.1f}"),
    ("mean_speed", "mean v [m/s]", "{:.0f}"),
    ("peak_speed", "peak v [m/s]", "{:.0f}"),
    ("peak_over_rayleigh", "peak / c_R", "{:.2f}"),
    ("seconds", "time [s]", "{:.1f}"),
    ("angle_ok", "angle 60-75", "{}"),
    ("speed_ok", "v < c_R", "{}"),
]


def format_table(rows: list[dict], markdown: bool = True) -> str:
    """The Kalthoff-Winkler rows as a markdown table (or plain aligned text)."""
    return _table(_HEAD, rows, markdown)


_DROP_HEAD = [
    ("threshold_pa", "threshold [Pa]", "{:g}"),
    ("cells", "cells", "{}"),
    ("ranks", "ranks", "{}"),
    ("steps", "steps", "{}"),
    ("max_intersections", "max pairs", "{}"),
    ("steps_with_intersections", "steps with pairs", "{}"),
    ("max_ignored", "max ignored", "{}"),
    ("first_dt", "first dt [s]", "{:.3g}"),
    ("min_dt", "min dt [s]", "{:.3g}"),
    ("cut_cells", "cut cells", "{}"),
    ("fragments", "fragments", "{}"),
    ("seconds_per_step", "s / step", "{:.3f}"),
    ("stages", "s / step by stage", "{}"),
    ("collision_free", "0 pairs", "{}"),
    ("step_kept", "dt >= dt0 / 2", "{}"),
]


def _drop_rows(results) -> list[dict]:
    rows = []
    for r in results:
        s = r.summary()
        stages = ", ".join(
            f"{k[len('s_per_step_') :]} {v:.3f}"
            for k, v in s.items()
            if k.startswith("s_per_step_") and v >= 1e-3
        )
        rows.append(
            dict(
                {k: s[k] for k, _, _ in _DROP_HEAD[:12]},
                stages=stages,
                collision_free=s["max_intersections"] == 0,
                step_kept=s["min_dt"] >= 0.5 * s["first_dt"],
            )
        )
    return rows


def _table(head, rows: list[dict], markdown: bool) -> str:
    names = [h for _, h, _ in head]
    body = []
    for r in rows:
        line = []
        for key, _, fmt in head:
            v = r[key]
            line.append(("PASS" if v else "FAIL") if isinstance(v, bool) else fmt.format(v))
        body.append(line)
    if markdown:
        lines = ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
        return "\n".join(lines + ["| " + " | ".join(b) + " |" for b in body])
    widths = [max(len(x) for x in col) for col in zip(names, *body)]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*names)] + [fmt.format(*b) for b in body])


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def run(args: argparse.Namespace) -> int:
    cases = list(CASES) if args.cases == "all" else [c.strip() for c in args.cases.split(",")]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        raise UsageError(
            f"--cases: unknown case(s) {', '.join(unknown)}; choose from {', '.join(CASES)} or all"
        )
    sizes = parse_sizes("16,12,8" if args.quick and args.sizes == "8,6,4" else args.sizes)
    thresholds = parse_sizes(args.drop_thresholds, "--drop-thresholds", "Pa")
    if not args.t_end > 0:
        raise UsageError(f"--t-end: must be a positive time in us, got {args.t_end}")
    if not args.threshold > 0:
        raise UsageError(f"--threshold: must be a positive stress in MPa, got {args.threshold}")
    if args.drop_steps < 1:
        raise UsageError(f"--drop-steps: must be a positive integer, got {args.drop_steps}")
    t_end = min(args.t_end, 35.0) if args.quick else args.t_end
    drop_steps = min(args.drop_steps, 5) if args.quick else args.drop_steps
    comm = module("mpi4py.MPI").COMM_WORLD
    t0 = time.perf_counter()
    out = Path(args.out)
    text = ["# Fracture study", ""]
    ok = True
    lines = []

    def say(msg: str) -> None:
        if comm.rank == 0:
            print(f"[fracture] {msg} ...", file=sys.stderr, flush=True)

    if "kalthoff" in cases:
        kalthoff = module("vnode_dolfinx.study.kalthoff")
        results = []
        for h in sizes:
            say(f"Kalthoff-Winkler, h = {h:g} mm")
            setup = kalthoff.KalthoffSetup(
                h=h * 1e-3,
                h_tip=h * 0.25e-3,
                coarse_radius=max(0.03, 5 * h * 1e-3),
                tensile_threshold=args.threshold * 1e6,
                t_end=t_end * 1e-6,
            )
            results.append(kalthoff.run_kalthoff(comm, setup))
        c_r = results[0].rayleigh
        rows = _rows(results, c_r)
        ok &= all(r["angle_ok"] and r["speed_ok"] for r in rows)
        if comm.rank == 0:
            _write_csv(out / "fracture.csv", rows)
            pngs = [
                kalthoff.plot_crack(r, out / f"kalthoff_h{r.setup.h * 1e3:g}mm.png")
                for r in results
            ]
            s0 = results[0].setup
            text += [
                "## The Kalthoff-Winkler experiment",
                "",
                f"Half plate 100 x 100 mm, maraging steel (E = {s0.young / 1e9:g} GPa, "
                f"nu = {s0.poisson}, rho = {s0.density:g} kg/m^3), impact "
                f"{s0.impact_speed} m/s, plane strain, Rankine threshold "
                f"{args.threshold:g} MPa, t_end = {t_end:g} us, {comm.size} rank(s). "
                f"Rayleigh wave speed c_R = {c_r:.0f} m/s. Angle: initial direction within "
                f"{s0.angle_radius * 1e3:g} mm of the notch tip (experiment about 70 deg, "
                f"accepted {ANGLE_RANGE[0]:g}-{ANGLE_RANGE[1]:g}); chord: tip to the last "
                "crack node; speeds from the tip's distance to the notch tip, the peak "
                "over 2 us windows.",
                "",
                format_table(rows, markdown=True),
                "",
                *[f"![h = {r.setup.h * 1e3:g} mm]({p.name})" for r, p in zip(results, pngs)],
                "",
            ]
            (out / "fracture.json").write_text(
                json.dumps([dict(r.summary(), **row) for r, row in zip(results, rows)], indent=2)
            )
            lines += [format_table(rows, markdown=False), f"c_R = {c_r:.0f} m/s", ""]
    if "drop" in cases:
        block_drop = module("vnode_dolfinx.study.block_drop")
        drops = []
        for thr in thresholds:
            say(f"block drop, threshold {thr:g} Pa, {drop_steps} steps")
            setup = block_drop.DropSetup(threshold=thr, steps=drop_steps)
            drops.append(block_drop.run_block_drop(comm, setup))
        rows = _drop_rows(drops)
        ok &= all(r["collision_free"] and r["step_kept"] for r in rows)
        if comm.rank == 0:
            steps = [dict(threshold_pa=d.setup.threshold, **row) for d in drops for row in d.rows]
            _write_csv(out / "fracture_drop.csv", steps)
            text += [
                "## A brittle block dropped on the ground",
                "",
                "Fracture (Rankine, initiation budget 1) with self-collision and a ground "
                f"plane, the paper's Newmark scheme, {drop_steps} steps; pairs: "
                "intersecting triangle pairs of the saved collision surface (exact test) "
                "after each step; per-step rows in fracture_drop.csv.",
                "",
                _table(_DROP_HEAD, rows, markdown=True),
                "",
            ]
            lines += [_table(_DROP_HEAD, rows, markdown=False), ""]
    if comm.rank == 0:
        (out / "fracture.md").write_text("\n".join(text))
        print("\n".join(lines))
        print(
            f"{'all checks pass' if ok else 'a check FAILS'} ({comm.size} rank(s), "
            f"{time.perf_counter() - t0:.1f} s); written to {out}/fracture.md"
        )
    return 0 if ok else 1
