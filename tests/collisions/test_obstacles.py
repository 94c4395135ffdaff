"""Obstacles: signed distances and normals against closed forms, motion, response, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.collisions.obstacles import (
    Box,
    Capsule,
    Cylinder,
    Moving,
    Plane,
    SDFGrid,
    Sphere,
    contact_response,
    linear_motion,
    spin_motion,
)

pytestmark = pytest.mark.serial  # arrays only: no communicator (tests/conftest.py)

RNG = np.random.default_rng(7)
PTS = RNG.uniform(-2.0, 2.0, size=(4000, 3))


def _rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _gradient_check(obs, x, h=1e-6):
    """The normal is the gradient of phi where phi is smooth."""
    g = np.zeros_like(x)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        g[:, k] = (obs.phi(x + e) - obs.phi(x - e)) / (2 * h)
    return g


def test_plane():
    p = Plane((0.0, 0.0, 0.5), (0.0, 0.0, 2.0))
    np.testing.assert_allclose(p.phi(PTS), PTS[:, 2] - 0.5)
    np.testing.assert_allclose(p.normal(PTS), np.tile([0.0, 0.0, 1.0], (len(PTS), 1)))


def test_sphere():
    s = Sphere((0.1, 0.2, -0.3), 0.7)
    d = PTS - s.centre
    r = np.linalg.norm(d, axis=1)
    np.testing.assert_allclose(s.phi(PTS), r - 0.7)
    np.testing.assert_allclose(s.normal(PTS), d / r[:, None])
    np.testing.assert_allclose(s.normal(np.array([[0.1, 0.2, -0.3]])), [[0, 0, 1]])


def _box_sdf(p, half):
    q = np.abs(p) - half
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


@pytest.mark.parametrize("rotated", [False, True])
def test_box(rotated):
    R = _rotation((1, 2, 3), 0.7) if rotated else None
    b = Box.from_centre((0.2, -0.1, 0.3), (0.5, 0.8, 0.3), rotation=R)
    Rm = np.eye(3) if R is None else R
    p = (PTS - b.centre) @ Rm
    ref = _box_sdf(p, np.array([0.5, 0.8, 0.3]))
    np.testing.assert_allclose(b.phi(PTS), ref, atol=1e-14)
    n = b.normal(PTS)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    g = _gradient_check(b, PTS)
    smooth = np.linalg.norm(g, axis=1) > 0.999  # away from the medial axis and edges
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(n[smooth], g[smooth], atol=1e-5)
    # lo/hi form agrees with centre/half sizes
    b2 = Box((-0.3, -0.9, 0.0), (0.7, 0.7, 0.6))
    np.testing.assert_allclose(
        b2.phi(PTS), Box.from_centre((0.2, -0.1, 0.3), (0.5, 0.8, 0.3)).phi(PTS)
    )


def test_cylinder_capped():
    p0, p1, r = np.array([0.0, 0.0, -0.5]), np.array([0.0, 0.0, 1.0]), 0.6
    rot = _rotation((1, 1, 0), 0.4)
    c = Cylinder(p0 @ rot.T, p1 @ rot.T, r)
    loc = PTS @ rot  # coordinates in the frame where the axis is z
    radial = np.linalg.norm(loc[:, :2], axis=1) - r
    axial = np.abs(loc[:, 2] - 0.25) - 0.75
    q = np.column_stack([radial, axial])
    ref = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    np.testing.assert_allclose(c.phi(PTS), ref, atol=1e-13)
    g = _gradient_check(c, PTS)
    smooth = np.linalg.norm(g, axis=1) > 0.999
    np.testing.assert_allclose(c.normal(PTS)[smooth], g[smooth], atol=1e-5)
    # on the axis inside: the nearest face is a cap or the side
    on_axis = np.array([[0.0, 0.0, 0.9]]) @ rot.T
    assert c.phi(on_axis)[0] == pytest.approx(-0.1)
    np.testing.assert_allclose(c.normal(on_axis)[0], rot @ [0, 0, 1.0], atol=1e-12)


def test_capsule():
    c = Capsule((0.0, -0.5, 0.0), (0.0, 0.5, 0.0), 0.3)
    s = np.clip((PTS[:, 1] + 0.5), 0.0, 1.0) - 0.5
    closest = np.column_stack([np.zeros(len(PTS)), s, np.zeros(len(PTS))])
    d = PTS - closest
    np.testing.assert_allclose(c.phi(PTS), np.linalg.norm(d, axis=1) - 0.3)
    np.testing.assert_allclose(c.normal(PTS), d / np.linalg.norm(d, axis=1)[:, None])


def test_sdf_grid_reproduces_a_plane_exactly_and_a_sphere_closely():
    plane = Plane((0.0, 0.0, 0.1), (1.0, 2.0, 2.0))
    g = SDFGrid.from_function(plane.phi, (-1, -1, -1), (1, 1, 1), (5, 6, 7))
    inside = PTS[(np.abs(PTS) <= 1).all(axis=1)]
    np.testing.assert_allclose(g.phi(inside), plane.phi(inside), atol=1e-13)
    np.testing.assert_allclose(g.normal(inside), plane.normal(inside), atol=1e-12)
    s = Sphere((0.0, 0.0, 0.0), 0.6)
    gs = SDFGrid.from_function(s.phi, (-1, -1, -1), (1, 1, 1), (41, 41, 41))
    near = inside[np.abs(s.phi(inside)) < 0.3]
    np.testing.assert_allclose(gs.phi(near), s.phi(near), atol=2e-3)
    cos = np.einsum("ij,ij->i", gs.normal(near), s.normal(near))
    assert cos.min() > 0.99
    # outside the grid: at least the distance to the grid
    far = np.array([[3.0, 0.0, 0.0]])
    assert gs.phi(far)[0] >= 2.0


def test_moving_translation_and_spin():
    ball = Sphere((0.0, 0.0, 0.0), 0.5)
    mv = Moving(ball, linear_motion((1.0, 0.0, -2.0), offset=(0.0, 0.0, 1.0)))
    t = 0.3
    c = np.array([0.3, 0.0, 0.4])
    np.testing.assert_allclose(mv.phi(PTS, t), np.linalg.norm(PTS - c, axis=1) - 0.5)
    np.testing.assert_allclose(mv.velocity(PTS, t), np.tile([1.0, 0.0, -2.0], (len(PTS), 1)))
    # a box spinning about z through (1, 0, 0) at 2 rad/s
    box = Box.from_centre((1.0, 0.0, 0.0), (0.2, 0.4, 0.1))
    sp_ = Moving(box, spin_motion((1.0, 0.0, 0.0), (0, 0, 1), 2.0))
    R = _rotation((0, 0, 1), 2.0 * t)
    ref = Box.from_centre((1.0, 0.0, 0.0), (0.2, 0.4, 0.1), rotation=R)
    np.testing.assert_allclose(sp_.phi(PTS, t), ref.phi(PTS), atol=1e-12)
    np.testing.assert_allclose(sp_.normal(PTS, t), ref.normal(PTS), atol=1e-9)
    v = sp_.velocity(PTS, t)
    np.testing.assert_allclose(v, np.cross([0, 0, 2.0], PTS - [1.0, 0.0, 0.0]), atol=1e-12)
    # the same motion given as (R, d) only: velocity by central differences
    fd = Moving(box, lambda tt: spin_motion((1.0, 0.0, 0.0), (0, 0, 1), 2.0)(tt)[:2])
    np.testing.assert_allclose(fd.velocity(PTS, t), v, atol=1e-7)


def test_response_restitution_and_friction_closed_forms():
    ground = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    x = np.array([[0.0, 0.0, -0.01], [1.0, 0.0, -0.02], [2.0, 0.0, -0.03], [3.0, 0, 0.2]])
    v = np.array([[0.0, 0.0, -1.0], [2.0, 0.0, -1.0], [0.1, 0.0, -1.0], [0.0, 0, -1.0]])
    for e in (0.0, 1.0, 0.5):
        r = contact_response(ground, x, v, thickness=0.0, friction=0.3, restitution=e)
        xn, vn = x + r.dx, v + r.dv
        assert r.hit.tolist() == [True, True, True, False]
        np.testing.assert_allclose(xn[:3, 2], 0.0, atol=1e-15)
        np.testing.assert_allclose(vn[:3, 2], e * 1.0)
        # |dv_n| = 1 + e: tangential 2 -> 2 - 0.3 (1 + e); 0.1 stops (clamped at zero)
        np.testing.assert_allclose(vn[1, 0], 2.0 - 0.3 * (1.0 + e))
        np.testing.assert_allclose(vn[2, 0], 0.0, atol=1e-15)
        np.testing.assert_allclose(r.dx[3], 0.0)
        np.testing.assert_allclose(r.dv[3], 0.0)
    # thickness: kept at phi = thickness; separating velocity left alone
    r = contact_response(ground, x[:1], np.array([[0.0, 0.0, 1.0]]), thickness=0.05)
    assert (x[:1] + r.dx)[0, 2] == pytest.approx(0.05)
    np.testing.assert_allclose(r.dv, 0.0)
    # relative to a moving obstacle: the normal velocity becomes the obstacle's
    lift = Moving(ground, linear_motion((0.0, 0.0, 0.5)))
    r = contact_response(lift, x[:1], np.array([[0.0, 0.0, 0.0]]), t=0.1)
    assert (x[:1] + r.dx)[0, 2] == pytest.approx(0.05)
    assert (r.dv[0, 2]) == pytest.approx(0.5)


def test_response_projects_everything_outside():
    for obs in (
        Sphere((0, 0, 0), 0.8),
        Box.from_centre((0, 0, 0), (0.5, 0.7, 0.9), _rotation((1, 0, 1), 0.3)),
        Cylinder((0, 0, -1), (0, 0.2, 1), 0.5),
        Capsule((0, 0, 0), (1, 1, 0), 0.4),
        SDFGrid.from_function(Sphere((0, 0, 0), 0.7).phi, (-2, -2, -2), (2, 2, 2), (21, 21, 21)),
    ):
        r = contact_response(obs, PTS, np.zeros_like(PTS), thickness=0.01)
        assert r.hit.any()
        assert obs.phi(PTS + r.dx).min() >= 0.01 - 1e-9


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Sphere((0, 0, 0), -1.0), "radius"),
        (lambda: Sphere((0, 0, np.nan), 1.0), "centre"),
        (lambda: Plane((0, 0, 0), (0, 0, 0)), "normal"),
        (lambda: Box((0, 0, 0), (1, -1, 1)), "hi must exceed lo"),
        (lambda: Box.from_centre((0, 0, 0), (1, 0, 1)), "half_sizes"),
        (lambda: Box((0, 0, 0), (1, 1, 1), rotation=np.diag([1, 1, -1])), "rotation"),
        (lambda: Cylinder((0, 0, 0), (0, 0, 1), 0.0), "radius"),
        (lambda: Cylinder((0, 0, 0), (0, 0, 0), 1.0), "zero length"),
        (lambda: Capsule((0, 0, 0), (0, 0, 1), -0.1), "radius"),
        (lambda: SDFGrid((0, 0, 0), -0.1, np.zeros((2, 2, 2))), "spacing"),
        (lambda: SDFGrid((0, 0, 0), 0.1, np.zeros((2, 1, 2))), "at least 2"),
        (lambda: SDFGrid((0, 0, 0), 0.1, np.full((2, 2, 2), np.nan)), "sample"),
        (lambda: Moving(Plane((0, 0, 0), (0, 0, 1)), 3.0), "motion"),
        (
            lambda: Moving(Plane((0, 0, 0), (0, 0, 1)), lambda t: (np.eye(3) * 2, np.zeros(3))),
            "rotation",
        ),
        (lambda: Sphere((0, 0, 0), 1.0).phi(np.array([[0.0, np.nan, 0.0]])), "point 0"),
        (
            lambda: contact_response(
                Sphere((0, 0, 0), 1.0), np.zeros((1, 3)), np.zeros((1, 3)), friction=-1.0
            ),
            "friction",
        ),
        (
            lambda: contact_response(
                Sphere((0, 0, 0), 1.0), np.zeros((1, 3)), np.zeros((1, 3)), restitution=2.0
            ),
            "restitution",
        ),
    ],
)
def test_bad_input(make, match):
    with pytest.raises(ValueError, match=match):
        make()
