"""Run every ``demos/demo_*.py`` briefly, serially and on 2 ranks, and check what the
README's demo table claims for it, from the ``summary.json`` of its ``--quick`` run.

Convention (README "Demos", ``demos/_cli.py``): every demo accepts ``--quick`` (the
shortest meaningful run) and ``--out DIR`` (where all its files go, ``summary.json``
among them), prints its summary and then where its results are, and is quiet (no log
records below WARNING, nothing from the form compiler). Bad usage is ``error: ...``
and status 2 before any work. Demos are found by glob; :data:`CLAIMS` must have an
entry for each (a new demo without one fails :func:`test_every_demo_has_a_claim`).

Each demo runs once per rank count (:func:`demo_run`, cached for the session), and
every check of that run reuses it. These tests start their own processes (``mpirun
-n 2 ...``), so they run only in the serial leg of the test suite.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEMOS = sorted((ROOT / "demos").glob("demo_*.py"))
TIMEOUT = 600  # s per demo run
serial_only = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own MPI processes")

# Variables an MPI library sets in a process it initialised (also a singleton); a
# child mpirun that inherits them believes it is nested and misbehaves.
_MPI_ENV_PREFIXES = ("OMPI_", "PMIX_", "PMI_", "HYDRA_", "MPIR_", "OPAL_", "ORTE_", "MPICH_")


def mpirun_command() -> list[str]:
    """The launcher that belongs to this Python's MPI.

    ``$VNODE_MPIRUN`` if set; else the venv's own ``mpirun`` (the PyPI stack ships
    MPICH's in the venv); else ``mpirun`` on PATH.
    """
    if os.environ.get("VNODE_MPIRUN"):
        return os.environ["VNODE_MPIRUN"].split()
    venv_mpirun = Path(sys.prefix) / "bin" / "mpirun"
    if venv_mpirun.exists():
        return [str(venv_mpirun)]
    found = shutil.which("mpirun")
    if found is None:
        pytest.skip("no mpirun found")
    return [found]


def _child_env() -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(_MPI_ENV_PREFIXES) or k.startswith("OMPI_ALLOW_RUN_AS_ROOT")
    }
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env["MPLBACKEND"] = "Agg"
    return env


@dataclass
class Run:
    """One finished demo run."""

    cmd: list[str]
    cwd: Path
    out: Path
    returncode: int
    stdout: str
    stderr: str

    def report(self) -> str:
        return (
            f"{' '.join(self.cmd)} exited with {self.returncode}\n"
            f"--- stdout ---\n{self.stdout[-4000:]}\n--- stderr ---\n{self.stderr[-4000:]}"
        )

    def summary(self):
        assert self.returncode == 0, self.report()
        return json.loads((self.out / "summary.json").read_text())


def run_demo(demo: Path, nprocs: int, cwd: Path, *args: str, env=None) -> Run:
    out = cwd / "out"
    cmd = [sys.executable, str(demo), *args, "--out", str(out)]
    if nprocs > 1:
        cmd = [*mpirun_command(), "-n", str(nprocs), *cmd]
    proc = subprocess.run(
        cmd, cwd=cwd, env=env or _child_env(), capture_output=True, text=True, timeout=TIMEOUT
    )
    return Run(cmd, cwd, out, proc.returncode, proc.stdout, proc.stderr)


_RUNS: dict[tuple[str, int], Run] = {}


def quick_run(demo: Path, nprocs: int, tmp_path_factory) -> Run:
    """The ``--quick`` run of ``demo`` on ``nprocs`` ranks (run once, then reused)."""
    key = (demo.stem, nprocs)
    if key not in _RUNS:
        cwd = tmp_path_factory.mktemp(f"{demo.stem}_n{nprocs}")
        _RUNS[key] = run_demo(demo, nprocs, cwd, "--quick")
    return _RUNS[key]


@pytest.fixture
def demo_run(request, tmp_path_factory):
    """The ``--quick`` run of ``demo`` on ``nprocs`` ranks (run once, then reused)."""
    demo, nprocs = request.getfixturevalue("demo"), request.getfixturevalue("nprocs")
    return quick_run(demo, nprocs, tmp_path_factory)


# --- what each README row claims, as a check of the quick run's summary.json ---------
def _scalpel(s):
    first, partial, last = s[0], s[1], s[-1]
    return (
        first["cut_cells"] == 0
        and partial["cut_cells"] > 0
        and partial["fragments"] == 1  # partway: still one piece
        and last["fragments"] == 2  # fully through: two pieces
        and last["energy"] < 1e-6 * first["energy"]  # the freed halves carry no load
    )


def _sculpt(s):
    vol, uz = s["fragment_volumes_m3"], s["fragment_mean_uz_m"]
    head = vol.index(min(vol))
    return (
        s["sculpted"]["fragments"] == 1  # one sculpture on its pedestal
        and s["sculpted"]["replicas"] < s["block_cells"]  # most of the block is gone
        and s["indelible_vertices"] > 0
        and s["indelible_vertices_kept"]
        and s["fragments"] == 2  # the cut through the neck frees the head
        and uz[head] < uz[1 - head] < 0.0  # which falls further than the held rest
    )


def _collision_free(s):
    return s["all_collision_free"] and s["max_intersections"] == 0


CLAIMS = {
    "demo_scalpel": _scalpel,
    # a block sculpted with an indelible pedestal, simulated, then cut through the neck
    "demo_sculpt": _sculpt,
    # a cantilever under gravity; P1 tetrahedra are stiffer than the beam (locking)
    "demo_elasticity": lambda s: (
        s["strain_energy_J"] > 0
        and 0.5 * s["beam_theory_tip_deflection_m"]
        < s["max_displacement_m"]
        < s["beam_theory_tip_deflection_m"]
    ),
    # mode I with propagation bias: the crack stays in the notch layer, splits the bar
    "demo_notched_bar": lambda s: (
        s["fragments"] == 2 and s["cut_cells"] > 0 and s["max_offset_in_elements"] <= 0.5
    ),
    # dynamics and plasticity of a notched slab: no fracture
    "demo_notched_slab": lambda s: (
        s["fragments"] == 1 and s["max_plastic_strain"] > 0 and s["plastic_cells"] > 0
    ),
    # flows plastically, then tears
    "demo_plastic_tear": lambda s: (
        s["plastic_strain_at_first_fracture"] > 0
        and s["fracture_events"] > 0
        and s["fragments"] == 2
    ),
    # figure 1 at scale (explicit): flows plastically, then tears in two
    "demo_figure1": lambda s: (
        s["plastic_strain_at_first_fracture"] > 0
        and s["fracture_events"] > 0
        and s["fragments"] == 2
        and s["seconds_per_frame"] > 0
    ),
    # a notched beam breaks in three-point bending, from the notch by the stress alone
    "demo_three_point_bending": lambda s: (
        s["first_crack_step"] > 1 and s["fragments"] == 2 and s["max_offset_in_elements"] <= 0.5
    ),
    # cracks along each seeded region's grain
    "demo_grain_block": lambda s: (
        s["fragments"] == 2
        and len(s["per_region"]) == 3
        and all(r["cuts"] > 0 and r["min_alignment"] >= 0.6 for r in s["per_region"].values())
    ),
    # breaks out along the prescored star (within a quarter element of phi = 0)
    "demo_prescored_slab": lambda s: (
        s["fragments"] == 2 and s["max_phi_at_crack_in_elements"] <= 0.25
    ),
    # cut halves onto obstacles: they hit, never enter, and never intersect after t = 0
    "demo_obstacles": lambda s: (
        s["fragments"] == 2
        and s["hits"] > 0
        and s["min_phi_frames"] >= -1e-8
        and not any(s["intersecting_pairs"][1:])
    ),
    "demo_five_tets": lambda s: _collision_free(s) and s["steps_with_repulsions"] > 0,
    "demo_brick_drop": lambda s: (
        _collision_free(s) and s["steps_with_repulsions"] > 0 and s["crack_offset_faces"] > 0
    ),
    "demo_fracture_pile": lambda s: _collision_free(s) and s["fragments"] >= 2,
    # stress-driven fracture and self-collision: 0 intersecting pairs at every step
    "demo_shatter": lambda s: (
        _collision_free(s)
        and s["max_intersections_any_step"] == 0
        and s["cut_cells"] >= 10
        and s["fragments"] >= 2
    ),
    # one initiation point cracks the shell
    "demo_shell_crack": lambda s: s["cut_cells"] > 0 and s["fracture_events"] > 0,
    "demo_shell_ductile": lambda s: s["cut_cells"] > 0 and s["fracture_events"] > 0,
    # breaks out along the prescored shape: exactly the prescored cells are cut
    "demo_shell_prescored": lambda s: (
        s["fragments"] == 2 and s["cut_cells"] == s["prescored_cells"]
    ),
    # rim-on-rim collision of the fractured shell, never intersecting (at any step)
    "demo_shell_collide": lambda s: (
        s["fragments"] == 2
        and s["steps_with_contact"] > 0
        and _collision_free(s)
        and s["max_intersections_any_step"] == 0
    ),
    # a straight cut: the crack follows the blade's path
    "demo_shell_blade": lambda s: s["fragments"] == 2 and abs(s["length_ratio"] - 1.0) < 1e-3,
    # the scalpel cuts the hanging panel in two while it simulates; the state stays finite
    "demo_shell_figure18": lambda s: (
        s["fragments"] == 2 and s["finite"] and s["max_sag"] > 0 and s["steps"] > 0
    ),
    # the impact drives a crack from the notch tip, away from the impacted strip
    "demo_kalthoff_winkler": lambda s: (
        s["crack_nodes"] > 0 and 0.0 < s["angle_deg"] < 90.0 and s["initiation_us"] < 35.0
    ),
}


def test_demos_found():
    assert DEMOS, "no demos/demo_*.py found"


def test_every_demo_has_a_claim():
    """Every demo of demos/ and every demo of the README's table has a check here."""
    readme = (ROOT / "README.md").read_text()
    table = set(re.findall(r"^\| `(demo_\w+)`", readme, re.M))
    table |= set(re.findall(r"^\| `demo_\w+`, `(demo_\w+)`", readme, re.M))
    assert {d.stem for d in DEMOS} == set(CLAIMS), "demos without a claim (or stale ones)"
    assert table == set(CLAIMS), f"README demo table: {sorted(table ^ set(CLAIMS))}"


