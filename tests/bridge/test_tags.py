"""Tags through cuts: ``CutBody.from_gmsh`` keeps a gmsh model's physical groups as
``body.cell_tags`` / ``body.facet_tags`` on the simulation mesh after every rebuild
(replicas inherit their parent's cell tag, facet tags go to material facets); a user's
two-material form with tagged grips and loads gives the same energy on any number of
ranks."""

from __future__ import annotations

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import pytest

import dolfinx
import dolfinx.fem
import dolfinx.mesh
import ufl

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge import boundary as bd
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.spaces import function_space
from vnode_dolfinx.core.sources import Blade
from vnode_dolfinx.physics import lame_parameters

gmsh = pytest.importorskip("gmsh")

LEFT, RIGHT, TOP = 11, 12, 13
SOFT, HARD = 1, 2


def _two_box_model():
    """Two unit boxes side by side ([0, 1] soft, [1, 2] hard), faces x = 0, x = 2 and
    the top z = 1 tagged (the same model on every rank: each rank meshes it)."""
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("two_boxes")
    a = gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
    b = gmsh.model.occ.addBox(1, 0, 0, 1, 1, 1)
    gmsh.model.occ.fragment([(3, a)], [(3, b)])
    gmsh.model.occ.synchronize()
    for dim, tag in gmsh.model.getEntities(3):
        x = gmsh.model.occ.getCenterOfMass(dim, tag)[0]
        gmsh.model.addPhysicalGroup(3, [tag], SOFT if x < 1 else HARD)
    groups = {LEFT: [], RIGHT: [], TOP: []}
    for dim, tag in gmsh.model.getEntities(2):
        c = gmsh.model.occ.getCenterOfMass(dim, tag)
        if np.isclose(c[0], 0.0):
            groups[LEFT].append(tag)
        elif np.isclose(c[0], 2.0):
            groups[RIGHT].append(tag)
        elif np.isclose(c[2], 1.0):
            groups[TOP].append(tag)
    for value, tags in groups.items():
        gmsh.model.addPhysicalGroup(2, tags, value)
    gmsh.option.setNumber("Mesh.MeshSizeMin", 0.3)
    gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
    gmsh.model.mesh.generate(3)
    return gmsh.model


def _rect_blade(x, z0, z1):
    v = [[x, -0.1, z0], [x, 1.1, z0], [x, 1.1, z1], [x, -0.1, z1]]
    return Blade(np.array(v), np.array([[0, 1, 2], [0, 2, 3]]))


def _cut_three_times(body):
    body.sculpt(lambda X: 0.3 - np.linalg.norm(X - [1.0, 0.5, 0.5], axis=1))
    body.cut_blade(_rect_blade(0.55, 0.55, 1.1))
    body.cut_blade(_rect_blade(1.45, -0.1, 0.45))


def _energy(body):
    """A user's two-material form: clamp the tagged left face, pull the right one,
    a traction on the tagged top (on its material only)."""
    msh = body.mesh
    V = function_space(msh, shape=(3,))
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, msh.topology.dim)
    ft, ct = body.facet_tags, body.cell_tags
    dl = body.real_dofs(V, dolfinx.fem.locate_dofs_topological(V, fdim, ft.find(LEFT)))
    dr = body.real_dofs(V, dolfinx.fem.locate_dofs_topological(V, fdim, ft.find(RIGHT)))
    ur = dolfinx.fem.Function(V)
    ur.x.array.reshape(-1, 3)[:, 0] = 1e-3
    bcs = [
        dolfinx.fem.dirichletbc(np.zeros(3, dtype=_compat.ScalarType), dl, V),
        dolfinx.fem.dirichletbc(ur, dr),
    ]
    w = body.volume_fraction()
    dx = ufl.Measure("dx", domain=msh, subdomain_data=ct)
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)

    def eps(z):
        return ufl.sym(ufl.grad(z))

    def energy_density(a, b, E):
        mu, lam = (float(p) for p in lame_parameters(E, 0.3))
        return w * (2 * mu * ufl.inner(eps(a), eps(b)) + lam * ufl.div(a) * ufl.div(b))

    a = energy_density(u, v, 1e3) * dx(SOFT) + energy_density(u, v, 1e4) * dx(HARD)
    zero = dolfinx.fem.Constant(msh, np.zeros(3, dtype=_compat.ScalarType))
    L = ufl.inner(zero, v) * dx
    fp = _compat.fem_petsc()
    A = fp.assemble_matrix(_compat.form(a), bcs=bcs)
    A.assemble()
    b = fp.assemble_vector(_compat.form(L))
    _compat.apply_lifting(b, [_compat.form(a)], bcs=[bcs])
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    n_own = V.dofmap.index_map.size_local * 3
    load = bd.traction_load(body, V, [0.0, 0.0, -1.0], facets=ft.find(TOP))
    b.array[:] += load.x.array[:n_own]
    _compat.set_bc(b, bcs)
    ksp = PETSc.KSP().create(msh.comm)
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    uh = dolfinx.fem.Function(V)
    ksp.solve(b, _compat.petsc_vec(uh))
    uh.x.scatter_forward()
    en = 0.5 * energy_density(uh, uh, 1e3) * dx(SOFT) + 0.5 * energy_density(uh, uh, 1e4) * dx(HARD)
    e = msh.comm.allreduce(dolfinx.fem.assemble_scalar(_compat.form(en)), op=MPI.SUM)
    for obj in (ksp, A, b):
        obj.destroy()
    return e


