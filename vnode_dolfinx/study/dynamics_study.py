"""Ladders and reports of the dynamics accuracy study (``vnode-study dynamics``).

:func:`modal_ladder` runs the cracked cantilever (:mod:`.dynamics_accuracy`) over
mesh sizes for every curve (conforming; embedded with each mass rule) and measures
each frequency against the Richardson extrapolation of the conforming ladder;
:func:`pulse_ladder` runs the reflected pulse over mesh sizes for every integrator,
method and mass rule; :func:`write_report` writes

- ``<name>_modal.csv``, ``<name>_pulse.csv``: one row per run,
- ``<name>.md``: the tables, the reference, the run time at which each curve first
  reaches 1 % and 0.1 %, the run-time ratio at equal error, the acceptance checks,
- ``<name>.png``: error against wall time (frequencies; pulse amplitude; pulse
  arrival time), one curve per method / mass rule / integrator.

The wall time of a run is the whole computation after one untimed warm-up run per
curve (form compilation); the minimum over ``repeat`` runs is kept.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from mpi4py import MPI

import numpy as np

from vnode_dolfinx._lazy import optional

from .convergence import reach_table, reach_times, richardson
from .dynamics_accuracy import (
    INTEGRATORS,
    CantileverCase,
    PulseCase,
    cracked_beam_frequencies,
    run_modal,
    run_pulse,
)

__all__ = [
    "modal_acceptance",
    "modal_ladder",
    "modal_markdown",
    "modal_reference",
    "pulse_acceptance",
    "pulse_ladder",
    "pulse_markdown",
    "ratio_at_equal_error",
    "write_report",
]

TOLS = (0.01, 0.001)


def _label(method: str, mass_rule: str, mesh: str = "structured") -> str:
    m = "conforming" if method == "conforming" else f"embedded/{mass_rule}"
    return m if mesh == "structured" else f"{m}, {mesh}"


def _best(run: Callable, case, repeat: int, comm: MPI.Comm):
    best = None
    for _ in range(max(1, repeat)):
        r = run(case, comm)
        if best is None or r.wall_time < best.wall_time:
            best = r
    return best


# ========================================================================= modal
def modal_reference(
    base: CantileverCase, ns: Sequence[int], comm: MPI.Comm = MPI.COMM_WORLD, cache=None
) -> dict:
    """Richardson extrapolation of the conforming structured ladder ``ns`` (the three
    finest) of ``base`` (collective).

    Args:
        cache: optional ``{n: frequencies}`` of conforming runs already made.

    Returns:
        ``{"frequencies": [...], "order": [...], "error_estimate": [...], "ns": [...],
        "ladder": [[...], ...], "formula": cracked_beam_frequencies(base)}``.
    """
    ns = sorted(int(n) for n in ns)
    if len(ns) < 3:
        raise ValueError(f"the reference needs 3 conforming mesh sizes, got {ns}")
    cache = {} if cache is None else cache
    vals = []
    for n in ns:
        if n not in cache:
            c = replace(base, n=n, method="conforming", mesh="structured")
            cache[n] = run_modal(c, comm).frequencies
        vals.append(cache[n])
    hs = [base.depth / n for n in ns]
    r = richardson(hs, vals)
    return {
        "frequencies": [float(v) for v in r["value"]],
        "order": [float(v) for v in r["order"]],
        "error_estimate": [float(v) for v in r["error_estimate"]],
        "ns": ns,
        "ladder": [list(v) for v in vals],
        "formula": cracked_beam_frequencies(base),
    }


def modal_ladder(
    base: CantileverCase,
    ns: Sequence[int],
    *,
    reference_ns: Sequence[int] = (10, 20, 40),
    methods=("embedded", "conforming"),
    mass_rules=("paper", "fraction"),
    meshes=("structured",),
    repeat: int = 1,
    comm: MPI.Comm = MPI.COMM_WORLD,
    log=None,
) -> tuple[list[dict], dict]:
    """Frequencies over mesh sizes for each curve, with their errors (collective).

    Returns:
        ``(rows, reference)``: one row per run (equal on all ranks) and the
        :func:`modal_reference`.
    """
    curves = []
    for mesh in meshes:
        for method in methods:
            for rule in mass_rules if method == "embedded" else ("fraction",):
                curves.append((method, rule, mesh))
    for method, rule, mesh in curves:  # warm-up: JIT, gmsh, imports
        run_modal(replace(base, n=min(ns), method=method, mass_rule=rule, mesh=mesh), comm)
    best = {}
    for n in ns:
        for method, rule, mesh in curves:
            c = replace(base, n=int(n), method=method, mass_rule=rule, mesh=mesh)
            best[method, rule, mesh, n] = _best(run_modal, c, repeat, comm)
    cache = {
        n: best["conforming", "fraction", "structured", n].frequencies
        for n in ns
        if ("conforming", "fraction", "structured", n) in best
    }
    ref = modal_reference(base, reference_ns, comm, cache)
    fref = np.asarray(ref["frequencies"])
    feb = np.asarray(ref["formula"]["cracked"])
    rows = []
    for method, rule, mesh in curves:
        label = _label(method, rule, mesh)
        for n in ns:
            b = best[method, rule, mesh, n]
            f = np.asarray(b.frequencies)
            err = f / fref - 1.0
            row = {
                "curve": label,
                "method": method,
                "mass_rule": rule,
                "mesh": mesh,
                "n": int(n),
                "h": base.depth / n,
                "dofs": b.num_dofs,
                "cut_cells": b.cut_cells,
                "wall_time": b.wall_time,
                "eigensolve_time": b.timings["eigensolve"],
                **{f"f{i + 1}": float(v) for i, v in enumerate(f)},
                **{f"error_f{i + 1}": float(v) for i, v in enumerate(err)},
                **{
                    f"error_beam_f{i + 1}": float(v)
                    for i, v in enumerate(f[: len(feb)] / feb - 1.0)
                },
                "error": float(np.max(np.abs(err))),
                "ranks": comm.size,
            }
            rows.append(row)
            if log is not None and comm.rank == 0:
                log(
                    f"modal {label:28s} n={n:4d} dofs={row['dofs']:7d} "
                    f"t={row['wall_time']:7.2f}s error={row['error']:.2e}"
                )
    return rows, ref


def ratio_at_equal_error(rows: Sequence[dict], curve: str, peer: str, tol: float):
    """Run time of ``curve`` over that of ``peer`` at the error ``tol`` (both
    interpolated log-log along their ladders, :func:`~.convergence.reach_times`);
    None when either does not reach it."""
    rt = reach_times(rows, tol)
    a, b = rt.get(curve, {}).get("interpolated"), rt.get(peer, {}).get("interpolated")
    return None if a is None or b is None else a / b


def modal_acceptance(rows: Sequence[dict], tol: float = 0.01) -> dict:
    """The coarsest ``n`` at which the conforming curve has every mode within ``tol``
    of the reference, and, per embedded curve, whether it is within ``tol`` there.

    Returns:
        ``{"n": n or None, "conforming_error": e, "embedded": {curve: (error, ok)}}``.
    """
    conf = sorted((r for r in rows if r["curve"] == "conforming"), key=lambda r: r["n"])
    hit = next((r for r in conf if r["error"] <= tol), None)
    out = {"n": None, "conforming_error": None, "embedded": {}}
    if hit is None:
        return out
    out["n"], out["conforming_error"] = hit["n"], hit["error"]
    for r in rows:
        if r["method"] == "embedded" and r["n"] == hit["n"] and r["mesh"] == "structured":
            out["embedded"][r["curve"]] = (r["error"], r["error"] <= tol)
    return out


def _fmt_t(t) -> str:
    return "not reached" if t is None else f"{t:.2f} s"


def modal_markdown(rows: Sequence[dict], ref: dict, base: CantileverCase) -> str:
    """The markdown section of the modal ladder."""
    k = len(ref["frequencies"])
    buf = io.StringIO()
    buf.write(
        f"### Cantilever with a partial crack: first {k} frequencies\n\n"
        f"L = {base.length:g}, D = {base.depth:g} (L/D = {base.length / base.depth:g}), "
        f"crack a/D = {base.crack_depth / base.depth:g} at {base.crack_at:g} from the "
        f"clamp; E = {base.E:g}, nu = {base.nu:g}, rho = {base.density:g}, plane "
        "stress; P1 triangles, lumped mass.\n\n"
    )
    buf.write(
        "Reference: conforming structured meshes n = "
        + ", ".join(map(str, ref["ns"]))
        + " Richardson extrapolated:\n\n| mode | reference f | observed order | "
        "estimated error | Euler-Bernoulli cracked | uncracked |\n|---:|---:|---:|---:|---:|---:|\n"
    )
    fb = ref["formula"]
    for i in range(k):
        eb = fb["cracked"][i] if i < len(fb["cracked"]) else np.nan
        ub = fb["uncracked"][i] if i < len(fb["uncracked"]) else np.nan
        buf.write(
            f"| {i + 1} | {ref['frequencies'][i]:.7g} | {ref['order'][i]:.2f} | "
            f"{100 * ref['error_estimate'][i]:.3f} % | {eb:.6g} "
            f"({100 * (eb / ref['frequencies'][i] - 1):+.2f} %) | {ub:.6g} |\n"
        )
    buf.write(
        f"\nCrack rotational compliance (per unit thickness): c = {fb['compliance']:.5g}.\n\n"
    )
    buf.write(
        "| curve | n = D/h | dofs | cut cells | wall time [s] | eigensolve [s] | "
        + " | ".join(f"f{i + 1} error" for i in range(k))
        + " |\n|---|---:|---:|---:|---:|---:|"
        + "---:|" * k
        + "\n"
    )
    for r in rows:
        buf.write(
            f"| {r['curve']} | {r['n']} | {r['dofs']} | {r['cut_cells']} | "
            f"{r['wall_time']:.3f} | {r['eigensolve_time']:.3f} | "
            + " | ".join(f"{100 * r[f'error_f{i + 1}']:+.3f} %" for i in range(k))
            + " |\n"
        )
    buf.write(
        "\nRun time at which each curve first reaches the error (max over the modes; "
        "first ladder point, log-log interpolation in brackets):\n\n"
    )
    reach_table(buf, rows, TOLS)
    buf.write(
        "\nEmbedded over conforming at equal error: run time, and (independent of the "
        "machine's load) dofs:\n\n"
    )
    by_dofs = [{**r, "wall_time": float(r["dofs"])} for r in rows]
    for label in dict.fromkeys(r["curve"] for r in rows if r["method"] == "embedded"):
        peer = "conforming" if "," not in label else f"conforming,{label.split(',', 1)[1]}"
        txt = []
        for t in TOLS:
            v = ratio_at_equal_error(rows, label, peer, t)
            w = ratio_at_equal_error(by_dofs, label, peer, t)
            txt.append(
                f"{100 * t:g} %: " + ("not reached" if v is None else f"time {v:.2f}, dofs {w:.2f}")
            )
        buf.write(f"- {label}: {', '.join(txt)}\n")
    acc = modal_acceptance(rows)
    buf.write("\nAcceptance (every mode within 1 % where the conforming mesh is): ")
    if acc["n"] is None:
        buf.write("the conforming ladder does not reach 1 %.\n")
    else:
        buf.write(
            f"conforming first within 1 % at n = {acc['n']} "
            f"({100 * acc['conforming_error']:.3f} %); there "
            + "; ".join(
                f"{c}: {100 * e:.3f} % ({'pass' if ok else 'FAIL'})"
                for c, (e, ok) in acc["embedded"].items()
            )
            + ".\n"
        )
    return buf.getvalue()


# ========================================================================= pulse
def pulse_ladder(
    base: PulseCase,
    ns: Sequence[int],
    *,
    integrators=tuple(INTEGRATORS),
    methods=("embedded", "conforming"),
    mass_rules=("paper", "fraction"),
    repeat: int = 1,
    comm: MPI.Comm = MPI.COMM_WORLD,
    log=None,
) -> list[dict]:
    """The reflected pulse over mesh sizes for each integrator, method and mass rule
    (collective). Returns one row per run, equal on all ranks."""
    curves = []
    for integ in integrators:
        for method in methods:
            for rule in mass_rules if method == "embedded" else ("fraction",):
                curves.append((integ, method, rule))
    for integ, method, rule in curves:  # warm-up (one per integrator is enough)
        if method == methods[0] and rule == (mass_rules[0] if method == "embedded" else "fraction"):
            run_pulse(
                replace(base, n=min(ns), integrator=integ, method=method, mass_rule=rule), comm
            )
    rows = []
    for n in ns:
        for integ, method, rule in curves:
            c = replace(base, n=int(n), integrator=integ, method=method, mass_rule=rule)
            b = _best(run_pulse, c, repeat, comm)
            order = INTEGRATORS[integ][1]
            label = f"{integ}, {_label(method, rule)}"
            row = {
                "curve": label,
                "integrator": integ,
                "order": order,
                "method": method,
                "mass_rule": rule,
                "n": int(n),
                "h": base.length / n,
                "dofs": b.num_dofs,
                "dt": b.dt,
                "dt_critical": b.dt_critical,
                "dt_lanczos": b.dt_lanczos,
                "steps": b.steps,
                "wall_time": b.wall_time,
                "arrival": b.arrival,
                "sensor_position": b.sensor_position,
                "arrival_reference": b.arrival_reference,
                "arrival_error_steps": b.arrival_error,
                "arrival_error": abs(b.arrival - b.arrival_reference) / b.arrival_reference,
                "amplitude": b.amplitude,
                "amplitude_error_signed": b.amplitude_error,
                "incident": b.incident,
                "error": abs(b.amplitude_error),
                "ranks": comm.size,
            }
            rows.append(row)
            if log is not None and comm.rank == 0:
                log(
                    f"pulse {label:40s} n={n:4d} steps={b.steps:5d} t={b.wall_time:7.2f}s "
                    f"arrival={b.arrival_error:+.2f} steps amplitude={b.amplitude_error:+.4f}"
                )
    return rows


def pulse_acceptance(rows: Sequence[dict], steps: float = 1.0, amplitude: float = 0.02) -> dict:
    """Per curve of a second-order integrator, the coarsest ``n`` at which the arrival
    time is within ``steps`` steps and the amplitude within ``amplitude`` (and the
    values at the finest ``n``).

    Returns:
        ``{curve: {"n": n or None, "finest": (n, arrival steps, amplitude error),
        "ok_at_finest": bool}}``.
    """
    out = {}
    for label in dict.fromkeys(r["curve"] for r in rows if r["order"] >= 2):
        rr = sorted((r for r in rows if r["curve"] == label), key=lambda r: r["n"])
        ok = [
            abs(r["arrival_error_steps"]) <= steps and abs(r["amplitude_error_signed"]) <= amplitude
            for r in rr
        ]
        first = next((r["n"] for r, k in zip(rr, ok) if k), None)
        f = rr[-1]
        out[label] = {
            "n": first,
            "finest": (f["n"], f["arrival_error_steps"], f["amplitude_error_signed"]),
            "ok_at_finest": bool(ok[-1]),
        }
    return out


def pulse_markdown(rows: Sequence[dict], base: PulseCase) -> str:
    """The markdown section of the pulse ladder."""
    buf = io.StringIO()
    buf.write(
        "### Stress pulse reflected at a full cut\n\n"
        f"Bar [0, {base.length:g}] x [0, {base.height:g}] (at least 2 rows of cells), "
        f"E = {base.E:g}, nu = 0, rho = {base.density:g} (c = {base.wave_speed:g}); "
        f"pulse sigma0 sin^2(pi t / T), T = {base.duration:g}, on x = 0; cut at "
        f"x_c = {base.cut_at:g}, sensor at x_s = {base.sensor_at:g} (the mean of the "
        "column of cells there: the analytic time is taken at their mean x, within h/2 "
        f"of x_s; at x_s itself t_r = {base.arrival:.6g}); analytic reflected peak "
        f"+sigma0. Steps: {base.cfl:g} x the element critical step of each body, for "
        "every integrator.\n\n"
    )
    buf.write(
        "| curve | n = L/h | dofs | dt | dt_crit (element) | dt_crit (Lanczos) | steps | "
        "wall time [s] | arrival error [steps] | amplitude error | incident peak |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    for r in rows:
        buf.write(
            f"| {r['curve']} | {r['n']} | {r['dofs']} | {r['dt']:.4g} | "
            f"{r['dt_critical']:.4g} | {r['dt_lanczos']:.4g} | {r['steps']} | "
            f"{r['wall_time']:.2f} | {r['arrival_error_steps']:+.2f} | "
            f"{100 * r['amplitude_error_signed']:+.2f} % | {r['incident']:.4f} |\n"
        )
    buf.write(
        "\nRun time at which each curve first reaches the amplitude error (first ladder "
        "point; log-log interpolation in brackets):\n\n"
    )
    reach_table(buf, rows, TOLS)
    buf.write(
        "\nAcceptance (second-order integrators: arrival within one step and amplitude "
        "within 2 %):\n\n"
    )
    for label, a in pulse_acceptance(rows).items():
        n, ae, am = a["finest"]
        buf.write(
            f"- {label}: first at n = {a['n'] if a['n'] is not None else 'none'}; at the "
            f"finest n = {n}: {ae:+.2f} steps, {100 * am:+.2f} % "
            f"({'pass' if a['ok_at_finest'] else 'FAIL'})\n"
        )
    return buf.getvalue()


# ========================================================================= report
def _style(r: dict) -> tuple[str, str, str]:
    if r["method"] == "conforming":
        color = "tab:red"
    else:
        color = "tab:blue" if r["mass_rule"] == "fraction" else "tab:green"
    integ = r.get("integrator", "paper-newmark")
    ls = {"paper-newmark": "-", "newmark": "--", "backward-euler": ":"}[integ]
    marker = {"paper-newmark": "o", "newmark": "s", "backward-euler": "^"}[integ]
    return color, marker, ls


def plot(modal_rows, pulse_rows, path: Path) -> None:
    """Error against wall time: frequencies, pulse amplitude, pulse arrival time."""
    FigureCanvasAgg = optional("matplotlib.backends.backend_agg", needed_for="plot").FigureCanvasAgg
    Figure = optional("matplotlib.figure", needed_for="plot").Figure
    panels = []
    if modal_rows:
        panels.append(("cracked cantilever: max frequency error", modal_rows, "error"))
    if pulse_rows:
        panels.append(("reflected pulse: amplitude error", pulse_rows, "error"))
        panels.append(("reflected pulse: arrival time error / t_r", pulse_rows, "arrival_error"))
    fig = Figure(figsize=(5.4 * len(panels), 4.6))
    FigureCanvasAgg(fig)
    for j, (title, rows, key) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), j + 1)
        for label in dict.fromkeys(r["curve"] for r in rows):
            rr = sorted((r for r in rows if r["curve"] == label), key=lambda r: r["wall_time"])
            color, marker, ls = _style(rr[0])
            ax.loglog(
                [r["wall_time"] for r in rr],
                [max(r[key], 1e-6) for r in rr],
                ls=ls,
                marker=marker,
                color=color,
                label=label,
                ms=4,
            )
        for tol in TOLS:
            ax.axhline(tol, color="0.6", lw=0.8, ls=":")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel("relative error")
        ax.set_title(title, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(str(path), dpi=110)


def _write_csv(path: Path, rows: Sequence[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        for r in rows:
            w.writerow(r)


def write_report(
    out: Path,
    name: str = "dynamics",
    *,
    modal=None,
    pulse=None,
) -> dict[str, Path]:
    """Write CSV, markdown and PNG (call on one rank).

    Args:
        out: output directory.
        name: file stem.
        modal: ``(rows, reference, base case)`` of :func:`modal_ladder`, or None.
        pulse: ``(rows, base case)`` of :func:`pulse_ladder`, or None.

    Returns:
        The paths written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"md": out / f"{name}.md", "png": out / f"{name}.png"}
    text = ""
    if modal is not None:
        paths["modal_csv"] = out / f"{name}_modal.csv"
        _write_csv(paths["modal_csv"], modal[0])
        text += modal_markdown(*modal) + "\n"
    if pulse is not None:
        paths["pulse_csv"] = out / f"{name}_pulse.csv"
        _write_csv(paths["pulse_csv"], pulse[0])
        text += pulse_markdown(*pulse) + "\n"
    paths["md"].write_text(text)
    plot(modal[0] if modal else [], pulse[0] if pulse else [], paths["png"])
    return paths
