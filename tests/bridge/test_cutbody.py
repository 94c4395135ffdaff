"""The dolfinx bridge of cut bodies: rank-independent topology, exact transfer,
fragments, quasi-static solves and outputs. Runs serially and on 2 and 3 ranks."""

from __future__ import annotations

from mpi4py import MPI

import meshio
import numpy as np
import pytest

import dolfinx

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import FrameWriter, gather_surface
from vnode_dolfinx.bridge.quasistatic import Grip, solve_quasistatic
from vnode_dolfinx.core import (
    CutState,
    ParentMesh,
    Scalpel,
    build_topology,
    cut_blade,
    cut_plane,
    material_surface,
)
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles

PLANE_A = ([0.5013, 0.5, 0.5], [1.0, 0.2, 0.1])
PLANE_B = ([0.5, 0.4587, 0.5], [0.1, 1.0, 0.05])


def _arrays(kind):
    if kind == "tet":
        return box_tetrahedra(5)
    return rectangle_triangles(8)


def _planes(kind):
    if kind == "tet":
        return [PLANE_A, PLANE_B]
    return [(p[:2], n[:2]) for p, n in (PLANE_A, PLANE_B)]


def _body(comm, kind):
    x, c = _arrays(kind)
    return CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("kind", ["tet", "tri"])
def test_counts_match_the_serial_core(comm, assert_all, kind):
    """The distributed body has exactly the counts of the serial core algorithm on the
    whole mesh, on any number of ranks."""
    body = _body(comm, kind)
    x, c = _arrays(kind)
    state = CutState.empty(ParentMesh.from_arrays(x, c, reorient=True))
    for p, n in _planes(kind):
        body.cut_plane(p, n)
        state = cut_plane(state, p, n)
        ref = build_topology(state).summary()
        got = body.summary()
        assert_all(got == ref, f"{got} != {ref}")
        vol = body.material_volume()
        assert_all(abs(vol - 1.0) < 1e-12, f"material volume {vol}")


@pytest.mark.mpi(2, 3)
def test_blade_partial_then_through(comm, assert_all):
    body = _body(comm, "tet")
    x, c = _arrays("tet")
    state = CutState.empty(ParentMesh.from_arrays(x, c))
    scalpel = Scalpel([[0.513, -0.1, 1.1], [0.513, 1.1, 1.1]])
    for depth in (0.5, 1.3):
        blade = scalpel.move_to([[0.513, -0.1, 1.1 - depth], [0.513, 1.1, 1.1 - depth]])
        body.cut_blade(blade)
        state = cut_blade(state, blade)
        ref = build_topology(state).summary()
        assert_all(body.summary() == ref, f"{body.summary()} != {ref}")
    assert_all(body.summary()["fragments"] == 2, str(body.summary()))


def _linear(xx):
    return xx[:, :3] @ np.array([[1.0, 0.5, -2.0], [0.25, 2.0, 1.0], [3.0, -1.0, 0.5]])


@pytest.mark.mpi(2, 3)
def test_transfer_is_exact_for_p1_and_dg0(comm, assert_all):
    body = _body(comm, "tet")
    V = _compat.vector_function_space(body.mesh)
    u = dolfinx.fem.Function(V)
    u.x.array[:] = _linear(V.tabulate_dof_coordinates()).ravel()
    W0 = _compat.function_space(body.mesh, "DG", 0)
    d = dolfinx.fem.Function(W0)
    d.x.array[:] = body.cell_parent_gid.astype(float) * 1.5
    for p, n in _planes("tet"):
        # make the field discriminate copies at the same position: add the fragment
        frag = body.fragment()
        dm = _compat.dofmap_array(V)
        vals = u.x.array.reshape(-1, 3)
        vals[dm.ravel(), 0] = (
            100.0
            * np.repeat(frag.x.array[_compat.dofmap_array(frag.function_space)[:, 0]], dm.shape[1])
            + _linear(V.tabulate_dof_coordinates())[dm.ravel(), 0]
        )
        u.x.scatter_forward()
        old_frag_of_parent = {}
        for cg, f in zip(
            body.cell_parent_gid, frag.x.array[_compat.dofmap_array(frag.function_space)[:, 0]]
        ):
            old_frag_of_parent.setdefault(int(cg), set()).add(float(f))
        tr = body.cut_plane(p, n)
        u, d = tr(u), tr(d)
        V = u.function_space
        xx = V.tabulate_dof_coordinates()
        got = u.x.array.reshape(-1, 3)
        ok_yz = np.allclose(got[:, 1:], _linear(xx)[:, 1:], rtol=0, atol=1e-12)
        assert_all(ok_yz, "P1 components not copied exactly")
        # component 0 holds 100 * old fragment + linear: the old fragment is one of
        # the fragments of the node's parent cells
        old_f = np.round((got[:, 0] - _linear(xx)[:, 0]) / 100.0)
        dmn = _compat.dofmap_array(V)
        cell_old_frag = old_f[dmn[:, 0]]
        same_in_cell = np.all(old_f[dmn] == cell_old_frag[:, None])
        assert_all(same_in_cell, "corners of a cell inherited from different fragments")
        allowed = all(
            cell_old_frag[i] in old_frag_of_parent[int(g)]
            for i, g in enumerate(body.cell_parent_gid)
        )
        assert_all(allowed, "a cell inherited from a fragment its parent did not have")
        ddm = _compat.dofmap_array(d.function_space)[:, 0]
        assert_all(
            np.array_equal(d.x.array[ddm], body.cell_parent_gid * 1.5), "DG0 not copied exactly"
        )
        V = u.function_space


