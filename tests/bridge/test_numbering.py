"""The public numbering of a cut body (``body.numbering``): consistent with the dolfinx
mesh and its spaces, rank-independent where it says so, read-only, and ``real_dofs``
dropping the virtual nodes a geometric Dirichlet search finds next to a cut. Runs
serially and on 2 and 3 ranks."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

import dolfinx.fem

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.numbering import Numbering
from vnode_dolfinx.bridge.spaces import cell_dofs, function_space
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles, sphere_triangles

CASES = {
    # kind: (mesh, cuts as (point, normal))
    "tet": (
        lambda: box_tetrahedra(4),
        [([0.5013, 0.5, 0.5], [1.0, 0.2, 0.1]), ([0.5, 0.4587, 0.5], [0.1, 1.0, 0.05])],
    ),
    "tri": (lambda: rectangle_triangles(7), [([0.5013, 0.5], [1.0, 0.3])]),
    "shell": (lambda: sphere_triangles(3, 1.0), [([0.0, 0.0, 0.113], [0.2, 0.1, 1.0])]),
}


def _body(comm, kind, cut=True):
    make, planes = CASES[kind]
    x, cells = make()
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    if cut:
        for p, n in planes:
            body.cut_plane(p, n)
    return body


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("kind", list(CASES))
def test_numbering_matches_the_dolfinx_mesh(comm, assert_all, kind):
    body = _body(comm, kind)
    num = body.numbering
    topo = body.topology
    msh = body.mesh
    gdim = msh.geometry.dim
    ok, why = True, []

    def check(flag, msg):
        nonlocal ok
        ok &= bool(flag)
        if not flag:
            why.append(msg)

    check(isinstance(num, Numbering) and num.mesh is msh, "not the current mesh's numbering")
    # geometry nodes sit at their sim nodes' rest positions
    x = msh.geometry.x[:, :gdim]
    check(np.array_equal(x, topo.x[num.geometry_node]), "geometry positions")
    # cells <-> replicas: the owned replicas, one cell each
    n = num.num_cells
    check(n == msh.topology.index_map(msh.topology.dim).size_local, "cell count")
    check(np.array_equal(num.replica_cell[num.cell_replica], np.arange(n)), "replica_cell")
    check(num.replica_owned[num.cell_replica].all(), "a cell's replica is not owned")
    check(int(num.replica_owned.sum()) == n, "owned replicas without a cell")
    check(np.array_equal(np.sort(num.owned_replicas), np.sort(num.cell_replica)), "owned")
    pv = num.node_parent_gid[topo.cells[num.cell_replica]]
    check(
        np.array_equal(np.sort(pv, axis=1), np.sort(num.cell_parent_vertex, axis=1)),
        "cell_parent_vertex",
    )
    check(
        np.array_equal(
            num.cell_parent_gid(), body.local.cell_gid[topo.cell_parent][num.cell_replica]
        ),
        "cell_parent_gid",
    )
    check(np.array_equal(num.node_is_real, topo.node_is_real), "real flags")
    check(bool((~num.node_is_real).any()), "no virtual node: the cut did nothing")
    check(
        np.array_equal(num.node_index[num.node_is_real], np.zeros(int(num.node_is_real.sum()))),
        "a real node is not first at its vertex",
    )
    # P1 spaces, vector and scalar: blocks at their nodes, maps inverse to each other
    for shape in ((gdim,), None):
        V = function_space(msh, "Lagrange", 1, shape=shape)
        s2d, d2s = num.sim_to_dof(V), num.dof_to_sim(V)
        on = s2d >= 0
        X = V.tabulate_dof_coordinates()[:, :gdim]
        check(np.allclose(X[s2d[on]], topo.x[on], rtol=0, atol=1e-13), f"dof positions {shape}")
        check((d2s >= 0).all() and np.array_equal(s2d[d2s], np.arange(len(d2s))), "inverse")
        check(np.array_equal(num.real_dof_mask(V), topo.node_is_real[d2s]), "real_dof_mask")
        dofs = cell_dofs(V)[:n]
        check(
            np.array_equal(
                np.sort(dofs, axis=1), np.sort(s2d[topo.cells[num.cell_replica]], axis=1)
            ),
            "cell dofs",
        )
    # DG0: one dof per owned replica
    Q = function_space(msh, "DG", 0)
    r2d, d2r = num.replica_to_dof(Q), num.dof_to_replica(Q)
    check(np.array_equal(d2r[r2d[num.cell_replica]], num.cell_replica), "DG0 maps")
    check(((r2d >= 0) == num.replica_owned).all(), "DG0 dofs of ghost-layer replicas")
    assert_all(ok, "; ".join(why))


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("kind", ["tet", "shell"])
def test_global_ids_do_not_depend_on_the_number_of_ranks(comm, assert_all, kind):
    world, serial = _body(comm, kind), _body(MPI.COMM_SELF, kind)

    def node_rows(body, c):
        num = body.numbering
        mine = num.node_owned & (num.node_gid >= 0)
        rows = np.column_stack(
            [
                num.node_parent_gid[mine],
                num.node_index[mine],
                num.node_is_real[mine],
                np.round(body.topology.x[mine] * 1e12),
            ]
        )
        rows = np.concatenate(c.allgather(rows))
        return rows[np.lexsort(rows.T[::-1])], np.sort(
            np.concatenate(c.allgather(num.node_gid[mine]))
        )

    def cell_rows(body, c):
        num = body.numbering
        key = num.node_parent_gid * 64 + num.node_index  # (parent vertex, index) of a node
        corners = np.sort(key[body.topology.cells[num.cell_replica]], axis=1)
        rows = np.column_stack([num.cell_parent_gid(), corners])
        rows = np.concatenate(c.allgather(rows))
        return rows[np.lexsort(rows.T[::-1])]

    (nw, gw), (ns, gs) = node_rows(world, comm), node_rows(serial, MPI.COMM_SELF)
    ok = np.array_equal(nw, ns)
    nglob = world.numbering.num_global_nodes
    ok &= nglob == serial.numbering.num_global_nodes
    ok &= world.numbering.num_global_replicas == serial.numbering.num_global_replicas
    ok &= np.array_equal(gw, np.arange(nglob)) and np.array_equal(gs, np.arange(nglob))
    ok &= np.array_equal(cell_rows(world, comm), cell_rows(serial, MPI.COMM_SELF))
    assert_all(ok, f"{len(nw)} vs {len(ns)} owned nodes")


def test_numbering_is_read_only_and_rebuilt_with_the_mesh():
    body = _body(MPI.COMM_SELF, "tri", cut=False)
    old = body.numbering
    with pytest.raises(ValueError):
        old.node_gid[0] = 7
    with pytest.raises(AttributeError):
        old.num_global_nodes = 3
    V_old = function_space(body.mesh, "Lagrange", 1)
    body.cut_plane(*CASES["tri"][1][0])
    assert body.numbering is not old and body.numbering.num_sim_nodes > old.num_sim_nodes
    with pytest.raises(ValueError, match="another mesh"):
        body.numbering.sim_to_dof(V_old)
    with pytest.raises(ValueError, match="P1"):
        body.numbering.sim_to_dof(function_space(body.mesh, "DG", 0))


# One element layer (h = 0.25) next to the clamped face x = 0: the cut at x = 0.1 gives
# the vertices on the face virtual copies in the piece beyond the cut.
CLAMP_CUT = ([0.1, 0.5, 0.5], [1.0, 0.07, 0.03])


def _dof_fragments(body, V):
    """``(num_blocks, )`` the global fragment of each dof block's cells (-1: none)."""
    labels, _ = body.fragment_labels()
    dofs = cell_dofs(V)[: len(labels)]
    frag = np.full(V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts, -1)
    frag[dofs.ravel()] = np.repeat(labels, dofs.shape[1])
    return frag


