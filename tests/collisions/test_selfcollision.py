"""Self-collision (Bridson et al. 2002): closest features, repulsions, CCD impulses,
the ignore set, untangling, bad input, and the SelfCollider on a cut body (serial and
2, 3 ranks give the same surface)."""

from __future__ import annotations

import numpy as np
import pytest
from _surfaces import two_cubes

from vnode_dolfinx.collisions.continuous import surface_ccd
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.collisions.selfcollision import (
    closest_edge_edge,
    closest_point_triangle,
    proximity_contacts,
    resolve,
)
from vnode_dolfinx.collisions.untangle import interfering_faces, perturb, untangle
from vnode_dolfinx.core.meshgen import sheet_triangles


def two_sheets(gap=0.1, n=6):
    xa, fa = sheet_triangles(n, (1.0, 1.0), 0.0)
    xb, fb = sheet_triangles(n, (1.0, 1.0), gap)
    xb[:, :2] += [0.031, 0.057]
    return np.vstack((xa, xb)), np.vstack((fa, fb + len(xa))), len(xa)


def test_closest_features_match_sampling():
    rng = np.random.default_rng(2)
    p, a, b, c = rng.standard_normal((4, 50, 3))
    bary, d = closest_point_triangle(p, a, b, c)
    assert np.allclose(bary.sum(axis=1), 1.0) and (bary >= -1e-15).all()
    s = np.linspace(0, 1, 81)
    uu, vv = np.meshgrid(s, s)
    ok = (uu + vv) <= 1
    uu, vv = uu[ok], vv[ok]
    pts = a[:, None] + uu[None, :, None] * (b - a)[:, None] + vv[None, :, None] * (c - a)[:, None]
    dmin = np.linalg.norm(pts - p[:, None], axis=2).min(axis=1)
    assert np.all(d <= dmin + 1e-12) and np.all(d >= dmin - 0.03)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    assert np.allclose(np.linalg.norm(p - q, axis=1), d)
    p0, p1, q0, q1 = rng.standard_normal((4, 50, 3))
    q1[:5] = q0[:5] + 2 * (p1[:5] - p0[:5])  # parallel edges
    s_, t_, d = closest_edge_edge(p0, p1, q0, q1)
    grid = np.linspace(0, 1, 201)
    pa = p0[:, None] + grid[None, :, None] * (p1 - p0)[:, None]
    pb = q0[:, None] + grid[None, :, None] * (q1 - q0)[:, None]
    dmin = np.linalg.norm(pa[:, :, None] - pb[:, None], axis=3).min(axis=(1, 2))
    assert np.all(d <= dmin + 1e-12) and np.all(d >= dmin - 0.05)


def test_no_collision_leaves_positions_unchanged():
    x0, f, n = two_sheets()
    x1 = x0.copy()
    x1[n:, 2] += 0.05  # moving apart
    x_new, v_new, info = resolve(f, x0, x1, np.ones(len(x0)), 0.5)
    assert np.array_equal(x_new, x1) and np.allclose(v_new, (x1 - x0) / 0.5)
    assert info.collision_free and info.ccd_pairs == 0 and info.zones == 0


@pytest.mark.parametrize("thickness", [0.0, 0.02])
def test_sheets_colliding_are_resolved_with_momentum_conserved(thickness):
    x0, f, n = two_sheets()
    x1 = x0.copy()
    x1[n:, 2] -= 0.3  # the upper sheet falls through the lower one
    x1[:n, 2] += 0.03 * np.sin(3 * x0[:n, 0])
    m = np.linspace(1.0, 2.0, len(x0))
    x_new, v_new, info = resolve(f, x0, x1, m, 0.1, thickness=thickness)
    assert info.collision_free and info.ccd_pairs > 0
    res = surface_ccd(f, x0, x_new)
    assert len(res.vf) + len(res.ee) == 0
    assert len(surface_self_intersections(f, x_new)) == 0
    p0 = (m[:, None] * (x1 - x0)).sum(axis=0) / 0.1
    p1 = (m[:, None] * v_new).sum(axis=0)
    assert np.allclose(p1, p0, rtol=0, atol=1e-12 * np.abs(p0).max())
    # the upper sheet was stopped by (and pushed) the lower one
    assert (x_new[n:, 2] - x0[n:, 2]).mean() > -0.25  # -0.3 if free
    assert (x_new[:n, 2] - x1[:n, 2]).mean() < -0.05


