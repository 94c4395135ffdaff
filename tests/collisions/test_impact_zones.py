"""Rigid impact zones: linear and angular momentum conserved to round-off, rigid
velocities, and the fail-safe leaves no collision."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.collisions.continuous import surface_ccd
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.collisions.selfcollision import resolve, rigid_zone_velocities
from vnode_dolfinx.core.meshgen import torus_triangles

pytestmark = pytest.mark.serial  # arrays only: no communicator (tests/conftest.py)


def momenta(x, v, m):
    return (m[:, None] * v).sum(axis=0), np.cross(x, m[:, None] * v).sum(axis=0)


@pytest.mark.parametrize("collinear", [False, True])
def test_zone_velocities_conserve_momentum_and_are_rigid(collinear):
    rng = np.random.default_rng(1)
    n = 40
    x = rng.standard_normal((n, 3))
    if collinear:
        x = rng.standard_normal((n, 1)) * np.array([[1.0, 2.0, -0.5]]) + 3.0
    v = rng.standard_normal((n, 3))
    m = rng.random(n) + 0.1
    zone = rng.integers(-1, 4, n)
    out = rigid_zone_velocities(x, v, m, zone)
    assert np.array_equal(out[zone < 0], v[zone < 0])
    for z in range(4):
        s = zone == z
        p0, l0 = momenta(x[s], v[s], m[s])
        p1, l1 = momenta(x[s], out[s], m[s])
        scale = np.abs(m[s, None] * v[s]).sum() * (1 + np.abs(x[s]).max())
        assert np.abs(p1 - p0).max() <= 1e-13 * scale
        if not collinear:
            assert np.abs(l1 - l0).max() <= 1e-13 * scale
        else:  # collinear points: only the spin about the line is undetermined
            d = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
            ll0, ll1 = l0 - (l0 @ d) * d, l1 - (l1 @ d) * d
            assert np.abs(ll1 - ll0).max() <= 1e-12 * scale
        # rigid: relative velocities are perpendicular to relative positions
        i, j = np.triu_indices(int(s.sum()), 1)
        xs, vs = x[s], out[s]
        rel = np.einsum("ij,ij->i", xs[i] - xs[j], vs[i] - vs[j])
        assert np.abs(rel).max() <= 1e-12 * scale


def colliding_tori():
    xt, ft = torus_triangles(16, 8, 1.0, 0.3)
    x0 = np.vstack((xt, xt @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]]) + [3.0, 0.0, 0.0]))
    f = np.vstack((ft, ft + len(xt)))
    rng = np.random.default_rng(5)
    v = np.zeros_like(x0)
    v[: len(xt)] = [0.6, 0.05, 0.0]
    v[len(xt) :] = [-0.6, 0.0, 0.02]
    v += 0.05 * rng.standard_normal(v.shape)
    m = 0.5 + rng.random(len(x0))
    return f, x0, x0 + v, m


def test_impact_zones_alone_resolve_collisions_and_conserve_momentum():
    f, x0, x1, m = colliding_tori()
    assert len(surface_ccd(f, x0, x1).vf) > 0
    assert len(surface_self_intersections(f, x0)) == 0
    x_new, v_new, info = resolve(f, x0, x1, m, 1.0, max_impulse_passes=0)
    assert info.collision_free and info.zones >= 1 and info.zone_vertices > 0
    assert len(surface_ccd(f, x0, x_new).vf) + len(surface_ccd(f, x0, x_new).ee) == 0
    assert len(surface_self_intersections(f, x_new)) == 0
    p0, l0 = momenta(x0, x1 - x0, m)
    p1, l1 = momenta(x0, v_new, m)
    scale = np.abs(m[:, None] * (x1 - x0)).sum() * (1 + np.abs(x0).max())
    assert np.abs(p1 - p0).max() <= 1e-13 * scale
    assert np.abs(l1 - l0).max() <= 1e-13 * scale