@pytest.mark.mpi(2, 3)
def test_fragment_and_fraction_functions(comm, assert_all):
    body = _body(comm, "tet")
    for p, n in _planes("tet"):
        body.cut_plane(p, n)
    frac = body.volume_fraction()
    frag = body.fragment()
    W = frac.function_space
    dm = _compat.dofmap_array(W)[:, 0]
    vol = dolfinx.fem.assemble_scalar(
        _compat.form(
            frac * dolfinx.fem.Constant(body.mesh, _compat.ScalarType(1.0)) * __import__("ufl").dx
        )
    )
    vol = comm.allreduce(vol, op=MPI.SUM)
    assert_all(abs(vol - 1.0) < 1e-12, f"integral of the volume fraction {vol}")
    labels = set(np.unique(frag.x.array[dm]).tolist())
    all_labels = set().union(*comm.allgather(labels))
    assert_all(all_labels == {0.0, 1.0, 2.0, 3.0}, str(all_labels))


@pytest.mark.mpi(2, 3)
def test_quasistatic_free_fragments_and_rank_independence(comm, assert_all):
    x, c = box_tetrahedra((8, 3, 3), lengths=(2.0, 1.0, 1.0))
    grips = [
        Grip(lambda p: p[:, 0] < 1e-9, 0.0),
        Grip(lambda p: p[:, 0] > 2 - 1e-9, [0.01, 0.0, 0.0]),
    ]
    energies = {}
    for name, cm in (("self", MPI.COMM_SELF), ("world", comm)):
        body = CutBody.from_arrays(cm, x if cm.rank == 0 else None, c if cm.rank == 0 else None)
        r0 = solve_quasistatic(body, 1e6, 0.3, grips)
        body.cut_plane([1.03, 0.5, 0.5], [1.0, 0.1, 0.0])
        r1 = solve_quasistatic(body, 1e6, 0.3, grips)  # two halves, each held
        body.cut_plane([0.51, 0.5, 0.5], [1.0, 0.0, 0.1])  # a middle piece floats free
        r2 = solve_quasistatic(body, 1e6, 0.3, grips, body_force=[0.0, 0.0, -1e3])
        energies[name] = (r0.energy, r1.energy, r2.energy, r2.free_fragments, r2.unbalanced_load)
    s, w = energies["self"], energies["world"]
    assert_all(s[1] < 1e-10 * s[0], f"separated halves store energy {s[1]}")
    assert_all(len(w[3]) == 1 and w[4] > 0, f"free fragments {w[3]}, unbalanced {w[4]}")
    assert_all(np.isfinite(w[2]) and w[2] > 0, f"energy with a free fragment {w[2]}")
    for a, b in zip(s[:3], w[:3]):
        assert_all(
            abs(a - b) <= 1e-7 * max(abs(a), 1e-300) + 1e-14, f"serial {a} vs {comm.size} ranks {b}"
        )


@pytest.mark.mpi(2, 3)
def test_outputs_round_trip(comm, assert_all, mpi_tmp_path):
    body = _body(comm, "tet")
    body.cut_plane(*PLANE_A)
    r = solve_quasistatic(
        body,
        1e6,
        0.3,
        [Grip(lambda p: p[:, 0] < 1e-9, 0.0), Grip(lambda p: p[:, 0] > 1 - 1e-9, [0.01, 0, 0])],
    )
    frame = gather_surface(body, r.u)
    writer = FrameWriter(mpi_tmp_path, comm, png=True)
    writer.write(body, 0.0, r.u, [body.volume_fraction()], title="test")
    writer.close()
    comm.barrier()
    if comm.rank == 0:
        m = meshio.read(mpi_tmp_path / "surface_0000.vtu")
        ok = (
            np.allclose(m.points, frame.x)
            and np.array_equal(m.cells[0].data, frame.faces)
            and np.allclose(m.point_data["u"], frame.u)
        )
        # the gathered surface equals the serial core surface: closed, same area
        x, c = _arrays("tet")
        ref = material_surface(
            build_topology(cut_plane(CutState.empty(ParentMesh.from_arrays(x, c)), *PLANE_A))
        )
        ok = ok and len(frame.faces) == ref.num_faces and len(frame.x) == ref.num_vertices
        ok = ok and (mpi_tmp_path / "frame_0000.png").stat().st_size > 1000
        ok = ok and (mpi_tmp_path / "surface.pvd").exists()
        ok = ok and (mpi_tmp_path / "volume_epoch1.xdmf").exists()
    else:
        ok = True
    assert_all(ok, "outputs do not round-trip")