def test_vertex_onto_heavy_triangle_stops_at_the_separation():
    x0 = np.array([[0.2, 0.2, 0.5], [0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 0.6]], float)
    x1 = x0.copy()
    x1[0, 2] = -0.5
    m = np.array([1.0, 1e12, 1e12, 1e12, 1.0])
    # vertex 0 is not on a face (not on the surface): nothing happens
    x_new, _, _ = resolve([[1, 2, 3]], x0, x1, m, separation=1e-3)
    assert np.array_equal(x_new, x1)
    # now with a face holding it
    x0 = np.vstack((x0, [[0.3, 0.2, 0.5]]))
    x1 = np.vstack((x1, [[0.3, 0.2, 0.5]]))
    m = np.append(m, 1.0)
    faces = np.array([[1, 2, 3], [0, 4, 5]])
    x_new, _, info = resolve(faces, x0, x1, m, separation=1e-3)
    assert info.collision_free
    assert x_new[0, 2] >= 1e-3 * (1 - 1e-6)  # stopped above the triangle, at about 1e-3
    assert x_new[0, 2] < 0.5
    assert np.allclose(x_new[1:4], x0[1:4], atol=1e-9)  # heavy face barely moves


def test_repulsion_stops_close_pairs_approaching():
    x0, f, n = two_sheets(gap=0.01)
    x1 = x0.copy()
    x1[n:, 2] -= 0.005  # approaching, no contact within the step
    assert len(surface_ccd(f, x0, x1).vf) == 0
    m = np.ones(len(x0))
    x_new, v_new, info = resolve(f, x0, x1, m, 1.0, thickness=0.02, repulsion=0.1)
    assert info.proximity > 0
    con = proximity_contacts(f, x0, 0.02)
    rel = np.einsum("kj,kjd->kd", con.w, v_new[con.idx])
    vn = np.einsum("kd,kd->k", rel, con.n)
    assert vn.min() >= -1e-9  # no pair within the thickness still approaches


def test_ignore_leaves_faces_out():
    x0, f, n = two_sheets()
    x1 = x0.copy()
    x1[n:, 2] -= 0.3
    ig = np.zeros(len(f), bool)
    ig[len(f) // 2 :] = True  # ignore the upper sheet
    x_new, _, info = resolve(f, x0, x1, np.ones(len(x0)), ignore=ig)
    assert np.array_equal(x_new, x1) and info.ccd_pairs == 0


def test_untangle_and_perturb_after_in_place_fracture():
    x, f, _ = two_cubes((1.0, 0.2, 0.1))  # touching face to face (cracked in place)
    ig = interfering_faces(f, x)
    assert ig.any() and len(surface_self_intersections(f, x)) > 0
    xp, free = perturb(f, x, 1e-9, ig)
    assert free and len(surface_self_intersections(f, xp)) == 0
    assert np.abs(xp - x).max() <= 1e-9 * (1 + 1e-6)
    x, f, _ = two_cubes((0.9, 0.15, 0.1))  # interpenetrating by 0.1
    xu, info = untangle(f, x, 0.01)
    assert info.pairs_before > 0 and info.pairs_after == 0
    assert len(surface_self_intersections(f, xu)) == 0


def test_bad_input_raises_before_anything():
    x0, f, n = two_sheets()
    m = np.ones(len(x0))
    bad = x0.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        resolve(f, bad, x0, m)
    with pytest.raises(ValueError, match="mass"):
        resolve(f, x0, x0, -m)
    with pytest.raises(ValueError, match="shape"):
        resolve(f, x0, x0[:-1], m)
    with pytest.raises(ValueError, match="dt"):
        resolve(f, x0, x0, m, 0.0)
    with pytest.raises(ValueError, match="thickness"):
        resolve(f, x0, x0, m, thickness=-1.0)
    with pytest.raises(ValueError, match="ignore"):
        resolve(f, x0, x0, m, ignore=np.zeros(2, bool))


def test_docs_self_collision_example_runs():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "collisions.md").read_text()
    start = text.index("## Self-collision\n")
    section = text[start : text.find("\n## ", start + 1)]
    blocks = re.findall(r"^```python\n(.*?)^```$", section, flags=re.S | re.M)
    assert blocks, "docs/collisions.md lost its self-collision example"
    exec(compile(blocks[0], "docs/collisions.md", "exec"), {"__name__": "__doc_example__"})


