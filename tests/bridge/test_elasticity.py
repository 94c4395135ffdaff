"""The elasticity slice gives the same answer on any number of ranks."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge import elasticity, meshes, nullspace
from vnode_dolfinx.bridge.quasistatic import Grip, QuasiStaticElasticity, solve_quasistatic

# Small meshes: the whole suite runs on 2 cores under mpirun -n 3 too.
_CASES = {
    "2d": dict(n=(16, 4), upper=(2.0, 0.5)),
    "3d": dict(n=(8, 2, 2), upper=(2.0, 0.5, 0.5)),
}


def _solve(comm, case, load_factor=1.0):
    x, cells = meshes.box_simplices(**_CASES[case])
    msh = meshes.mesh_from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    return elasticity.solve_elasticity(msh, load_factor=load_factor)


def _rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("case", sorted(_CASES))
def test_same_result_on_any_number_of_ranks(comm, assert_all, case):
    """COMM_WORLD result == the serial result each rank computes on COMM_SELF."""
    par = _solve(comm, case)
    ser = _solve(MPI.COMM_SELF, case)
    assert_all(par.num_dofs == ser.num_dofs, "dof count")
    assert_all(
        _rel(par.energy, ser.energy) < 1e-10, f"energy {par.energy!r} vs serial {ser.energy!r}"
    )
    assert_all(
        _rel(par.max_displacement, ser.max_displacement) < 1e-10,
        f"max |u| {par.max_displacement!r} vs serial {ser.max_displacement!r}",
    )
    # Same numbers on every rank.
    values = comm.allgather((par.energy, par.max_displacement))
    assert_all(all(v == values[0] for v in values), "ranks disagree")


@pytest.mark.mpi(2, 3)
def test_regression_and_clapeyron(comm, assert_all):
    """Strain energy = half the work of the load (Clapeyron); linear in the load squared."""
    import dolfinx.fem
    import ufl

    from vnode_dolfinx import _compat

    x, cells = meshes.box_simplices(**_CASES["3d"])
    msh = meshes.mesh_from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    problem = elasticity.LinearElasticity(msh)
    sol = problem.solve(1.0)
    p = problem.params
    f = dolfinx.fem.Constant(msh, _compat.ScalarType((0.0, 0.0, -p.density * p.gravity)))
    work = comm.allreduce(
        dolfinx.fem.assemble_scalar(_compat.form(ufl.inner(f, sol.uh) * ufl.dx)), op=MPI.SUM
    )
    assert_all(_rel(sol.energy, 0.5 * work) < 1e-9, f"{sol.energy} vs {0.5 * work}")
    half = problem.solve(0.5)
    assert_all(_rel(half.energy, 0.25 * sol.energy) < 1e-9, "energy ~ load^2")
    # Regression against the value of the first implementation (both stacks agree).
    assert_all(_rel(sol.energy, 53.7396151370) < 1e-8, f"energy {sol.energy!r}")
    assert_all(
        _rel(sol.max_displacement, 5.32113039357e-02) < 1e-8, f"max |u| {sol.max_displacement!r}"
    )


def test_rigid_body_modes_orthonormal_and_in_kernel(comm):
    from vnode_dolfinx import _compat

    x, cells = meshes.box_simplices((2, 2, 2))
    msh = meshes.mesh_from_arrays(MPI.COMM_SELF, x, cells)
    problem = elasticity.LinearElasticity(msh)
    modes = nullspace.rigid_body_modes(problem.V)
    assert len(modes) == 6
    gram = np.array([[a.dot(b) for b in modes] for a in modes])
    np.testing.assert_allclose(gram, np.eye(6), atol=1e-12)
    # The unconstrained stiffness annihilates rigid motions.
    fp = _compat.fem_petsc()
    K = fp.assemble_matrix(problem.a)
    K.assemble()
    y = K.createVecLeft()
    for m in modes:
        K.mult(m, y)
        assert y.norm() < 1e-8 * K.norm()


def test_no_clamped_face_raises():
    x, cells = meshes.box_simplices((2, 2))
    msh = meshes.mesh_from_arrays(MPI.COMM_SELF, x, cells)
    with pytest.raises(ValueError, match="clamp_axis must be in 0..1"):
        elasticity.LinearElasticity(msh, elasticity.ElasticityParameters(clamp_axis=5))


_BAD_MATERIALS = [
    (-1.0e7, 0.3, r"E \(Young's modulus\)"),
    (0.0, 0.3, r"E \(Young's modulus\)"),
    (float("nan"), 0.3, r"E \(Young's modulus\)"),
    (1.0e7, 0.5, r"nu \(Poisson's ratio\)"),
    (1.0e7, 0.6, r"nu \(Poisson's ratio\)"),
    (1.0e7, -1.0, r"nu \(Poisson's ratio\)"),
]


@pytest.mark.parametrize("E, nu, match", _BAD_MATERIALS)
def test_elasticity_parameters_reject_meaningless_materials_up_front(E, nu, match):
    with pytest.raises(ValueError, match=match):
        elasticity.ElasticityParameters(E=E, nu=nu)


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("E, nu, match", _BAD_MATERIALS)
def test_every_elasticity_entry_point_names_a_bad_E_or_nu(comm, assert_all, E, nu, match):
    x, cells = meshes.box_simplices(**_CASES["2d"])
    msh = meshes.mesh_from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    clamp = Grip(lambda X: X[:, 0] < 1e-9)
    with pytest.raises(ValueError, match=match):
        QuasiStaticElasticity(msh, E, nu, [clamp])
    with pytest.raises(ValueError, match=match):
        solve_quasistatic(msh, E, nu, [clamp])
