"""Boundary terms on material only (bridge.boundary): a traction reaches only the
replica that holds the material of a loaded facet, exactly, on uncut, fully and partly
material facets; a piece that a cut separates from the loaded face carries no load in
quasi-static and dynamic solves; Dirichlet conditions through ``body.real_dofs``."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

import dolfinx
import dolfinx.fem
import dolfinx.mesh
import ufl

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge import boundary as bd
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import Grip, Traction, solve_quasistatic
from vnode_dolfinx.bridge.spaces import function_space
from vnode_dolfinx.core import meshgen
from vnode_dolfinx.dynamics import BackwardEuler, Mechanics, QuasiStatic
from vnode_dolfinx.dynamics import Grip as DynGrip
from vnode_dolfinx.dynamics import Traction as DynTraction
from vnode_dolfinx.physics import LinearElastic, NeoHookean, lame_parameters
from vnode_dolfinx.shells import ShellMechanics, ShellModel

E, NU = 1e3, 0.3
SHELL_MAT = NeoHookean(E=1e6, nu=0.3, density=500.0)
# cut positions sweeping the last element layer (x in [1.75, 2] for 8 cells on [0, 2])
LAST_LAYER = [1.76, 1.8, 1.875, 1.95, 1.99]


def _box(comm, tdim, n=None):
    if tdim == 2:
        return dolfinx.mesh.create_rectangle(
            comm, [[0.0, 0.0], [2.0, 1.0]], n or [8, 4], dolfinx.mesh.CellType.triangle
        )
    return dolfinx.mesh.create_box(
        comm, [[0.0, 0.0, 0.0], [2.0, 1.0, 1.0]], n or [8, 2, 2], dolfinx.mesh.CellType.tetrahedron
    )


def _held_fragments(body, V, held_blocks):
    """Global fragment labels with a held dof block (collective)."""
    labels, nfrag = body.fragment_labels()
    dm = _compat.dofmap_array(V)
    frag = np.full(V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts, -1)
    frag[dm.ravel()] = np.repeat(labels, dm.shape[1])
    out = np.zeros(nfrag, dtype=np.int64)
    out[frag[held_blocks]] = 1
    return np.flatnonzero(body.comm.allreduce(out, op=MPI.SUM) > 0)


def _fragment_energy(body, u, fragments):
    """Strain energy (fraction weighting) of the cells of the given fragments."""
    mu, lam = (float(p) for p in lame_parameters(E, NU, plane_stress=False))
    labels, _ = body.fragment_labels()
    ind = body.volume_fraction()
    dm = _compat.dofmap_array(ind.function_space)[:, 0]
    ind.x.array[dm] *= np.isin(labels, fragments)
    ind.x.scatter_forward()
    eps = ufl.sym(ufl.grad(u))
    form = 0.5 * ind * (2 * mu * ufl.inner(eps, eps) + lam * ufl.tr(eps) ** 2) * ufl.dx
    return body.comm.allreduce(dolfinx.fem.assemble_scalar(_compat.form(form)), op=MPI.SUM)


def _left(X):
    return np.isclose(X[:, 0], 0.0)


def _right(x):
    return np.isclose(x[0], 2.0)


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("tdim", [2, 3])
@pytest.mark.parametrize("c", LAST_LAYER)
def test_quasistatic_traction_spares_the_piece_cut_off(comm, assert_all, tdim, c):
    """Left face clamped, traction on x = 2, a full plane cut at x = c in the last
    layer: the clamped piece no longer touches the loaded face and gets 0 J (the old
    ``ds`` on the replicas' whole facets gave it about the uncut energy)."""
    t = [10.0, 0.0] if tdim == 2 else [10.0, 0.0, 0.0]
    uncut = solve_quasistatic(
        CutBody.from_mesh(_box(comm, tdim)), E, NU, [Grip(_left)], tractions=[Traction(_right, t)]
    ).energy
    body = CutBody.from_mesh(_box(comm, tdim))
    body.cut_plane([c] + [0.0] * (tdim - 1), [1.0] + [0.0] * (tdim - 1))
    r = solve_quasistatic(body, E, NU, [Grip(_left)], tractions=[Traction(_right, t)], pc="lu")
    assert_all(len(r.free_fragments) == 1, f"free fragments {r.free_fragments}")
    held = [f for f in range(body.fragment_labels()[1]) if f not in r.free_fragments]
    e = _fragment_energy(body, r.u, held)
    assert_all(abs(e) <= 1e-12 * uncut, f"clamped piece energy {e:.3e} (uncut {uncut:.3e})")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("c", [1.8, 1.95])
def test_dynamic_traction_spares_the_piece_cut_off(comm, assert_all, c):
    """The same in dynamics: the clamped piece stays at rest (u = 0 exactly) under a
    dynamics Traction on the face it was cut off from, while the other piece moves."""
    body = CutBody.from_mesh(_box(comm, 3))
    body.cut_plane([c, 0.0, 0.0], [1.0, 0.0, 0.0])
    mat = LinearElastic(E=E, nu=NU, density=1.0)
    sys = Mechanics(
        body, mat, grips=[DynGrip(_left)], loads=[DynTraction(_right, (10.0, 0.0, 0.0))], pc="lu"
    )
    for _ in range(3):
        BackwardEuler(rtol=1e-12).step(sys, 0.01)
    held = _held_fragments(body, sys.V, np.flatnonzero(sys.held))
    labels, nfrag = body.fragment_labels()
    dm = _compat.dofmap_array(sys.V)
    on_held = np.zeros(len(sys.arr(sys.u)), dtype=bool)
    on_held[dm[np.isin(labels, held)].ravel()] = True
    u = sys.arr(sys.u)
    umax_held = comm.allreduce(float(np.abs(u[on_held]).max(initial=0.0)), op=MPI.MAX)
    umax = comm.allreduce(float(np.abs(u).max(initial=0.0)), op=MPI.MAX)
    e = _fragment_energy(body, sys.u, held)
    assert_all(nfrag == 2 and len(held) == 1, f"{nfrag} fragments, held {held}")
    assert_all(umax > 1e-6, f"the loaded piece did not move ({umax:.3e})")
    assert_all(umax_held == 0.0 and e == 0.0, f"clamped piece moved {umax_held:.3e}, {e:.3e} J")


def _fragment_resultant(body, F, bs):
    """Global resultant of nodal forces per fragment, ``(num_fragments, bs)``."""
    V = F.function_space
    labels, nfrag = body.fragment_labels()
    dm = _compat.dofmap_array(V)
    n_own = V.dofmap.index_map.size_local
    frag = np.full(n_own + V.dofmap.index_map.num_ghosts, -1)
    frag[dm.ravel()] = np.repeat(labels, dm.shape[1])
    out = np.zeros((nfrag, bs))
    np.add.at(out, frag[:n_own], F.x.array.reshape(-1, bs)[:n_own])
    return body.comm.allreduce(out, op=MPI.SUM)


# (cut normal, exact material area of the loaded face on the piece x < cut of each
# fragment as a function of c): straight cut, slanted cut
CUTS = {
    "uncut": None,
    "straight": (lambda c: [1.0, 0.0, 0.0], lambda c: c),
    "slanted": (lambda c: [1.0, 0.3, 0.0], lambda c: c - 0.15),
}


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("tdim", [2, 3])
@pytest.mark.parametrize("cut", list(CUTS))
def test_resultant_is_traction_times_material_area(comm, assert_all, tdim, cut):
    """Traction on the face y = 1 (2D) / z = 1 (3D) crossed by a cut at x = 1.37: each
    piece gets exactly traction x its material area of the face, for a constant
    traction, and the exact first moment for one linear in x."""
    c = 1.37  # the cuts meet no vertex (a cut through a vertex is snapped by eps)
    body = CutBody.from_mesh(_box(comm, tdim))
    if CUTS[cut] is not None:
        n = CUTS[cut][0](c)[:tdim]
        if tdim == 2 and cut == "slanted":
            n = [1.0, 0.3]
        body.cut_plane([c] + [0.0] * (tdim - 1), n)
    top_axis = tdim - 1

    def top(x):
        return np.isclose(x[top_axis], 1.0)

    V = function_space(body.mesh, shape=(body.mesh.geometry.dim,))
    t = np.arange(1.0, tdim + 1.0)
    F = bd.traction_load(body, V, t, top)
    R = _fragment_resultant(body, F, tdim)
    area = bd.material_area(body, top)
    assert_all(abs(area - 2.0) < 1e-12, f"material area of the face {area!r}")
    if CUTS[cut] is None:
        expect = [2.0]
    else:
        a_left = CUTS[cut][1](c) if tdim == 3 else c - 0.3  # 2D: the line y = 1 at x = c - 0.3
        a_left = c if cut == "straight" else a_left
        expect = [a_left, 2.0 - a_left]
    # fragments are numbered by their smallest parent cell: order by resultant size
    got = np.sort(R[:, 0])
    ok = len(got) == len(expect) and np.allclose(got, np.sort(expect), rtol=1e-12, atol=0)
    assert_all(ok, f"resultants {R.tolist()} against areas {expect}")
    assert_all(np.allclose(R, R[:, :1] * t[None, :], rtol=1e-12, atol=0), "direction of t")
    # a traction linear in x: the resultant is the first moment int x dA over the face
    Fx = bd.traction_load(body, V, lambda X: X[:, :1] * t[None, :], top)
    total = _fragment_resultant(body, Fx, tdim).sum(axis=0)
    assert_all(np.allclose(total, 2.0 * t, rtol=1e-12, atol=0), f"first moment {total}")


@pytest.mark.mpi(2, 3)
def test_facet_tags_and_boundary_integral(comm, assert_all):
    """Material facet tags: on an uncut body every exterior facet is FULL and ds(FULL)
    is the whole boundary; after a cut ds(FULL) misses the partly material facets and
    the void ones, and boundary_integral measures the material area exactly."""
    body = CutBody.from_mesh(_box(comm, 3))

    def ds_area(tag):
        tags = bd.material_facet_tags(body)
        ds = ufl.Measure("ds", domain=body.mesh, subdomain_data=tags)
        one = dolfinx.fem.Constant(body.mesh, _compat.ScalarType(1.0))
        form = _compat.form(one * ds(tag))
        return comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)

    assert_all(abs(ds_area(bd.FULL) - 10.0) < 1e-12, "uncut: all facets full")
    assert_all(abs(bd.material_area(body) - 10.0) < 1e-12, "uncut area")
    body.cut_plane([1.9, 0.0, 0.0], [1.0, 0.0, 0.0])
    full = ds_area(bd.FULL)
    # faces y = 0, 1 and z = 0, 1 in the last layer are partly material (4 x 0.25)
    assert_all(abs(full - 9.0) < 1e-12, f"ds(FULL) = {full}")
    assert_all(abs(bd.material_area(body) - 10.0) < 1e-12, "cut: material area unchanged")
    m = bd.boundary_integral(body, lambda X: X[:, 0], lambda x: np.isclose(x[1], 0.0))
    assert_all(abs(m - 2.0) < 1e-12, f"int x dA over y = 0: {m}")


