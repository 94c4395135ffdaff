"""Short runs of the self-collision demos: no surface triangle pair of the saved surface
intersects after any step (exact test after every step, so also in the steps right
after a mid-run fracture) nor at any saved frame, every step is collision free, every
rank holds the same saved surface, and it is the serial run's to round-off on 2 and 3
ranks (five tets)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

DEMOS = Path(__file__).resolve().parents[2] / "demos"
sys.path.insert(0, str(DEMOS))  # the demos import their helper module demos/_collide.py


def load(name):
    spec = importlib.util.spec_from_file_location(f"_demo_{name}", DEMOS / f"demo_{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def check(summary, assert_all):
    frames = summary["frames"]
    assert_all(len(frames) >= 3, f"only {len(frames)} frames")
    bad = [(f["t"], f["intersections"]) for f in frames if f["intersections"]]
    assert_all(not bad, f"{summary['demo']}: intersecting surface triangles at {bad}")
    assert_all(
        summary["max_intersections_any_step"] == 0 and summary["steps_with_intersections"] == 0,
        f"{summary['demo']}: {summary['max_intersections_any_step']} intersecting pairs at a "
        f"step ({summary['steps_with_intersections']} steps)",
    )
    assert_all(summary["all_collision_free"], f"{summary['demo']}: a step was not collision free")
    assert_all(
        summary["steps_with_repulsions"] + summary["steps_with_impulses"] > 0,
        f"{summary['demo']}: nothing collided",
    )


@pytest.mark.mpi(2, 3)
def test_five_tets_no_intersections(mpi_tmp_path, assert_all, comm):
    summary = load("five_tets").main(["--quick", "--out", str(mpi_tmp_path)], comm=comm)
    check(summary, assert_all)
    faces, x = summary["surface"]
    same = comm.allgather((faces.tobytes(), x.tobytes()))
    assert_all(all(s == same[0] for s in same), "ranks hold different saved surfaces")


@pytest.mark.mpi(2, 3, min_size=2)
def test_five_tets_rank_independent(mpi_tmp_path, comm):
    mod = load("five_tets")
    summary = mod.main(["--quick", "--out", str(mpi_tmp_path / "world")], comm=comm)
    faces, x = summary["surface"]
    ok = True
    if comm.rank == 0:  # the same scene on one rank
        ref = mod.main(["--quick", "--out", str(mpi_tmp_path / "self")], comm=MPI.COMM_SELF)
        f1, x1 = ref["surface"]
        ok = np.array_equal(f1, faces) and np.allclose(x1, x, rtol=0, atol=1e-9)
    assert comm.bcast(ok, root=0)


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("name", ["brick_drop", "fracture_pile"])
def test_demo_no_intersections_at_any_step(name, mpi_tmp_path, assert_all, comm):
    summary = load(name).main(["--quick", "--out", str(mpi_tmp_path)], comm=comm)
    check(summary, assert_all)
    assert_all(summary["crack_offset_faces"] > 0, f"{name}: no crack faces were offset")
    if name == "fracture_pile":
        assert_all(
            summary["surface_rebuilds"] == 2 and summary["fragments"] == 3,
            f"fracture_pile: {summary['surface_rebuilds']} rebuilds, "
            f"{summary['fragments']} fragments",
        )
    faces, x = summary["surface"]
    same = comm.allgather((faces.tobytes(), x.tobytes()))
    assert_all(all(s == same[0] for s in same), "ranks hold different saved surfaces")
