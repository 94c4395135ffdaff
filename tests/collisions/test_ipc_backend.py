"""The optional ipctk backend: collision-free steps, the barrier through the surface map,
and ipctk's CCD side by side with ours (skipped when ipctk is not importable)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from vnode_dolfinx.collisions import broadphase as bp
from vnode_dolfinx.collisions import ccd
from vnode_dolfinx.collisions import ipc_backend as ipc
from vnode_dolfinx.collisions.continuous import build_queries, surface_ccd
from vnode_dolfinx.core.meshgen import sheet_triangles, torus_triangles

pytestmark = [
    pytest.mark.serial,  # arrays only: no communicator (tests/conftest.py)
    pytest.mark.skipif(
        not ipc.ipctk_available(),
        reason="ipctk is not importable (optional: pip install ipctk, or scripts/setup*.sh)",
    ),
]


def two_sheets(gap=0.5, n=4):
    """A sheet at z = 0 and a smaller, offset one at z = gap; (x, faces, top vertices)."""
    xa, fa = sheet_triangles(n)
    xb, fb = sheet_triangles(n, z=gap)
    xb[:, :2] = 0.1 + 0.8 * xb[:, :2]
    x = np.vstack([xa, xb])
    return x, np.vstack([fa, fb + len(xa)]), np.arange(len(xa), len(x))


def embedded_map(x_surf, rng, spread=0.2):
    """A surface map like the virtual node algorithm's: every surface vertex is a real
    sim node or an embedded node ``(1 - lam) a + lam b`` between two sim nodes.

    Returns:
        ``(x_sim (num_sim, 3), W (num_surf, num_sim))`` with ``W @ x_sim == x_surf``.
    """
    n = len(x_surf)
    embedded = rng.random(n) < 0.6
    rows, cols, vals, nodes = [], [], [], []
    for v in range(n):
        if embedded[v]:
            lam = rng.uniform(0.2, 0.8)
            d = spread * rng.standard_normal(3)
            a, b = x_surf[v] - lam * d, x_surf[v] + (1.0 - lam) * d  # (1-lam) a + lam b = x
            rows += [v, v]
            cols += [len(nodes), len(nodes) + 1]
            vals += [1.0 - lam, lam]
            nodes += [a, b]
        else:
            rows.append(v)
            cols.append(len(nodes))
            vals.append(1.0)
            nodes.append(x_surf[v])
    W = sp.csr_matrix((vals, (rows, cols)), shape=(n, len(nodes)))
    return np.array(nodes), W


def test_pass_through_step_is_cut():
    x0, faces, top = two_sheets()
    W = sp.identity(len(x0), format="csr")
    be = ipc.IPCBackend(x0, faces, W, dhat=0.05)
    x1 = x0.copy()
    x1[top, 2] -= 1.0  # the top sheet passes through the bottom one at t = 1/2
    alpha = be.collision_free_step(x0, x1)
    assert 0.4 < alpha < 0.5
    xa = x0 + alpha * (x1 - x0)
    assert not be.has_intersections(xa)
    assert 0.0 < be.min_distance(xa) <= 0.5 - alpha + 1e-9
    # our CCD on the same step: contact at 1/2, and no contact before ipctk's alpha
    ours = surface_ccd(faces, x0, x1)
    assert 0.5 - 1e-6 <= ours.toi <= 0.5
    assert surface_ccd(faces, x0, xa).toi == np.inf
    # a step that stops short is taken whole
    x_short = x0.copy()
    x_short[top, 2] -= 0.3
    assert be.collision_free_step(x0, x_short) == 1.0


def test_barrier_gradient_through_surface_map_matches_finite_differences():
    rng = np.random.default_rng(4)
    x_surf, faces, top = two_sheets(gap=0.03, n=3)
    x_surf[top] += 0.003 * rng.standard_normal((len(top), 3))
    x_sim, W = embedded_map(x_surf, rng)
    assert np.allclose(W @ x_sim, x_surf)
    be = ipc.IPCBackend(x_sim, faces, W, dhat=0.05, stiffness=10.0)
    e0 = be.barrier_potential(x_sim)
    g = be.barrier_gradient(x_sim)
    assert e0 > 0.0 and g.shape == x_sim.shape
    assert np.abs(g).max() > 1e-3
    # central differences on the sim dofs where the gradient is largest
    h = 1e-7
    dofs = np.argsort(-np.abs(g).ravel())[:12]
    for k in dofs:
        dx = np.zeros(x_sim.size)
        dx[k] = h
        dx = dx.reshape(x_sim.shape)
        fd = (be.barrier_potential(x_sim + dx) - be.barrier_potential(x_sim - dx)) / (2 * h)
        assert fd == pytest.approx(g.ravel()[k], rel=1e-4, abs=1e-6 * np.abs(g).max())
    # Hessian columns against differences of the gradient
    H = be.barrier_hessian(x_sim)
    assert H.shape == (x_sim.size, x_sim.size)
    assert abs(H - H.T).max() <= 1e-8 * abs(H).max()
    for k in dofs[:4]:
        dx = np.zeros(x_sim.size)
        dx[k] = h
        dx = dx.reshape(x_sim.shape)
        col = (be.barrier_gradient(x_sim + dx) - be.barrier_gradient(x_sim - dx)).ravel() / (2 * h)
        ref = H[:, k].toarray().ravel()
        assert np.allclose(col, ref, rtol=1e-3, atol=1e-5 * abs(H).max())
    psd = be.barrier_hessian(x_sim, project_psd=True)
    assert np.linalg.eigvalsh(psd.toarray()).min() >= -1e-8 * abs(psd).max()


def test_surface_map_weights_enter_every_quantity():
    """Distances and steps seen through an embedded map equal those of the surface."""
    rng = np.random.default_rng(8)
    x_surf, faces, top = two_sheets(gap=0.02, n=3)
    x_sim, W = embedded_map(x_surf, rng)
    direct = ipc.IPCBackend(x_surf, faces, sp.identity(len(x_surf), format="csr"), dhat=0.05)
    mapped = ipc.IPCBackend(x_sim, faces, W, dhat=0.05)
    assert mapped.min_distance(x_sim) == pytest.approx(direct.min_distance(x_surf), rel=1e-12)
    assert mapped.barrier_potential(x_sim) == pytest.approx(direct.barrier_potential(x_surf))
    # moving every sim node down by 0.04: the top sheet passes the bottom one
    v_sim = np.zeros_like(x_sim)
    top_nodes = np.unique(W[top].indices)
    v_sim[top_nodes, 2] = -0.04
    v_surf = np.asarray(W @ v_sim)
    a_mapped = mapped.collision_free_step(x_sim, x_sim + v_sim)
    a_direct = direct.collision_free_step(x_surf, x_surf + v_surf)
    assert a_mapped == pytest.approx(a_direct, abs=1e-6)
    assert a_mapped < 0.5


def test_ccd_agrees_with_ours_on_the_same_candidates():
    """Both narrow phases on one candidate set of a self-intersecting motion."""
    rng = np.random.default_rng(3)
    x, f = torus_triangles(10, 6)
    x0 = x + 0.02 * rng.standard_normal(x.shape)
    x1 = x0 + 0.3 * rng.standard_normal(x.shape)
    cand = bp.candidates(f, x0, x1)
    q = build_queries(cand, f, x0, x1)
    ours_vf, ours_ee = ccd.vertex_face(q[0], q[1]), ccd.edge_edge(q[2], q[3])
    ipc_vf, ipc_ee = ipc.ipc_vertex_face(q[0], q[1]), ipc.ipc_edge_edge(q[2], q[3])
    for ours, theirs in ((ours_vf, ipc_vf), (ours_ee, ipc_ee)):
        assert theirs.hit.sum() > 10
        # every contact ipctk finds, ours finds too (ours has no false negatives);
        # both are conservative, so they may differ only on near misses
        assert not (theirs.hit & ~ours.hit).any()
        assert (ours.hit != theirs.hit).mean() < 0.01
        both = ours.hit & theirs.hit
        # both times are lower bounds of the same first contact, within the tolerance
        assert np.allclose(ours.toi[both], theirs.toi[both], atol=2e-3)


def test_bad_input():
    x, faces, _ = two_sheets()
    W = sp.identity(len(x), format="csr")
    with pytest.raises(ValueError, match="W has 49 columns but there are 50"):
        ipc.IPCBackend(x, faces, W[:, :49])
    with pytest.raises(ValueError, match="W must be a scipy sparse"):
        ipc.IPCBackend(x, faces, W.toarray())
    with pytest.raises(ValueError, match="dhat"):
        ipc.IPCBackend(x, faces, W, dhat=0.0)
    with pytest.raises(ValueError, match="stiffness"):
        ipc.IPCBackend(x, faces, W, stiffness=-1.0)
    with pytest.raises(
        ValueError, match=r"face 4 \[5, 10, 11\] has a vertex index outside \[0, 10\)"
    ):
        ipc.IPCBackend(x, faces, W[:10, :])
    bad = x.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="rest_positions_sim has NaN.*node 3"):
        ipc.IPCBackend(bad, faces, W)
    be = ipc.IPCBackend(x, faces, W)
    with pytest.raises(ValueError, match="x1_sim has NaN.*node 3"):
        be.collision_free_step(x, bad)
    with pytest.raises(ValueError, match=r"x_sim must have shape \(50, 3\)"):
        be.barrier_potential(x[:-1])
    with pytest.raises(ValueError, match=r"shape \(n, 4, 3\)"):
        ipc.ipc_vertex_face(np.zeros((2, 3, 3)), np.zeros((2, 3, 3)))


def test_doc_example_runs():
    """The python block of the "ipctk backend" section of docs/collisions.md."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "collisions.md").read_text()
    start = text.index("## ipctk backend\n")
    section = text[start : text.find("\n## ", start + 1)]
    blocks = re.findall(r"^```python\n(.*?)^```$", section, flags=re.S | re.M)
    assert len(blocks) == 1
    exec(compile(blocks[0], "docs/collisions.md", "exec"), {"__name__": "__doc_example__"})
