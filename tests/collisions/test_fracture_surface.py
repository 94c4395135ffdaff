"""A freshly cracked surface parts into an intersection-free saved state (issue 17).

Two regressions of the block drop with fracture and self-collision:

- an acute crack rim: a diamond (two pyramids base to base) cracked at its equator,
  with a finely split crack and coarse sides. At a rim vertex the area-weighted vertex
  normal leans out of the small crack faces, so retreating against it moved the rim
  *towards* the other side; :func:`.untangle.cone_directions` enters every incident
  face at once and one round of retreat parts the crack;
- a fracture event rebuilds the saved surface from ``W x``, which is not collision
  free (the drift): :func:`.self_scene.carry_drift` starts the kept vertices from the
  old saved surface instead;
- impact zones that run out of passes leave the surface at its collision-free start
  (``SelfCollisionInfo.frozen``) instead of returning colliding trajectories.
"""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.collisions.continuous import surface_ccd
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.collisions.self_scene import carry_drift
from vnode_dolfinx.collisions.selfcollision import resolve
from vnode_dolfinx.collisions.untangle import cone_directions, separate
from vnode_dolfinx.core.meshgen import sheet_triangles


def half_diamond(n: int, h: float, up: bool):
    """Pyramid over the square ``[-1, 1]^2`` at ``z = 0`` (split ``n`` by ``n``) with its
    apex at ``z = -h`` (``up``: ``+h``); outward-oriented ``(x, faces)``."""
    s = np.linspace(-1.0, 1.0, n + 1)
    gx, gy = np.meshgrid(s, s, indexing="ij")
    x = np.column_stack((gx.ravel(), gy.ravel(), np.zeros(gx.size)))
    idx = np.arange(gx.size).reshape(n + 1, n + 1)
    faces = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]
            faces += [[a, b, c], [a, c, d]]  # normal +z
    rim = np.concatenate((idx[:, 0], idx[-1, 1:], idx[-2::-1, -1], idx[0, -2:0:-1]))
    apex = len(x)
    x = np.vstack((x, [0.0, 0.0, h if up else -h]))
    for k in range(len(rim)):  # counter-clockwise rim seen from +z
        faces.append([rim[k], apex, rim[(k + 1) % len(rim)]])  # outward, downwards
    f = np.array(faces, dtype=np.int64)
    if up:  # mirror: the square is the bottom, normals flip
        f = f[:, ::-1]
    return x, f


def cracked_diamond(n: int = 8, h: float = 0.3):
    xa, fa = half_diamond(n, h, up=False)
    xb, fb = half_diamond(n, h, up=True)
    return np.vstack((xa, xb)), np.vstack((fa, fb + len(xa))), len(xa)


@pytest.mark.parametrize("n, h", [(8, 0.3), (12, 0.2)])
def test_acute_crack_rim_parts_in_one_round(n, h):
    x, f, na = cracked_diamond(n, h)
    tri = x[f]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    assert vol > 0.0, "faces not outward"
    before = surface_self_intersections(f, x)
    assert len(before) > 0
    xs, _, info = separate(f, x, 1e-6, 1e-4, max_rounds=1)
    assert info.pairs_after == 0 and len(surface_self_intersections(f, xs)) == 0
    # every piece retreated into its own side of the crack
    assert (xs[:na, 2] <= 0.0).all() and (xs[na:, 2] >= 0.0).all()


def test_cone_directions_enter_every_face():
    x, f, _ = cracked_diamond(8, 0.3)
    d, value = cone_directions(f, x)
    n = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    assert (value > 0.1).all()
    for k in range(3):
        assert (np.einsum("ij,ij->i", d[f[:, k]], n) <= -value[f[:, k]] + 1e-12).all()


def test_carry_drift_keeps_old_vertices_saved_positions():
    rng = np.random.default_rng(3)
    synced = rng.random((20, 3))
    saved = synced + 1e-3 * rng.standard_normal((20, 3))
    new = np.vstack((synced[::-1], [[5.0, 5.0, 5.0]]))  # renumbered, plus a new vertex
    out = carry_drift(new, (saved, synced))
    assert np.array_equal(out[:-1], saved[::-1]) and np.array_equal(out[-1], new[-1])
    assert carry_drift(new, None) is new


@pytest.mark.parametrize("zone_passes, frozen", [(0, True), (200, False)])
def test_resolve_freezes_when_impact_zones_run_out(zone_passes, frozen):
    xa, fa = sheet_triangles(4, (1.0, 1.0), 0.0)
    xb, fb = sheet_triangles(4, (1.0, 1.0), 0.1)
    xb[:, :2] += [0.031, 0.057]
    x0, faces = np.vstack((xa, xb)), np.vstack((fa, fb + len(xa)))
    x1 = x0.copy()
    x1[len(xa) :, 2] -= 0.3  # the upper sheet falls through the lower one
    x_new, v_new, info = resolve(
        faces, x0, x1, np.ones(len(x0)), 0.01, max_impulse_passes=0, max_zone_passes=zone_passes
    )
    assert info.frozen == frozen and info.collision_free
    assert np.array_equal(x_new, x0) == frozen and not np.any(v_new) == frozen
    res = surface_ccd(faces, x0, x_new)
    assert len(res.vf) + len(res.ee) == 0
    assert len(surface_self_intersections(faces, x_new)) == 0