@pytest.mark.mpi(2, 3)
def test_dirichlet_through_real_dofs(comm, assert_all):
    """A cut one element from a clamped face, the far face pulled: the two pieces are
    apart, so the energy is 0 with the package's grip and with a user's own
    ``dirichletbc`` on ``body.real_dofs(V, locate_dofs_geometrical(...))``; without the
    filter the virtual nodes at x = 0 glue the far piece to the clamp."""
    body = CutBody.from_mesh(_box(comm, 3))
    body.cut_plane([0.1, 0.0, 0.0], [1.0, 0.0, 0.0])
    pull = Grip(lambda X: np.isclose(X[:, 0], 2.0), displacement=(0.01, 0.0, 0.0))
    r = solve_quasistatic(body, E, NU, [Grip(_left), pull], pc="lu")
    assert_all(abs(r.energy) < 1e-12, f"package grips: {r.energy:.3e} J")
    mat = LinearElastic(E=E, nu=NU, density=1.0)
    dyn = [DynGrip(_left), DynGrip(lambda X: np.isclose(X[:, 0], 2.0), (0.01, 0.0, 0.0))]
    sys = Mechanics(body, mat, grips=dyn, pc="lu")
    QuasiStatic().step(sys, 1.0)
    strain = sys.energy().strain
    assert_all(abs(strain) < 1e-12, f"dynamics grips: {strain:.3e} J")

    V = function_space(body.mesh, shape=(body.mesh.geometry.dim,))
    mu, lam = (float(p) for p in lame_parameters(E, NU))
    w = body.volume_fraction()
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)

    def eps(z):
        return ufl.sym(ufl.grad(z))

    a = w * (2 * mu * ufl.inner(eps(u), eps(v)) + lam * ufl.div(u) * ufl.div(v)) * ufl.dx
    zero = dolfinx.fem.Constant(body.mesh, np.zeros(3, dtype=_compat.ScalarType))
    L = ufl.inner(zero, v) * ufl.dx

    def energy(filtered):
        dl = dolfinx.fem.locate_dofs_geometrical(V, lambda x: np.isclose(x[0], 0.0))
        dr = dolfinx.fem.locate_dofs_geometrical(V, lambda x: np.isclose(x[0], 2.0))
        if filtered:
            dl, dr = body.real_dofs(V, dl), body.real_dofs(V, dr)
        ur = dolfinx.fem.Function(V)
        ur.x.array.reshape(-1, 3)[:, 0] = 0.01
        bcs = [
            dolfinx.fem.dirichletbc(np.zeros(3, dtype=_compat.ScalarType), dl, V),
            dolfinx.fem.dirichletbc(ur, dr),
        ]
        lu = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        uh = _compat.linear_problem(a, L, bcs, petsc_options=lu).solve()
        en = _compat.form(
            0.5 * w * (2 * mu * ufl.inner(eps(uh), eps(uh)) + lam * ufl.div(uh) ** 2) * ufl.dx
        )
        return comm.allreduce(dolfinx.fem.assemble_scalar(en), op=MPI.SUM)

    e_ok, e_bad = energy(True), energy(False)
    assert_all(abs(e_ok) < 1e-12, f"with body.real_dofs: {e_ok:.3e} J")
    assert_all(e_bad > 1e-3, f"without the filter the cut is glued: {e_bad:.3e} J")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("cut", [False, True])
