"""ShellMechanics on distributed cut bodies: zero modes, exact tangents, no bending
across cuts, rank independence, bad input (serially and on 2 and 3 ranks)."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.core import meshgen
from vnode_dolfinx.dynamics import BackwardEuler, Grip
from vnode_dolfinx.physics import HenckyPlasticity, LinearElastic, NeoHookean
from vnode_dolfinx.shells import ShellMechanics, ShellModel

MAT = NeoHookean(E=1e5, nu=0.3, density=500.0)
SHELL = ShellModel(thickness=0.02)


def make(comm=None, curved=True, n=6, **kw):
    comm = MPI.COMM_WORLD if comm is None else comm
    if curved:
        x, c = meshgen.curved_sheet_triangles(n, radius=0.8)
    else:
        x, c = meshgen.sheet_triangles(n)
    return CutBody.from_arrays(comm, x, c)


def field(X, seed=0.0):
    """A smooth field keyed by rest position (the same on any number of ranks)."""
    return 0.02 * np.sin(3.0 * X[:, [1, 2, 0]] + np.array([0.1, 0.7, 1.3]) + seed)


def owned_dot(sys, a, b):
    return sys.gsum(np.sum((a * b)[: sys.n_owned]))


@pytest.mark.mpi(2, 3)
def test_rest_and_rigid_motions_have_zero_energy_and_force(assert_all):
    msgs = []
    for curved in (False, True):
        sys = ShellMechanics(make(curved=curved), MAT, SHELL)
        X = sys.kin.X
        f = sys.internal_force(np.zeros_like(X))
        e0 = sys.energy().strain
        Q, _ = np.linalg.qr(np.array([[0.3, -1.0, 0.2], [0.9, 0.1, -0.4], [0.2, 0.5, 1.0]]))
        u = X @ Q.T - X + np.array([0.5, -0.2, 1.0])
        fr = sys.internal_force(u)
        sys.arr(sys.u)[:] = u
        er = sys.energy().strain
        scale = MAT.E * SHELL.thickness  # N/m
        ok = abs(e0) < 1e-20 and abs(er) < 1e-12 * scale
        ok &= sys.norm(f) < 1e-10 * scale and sys.norm(fr) < 1e-9 * scale
        msgs.append(f"curved={curved}: {e0} {er} {sys.norm(f)} {sys.norm(fr)}")
        assert_all(ok, "; ".join(msgs))


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("rule", ["paper", "fraction"])
def test_force_and_tangent_match_finite_differences(rule, assert_all):
    body = make()
    if rule == "fraction":  # a cut: virtual nodes, weighted replicas and hinges
        body.cut_plane((0.4 + 0.01, 0.5, 0.0), (1.0, 0.4, 0.0))
    sys = ShellMechanics(
        body, MAT, ShellModel(0.02, bending_stiffness=0.5), definite=False, mass_rule=rule
    )
    X = sys.kin.X
    u, d, h = 5 * field(X), field(X, 2.0), 1e-6

    def energy(uu):
        sys.arr(sys.u)[:] = uu
        return sys.energy().strain

    f = sys.internal_force(u, tangent=True)
    Kd = sys.K_mult(d)
    fd_e = (energy(u + h * d) - energy(u - h * d)) / (2 * h)
    fd_f = (sys.internal_force(u + h * d) - sys.internal_force(u - h * d)) / (2 * h)
    err_f = abs(fd_e - owned_dot(sys, f, d)) / abs(fd_e)
    err_K = sys.norm(fd_f - Kd) / sys.norm(Kd)
    sym = abs(owned_dot(sys, sys.K_mult(u), d) - owned_dot(sys, u, Kd)) / abs(owned_dot(sys, u, Kd))
    assert_all(err_f < 1e-7 and err_K < 1e-6 and sym < 1e-10, f"{err_f} {err_K} {sym}")


@pytest.mark.mpi(2, 3)
def test_results_do_not_depend_on_the_number_of_ranks(assert_all):
    def figures(comm):
        body = make(comm)
        body.cut_plane((0.5 + 0.01, 0.5, 0.0), (1.0, 0.3, 0.0))  # a cut: virtual nodes
        sys = ShellMechanics(body, MAT, SHELL, mass_rule="fraction")
        X = sys.kin.X
        u, d = 4 * field(X), field(X, 1.0)
        f = sys.internal_force(u, tangent=True)
        Kd = sys.K_mult(d)
        sys.arr(sys.u)[:] = u
        return np.array(
            [
                sys.energy().strain,
                sys.norm(f),
                owned_dot(sys, f, d),
                sys.norm(Kd),
                sys.num_hinges,
                sys.gsum(sys.mass[: sys.n_owned].sum()),
                sys.element_critical_step(),
            ]
        )

    world = figures(MPI.COMM_WORLD)
    serial = figures(MPI.COMM_SELF)
    rel = np.abs(world - serial) / np.abs(serial)
    assert_all(rel.max() < 1e-10, f"{world} vs {serial}")


def fragment_of_blocks(sys):
    labels, nfrag = sys.body.fragment_labels()
    frag = np.full(len(sys.kin.X), -1.0)
    frag[sys.kin.dofs.ravel()] = np.repeat(labels, 3)
    return frag, nfrag


@pytest.mark.mpi(2, 3)
def test_a_cut_sheet_has_no_hinge_across_the_cut(assert_all):
    body = make(curved=False, n=8)
    sys0 = ShellMechanics(body, MAT, SHELL)
    n0 = sys0.num_hinges
    body.cut_plane((0.5 + 0.3 / 8, 0.0, 0.0), (1.0, 0.0, 0.0))  # between grid lines
    sys = ShellMechanics(body, MAT, SHELL)
    frag, nfrag = fragment_of_blocks(sys)
    hinge_frag = sys._gather(frag[: sys.n_owned, None])[:, 0].reshape(-1, 4)
    across = int(sys.comm.allreduce(int((hinge_frag != hinge_frag[:, :1]).any(axis=1).sum())))
    # the hinges of the cut column of cells are gone, the others stay (replicas add their own)
    assert_all(
        nfrag == 2 and across == 0 and sys.num_hinges > 0,
        f"{nfrag} fragments, {across} hinges across, {sys.num_hinges} vs {n0}",
    )


def pull(body, steps=3):
    """Lift the left edge of a sheet (no gravity) with backward Euler."""
    lift = Grip(
        lambda X: X[:, 0] < 1e-9,
        displacement=lambda t, X: np.column_stack(
            [0 * X[:, 0], 0 * X[:, 0], 5.0 * t + 0 * X[:, 0]]
        ),
    )
    sys = ShellMechanics(body, MAT, SHELL, grips=[lift])
    integ = BackwardEuler()
    for _ in range(steps):
        integ.step(sys, 0.01)
    return sys


@pytest.mark.mpi(2, 3)
def test_the_two_sides_of_a_cut_move_independently(assert_all):
    right = lambda X: X[:, 0] > 0.75  # noqa: E731
    uncut = pull(make(curved=False, n=8))
    moved_uncut = uncut.gsum(
        np.abs(uncut.arr(uncut.u)[: uncut.n_owned][right(uncut.kin.X[: uncut.n_owned])]).sum()
    )
    body = make(curved=False, n=8)
    body.cut_plane((0.5 + 0.3 / 8, 0.0, 0.0), (1.0, 0.0, 0.0))
    cut = pull(body)
    frag, _ = fragment_of_blocks(cut)
    right_frag = (
        frag[: cut.n_owned] == frag[: cut.n_owned][right(cut.kin.X[: cut.n_owned])][0]
        if right(cut.kin.X[: cut.n_owned]).any()
        else np.zeros(cut.n_owned, bool)
    )
    moved_cut = cut.gsum(np.abs(cut.arr(cut.u)[: cut.n_owned][right_frag]).sum())
    left_lift = cut.comm.allreduce(
        float(cut.arr(cut.u)[: cut.n_owned, 2].max(initial=0.0)), op=MPI.MAX
    )
    # the free side feels only the round-off stress of its rest state (1e-15 m)
    assert_all(
        moved_uncut > 1e-3 and moved_cut < 1e-10 * moved_uncut and left_lift > 0.1,
        f"uncut {moved_uncut}, cut {moved_cut}, lift {left_lift}",
    )


def test_hinge_rule_drops_replicas_whose_material_does_not_meet():
    """Synthetic half-edges on one sim edge: A (parent 1) holds both ends, B (parent 2)
    holds only the low end, C (parent 2) holds neither: hinges A-B only."""
    from vnode_dolfinx.shells import mechanics as m

    rec = np.zeros((3, m._NREC))
    rec[:, m._LO], rec[:, m._HI] = 10, 11
    rec[:, m._PCELL] = [1, 2, 2]
    rec[:, m._SIGN] = [1, -1, -1]
    rec[:, m._HLO] = [1, 1, 0]
    rec[:, m._HHI] = [1, 0, 0]
    ia, ib = ShellMechanics._pair(rec)
    assert sorted(zip(ia.tolist(), ib.tolist())) == [(0, 1)]
    rec[1, m._SIGN] = 1  # the same traversal direction: not consistently oriented
    with pytest.raises(ValueError, match="inconsistent orientation"):
        ShellMechanics._pair(rec)


@pytest.mark.mpi(2, 3)
def test_mass_is_density_times_thickness_times_area_and_gravity_is_exact(assert_all):
    from vnode_dolfinx.dynamics import Gravity, PaperNewmark

    body = make()
    sys = ShellMechanics(body, MAT, SHELL, loads=[Gravity((0.0, 0.0, -9.81))])
    area = float(body.material_volume())
    total = sys.gsum(sys.mass[: sys.n_owned].sum())
    integ = PaperNewmark()
    dt = integ.suggested_dt(sys)
    for _ in range(5):
        integ.step(sys, dt)
    t = sys.t
    err = np.abs(sys.arr(sys.u)[: sys.n_owned] - [0, 0, -0.5 * 9.81 * t * t]).max(initial=0.0)
    err = sys.comm.allreduce(float(err), op=MPI.MAX)
    ok = abs(total - MAT.density * SHELL.thickness * area) < 1e-10 * total and err < 1e-12
    assert_all(ok, f"{total} vs {MAT.density * SHELL.thickness * area}, free fall {err}")


@pytest.mark.mpi(2, 3)
def test_bending_plasticity_keeps_a_fold_through_a_cut(assert_all):
    body = make(curved=False, n=6)
    sys = ShellMechanics(body, MAT, ShellModel(0.02, bending_yield=0.05))
    X = sys.kin.X
    # fold the sheet about x = 0.5 by 0.6 rad (rigid halves)
    a = 0.6
    right = X[:, 0] > 0.5
    u = np.zeros_like(X)
    dx = X[right, 0] - 0.5
    u[right, 0] = 0.5 + dx * np.cos(a) - X[right, 0]
    u[right, 2] = dx * np.sin(a)
    sys.arr(sys.u)[:] = u
    e_before = sys.energy().strain
    yielded = sys.plastic_update(u)
    e_after = sys.energy().strain
    rest_max = sys.comm.allreduce(float(np.abs(sys.hinges.rest).max(initial=0.0)), op=MPI.MAX)
    # a cut elsewhere rebuilds the hinges: the fold's plastic rest angles survive
    tr = body.cut_plane((0.0, 0.2 + 0.01, 0.0), (0.1, 1.0, 0.0))
    sys.on_topology_change(tr)
    rest_after = sys.comm.allreduce(float(np.abs(sys.hinges.rest).max(initial=0.0)), op=MPI.MAX)
    ok = yielded > 0 and e_after < 0.1 * e_before
    ok &= abs(rest_max - (a - 0.05)) < 1e-9 and abs(rest_after - rest_max) < 1e-12
    assert_all(ok, f"{yielded} {e_before} {e_after} {rest_max} {rest_after}")


@pytest.mark.mpi(2, 3)
def test_bending_damping_dissipates_only_bending(assert_all):
    sys = ShellMechanics(make(), MAT, ShellModel(0.02, bending_damping=0.3))
    X = sys.kin.X
    sys.internal_force(np.zeros_like(X), tangent=True)
    w = np.cross([0.2, 1.0, -0.3], X - 0.5) + np.array([1.0, 2.0, 3.0])  # rigid velocity
    rigid = owned_dot(sys, w, sys.extra_damping_force(w))
    v = field(X)
    bend = owned_dot(sys, v, sys.extra_damping_force(v))
    ratio = (sys.norm(w) / sys.norm(v)) ** 2  # compare at equal speeds
    assert_all(abs(rigid) < 1e-10 * bend * ratio and bend > 0, f"{rigid} {bend}")


@pytest.mark.mpi(2, 3)
def test_membrane_cauchy_stress_is_in_plane(assert_all):
    sys = ShellMechanics(make(curved=False), NeoHookean(E=1e5, nu=0.0), SHELL)
    X = sys.kin.X
    sys.arr(sys.u)[:] = np.column_stack([0.1 * X[:, 0], 0 * X[:, 0], 0 * X[:, 0]])
    s = sys.cauchy_stress()
    ok = s.shape == (len(sys.kin.dofs), 3, 3)
    ok &= bool((s[:, 0, 0] > 0).all()) and np.abs(s[:, 2, :]).max(initial=0) < 1e-9
    ok &= np.allclose(s, np.swapaxes(s, 1, 2))
    assert_all(ok, f"{s[:1]}")


# ------------------------------------------------------------------ bad input
def test_zero_or_negative_thickness_and_bad_parameters():
    for h in (0.0, -0.1, np.nan, "1"):
        with pytest.raises(ValueError, match="thickness"):
            ShellModel(h)
    with pytest.raises(ValueError, match="bending_stiffness"):
        ShellModel(0.1, bending_stiffness=-1.0)
    with pytest.raises(ValueError, match="bending_damping"):
        ShellModel(0.1, bending_damping=-1.0)
    with pytest.raises(ValueError, match="bending_yield"):
        ShellModel(0.1, bending_yield=0.0)


@pytest.mark.mpi(2, 3)
def test_bad_input_is_rejected_on_every_rank(assert_all):
    comm = MPI.COMM_WORLD
    cases = []
    # a non-manifold surface: an edge shared by 3 triangles
    x = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1.0]])
    c = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    try:
        CutBody.from_arrays(comm, x, c)
        cases.append("non-manifold accepted")
    except ValueError as e:
        if "non-manifold" not in str(e) and "shared by 3 cells" not in str(e):
            cases.append(str(e))
    # inconsistent orientation: one triangle of a sheet flipped
    body = CutBody.from_arrays(comm, *flipped_sheet())
    for name, call, match in [
        ("orientation", lambda: ShellMechanics(body, MAT, SHELL), "inconsistent orientation"),
        (
            "volume mesh",
            lambda: ShellMechanics(CutBody.from_arrays(comm, *box_simplices((2, 2))), MAT, SHELL),
            "tdim 2, gdim 3",
        ),
        (
            "material",
            lambda: ShellMechanics(make(), LinearElastic(E=1.0, nu=0.3), SHELL),
            "DiagonalizedMaterial",
        ),
        (
            "plasticity",
            lambda: ShellMechanics(make(), MAT, SHELL, plasticity=HenckyPlasticity(1e3)),
            "bending_yield",
        ),
        ("model", lambda: ShellMechanics(make(), MAT, 0.01), "ShellModel"),
        ("grips", lambda: ShellMechanics(make(), MAT, SHELL, grips=[object()]), "Grip"),
    ]:
        try:
            call()
            cases.append(f"{name} accepted")
        except ValueError as e:
            if match not in str(e):
                cases.append(f"{name}: {e}")
    assert_all(not cases, "; ".join(cases))


def flipped_sheet(cell=5):
    x, c = meshgen.sheet_triangles(4)
    c = c.copy()
    c[cell] = c[cell][[1, 0, 2]]
    return x, c


def test_orientation_check_names_the_edge_and_cells():
    x, c = flipped_sheet(5)
    body = CutBody.from_arrays(MPI.COMM_SELF, x, c)
    with pytest.raises(
        ValueError,
        match=r"triangles (\d+) and (\d+) traverse their common edge "
        r"\[\d+, \d+\] in the same direction",
    ) as info:
        ShellMechanics(body, MAT, SHELL)
    named = info.value.args[0].split("traverse")[0]
    assert "5" in named.replace("triangles", "").split()
    good = CutBody.from_arrays(MPI.COMM_SELF, *meshgen.sheet_triangles(4))
    assert ShellMechanics(good, MAT, SHELL).num_hinges == 4 * 3 * 2 + 16


@pytest.mark.mpi(2)
def test_component_grips_are_rejected_for_shells():
    """Shell grips hold whole nodes; a component subset is an error, not ignored."""
    roller = Grip(lambda X: X[:, 0] < 1e-9, components=(2,))
    with pytest.raises(ValueError, match=r"grip 0: components=\(2,\): a shell grip holds"):
        ShellMechanics(make(), MAT, SHELL, grips=[roller])