@serial_only
@pytest.mark.parametrize("nprocs", [1, 2])
@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_demo_runs(demo, nprocs, demo_run):
    """It exits with 0, writes into --out only, is quiet and says where its results are."""
    assert demo_run.returncode == 0, demo_run.report()
    out = demo_run.out
    assert (out / "summary.json").is_file(), f"{demo.name} wrote no summary.json into {out}"
    stray = [p.name for p in demo_run.cwd.iterdir() if p.name != "out"]
    assert not stray, f"{demo.name} wrote outside --out: {stray}"
    logs = [ln for ln in (demo_run.stdout + demo_run.stderr).splitlines() if "INFO:" in ln]
    assert not logs, f"{demo.name} is not quiet:\n" + "\n".join(logs[:10])
    last = demo_run.stdout.strip().splitlines()[-1]
    assert last.startswith(f"results in {out}/:") and "summary.json" in last, last


@serial_only
@pytest.mark.parametrize("nprocs", [1, 2])
@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_demo_claim(demo, nprocs, demo_run):
    """What the README's row says the demo shows, from its summary.json."""
    summary = demo_run.summary()
    assert CLAIMS[demo.stem](summary), json.dumps(summary, indent=1)[:4000]


@serial_only
def test_sculpt_demo_is_rank_independent(tmp_path_factory):
    """demo_sculpt: the same cut cells (by global parent id), topology and fragments on
    1 and 2 ranks, and the same motion (the quick runs of the tests above, reused)."""
    demo = ROOT / "demos" / "demo_sculpt.py"
    a, b = (quick_run(demo, n, tmp_path_factory).summary() for n in (1, 2))
    keys = (
        "sculpted",
        "sculpted_cut_cells_digest",
        "indelible_vertices",
        "nodes",
        "virtual_nodes",
        "replicas",
        "fragments",
        "cut_cells",
        "cut_cells_digest",
        "steps",
    )
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
    assert b["fragment_volumes_m3"] == pytest.approx(a["fragment_volumes_m3"], rel=1e-12)
    assert b["fragment_mean_uz_m"] == pytest.approx(a["fragment_mean_uz_m"], rel=1e-8)


