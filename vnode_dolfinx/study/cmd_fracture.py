"""``vnode-study fracture``: the Kalthoff-Winkler experiment at several resolutions."""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from vnode_dolfinx._lazy import module

from .cli import UsageError

__all__ = ["HELP", "add_arguments", "parse_sizes", "run"]

HELP = (
    "dynamic fracture against experiment: Kalthoff-Winkler crack angle and crack speed "
    "at three resolutions (table, CSV, markdown)"
)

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
        "--quick", action="store_true", help="coarse and short (tests): sizes 16,12,8, 35 us"
    )


def parse_sizes(text: str) -> list[float]:
    """``"8,6,4"`` -> ``[8.0, 6.0, 4.0]`` (mm).

    Raises:
        UsageError: an entry is not a positive number, or there is none.
    """
    sizes = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise UsageError(f"--sizes: {part.strip()!r} is not a number (mm)") from None
        if not v > 0 or v != v or v == float("inf"):
            raise UsageError(f"--sizes: {part.strip()!r} must be a positive size in mm")
        sizes.append(v)
    if not sizes:
        raise UsageError("--sizes: give at least one mesh size (mm)")
    return sizes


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
    """The rows as a markdown table (or plain aligned text)."""
    head = [h for _, h, _ in _HEAD]
    body = []
    for r in rows:
        line = []
        for key, _, fmt in _HEAD:
            v = r[key]
            line.append(("PASS" if v else "FAIL") if isinstance(v, bool) else fmt.format(v))
        body.append(line)
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        return "\n".join(lines + ["| " + " | ".join(b) + " |" for b in body])
    widths = [max(len(x) for x in col) for col in zip(head, *body)]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*head)] + [fmt.format(*b) for b in body])


def run(args: argparse.Namespace) -> int:
    sizes = parse_sizes("16,12,8" if args.quick and args.sizes == "8,6,4" else args.sizes)
    if not args.t_end > 0:
        raise UsageError(f"--t-end: must be a positive time in us, got {args.t_end}")
    if not args.threshold > 0:
        raise UsageError(f"--threshold: must be a positive stress in MPa, got {args.threshold}")
    t_end = min(args.t_end, 35.0) if args.quick else args.t_end
    comm = module("mpi4py.MPI").COMM_WORLD
    kalthoff = module("vnode_dolfinx.study.kalthoff")
    t0 = time.perf_counter()
    results = []
    for h in sizes:
        if comm.rank == 0:
            print(f"[fracture] Kalthoff-Winkler, h = {h:g} mm ...", file=sys.stderr, flush=True)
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
    ok = all(r["angle_ok"] and r["speed_ok"] for r in rows)
    if comm.rank == 0:
        out = Path(args.out)
        with open(out / "fracture.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        pngs = [
            kalthoff.plot_crack(r, out / f"kalthoff_h{r.setup.h * 1e3:g}mm.png") for r in results
        ]
        s0 = results[0].setup
        text = [
            "# Fracture study: the Kalthoff-Winkler experiment",
            "",
            f"Half plate 100 x 100 mm, maraging steel (E = {s0.young / 1e9:g} GPa, "
            f"nu = {s0.poisson}, rho = {s0.density:g} kg/m^3), impact {s0.impact_speed} m/s, "
            f"plane strain, Rankine threshold {args.threshold:g} MPa, t_end = {t_end:g} us, "
            f"{comm.size} rank(s). Rayleigh wave speed c_R = {c_r:.0f} m/s. Angle: initial "
            f"direction within {s0.angle_radius * 1e3:g} mm of the notch tip (experiment "
            f"about 70 deg, accepted {ANGLE_RANGE[0]:g}-{ANGLE_RANGE[1]:g}); chord: tip to "
            "the last crack node; peak speed over 2 us windows.",
            "",
            format_table(rows, markdown=True),
            "",
            *[f"![h = {r.setup.h * 1e3:g} mm]({p.name})" for r, p in zip(results, pngs)],
            "",
        ]
        (out / "fracture.md").write_text("\n".join(text))
        (out / "fracture.json").write_text(
            json.dumps([dict(r.summary(), **row) for r, row in zip(results, rows)], indent=2)
        )
        print(format_table(rows, markdown=False))
        print(
            f"\nc_R = {c_r:.0f} m/s; {sum(r['angle_ok'] and r['speed_ok'] for r in rows)} of "
            f"{len(rows)} resolutions pass ({comm.size} rank(s), "
            f"{time.perf_counter() - t0:.1f} s); written to {out}/fracture.csv and fracture.md"
        )
    return 0 if ok else 1