@pytest.mark.mpi(2, 3)
def test_real_dofs_drop_the_virtual_nodes_of_a_clamp_next_to_a_cut(comm, assert_all):
    body = _body(comm, "tet", cut=False)
    body.cut_plane(*CLAMP_CUT)
    msh = body.mesh
    V = function_space(msh, "Lagrange", 1, shape=(3,))

    def clamp(p):
        return np.isclose(p[0], 0.0)

    dofs = dolfinx.fem.locate_dofs_geometrical(V, clamp)
    held = body.real_dofs(V, dofs)
    num = body.numbering
    d2s = num.dof_to_sim(V)
    frag = _dof_fragments(body, V)
    # the fragment holding the material at x = 0 (the sliver before the cut)
    sliver = comm.allreduce(
        int(frag[held].min()) if len(held) else np.iinfo(np.int64).max, op=MPI.MIN
    )
    glued = comm.allreduce(int(np.count_nonzero(frag[dofs] != sliver)), op=MPI.SUM)
    still = comm.allreduce(int(np.count_nonzero(frag[held] != sliver)), op=MPI.SUM)
    virtual = comm.allreduce(int(np.count_nonzero(~num.node_is_real[d2s[dofs]])), op=MPI.SUM)
    ok = glued > 0 and virtual == glued and still == 0
    ok &= np.array_equal(held, dofs[num.node_is_real[d2s[dofs]]]) and held.dtype == dofs.dtype
    # the same on unrolled dofs and on the (sub-space, collapsed) pair form
    bs = V.dofmap.index_map_bs
    unrolled = (dofs[:, None] * bs + np.arange(bs)).ravel()
    kept = body.real_dofs(V, unrolled, unrolled=True)
    ok &= np.array_equal(kept, (held[:, None] * bs + np.arange(bs)).ravel())
    V0, _ = V.sub(0).collapse()
    pair = dolfinx.fem.locate_dofs_geometrical((V.sub(0), V0), clamp)
    kept_pair = body.real_dofs(V, pair)
    ok &= np.array_equal(np.sort(kept_pair[0] // bs), np.sort(held))
    ok &= len(kept_pair[1]) == len(kept_pair[0]) <= len(pair[0])
    dropped = comm.allreduce(len(pair[0]) - len(kept_pair[0]), op=MPI.SUM)
    ok &= dropped == virtual  # one x component per virtual node
    assert_all(ok, f"glued {glued}, virtual {virtual}, still {still}")
