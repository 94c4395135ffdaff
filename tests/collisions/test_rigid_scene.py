"""RigidCollider: the section 6.1 order on a small surface, and cut bodies in a Scene
falling onto obstacles (no penetration, independent of the number of ranks), sliding
friction, bad input."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest
import scipy.sparse as sp

from vnode_dolfinx.collisions import SurfaceMap
from vnode_dolfinx.collisions.obstacles import Plane, Sphere
from vnode_dolfinx.collisions.rigid import RigidCollider

GROUND = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
LAM = 0.25


def _strip():
    """Blocks: 0 A, 1 C real surface nodes; 2 B, 3 D virtual/interior. Vertices A, C and
    the embedded e(A, B), e(C, D)."""
    W = sp.csr_matrix(
        np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [1 - LAM, 0, LAM, 0], [0, 1 - LAM, 0, LAM]])
    )
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    return W, SurfaceMap.from_arrays(W, faces)


def test_real_nodes_first_then_embedded_with_kept_boundary_parents():
    W, m = _strip()
    # A, C rest on the ground; B, D below it pull the embedded nodes under
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, -0.4], [1.0, 1.0, -0.2]])
    v = np.zeros_like(x)
    # one pass of the paper's method: A and C did not collide and stay; the virtual
    # parents take their least-norm share, lam / (lam^2 + (1 - lam)^2) dx
    rc = RigidCollider(GROUND, friction=0.0, iterations=1, final_passes=0, report_min_phi=True)
    xn, _ = rc.apply(m, x, v)
    np.testing.assert_allclose(xn[:2], x[:2])
    share = LAM / (LAM**2 + (1 - LAM) ** 2)
    np.testing.assert_allclose(xn[2:, 2], x[2:, 2] + share * LAM * -x[2:, 2], rtol=1e-12)
    assert rc.stats.real_hits == 0 and rc.stats.embedded_hits == 2
    assert rc.stats.min_phi < 0  # partly corrected (re-interpolated) embedded nodes
    # the default: more passes, then passes with every parent free: nothing inside
    rc = RigidCollider(GROUND, friction=0.0, report_min_phi=True)
    xn, _ = rc.apply(m, x, v)
    assert (W @ xn)[:, 2].min() >= -1e-9 and rc.stats.min_phi >= -1e-9
    assert rc.stats.passes == 3 and rc.stats.final_pass
    # without the refinement the real parents move at once (least norm, one pass)
    rc2 = RigidCollider(GROUND, friction=0.0, keep_boundary_parents=False)
    xn2, _ = rc2.apply(m, x, v)
    assert (xn2[:2, 2] > 0).all()
    np.testing.assert_allclose((W @ xn2)[2:, 2], 0.0, atol=1e-12)


def test_embedded_velocity_response_goes_to_the_parents():
    W, m = _strip()
    x = np.array([[0.0, 0.0, 0.1], [1.0, 0.0, 0.1], [0.0, 1.0, -0.5], [1.0, 1.0, -0.5]])
    v = np.tile([0.0, 0.0, -1.0], (4, 1))
    rc = RigidCollider(GROUND, friction=0.0, restitution=0.0, keep_boundary_parents=False)
    xn, vn = rc.apply(m, x, v)
    vs = W @ vn
    # every embedded node that collided stops approaching; A and C took a share
    assert (vs[2:, 2] >= -1e-9).all()
    assert (W @ xn)[:, 2].min() >= -1e-9


def _body(comm, n=(4, 3, 2), upper=(0.4, 0.3, 0.2), lift=0.004, cut=True):
    from vnode_dolfinx.bridge.cutbody import CutBody
    from vnode_dolfinx.bridge.meshes import box_simplices

    x, cells = box_simplices(n, upper=upper)
    x = x + np.array([0.0, 0.0, lift])
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    if cut:  # a slanted cut through the block, reaching the bottom face
        body.cut_plane((0.21, 0.0, 0.0), (1.0, 0.2, 0.3))
    return body


def _fall(comm, steps):
    from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene
    from vnode_dolfinx.physics import NeoHookean

    ball = Sphere((0.3, 0.15, -0.06), 0.062)  # pokes 2 mm above the ground
    rc = RigidCollider([GROUND, ball], friction=0.3)
    scene = Scene(
        _body(comm),
        NeoHookean(E=1e5, nu=0.3, density=1e3),
        PaperNewmark(),
        dt=2e-3,
        loads=[Gravity((0.0, 0.0, -9.81))],
        obstacles=[rc],
    )
    worst, hits = np.inf, 0
    for _ in range(steps):
        scene.step()
        smap = rc.surface_map(scene.system)
        worst = min(worst, rc.min_phi(smap, scene.system.positions, scene.system.t))
        hits += rc.stats.real_hits + rc.stats.embedded_hits
    sysm = scene.system
    keys = np.concatenate(comm.allgather(sysm.block_keys()))
    state = np.concatenate(comm.allgather(np.hstack([sysm.positions, sysm.arr(sysm.v)])))
    o = np.argsort(keys, kind="stable")
    return worst, hits, keys[o], state[o], rc


@pytest.mark.mpi(2, 3)
def test_cut_body_falls_on_plane_and_sphere_without_penetrating(assert_all):
    steps = 30
    worst, hits, kw, sw, rc = _fall(MPI.COMM_WORLD, steps)
    ok = worst >= -1e-9 and hits > 0 and rc.stats.passes >= 1
    msg = f"min phi {worst}, hits {hits}"
    if MPI.COMM_WORLD.size > 1:
        worst_s, hits_s, ks, ss, _ = _fall(MPI.COMM_SELF, steps)
        pos = np.searchsorted(ks, kw)
        diff = float(np.abs(sw - ss[pos]).max())
        ok = ok and np.array_equal(ks[pos], kw) and diff < 1e-9 and abs(worst - worst_s) < 1e-12
        msg += f", differs from serial by {diff}"
    assert_all(ok, msg)


def test_sliding_block_decelerates_at_mu_g():
    from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene
    from vnode_dolfinx.physics import NeoHookean

    mu, g = 0.3, 9.81
    body = _body(MPI.COMM_SELF, n=(4, 2, 2), upper=(0.4, 0.2, 0.1), lift=0.0, cut=False)
    rc = RigidCollider(GROUND, friction=mu)
    scene = Scene(
        body,
        NeoHookean(E=1e5, nu=0.3, density=1e3),
        PaperNewmark(),
        dt=1e-3,
        loads=[Gravity((0.0, 0.0, -g))],
        obstacles=[rc],
    )
    sysm = scene.system
    sysm.arr(sysm.v)[:, 0] = 1.0
    m = sysm.mass
    ts, vs = [], []
    for _ in range(100):
        scene.step()
        ts.append(sysm.t)
        vs.append(float((m * sysm.arr(sysm.v)[:, 0]).sum() / m.sum()))
    slope = np.polyfit(ts[20:], vs[20:], 1)[0]
    assert slope == pytest.approx(-mu * g, rel=0.03)
    assert vs[-1] == pytest.approx(1.0 - mu * g * ts[-1], abs=0.02)
    # frictionless: the block keeps sliding
    rc.friction = 0.0
    v_before = vs[-1]
    for _ in range(10):
        scene.step()
    v_after = float((m * sysm.arr(sysm.v)[:, 0]).sum() / m.sum())
    assert v_after == pytest.approx(v_before, abs=1e-3)


@pytest.mark.mpi(2, 3)
def test_bad_input_is_refused_on_every_rank_before_anything_moves(assert_all):
    from vnode_dolfinx.dynamics import Mechanics
    from vnode_dolfinx.physics import NeoHookean

    comm = MPI.COMM_WORLD
    sysm = Mechanics(_body(comm), NeoHookean(E=1e5, nu=0.3, density=1e3))
    rc = RigidCollider(GROUND)
    x = sysm.positions.copy()
    x[:, 2] -= 0.01  # everything below the ground
    v = sysm.arr(sysm.v).copy()
    if comm.rank == comm.size - 1 and len(x):
        x[0, 1] = np.nan
    x_before = x.copy()
    try:
        rc(sysm, x, v)
        raised = ""
    except ValueError as e:
        raised = str(e)
    same = np.array_equal(np.isnan(x), np.isnan(x_before)) and np.allclose(
        np.nan_to_num(x), np.nan_to_num(x_before)
    )
    assert_all("NaN or inf" in raised and same, raised)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"obstacles": [3]}, "not an Obstacle"),
        ({"friction": -0.1}, "friction"),
        ({"restitution": 1.5}, "restitution"),
        ({"thickness": np.nan}, "thickness"),
        ({"iterations": 0}, "iterations"),
        ({"final_passes": -1}, "final_passes"),
        ({"tolerance": 0.1}, "tolerance"),
    ],
)
def test_bad_parameters(kwargs, match):
    args = {"obstacles": [GROUND], **kwargs}
    with pytest.raises(ValueError, match=match):
        RigidCollider(**args)


@pytest.mark.mpi(2, 3)
def test_2d_body_cut_during_the_run_lands_on_the_ground(assert_all):
    from vnode_dolfinx.bridge.cutbody import CutBody
    from vnode_dolfinx.bridge.meshes import box_simplices
    from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene, ScheduledCut
    from vnode_dolfinx.physics import NeoHookean

    comm = MPI.COMM_WORLD
    x, cells = box_simplices((8, 4), upper=(0.4, 0.2))
    x = x + np.array([0.0, 0.003])
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    floor = Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # 2D: evaluated in the plane z = 0
    rc = RigidCollider(floor, friction=0.3, report_min_phi=True)
    cut = ScheduledCut(0.01, lambda b: b.cut_plane((0.213, 0.0), (1.0, 0.4)))
    scene = Scene(
        body,
        NeoHookean(E=1e5, nu=0.3, density=1e3),
        PaperNewmark(),
        dt=1e-3,
        loads=[Gravity((0.0, -9.81))],
        obstacles=[rc],
        cuts=[cut],
    )
    worst, hits = np.inf, 0
    for _ in range(50):
        scene.step()
        worst = min(worst, rc.stats.min_phi)
        hits += rc.stats.real_hits + rc.stats.embedded_hits
    smap = rc.surface_map(scene.system)
    ok = cut.done and worst >= -1e-9 and hits > 0 and smap.faces.shape[1] == 2
    ok = ok and bool((~smap.is_real).any())
    assert_all(ok, f"cut {cut.done}, min phi {worst}, hits {hits}")


def test_a_rising_floor_lifts_the_block_at_its_speed():
    from vnode_dolfinx.collisions.obstacles import Moving, linear_motion
    from vnode_dolfinx.dynamics import PaperNewmark, Scene
    from vnode_dolfinx.physics import NeoHookean

    speed = 0.5
    body = _body(MPI.COMM_SELF, n=(4, 2, 2), upper=(0.4, 0.2, 0.1), lift=0.0, cut=False)
    lift = Moving(GROUND, linear_motion((0.0, 0.0, speed)))  # the floor rises
    rc = RigidCollider(lift, friction=0.0, report_min_phi=True)
    scene = Scene(
        body, NeoHookean(E=1e5, nu=0.3, density=1e3), PaperNewmark(), dt=1e-3, obstacles=[rc]
    )
    sysm = scene.system
    for _ in range(40):
        scene.step()
        # the floor is evaluated at the end of each step: nothing below it then
        assert rc.min_phi(rc.surface_map(sysm), sysm.positions, sysm.t) >= -1e-9
    assert sysm.positions[:, 2].min() >= speed * sysm.t - 1e-9  # at or above the floor
    m = sysm.mass
    vz = float((m * sysm.arr(sysm.v)[:, 2]).sum() / m.sum())
    assert 0.2 * speed < vz < 2.0 * speed  # the block was pushed up (it rings elastically)
