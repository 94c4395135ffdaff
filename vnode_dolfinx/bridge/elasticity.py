"""Linear elasticity on a dolfinx mesh: the first end-to-end slice of the bridge.

Strong form, for the displacement :math:`u` on the body :math:`\\Omega`:

.. math::

    -\\nabla \\cdot \\sigma(u) = \\rho g \\quad \\text{in } \\Omega, \\qquad
    \\sigma(u) = 2 \\mu \\varepsilon(u) + \\lambda \\operatorname{tr}\\varepsilon(u) I, \\qquad
    \\varepsilon(u) = \\tfrac12 (\\nabla u + \\nabla u^T),

with :math:`u = 0` on the clamped face (the face :math:`x_0 = \\min x_0` by default)
and traction-free elsewhere. Weak form: find :math:`u \\in V` with
:math:`a(u, v) = \\int_\\Omega \\sigma(u) : \\varepsilon(v) \\, dx = \\int_\\Omega \\rho g
\\cdot v \\, dx = L(v)` for all :math:`v`. P1 (vector) elements; 2D is plane strain.

The system is solved with PETSc CG preconditioned by GAMG, with the rigid body
modes as near-nullspace. The matrix and preconditioner are built once; each
:meth:`LinearElasticity.solve` reassembles only the right-hand side, so load steps
are cheap.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np

import dolfinx
import dolfinx.fem
import dolfinx.mesh
import ufl

from vnode_dolfinx import _compat
from vnode_dolfinx._log import get_logger, timed

__all__ = [
    "ElasticityParameters",
    "ElasticitySolution",
    "LinearElasticity",
    "rigid_body_modes",
    "solve_elasticity",
]

_log = get_logger(__name__)
_solver_count = itertools.count()


@dataclass(frozen=True)
class ElasticityParameters:
    """Material, load and solver parameters (SI units).

    Attributes:
        E: Young's modulus [Pa].
        nu: Poisson's ratio [-].
        density: Mass density [kg/m^3].
        gravity: Gravitational acceleration, acting along ``-e_{gdim-1}`` [m/s^2].
        clamp_axis: The face ``x[clamp_axis] == min`` is clamped.
        rtol: Relative residual tolerance of CG.
        max_it: Iteration limit of CG.
    """

    E: float = 1.0e7
    nu: float = 0.3
    density: float = 1000.0
    gravity: float = 9.81
    clamp_axis: int = 0
    rtol: float = 1.0e-12
    max_it: int = 500

    @property
    def lame(self) -> tuple[float, float]:
        """Lamé parameters ``(mu, lambda)`` [Pa]."""
        mu = self.E / (2.0 * (1.0 + self.nu))
        lmbda = self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))
        return mu, lmbda


@dataclass
class ElasticitySolution:
    """Result of one solve; every scalar is global (the same on all ranks).

    Attributes:
        uh: Displacement, P1 vector Function [m].
        energy: Strain energy ``0.5 * a(u, u)`` [J].
        max_displacement: Largest nodal displacement magnitude [m].
        iterations: CG iterations.
        num_dofs: Global number of degrees of freedom.
        timings: Wall time per stage on this rank [s].
    """

    uh: dolfinx.fem.Function
    energy: float
    max_displacement: float
    iterations: int
    num_dofs: int
    timings: dict[str, float] = field(default_factory=dict)


def rigid_body_modes(V: dolfinx.fem.FunctionSpace) -> list[PETSc.Vec]:
    """Orthonormal rigid body modes of a P1 vector space (owned dofs).

    Args:
        V: Blocked P1 space with block size ``gdim`` (2 or 3).

    Returns:
        3 (2D) or 6 (3D) PETSc vectors, orthonormal in the Euclidean inner product:
        translations, then rotations about the coordinate axes.
    """
    index_map = V.dofmap.index_map
    bs = V.dofmap.index_map_bs
    n_owned = index_map.size_local
    x = V.tabulate_dof_coordinates()[:n_owned]
    modes = []
    for d in range(bs):
        m = np.zeros((n_owned, bs))
        m[:, d] = 1.0
        modes.append(m)
    rotations = [(0, 1)] if bs == 2 else [(0, 1), (1, 2), (2, 0)]
    for i, j in rotations:
        m = np.zeros((n_owned, bs))
        m[:, i] = -x[:, j]
        m[:, j] = x[:, i]
        modes.append(m)
    vecs = []
    for m in modes:
        vec = PETSc.Vec().createMPI(
            (n_owned * bs, index_map.size_global * bs), bsize=bs, comm=V.mesh.comm
        )
        vec.array[:] = m.ravel()
        vecs.append(vec)
    # Modified Gram-Schmidt (collective dots).
    for i, v in enumerate(vecs):
        for w in vecs[:i]:
            v.axpy(-v.dot(w), w)
        v.scale(1.0 / v.norm())
    return vecs


class LinearElasticity:
    """Linear elasticity under gravity, clamped on one face; CG + GAMG.

    Args:
        msh: Triangle (2D, plane strain) or tetrahedron (3D) mesh.
        params: Material, load and solver parameters.

    Collective on ``msh.comm``.
    """

    def __init__(self, msh: dolfinx.mesh.Mesh, params: ElasticityParameters | None = None):
        self.msh = msh
        self.params = params = params or ElasticityParameters()
        self.timings: dict[str, float] = {}
        comm = msh.comm
        gdim = msh.geometry.dim
        tdim = msh.topology.dim
        if tdim != gdim:
            raise ValueError(f"need a volume mesh (tdim == gdim), got tdim {tdim}, gdim {gdim}")
        self.V = V = _compat.vector_function_space(msh)
        mu, lmbda = params.lame

        def eps(w):
            return ufl.sym(ufl.grad(w))

        def sigma(w):
            return 2.0 * mu * eps(w) + lmbda * ufl.tr(eps(w)) * ufl.Identity(gdim)

        u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        g = np.zeros(gdim, dtype=_compat.ScalarType)
        g[gdim - 1] = -params.density * params.gravity
        self._body_force = dolfinx.fem.Constant(msh, g)
        self._load_factor = dolfinx.fem.Constant(msh, _compat.ScalarType(1.0))
        self.uh = dolfinx.fem.Function(V, name="displacement")

        # Clamp the face x[axis] == min over all ranks.
        axis = params.clamp_axis
        if not 0 <= axis < gdim:
            raise ValueError(f"clamp_axis must be in 0..{gdim - 1}, got {axis}")
        x = msh.geometry.x
        local_min = x[:, axis].min() if len(x) else np.inf
        xmin = comm.allreduce(local_min, op=MPI.MIN)
        extent = comm.allreduce(np.ptp(x[:, axis]) if len(x) else 0.0, op=MPI.MAX)
        tol = 1e-10 * max(extent, 1.0)
        msh.topology.create_connectivity(tdim - 1, tdim)
        facets = dolfinx.mesh.locate_entities_boundary(
            msh, tdim - 1, lambda p: np.abs(p[axis] - xmin) < tol
        )
        dofs = dolfinx.fem.locate_dofs_topological(V, tdim - 1, facets)
        zero = np.zeros(gdim, dtype=_compat.ScalarType)
        self.bcs = [dolfinx.fem.dirichletbc(zero, dofs, V)]
        n_clamped = comm.allreduce(len(facets), op=MPI.SUM)
        if n_clamped == 0:
            raise ValueError(f"no boundary facet at x[{axis}] = {xmin}: nothing is clamped")

        with timed("vnode: elasticity forms", _log) as t:
            self.a = _compat.form(ufl.inner(sigma(u), eps(v)) * ufl.dx)
            self.L = _compat.form(self._load_factor * ufl.inner(self._body_force, v) * ufl.dx)
            self._energy = _compat.form(0.5 * ufl.inner(sigma(self.uh), eps(self.uh)) * ufl.dx)
        self.timings["forms"] = t.seconds

        fp = _compat.fem_petsc()
        with timed("vnode: elasticity assemble matrix", _log) as t:
            A = fp.assemble_matrix(self.a, bcs=self.bcs)
            A.assemble()
        self.timings["assemble_matrix"] = t.seconds
        self.A = A
        self._modes = rigid_body_modes(V)
        A.setNearNullSpace(PETSc.NullSpace().create(vectors=self._modes, comm=comm))

        self.ksp = ksp = PETSc.KSP().create(comm)
        prefix = f"vnode_elasticity_{next(_solver_count)}_"
        ksp.setOptionsPrefix(prefix)
        opts = PETSc.Options()
        for key, value in {
            "ksp_type": "cg",
            "ksp_rtol": params.rtol,
            "ksp_atol": 0.0,
            "ksp_max_it": params.max_it,
            "pc_type": "gamg",
            "pc_gamg_type": "agg",
            "mg_levels_ksp_type": "chebyshev",
            "mg_levels_pc_type": "jacobi",
        }.items():
            opts[prefix + key] = value
        ksp.setFromOptions()
        for key in list(opts.getAll()):
            if key.startswith(prefix):
                del opts[key]
        ksp.setOperators(A)
        with timed("vnode: elasticity GAMG setup", _log) as t:
            ksp.setUp()
        self.timings["pc_setup"] = t.seconds
        self.b = _compat.create_petsc_vector(V)

    @property
    def num_dofs(self) -> int:
        """Global number of degrees of freedom."""
        return self.V.dofmap.index_map.size_global * self.V.dofmap.index_map_bs

    def solve(self, load_factor: float = 1.0) -> ElasticitySolution:
        """Solve for the displacement under ``load_factor`` times gravity (collective).

        Args:
            load_factor: Scale of the body force.

        Returns:
            The solution; ``uh`` is this object's Function, overwritten by the next
            solve (copy it to keep it).

        Raises:
            RuntimeError: On every rank, when CG does not converge.
        """
        fp = _compat.fem_petsc()
        comm = self.msh.comm
        self._load_factor.value = load_factor
        timings = dict(self.timings)
        with timed("vnode: elasticity assemble vector", _log) as t:
            b = self.b
            with b.localForm() as b_local:
                b_local.set(0.0)
            fp.assemble_vector(b, self.L)
            _compat.apply_lifting(b, [self.a], bcs=[self.bcs])
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            _compat.set_bc(b, self.bcs)
        timings["assemble_vector"] = t.seconds
        with timed("vnode: elasticity solve", _log) as t:
            x = _compat.petsc_vec(self.uh)
            self.ksp.solve(b, x)
            self.uh.x.scatter_forward()
        timings["solve"] = t.seconds
        reason = self.ksp.getConvergedReason()
        its = self.ksp.getIterationNumber()
        if reason < 0:
            raise RuntimeError(
                f"CG+GAMG did not converge (reason {reason}, {its} iterations, "
                f"residual {self.ksp.getResidualNorm():.3e})"
            )
        energy = comm.allreduce(dolfinx.fem.assemble_scalar(self._energy), op=MPI.SUM)
        bs = self.V.dofmap.index_map_bs
        n_owned = self.V.dofmap.index_map.size_local
        u_owned = self.uh.x.array[: n_owned * bs].reshape(-1, bs)
        local_max = np.linalg.norm(u_owned, axis=1).max() if n_owned else 0.0
        max_u = comm.allreduce(local_max, op=MPI.MAX)
        _log.info(
            "elasticity: %d dofs, %d CG iterations, energy %.6e J, max |u| %.6e m",
            self.num_dofs,
            its,
            energy,
            max_u,
        )
        return ElasticitySolution(
            uh=self.uh,
            energy=float(energy),
            max_displacement=float(max_u),
            iterations=int(its),
            num_dofs=self.num_dofs,
            timings=timings,
        )

    def destroy(self) -> None:
        """Free the PETSc objects (optional; garbage collection does it too)."""
        for obj in (self.ksp, self.A, self.b, *self._modes):
            obj.destroy()


def solve_elasticity(
    msh: dolfinx.mesh.Mesh, params: ElasticityParameters | None = None, load_factor: float = 1.0
) -> ElasticitySolution:
    """Set up and solve :class:`LinearElasticity` once (collective).

    Args:
        msh: Triangle or tetrahedron mesh.
        params: Parameters (default :class:`ElasticityParameters`).
        load_factor: Scale of the body force.

    Returns:
        The solution.
    """
    return LinearElasticity(msh, params).solve(load_factor)
