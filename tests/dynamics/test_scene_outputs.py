"""Scene outputs named in the docs (FrameWriter, EnergyLog) and the progress bar."""

from __future__ import annotations

import io
import sys

import pytest

from vnode_dolfinx.bridge.frames import FrameWriter
from vnode_dolfinx.dynamics import EnergyLog, Gravity, PaperNewmark, Scene, fixed_grip
from vnode_dolfinx.dynamics import scene as scene_module
from vnode_dolfinx.physics import NeoHookean

MAT = NeoHookean(E=1e5, nu=0.3, density=1000.0)
DT = 1e-3  # s: well below the critical step of the 8 x 4 test body


def make_scene(body, **kwargs):
    return Scene(
        body,
        MAT,
        PaperNewmark(),
        dt=DT,
        loads=[Gravity((0.0, -9.81))],
        grips=[fixed_grip(lambda X: X[:, 0] < 1e-9)],
        **kwargs,
    )


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("every", [1, 3])
def test_frame_writer_is_a_scene_output(body2d, mpi_tmp_path, every, assert_all):
    """docs/architecture.md names ``bridge.frames.FrameWriter`` as a scene output."""
    writer = FrameWriter(mpi_tmp_path / "frames", body2d.comm, png=False, every=every)
    log = EnergyLog(every=every)
    scene = make_scene(body2d, outputs=[writer, log])
    scene.run(steps=6)
    frames = 6 // every
    ok = len(writer.frames) == frames and len(log.rows) == frames
    ok &= writer._xdmf is None  # closed at the end of the run
    if body2d.comm.rank == 0:
        vtu = sorted(p.name for p in (mpi_tmp_path / "frames").glob("surface_*.vtu"))
        ok &= len(vtu) == frames and (mpi_tmp_path / "frames" / "surface.pvd").is_file()
        ok &= (mpi_tmp_path / "frames" / "volume_epoch0.xdmf").is_file()
    assert_all(ok, f"{len(writer.frames)} frames, {len(log.rows)} rows; wanted {frames}")


@pytest.mark.mpi(2, 3)
def test_output_that_is_not_callable_is_refused(body2d, assert_all):
    try:
        make_scene(body2d, outputs=[EnergyLog(), object()])
    except TypeError as e:
        ok = "outputs[1] (object)" in str(e)
    else:
        ok = False
    assert_all(ok, "no TypeError naming outputs[1]")


def _run_with_stderr(monkeypatch, scene, **run):
    stream = io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    scene.run(**run)
    monkeypatch.undo()
    return stream.getvalue()


@pytest.mark.skipif(scene_module._tqdm is None, reason="tqdm is not installed")
@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("run", [{"steps": 12}, {"t_end": 12 * DT}])
def test_progress_is_one_updating_line_on_rank_0(body2d, monkeypatch, run, assert_all):
    scene = make_scene(body2d, progress=True, progress_min_steps=1)
    text = _run_with_stderr(monkeypatch, scene, **run)
    if body2d.comm.rank == 0:
        # one line: updates by carriage return, at most the final newline
        ok = text.count("\n") <= 1 and text.count("\r") >= 2 and "100%" in text
    else:
        ok = text == ""
    assert_all(ok, repr(text[-300:]))


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("run", [{"steps": 12}, {"t_end": 12 * DT}])
def test_progress_is_silent_when_not_a_terminal(body2d, monkeypatch, run, assert_all):
    scene = make_scene(body2d, progress_min_steps=2)  # progress=None: terminals only
    text = _run_with_stderr(monkeypatch, scene, **run)
    assert_all(text == "", repr(text[-300:]))


@pytest.mark.mpi(2, 3)
def test_progress_without_tqdm_is_no_bar(body2d, monkeypatch, assert_all):
    monkeypatch.setattr(scene_module, "_tqdm", None)
    scene = make_scene(body2d, progress=True)
    stream = io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    report = scene.run(steps=5)
    monkeypatch.undo()
    assert_all(report.steps == 5 and stream.getvalue() == "", repr(stream.getvalue()))
