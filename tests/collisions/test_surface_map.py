"""SurfaceMap: least-norm and average maps to the parents, gather/scatter, ranks, bad input."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest
import scipy.sparse as sp

from vnode_dolfinx.collisions import SurfaceMap, system_surface_map

LAM = 0.3


def _chain():
    """Blocks 0 A and 2 C real surface nodes, 1 B and 3 D interior; vertices: A,
    e(A,B), C, e(B,D), e(C,D)."""
    W = sp.csr_matrix(
        np.array(
            [[1, 0, 0, 0], [1 - LAM, LAM, 0, 0], [0, 0, 1, 0], [0, 0.6, 0, 0.4], [0, 0, 0.5, 0.5]]
        )
    )
    faces = np.array([[0, 1, 2], [1, 3, 4], [2, 1, 4]])
    return W, SurfaceMap.from_arrays(W, faces)


def test_attributes():
    W, m = _chain()
    assert m.is_real.tolist() == [True, False, True, False, False]
    assert m.parents.tolist() == [[0, -1], [0, 1], [2, -1], [1, 3], [2, 3]]
    np.testing.assert_allclose(m.weights[1], [1 - LAM, LAM])
    x = np.random.default_rng(0).normal(size=(4, 3))
    np.testing.assert_allclose(m.positions(x), W @ x)
    np.testing.assert_allclose(m.velocities(x), W @ x)


def test_least_norm_is_the_papers_formula_for_one_embedded_node():
    W, m = _chain()
    dx = np.zeros((5, 3))
    dx[1] = [0.1, -0.2, 1.0]
    dp = m.to_parents(dx, keep_boundary_parents=False)
    s = LAM**2 + (1 - LAM) ** 2
    np.testing.assert_allclose(dp[0], (1 - LAM) / s * dx[1], rtol=1e-12)
    np.testing.assert_allclose(dp[1], LAM / s * dx[1], rtol=1e-12)
    np.testing.assert_allclose(dp[2:], 0.0)
    np.testing.assert_allclose((W @ dp)[1], dx[1], rtol=1e-12)


def test_least_norm_shared_parents_take_the_weighted_average_of_the_shares():
    W, m = _chain()
    s = LAM**2 + (1 - LAM) ** 2
    dx = np.zeros((5, 3))
    dx[1] = [0, 0, 1.0]  # e(A, B), lam = 0.3
    dx[3] = [0, 0, 0.5]  # e(B, D), weights 0.6, 0.4
    dp = m.to_parents(dx, keep_boundary_parents=False)
    share_ab = np.array([1 - LAM, LAM]) / s * 1.0
    share_bd = np.array([0.6, 0.4]) / 0.52 * 0.5
    say = np.array([LAM * 1.0, 0.6 * 0.5])  # w_ep |dx_e| of the two children of B
    b = (say[0] * share_ab[1] + say[1] * share_bd[0]) / say.sum()
    np.testing.assert_allclose(dp[:, 2], [share_ab[0], b, 0.0, share_bd[1]], rtol=1e-12)
    # bounded by 1.21 max |dx_e| and continuous: a tiny correction has a tiny say
    assert np.abs(dp).max() <= (1 + np.sqrt(2)) / 2 * 1.0 + 1e-12
    dx2 = dx.copy()
    dx2[4] = [0, 0, 1e-14]
    np.testing.assert_allclose(
        m.to_parents(dx2, keep_boundary_parents=False)[:2], dp[:2], atol=1e-12
    )
    # children at lam = 1/2 moving alike are reproduced (adding would overshoot)
    W2 = sp.csr_matrix(np.array([[0.5, 0.5, 0, 0], [0.5, 0, 0.5, 0], [0.5, 0, 0, 0.5]]))
    m2 = SurfaceMap.from_arrays(W2, np.array([[0, 1, 2]]))
    d2 = np.tile([0.0, 0.0, 1.0], (3, 1))
    np.testing.assert_allclose(W2 @ m2.to_parents(d2), d2, rtol=1e-12)


def test_joint_reproduces_shared_parent_corrections_with_minimum_norm():
    W, m = _chain()
    rng = np.random.default_rng(1)
    dx = np.zeros((5, 3))
    dx[[1, 3, 4]] = rng.normal(size=(3, 3))
    dp = m.to_parents(dx, mode="joint", keep_boundary_parents=False)
    np.testing.assert_allclose((W @ dp)[[1, 3, 4]], dx[[1, 3, 4]], rtol=1e-10, atol=1e-13)
    # the minimum-norm solution of W_e dp = dx_e is the pseudo-inverse one
    ref = np.linalg.pinv(W[[1, 3, 4]].toarray()) @ dx[[1, 3, 4]]
    np.testing.assert_allclose(dp, ref, rtol=1e-10, atol=1e-13)
    # any other solution (plus a null-space vector) is longer
    null = np.array([0.5, -0.5 * (1 - LAM) / LAM, 0.0, 0.0])
    null[3] = -0.6 * null[1] / 0.4
    null[2] = -null[3]
    other = dp + null[:, None]
    np.testing.assert_allclose((W @ other)[[1, 3, 4]], dx[[1, 3, 4]], atol=1e-12)
    assert np.linalg.norm(other) > np.linalg.norm(dp)


def test_real_vertices_take_their_own_correction():
    W, m = _chain()
    s = LAM**2 + (1 - LAM) ** 2
    dx = np.zeros((5, 3))
    dx[0] = [0, 0, 0.3]
    dx[1] = [0, 0, 1.0]
    dp = m.to_parents(dx, keep_boundary_parents=False)
    np.testing.assert_allclose(dp[0], dx[0])
    np.testing.assert_allclose(dp[1, 2], LAM / s, rtol=1e-12)  # B: the child's share
    # joint: B takes exactly what A leaves
    dj = m.to_parents(dx, mode="joint", keep_boundary_parents=False)
    np.testing.assert_allclose(dj[0], dx[0])
    np.testing.assert_allclose((W @ dj)[1], dx[1], rtol=1e-12)
    np.testing.assert_allclose(dj[1, 2], (1.0 - (1 - LAM) * 0.3) / LAM, rtol=1e-12)


def test_keep_boundary_parents():
    W, m = _chain()
    dx = np.zeros((5, 3))
    dx[1] = [0, 0, 1.0]
    s = LAM**2 + (1 - LAM) ** 2
    dp = m.to_parents(dx)  # A is a real surface vertex that did not collide: kept
    np.testing.assert_allclose(dp[0], 0.0)
    np.testing.assert_allclose(dp[1, 2], LAM / s, rtol=1e-12)
    # re-interpolation: the embedded node moves by lam times B's share only
    np.testing.assert_allclose((W @ dp)[1, 2], LAM * LAM / s, rtol=1e-12)
    # A collided itself: it is processed
    hit = np.zeros(5, bool)
    hit[0] = True
    dp2 = m.to_parents(dx, collided=hit)
    np.testing.assert_allclose(dp2[0, 2], (1 - LAM) / s, rtol=1e-12)
    # joint, exact: the correction is reproduced by the free parent alone, A stays
    dp3 = m.to_parents(dx, mode="joint", exact=True)
    np.testing.assert_allclose(dp3[0], 0.0)
    np.testing.assert_allclose(dp3[1, 2], 1.0 / LAM, rtol=1e-12)
    np.testing.assert_allclose((W @ dp3)[1], dx[1], rtol=1e-12)


def test_average_mode():
    W, m = _chain()
    dx = np.zeros((5, 1))
    dx[0], dx[1], dx[3], dx[4] = 0.7, 1.0, 0.5, -0.2
    dp = m.to_parents(dx, mode="average")
    # A: its own only; B: children e(A,B), e(B,D); C: none; D: e(B,D), e(C,D)
    np.testing.assert_allclose(dp[:, 0], [0.7, 0.75, 0.0, 0.15])
    dx[3] = 0.0  # an uncorrected child counts as zero
    np.testing.assert_allclose(m.to_parents(dx, mode="average")[1, 0], 0.5)


def test_gather_and_scatter_serial():
    W, m = _chain()
    x = np.arange(12.0).reshape(4, 3)
    g = m.gather(x, 2 * x)
    assert g.num_vertices == 5 and g.faces.shape == (3, 3)
    np.testing.assert_allclose(g.x[m.global_index], W @ x)
    np.testing.assert_allclose(g.v, 2 * g.x)
    assert (g.faces[:, 0] == g.faces.min(axis=1)).all()
    assert g.nbytes > 0 and g.seconds >= 0
    np.testing.assert_allclose(m.scatter(g.x), W @ x)
    # faces keep their orientation: same oriented triangles
    loc = {tuple(np.roll(f, -int(np.argmin(f)))) for f in m.global_index[m.faces]}
    assert loc == {tuple(f) for f in g.faces}


@pytest.mark.parametrize("case", ["shape", "nan_w", "sum", "face", "key", "empty_row"])
def test_bad_arrays(case):
    W = sp.csr_matrix(np.array([[1.0, 0.0], [0.4, 0.6]]))
    faces = np.array([[0, 1]])
    key = None
    if case == "shape":
        W = np.ones((2, 2))
        match = "scipy sparse"
    elif case == "nan_w":
        W = sp.csr_matrix(np.array([[1.0, 0.0], [np.nan, 0.6]]))
        match = "NaN or inf weight in row 1"
    elif case == "sum":
        W = sp.csr_matrix(np.array([[1.0, 0.0], [0.4, 0.5]]))
        match = "surface vertex 1 sum to"
    elif case == "face":
        faces = np.array([[0, 2]])
        match = "face 0 has a vertex outside"
    elif case == "key":
        key = np.arange(3)
        match = "one key per block"
    else:
        W = sp.csr_matrix(np.array([[1.0, 0.0], [0.0, 0.0]]))
        match = "surface vertex 1 has no parent"
    with pytest.raises(ValueError, match=match):
        SurfaceMap.from_arrays(W, faces, key)


def test_bad_values():
    W, m = _chain()
    x = np.zeros((4, 3))
    x[2, 1] = np.nan
    with pytest.raises(ValueError, match="positions has a NaN or inf at block 2"):
        m.positions(x)
    with pytest.raises(ValueError, match="shape"):
        m.velocities(np.zeros((5, 3)))
    dx = np.zeros((5, 3))
    dx[3, 0] = np.inf
    with pytest.raises(ValueError, match="surface vertex 3"):
        m.to_parents(dx)
    with pytest.raises(ValueError, match="mode"):
        m.to_parents(np.zeros((5, 3)), mode="sum")
    with pytest.raises(ValueError, match="collided"):
        m.to_parents(np.zeros((5, 3)), collided=np.zeros(4, bool))
    with pytest.raises(ValueError, match="dx_global"):
        m.scatter(np.zeros((4, 3)))


# ------------------------------------------------------------------ on a cut body
def _system(comm):
    from vnode_dolfinx.bridge.cutbody import CutBody
    from vnode_dolfinx.bridge.meshes import box_simplices
    from vnode_dolfinx.dynamics import Mechanics
    from vnode_dolfinx.physics import NeoHookean

    x, cells = box_simplices((4, 3, 2), upper=(1.0, 0.75, 0.5))
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    body.cut_plane((0.52, 0.0, 0.0), (1.0, 0.3, 0.1))
    sys = Mechanics(body, NeoHookean(E=1e5, nu=0.3, density=1e3))
    sys.arr(sys.u)[:] = 0.01 * np.sin(7.0 * sys.kin.X)
    return sys


def _field(g):
    """A deterministic correction of some global surface vertices (from rest positions)."""
    xr = g.x
    on = np.sin(13.0 * xr[:, 0] + 5.0 * xr[:, 1]) > 0.2
    return np.where(on[:, None], np.cos(xr * 3.0), 0.0)


@pytest.mark.mpi(2, 3)
def test_cut_body_does_not_depend_on_ranks(assert_all):
    world = MPI.COMM_WORLD
    sys_w, sys_s = _system(world), _system(MPI.COMM_SELF)
    maps = [system_surface_map(s) for s in (sys_w, sys_s)]
    globs = [m.gather(s.positions) for m, s in zip(maps, (sys_w, sys_s))]
    gw, gs = globs
    ok = np.array_equal(gw.vertex_key, gs.vertex_key) and np.array_equal(gw.faces, gs.faces)
    ok = ok and np.allclose(gw.x, gs.x, rtol=0, atol=1e-13)
    ok = ok and bool((~gw.is_real).any()) and bool(gw.is_real.any())
    res = []
    for m, g in zip(maps, globs):
        dx = m.scatter(_field(g))
        res.append(
            {mode: m.to_parents(dx, mode=mode) for mode in ("least_norm", "average", "joint")}
        )
    for mode in ("least_norm", "average", "joint"):
        a, b = res[0][mode], res[1][mode]
        kw = np.concatenate(world.allgather(sys_w.block_keys()))
        vw = np.concatenate(world.allgather(a))
        ks = sys_s.block_keys()
        o = np.argsort(ks)
        pos = o[np.searchsorted(ks[o], kw)]
        # every local block (owned or ghost) agrees with the serial run
        ok = ok and np.allclose(vw, b[pos], rtol=0, atol=1e-12) and bool(np.abs(b).max() > 0)
    assert_all(ok, f"{gw.num_vertices} {gs.num_vertices} {gw.nbytes}")


def test_system_surface_map_rejects_a_stale_map():
    sys = _system(MPI.COMM_SELF)
    m = system_surface_map(sys)
    assert m.num_blocks == len(sys.kin.X) and m.faces.shape[1] == 3

    class Stale:
        W = sp.csr_matrix((m.num_vertices, m.num_blocks + 1))
        faces = m.faces

    sys.embedded = Stale()
    with pytest.raises(ValueError, match="rebuild sys.embedded"):
        system_surface_map(sys)


def test_large_rank_deficient_systems_use_lsmr_with_the_same_answer():
    from vnode_dolfinx.collisions import surface_map

    rng = np.random.default_rng(3)
    n_rows, n_cols = 700, 500  # more rows than columns: inconsistent and rank deficient
    a = rng.integers(0, n_cols, n_rows)
    b = (a + rng.integers(1, 5, n_rows)) % n_cols
    lam = rng.uniform(0.05, 0.95, n_rows)
    A = sp.csr_matrix(
        (np.r_[1 - lam, lam], (np.r_[np.arange(n_rows), np.arange(n_rows)], np.r_[a, b])),
        shape=(n_rows, n_cols),
    )
    rhs = rng.normal(size=(n_rows, 2))
    assert n_rows > surface_map._DENSE_ROWS
    got = surface_map._min_norm_lstsq(A, rhs)
    ref = np.linalg.lstsq(A.toarray(), rhs, rcond=1e-8)[0]
    np.testing.assert_allclose(got, ref, atol=1e-6 * np.abs(ref).max())