@serial_only
def test_demo_is_quiet_while_compiling(tmp_path):
    """With a fresh JIT cache the forms are compiled, and nothing of it is shown
    (Debian's ffcx 0.5 calls logging.basicConfig at import; the C compiler then logs
    ``INFO:root:running build_ext`` lines)."""
    cache = tmp_path / "cache"
    env = dict(_child_env(), XDG_CACHE_HOME=str(cache))
    run = run_demo(ROOT / "demos" / "demo_scalpel.py", 1, tmp_path, "--quick", env=env)
    assert run.returncode == 0, run.report()
    assert any(cache.rglob("*.c")) or any(cache.rglob("*.so")), "nothing was compiled"
    lines = (run.stdout + run.stderr).splitlines()
    assert not [ln for ln in lines if "INFO:" in ln], "\n".join(lines[:20])
    assert run.stderr.strip() == "", run.stderr[-2000:]
    # what `make demo` shows: the demo's summary (JSON lines), then where the results are
    *summary, last = run.stdout.splitlines()
    assert summary and all(ln.startswith("{") for ln in summary), run.stdout[:2000]
    assert last.startswith("results in "), last


@serial_only
def test_explicit_option_wins_over_quick(tmp_path):
    """``--quick --n 8``: the quick run with 8 cells (before, --quick silently reset --n)."""
    demo = ROOT / "demos" / "demo_notched_bar.py"
    run = run_demo(demo, 1, tmp_path, "--quick", "--n", "8")
    cells = run.summary()["cells"]
    assert cells < 1152, f"{cells} cells: --n 8 was overridden by --quick's 12 (1152 cells)"