@pytest.mark.mpi(2)
def test_bad_transfer_input_raises_on_all_ranks(comm, assert_all):
    body = _body(comm, "tet")
    V2 = _compat.vector_function_space(body.mesh, "Lagrange", 2)
    f2 = dolfinx.fem.Function(V2)
    old_mesh = body.mesh
    tr = body.cut_plane(*PLANE_A)
    with pytest.raises(ValueError, match="only P1 and DG0 spaces are supported"):
        tr(f2)
    other = _body(comm, "tet")
    g = dolfinx.fem.Function(_compat.vector_function_space(other.mesh))
    with pytest.raises(ValueError, match="another mesh"):
        tr(g)
    assert_all(tr.old_mesh is old_mesh, "previous mesh lost")


@pytest.mark.mpi(2)
def test_bad_cut_input_raises_on_all_ranks_and_keeps_state(comm, assert_all):
    body = _body(comm, "tet")
    body.cut_plane(*PLANE_A)
    before = body.summary()
    mesh_before = body.mesh
    with pytest.raises(ValueError, match="normal must be finite and non-zero"):
        body.cut_plane([0.5, 0.5, 0.5], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="one value per global parent vertex"):
        body.cut_level_set(np.zeros(3))
    assert_all(body.summary() == before and body.mesh is mesh_before, "state changed")


@pytest.mark.mpi(min_size=2)
def test_inconsistent_cuts_across_ranks_raise_everywhere(comm, assert_all):
    body = _body(comm, "tet")
    before = body.summary()
    p = [0.5 + 0.01 * comm.rank, 0.5, 0.5]
    with pytest.raises(ValueError, match="arguments differ between ranks"):
        body.cut_plane(p, [1.0, 0.0, 0.0])
    assert_all(body.summary() == before, "state changed")


@pytest.mark.mpi(3)
def test_rank_without_cells_is_a_clear_error_everywhere(comm):
    """Fewer parent cells than ranks: a MeshError naming the empty rank, on every rank."""
    from vnode_dolfinx.core.mesh import MeshError

    if comm.size < 3:
        pytest.skip("needs 3 ranks for 2 cells")
    x = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    cells = np.array([[0, 1, 2], [0, 2, 3]])
    root = comm.rank == 0
    with pytest.raises(MeshError, match="owns no cell of the parent mesh"):
        CutBody.from_arrays(comm, x if root else None, cells if root else None)


def test_user_written_ufl_form_on_a_cut_body(comm, assert_all):
    """docs/cutting.md: a user writes their own UFL elasticity on the cut mesh."""
    import ufl

    body = _body(comm, "tet")
    body.cut_plane([0.5013, 0.5, 0.5], [0.0, 1.0, 0.1])  # two slabs along x
    msh = body.mesh
    V = _compat.vector_function_space(msh)
    w = body.volume_fraction()  # material weight per replica (DG0)
    mu, lmbda = 1.0, 1.5
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)

    def eps(a):
        return ufl.sym(ufl.grad(a))

    a = w * (2 * mu * ufl.inner(eps(u), eps(v)) + lmbda * ufl.div(u) * ufl.div(v)) * ufl.dx
    L = w * ufl.inner(dolfinx.fem.Constant(msh, np.array([0.0, 0.0, -1.0])), v) * ufl.dx
    fdim = msh.topology.dim - 1
    facets = dolfinx.mesh.locate_entities_boundary(msh, fdim, lambda x: np.isclose(x[0], 0.0))
    bc = dolfinx.fem.dirichletbc(
        np.zeros(3), dolfinx.fem.locate_dofs_topological(V, fdim, facets), V
    )
    problem = _compat.linear_problem(
        a,
        L,
        [bc],
        petsc_options={
            "ksp_type": "preonly",
            "pc_type": "lu",
            "pc_factor_mat_solver_type": "mumps",
        },
    )
    uh = problem.solve()
    uh = uh[0] if isinstance(uh, tuple) else uh
    # both slabs hang from x = 0: each sags like a cantilever, by the same amount
    frag, _ = body.fragment_labels()
    dm = _compat.dofmap_array(V)
    tip = np.full(2, np.inf)
    z = uh.x.array.reshape(-1, 3)[:, 2]
    xx = V.tabulate_dof_coordinates()
    for f in (0, 1):
        d = dm[frag == f].ravel()
        at_tip = d[np.isclose(xx[d, 0], 1.0)]
        tip[f] = z[at_tip].min() if len(at_tip) else np.inf
    comm.Allreduce(MPI.IN_PLACE, tip, op=MPI.MIN)
    assert_all(np.all(tip < 0), f"slabs do not sag: {tip}")