def testprovably_apart_never_drops_a_sample_collision():
    from pathlib import Path

    from vnode_dolfinx.collisions.samples import load_sample_queries
    from vnode_dolfinx.collisions.selfcollision import provably_apart

    root = Path(__file__).resolve().parents[3] / "shared" / "data" / "ccd-sample-queries"
    if not root.is_dir():
        pytest.skip(f"CCD sample queries not found at {root}")
    for kind, short in (("vertex-face", "vf"), ("edge-edge", "ee")):
        data = load_sample_queries(root, kind)
        apart = provably_apart(data.x0, data.x1, short, 1e-6)
        assert not (apart & data.truth).any(), f"{kind}: a true collision was dropped"
        assert apart.sum() > len(apart) // 2  # most sample queries are decided here


def test_fresh_crack_faces_offset_apart_stay_apart():
    # two cubes cracked in place along a whole face (tilted: no coordinate separates
    # them), each side moved 1e-5 into its own material as the SelfCollider does at a
    # new surface, then moving together: the crack's parallel boundary edges exhaust the
    # inclusion search (conservative hits), the corner test of the resolve loop decides
    # them without it; closing the gap through the crack is still caught
    from scipy.spatial.transform import Rotation

    from vnode_dolfinx.collisions import ccd
    from vnode_dolfinx.collisions.broadphase import candidates
    from vnode_dolfinx.collisions.continuous import build_queries, surface_ccd
    from vnode_dolfinx.collisions.selfcollision import provably_apart

    x, f, n_first = two_cubes((1.0, 0.0, 0.0))
    x = x @ Rotation.from_rotvec([0.3, 0.5, 0.7]).as_matrix().T
    assert len(surface_self_intersections(f, x)) > 0
    xs, free = perturb(f, x, 1e-5, interfering_faces(f, x, 1e-5))
    assert free
    tol = 1e-6 * np.linalg.norm(np.ptp(xs, axis=0))
    x1 = xs + [0.01, 0.02, -0.03]
    _, _, ee0, ee1 = build_queries(candidates(f, xs, x1), f, xs, x1)
    plain = ccd.edge_edge(ee0, ee1, tol, max_checks=2000)
    assert plain.hit.any()  # budget exhausted: conservative hits

    def keep(q0, q1, kind):
        return ~provably_apart(q0, q1, kind, tol)

    res = surface_ccd(f, xs, x1, tol, max_checks=2000, keep=keep)
    assert len(res.vf) + len(res.ee) == 0
    x1 = xs.copy()
    x1[:n_first] += 0.01 * Rotation.from_rotvec([0.3, 0.5, 0.7]).as_matrix()[:, 0]
    res = surface_ccd(f, xs, x1, tol, max_checks=2000, keep=keep)  # first cube into second
    assert len(res.vf) + len(res.ee) > 0
    x_new, _, info = resolve(f, xs, x1, np.ones(len(xs)), thickness=1e-3)
    assert info.collision_free and len(surface_self_intersections(f, x_new)) == 0


def test_self_collider_options_checked():
    from vnode_dolfinx.collisions.self_scene import SelfCollider

    for bad in (-1e-6, np.nan, np.inf):
        with pytest.raises(ValueError, match="crack_offset"):
            SelfCollider(crack_offset=bad)
    c = SelfCollider(thickness=1e-3, crack_offset=0.0, check=True)
    assert c.crack_offset == 0.0 and c.check and c.stats.intersections == -1
