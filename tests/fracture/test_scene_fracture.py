"""Fracture inside the dynamics Scene (SceneFracture): ductile tearing of a notched
slab (plastic flow before fracture), nothing breaks below threshold, bad input. Runs
serially and on 2 and 3 ranks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import cut_cells_with_planes
from vnode_dolfinx.core.meshgen import rectangle_triangles
from vnode_dolfinx.dynamics import BackwardEuler, Grip, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import HenckyPlasticity, NeoHookean

W, H = 2.0, 1.0  # m
NX, NY = 12, 6
Y0 = 0.5 * H + 0.5 * H / NY  # notch plane, mid-layer
E = 2.0e6  # Pa
SPEED = 0.05  # m/s per grip


def _body(comm):
    x, c = rectangle_triangles((NX, NY), (W, H))
    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)

    def notch(st):
        xv = st.parent.x[st.parent.cells]
        lay = (xv[:, :, 1].min(axis=1) < Y0) & (xv[:, :, 1].max(axis=1) > Y0)
        cells = np.flatnonzero(lay & (xv[:, :, 0].mean(axis=1) < 0.5))
        n = np.tile([0.0, 1.0], (len(cells), 1))
        return cut_cells_with_planes(st, cells, Y0 * n, n)

    body.apply_cut(notch)
    return body


def _scene(body, fracture, plasticity):
    top = Grip(lambda X: X[:, 1] > H - 1e-9, 0.0, velocity=(0.0, SPEED))
    bottom = Grip(lambda X: X[:, 1] < 1e-9, 0.0, velocity=(0.0, -SPEED))
    return Scene(
        body,
        NeoHookean(E=E, nu=0.3, density=1000.0),
        BackwardEuler(rtol=1e-8),
        dt=0.1,
        plasticity=plasticity,
        grips=[top, bottom],
        pc="lu",
        fracture=fracture,
    )


def _tear(comm):
    body = _body(comm)
    fr = SceneFracture(Fracture(body.local.parent, (1.2e5, 1e9), beta1=4.0e4, initiation_budget=0))
    scene = _scene(body, fr, HenckyPlasticity(yield_strain=0.01, hardening=0.2))
    for _ in range(30):
        scene.step()
        if body.summary()["fragments"] == 2:
            break
    return body, fr.events


@pytest.mark.mpi(2, 3)
def test_ductile_slab_yields_before_it_tears(comm, assert_all):
    from mpi4py import MPI

    notch_cells = _body(comm).summary()["cut_cells"]
    body, ev = _tear(comm)
    if comm.size > 1:  # the same events as a serial run
        _, ref = _tear(MPI.COMM_SELF)
        got = [(e.step, e.cut_cells, e.fragments) for e in ev]
        want = [(e.step, e.cut_cells, e.fragments) for e in ref]
        assert_all(got == want, f"{got} != serial {want}")
    assert_all(len(ev) > 0, "no fracture event")
    first = ev[0]
    assert_all(
        first.step > 1 and first.max_plastic_strain > 0.0,
        f"first fracture at step {first.step}, plastic strain {first.max_plastic_strain}",
    )
    assert_all(ev[-1].fragments == 2, f"{body.summary()}")
    assert_all(
        all(b.cut_cells > a.cut_cells for a, b in itertools.pairwise(ev)),
        "an event without new cuts",
    )
    lp = body.local.parent
    own = np.flatnonzero((body.state.mask != 0) & body.local.owned)
    off = np.abs(lp.x[lp.cells[own]].mean(axis=1)[:, 1] - Y0).max(initial=0.0)
    assert_all(off <= 1.5 * H / NY, f"cut cell {off} from the notch plane")
    assert_all(body.summary()["cut_cells"] > notch_cells, "no crack growth")


@pytest.mark.mpi(2)
def test_below_threshold_nothing_breaks_and_no_rebuild(comm, assert_all):
    body = _body(comm)
    before = body.summary()
    fr = SceneFracture(Fracture(body.local.parent, 1e9, beta1=1e8))
    report = _scene(body, fr, None).run(steps=3)
    assert_all(report.topology_changes == 0 and fr.events == [], "something broke")
    assert_all(body.summary() == before, str(body.summary()))


def test_cauchy_stress_of_the_elastic_part(comm):
    body = _body(comm)
    scene = _scene(body, None, HenckyPlasticity(yield_strain=0.001))
    for _ in range(3):
        scene.step()
    sys = scene.system
    Fe = sys.deformation_gradient() @ np.linalg.inv(sys.plastic.Fp)
    assert np.allclose(sys.cauchy_stress(), sys.material.cauchy_stress(Fe))
    assert (sys.plastic.plastic_strain > 0).any() or comm.size > 1


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"stress": "piola"}, "stress"),
        ({"every": 0}, "every"),
    ],
)
def test_bad_scene_fracture_options(kwargs, name):
    from vnode_dolfinx.core import ParentMesh

    x, c = rectangle_triangles((2, 2))
    fr = Fracture(ParentMesh.from_arrays(x, c), 1.0)
    with pytest.raises(ValueError, match=name):
        SceneFracture(fr, **kwargs)
    with pytest.raises(ValueError, match="fracture"):
        SceneFracture("brittle")