def _under_a_file(tmp_path: Path) -> str:
    f = tmp_path / "a_file"
    f.write_text("not a directory")
    return str(f / "out")


# One parser for all demos (demos/_cli.py): the --quick rule, -v/--log-level and the
# --out check live there; a demo that builds its own argparse parser would escape them.
def _parser_source(demo: Path) -> str:
    text = demo.read_text()
    helpers = re.findall(r"^from (_[a-z]\w*) import", text, re.M)
    return text + "".join((ROOT / "demos" / f"{h}.py").read_text() for h in helpers)


@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_demo_uses_the_shared_parser(demo):
    source = _parser_source(demo)
    assert "argparse.ArgumentParser(" not in demo.read_text(), "its own parser"
    assert "DemoParser(" in source, f"{demo.name} does not parse through demos/_cli.py"
    assert "if args.quick:" not in source, "--quick must not override options after parsing"


USAGE_DEMOS = ["demo_scalpel", "demo_notched_bar", "demo_brick_drop", "demo_shell_crack"]


@serial_only
@pytest.mark.parametrize("bad", ["out-under-a-file", "unknown-option"])
@pytest.mark.parametrize("name", USAGE_DEMOS)
def test_bad_usage_is_error_and_status_2(name, bad, tmp_path):
    """``error: ...`` and status 2, before any work (one demo of each helper family)."""
    args = (
        ["--out", _under_a_file(tmp_path)]
        if bad == "out-under-a-file"
        else ["--no-such-option", "--out", str(tmp_path / "out")]
    )
    proc = subprocess.run(
        [sys.executable, str(ROOT / "demos" / f"{name}.py"), "--quick", *args],
        cwd=tmp_path,
        env=_child_env(),
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "error:" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    if bad == "out-under-a-file":
        assert proc.stderr.startswith("error: --out"), proc.stderr[-3000:]
    assert proc.stdout == "" and not (tmp_path / "out").exists()