def _tag_areas(body):
    """Global measures: volume per cell tag, material area per facet tag."""
    msh = body.mesh
    w = body.volume_fraction()
    dx = ufl.Measure("dx", domain=msh, subdomain_data=body.cell_tags)
    vols = [
        msh.comm.allreduce(dolfinx.fem.assemble_scalar(_compat.form(w * dx(t))), op=MPI.SUM)
        for t in (SOFT, HARD)
    ]
    areas = [bd.material_area(body, facets=body.facet_tags.find(t)) for t in (LEFT, RIGHT, TOP)]
    return vols, areas


@pytest.mark.mpi(2, 3)
def test_gmsh_tags_through_three_cuts(comm, assert_all):
    """from_gmsh keeps the physical groups; after a sculpted hole and two partial
    blade cuts the tags sit on the new mesh (material volumes per material and
    material areas per facet tag add up), and the two-material energy equals the one
    computed on one rank."""
    model = _two_box_model()
    try:
        body = CutBody.from_gmsh(comm, model, gdim=3)
        vols, areas = _tag_areas(body)
        assert_all(np.allclose(vols, [1.0, 1.0], rtol=1e-12), f"uncut volumes {vols}")
        assert_all(np.allclose(areas, [1.0, 1.0, 2.0], rtol=1e-12), f"uncut areas {areas}")
        _cut_three_times(body)
        assert_all(body.epoch == 3, f"epoch {body.epoch}")
        vols, areas = _tag_areas(body)
        total = body.material_volume()
        assert_all(abs(sum(vols) - total) < 1e-12, f"volumes per tag {vols}, total {total}")
        assert_all(1.0 - vols[0] > 1e-3 and 1.0 - vols[1] > 1e-3, f"the hole is in both {vols}")
        assert_all(np.allclose(areas, [1.0, 1.0, 2.0], rtol=1e-12), f"cut areas {areas}")
        e = _energy(body)
        serial = CutBody.from_gmsh(MPI.COMM_SELF, model, gdim=3)
        _cut_three_times(serial)
        e1 = _energy(serial)
    finally:
        gmsh.finalize()
    assert_all(
        e > 0 and abs(e - e1) <= 1e-9 * e1, f"energy {e!r} on {comm.size} ranks, {e1!r} on 1"
    )


def test_from_mesh_rejects_tags_of_the_wrong_dimension(comm):
    msh = dolfinx.mesh.create_unit_square(comm, 2, 2)
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local
    ct = dolfinx.mesh.meshtags(msh, tdim, np.arange(n, dtype=np.int32), np.ones(n, np.int32))
    with pytest.raises(ValueError, match="facet_tags must have dimension 1"):
        CutBody.from_mesh(msh, facet_tags=ct)


def test_untagged_body_has_empty_tags(comm):
    body = CutBody.from_mesh(dolfinx.mesh.create_unit_square(comm, 2, 2))
    assert len(body.cell_tags.indices) == 0 and len(body.facet_tags.indices) == 0


@pytest.mark.mpi(2, 3)
def test_noop_cut_is_an_identity_transfer_and_getters_are_local(comm, assert_all):
    """A cut that changes nothing returns an identity Transfer (same mesh, copies
    exactly); summary() and material_volume() are computed with every mesh, so one
    rank alone may call them (this would hang if they were collective)."""
    body = CutBody.from_mesh(dolfinx.mesh.create_unit_square(comm, 4, 4))
    body.cut_plane([0.55, 0.0], [1.0, 0.2])
    msh, epoch = body.mesh, body.epoch
    tr = body.cut_plane([0.55, 0.0], [1.0, 0.2])  # the same cut again: nothing new
    assert_all(not tr.changed and tr.new_mesh is msh and body.epoch == epoch, "identity")
    f = body.volume_fraction()
    g = tr(f)
    assert_all(np.array_equal(g.x.array, f.x.array), "identity copy")
    summary = body.summary() if comm.rank == 0 else None
    volume = body.material_volume() if comm.rank == comm.size - 1 else None
    summary, volume = comm.bcast(summary, root=0), comm.bcast(volume, root=comm.size - 1)
    assert_all(summary == body.summary() and summary["fragments"] == 2, f"{summary}")
    assert_all(abs(volume - 1.0) < 1e-12, f"volume {volume}")
