"""The scene driver: named components only, stage timings, cuts during a run."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.dynamics import (
    BackwardEuler,
    EnergyLog,
    Gravity,
    PaperNewmark,
    Scene,
    ScheduledCut,
    fixed_grip,
)
from vnode_dolfinx.physics import NeoHookean

MAT = NeoHookean(E=1e5, nu=0.3, density=1000.0)


@pytest.mark.mpi(2, 3)
def test_scene_with_a_scheduled_cut(body2d, assert_all):
    log = EnergyLog(every=5)
    cut = ScheduledCut(0.02, lambda body: body.cut_plane((1.0 + 0.25 * 0.5, 0.0), (1.0, 0.0)))
    scene = Scene(
        body2d,
        MAT,
        PaperNewmark(cfl=0.5),
        loads=[Gravity((0.0, -9.81))],
        grips=[fixed_grip(lambda X: X[:, 0] < 1e-9)],
        cuts=[cut],
        outputs=[log],
        track_surface=True,
    )
    report = scene.run(t_end=0.05)
    ok = report.topology_changes == 1 and abs(report.t - 0.05) < 1e-12
    ok &= {"integrator", "cuts", "outputs", "transfer"} <= set(report.timings)
    ok &= "collisions" not in report.timings and "fracture" not in report.timings
    ok &= len(log.rows) == report.steps // 5
    x = scene.system.embedded.x
    ok &= bool(np.isfinite(x).all())
    assert_all(ok, f"{report.steps} {report.t} {sorted(report.timings)}")


@pytest.mark.mpi(2, 3)
def test_obstacle_hook_between_position_and_velocity(body2d, assert_all):
    calls = []

    def floor(sys, x, v):  # a rigid floor at y = -0.01: project and stop
        calls.append(1)
        below = x[:, 1] < -0.01
        x = x.copy()
        x[below, 1] = -0.01
        v = v.copy()
        v[below, 1] = np.maximum(v[below, 1], 0.0)
        return x, v

    scene = Scene(
        body2d, MAT, PaperNewmark(cfl=0.5), loads=[Gravity((0.0, -9.81))], obstacles=[floor]
    )
    report = scene.run(steps=60)
    ymin = MPI.COMM_WORLD.allreduce(float(scene.system.positions[:, 1].min()), op=MPI.MIN)
    assert_all(
        len(calls) == 60 and ymin >= -0.01 - 1e-12 and "collisions" in report.timings,
        f"{len(calls)} {ymin}",
    )


def test_scene_rejects_bad_dt(body2d):
    with pytest.raises(ValueError, match="time step"):
        Scene(body2d, MAT, BackwardEuler(), dt=-1.0)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own process")
def test_unnamed_components_are_not_imported():
    code = textwrap.dedent("""
        import sys
        from mpi4py import MPI
        from vnode_dolfinx.bridge.cutbody import CutBody
        from vnode_dolfinx.bridge.meshes import box_simplices
        from vnode_dolfinx.dynamics import Scene
        from vnode_dolfinx.physics import LinearElastic
        x, c = box_simplices((4, 2), upper=(2.0, 1.0))
        body = CutBody.from_arrays(MPI.COMM_WORLD, x, c)
        Scene(body, LinearElastic(E=1e5, nu=0.3, density=1e3)).run(steps=3)
        bad = [m for m in sys.modules if m.startswith(("vnode_dolfinx.collisions",
               "vnode_dolfinx.study", "matplotlib"))]
        assert not bad, bad
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