def test_shell_edge_load_is_traction_times_material_length(comm, assert_all, cut):
    """A shell strip (1 x 0.25 in z = 0) cut across at x = 0.5375: a traction on the
    edge y = 0 reaches each piece as traction x its material length, exactly; the
    dynamics Traction of a ShellMechanics multiplies it by the thickness."""
    x, cells = meshgen.sheet_triangles((8, 2), lengths=(1.0, 0.25))
    root = comm.rank == 0
    body = CutBody.from_arrays(comm, x if root else None, cells if root else None)
    c = 0.5 + 0.3 / 8
    if cut:
        body.cut_plane((c, 0.0, 0.0), (1.0, 0.0, 0.0))

    def edge(p):
        return np.isclose(p[1], 0.0)

    V = function_space(body.mesh, shape=(3,))
    t = np.array([1.0, 2.0, 3.0])
    R = _fragment_resultant(body, bd.traction_load(body, V, t, edge), 3)
    expect = [c, 1.0 - c] if cut else [1.0]
    got = np.sort(R[:, 0])
    ok = len(got) == len(expect) and np.allclose(got, np.sort(expect), rtol=1e-12, atol=0)
    assert_all(ok, f"resultants {R.tolist()} against lengths {expect}")
    assert_all(abs(bd.material_area(body, edge) - 1.0) < 1e-12, "material length")
    h = 0.01
    sys = ShellMechanics(body, SHELL_MAT, ShellModel(h), loads=[DynTraction(edge, t)])
    n = sys.n_owned
    f = comm.allreduce(sys.external_force(0.0)[:n].sum(axis=0), op=MPI.SUM)
    assert_all(np.allclose(f, h * t, rtol=1e-12, atol=0), f"shell edge force {f}")
