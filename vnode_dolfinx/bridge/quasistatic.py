"""Quasi-static linear elasticity on a cut body, with PETSc (CG + GAMG or hypre).

Weak form on the simulation mesh (replicas of cut cells included): find ``u`` with

.. math::

    \\int_\\Omega w\\, \\sigma(u) : \\varepsilon(v)\\, dx
      = \\int_\\Omega w\\, f \\cdot v\\, dx + \\int_{\\Gamma_N} t \\cdot v\\, ds

for all ``v`` vanishing on the grips. The DG0 weight ``w`` is the replica's material
volume fraction clamped below by ``floor`` (``weighting="fraction"``: for P1 the
strain is constant per cell, so this integrates the embedded material exactly up to
the floor) or 1 (``weighting="full"``: the paper's rule, every replica a full
element).

Fragments that no grip holds float free: their rigid motions make the stiffness
singular. Those modes (3 in 2D, 6 in 3D per free fragment) are handed to PETSc as
the null space; the load's component along them (an unbalanced load, which a
quasi-static free body cannot carry) is removed and reported, and CG returns the
solution orthogonal to them.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.fem
import dolfinx.mesh
import ufl

from vnode_dolfinx import _compat
from vnode_dolfinx._log import get_logger, timed

from ._mpi import raise_on_all
from .boundary import traction_load
from .cutbody import CutBody
from .elasticity import rigid_body_modes

__all__ = [
    "Grip",
    "Traction",
    "QuasiStaticResult",
    "fragment_modes",
    "lame",
    "real_node_dofs",
    "solve_quasistatic",
]

_log = get_logger(__name__)
_count = itertools.count()


def lame(E: float, nu: float, plane_stress: bool = False) -> tuple[float, float]:
    """Lamé parameters ``(mu, lambda)``; 2D uses plane strain unless ``plane_stress``."""
    if not (np.isfinite(E) and E > 0):
        raise ValueError(f"Young's modulus E must be positive, got {float(E)!r}")
    if not (-1.0 < nu < 0.5):
        raise ValueError(f"Poisson's ratio nu must lie in (-1, 0.5), got {float(nu)!r}")
    mu = E / (2 * (1 + nu))
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    if plane_stress:
        lam = 2 * mu * lam / (lam + 2 * mu)
    return mu, lam


@dataclass(frozen=True)
class Grip:
    """A kinematic (Dirichlet) condition on the real nodes of a region.

    Attributes:
        where: ``x (n, gdim) -> (n,) bool`` on rest positions.
        displacement: ``(gdim,)`` prescribed displacement, or a callable
            ``x (n, gdim) -> (n, gdim)``.
    """

    where: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.bool_]]
    displacement: npt.ArrayLike | Callable = 0.0


@dataclass(frozen=True)
class Traction:
    """A surface load on the material part of the parent boundary.

    Only the material of each replica is loaded (:func:`~.boundary.traction_load`):
    a piece that a cut has separated from the loaded face carries none of it, and a
    partly material facet carries exactly its material area's share.

    Attributes:
        where: dolfinx locator ``x (3, n) -> (n,) bool``: the parent facets whose
            vertices are all marked are loaded.
        value: ``(gdim,)`` traction [Pa], or a callable ``X (n, gdim) -> (n, gdim)`` of
            rest positions (integrated exactly when linear in ``X``).
    """

    where: Callable
    value: npt.ArrayLike


@dataclass
class QuasiStaticResult:
    """Result of :func:`solve_quasistatic` (scalars are global, equal on all ranks).

    Attributes:
        u: P1 vector displacement on ``body.mesh``.
        iterations: Krylov iterations.
        energy: strain energy ``0.5 a(u, u)``.
        num_dofs: global number of unknowns.
        free_fragments: ids of fragments no grip holds.
        unbalanced_load: norm of the load removed along the free rigid modes.
        timings: wall time per stage on this rank [s].
    """

    u: dolfinx.fem.Function
    iterations: int
    energy: float
    num_dofs: int
    free_fragments: list[int]
    unbalanced_load: float
    timings: dict[str, float] = field(default_factory=dict)


def _weight(body: CutBody, weighting: str, floor: float) -> dolfinx.fem.Function:
    if weighting == "full":
        w = body.volume_fraction()
        w.x.array[:] = 1.0
        return w
    if weighting != "fraction":
        raise ValueError(f"weighting must be 'fraction' or 'full', got {weighting!r}")
    w = body.volume_fraction()
    w.x.array[:] = np.maximum(w.x.array, floor)
    return w


def real_node_dofs(body: CutBody, V) -> npt.NDArray[np.bool_]:
    """``(num_local_dof_blocks,)`` True where the dof belongs to a real (material)
    node; grips act on these only."""
    return body.numbering.real_dof_mask(V)


def solve_quasistatic(
    body: CutBody,
    E: float,
    nu: float,
    grips: Sequence[Grip],
    *,
    tractions: Sequence[Traction] = (),
    body_force: npt.ArrayLike | None = None,
    weighting: str = "fraction",
    floor: float = 1e-3,
    plane_stress: bool = False,
    pc: str = "gamg",
    rtol: float = 1e-10,
    max_it: int = 1000,
    augment: Callable | None = None,
) -> QuasiStaticResult:
    """Solve linear elasticity on the current simulation mesh of a cut body.

    Args:
        body: the cut body.
        E, nu: Young's modulus [Pa] and Poisson's ratio.
        grips: kinematic conditions on real nodes.
        tractions: surface loads.
        body_force: ``(gdim,)`` force per unit volume [N/m^3].
        weighting: ``"fraction"`` (default) or ``"full"`` (see the module docstring).
        floor: lower bound of the weight (keeps CG + AMG convergent; REFERENCE.md
            section 4 measured a breakdown at fractions of 1e-6 without it).
        plane_stress: 2D only.
        pc: ``"gamg"`` (default), ``"hypre"`` or ``"lu"`` (direct, MUMPS).
        rtol: relative tolerance of CG.
        max_it: iteration limit.
        augment: optional hook ``augment(V, A, b, null_vectors) -> (A', b',
            null_vectors', finish)`` that extends the assembled system with further
            unknowns (appended after the P1 ones, e.g. crack-tip enrichment); it owns
            (destroys) its inputs, and ``finish(x', u) -> energy`` writes the P1 part
            of the solution into ``u``.

    Raises:
        ValueError: bad parameters, on every rank, before anything is built.
        RuntimeError: on every rank if the solver does not converge.
    """
    comm = body.comm
    err = None
    try:
        mu, lam = lame(E, nu, plane_stress)
        if not (0 < floor <= 1):
            raise ValueError(f"floor must lie in (0, 1], got {floor!r}")
        if pc not in ("gamg", "hypre", "lu"):
            raise ValueError(f"pc must be 'gamg', 'hypre' or 'lu', got {pc!r}")
    except ValueError as e:
        err = e
    raise_on_all(comm, err)
    timings: dict[str, float] = {}
    msh = body.mesh
    gdim = msh.geometry.dim
    V = _compat.vector_function_space(msh)
    w = _weight(body, weighting, floor)

    def eps(v):
        return ufl.sym(ufl.grad(v))

    def sigma(v):
        return 2 * mu * eps(v) + lam * ufl.tr(eps(v)) * ufl.Identity(gdim)

    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    a = w * ufl.inner(sigma(u), eps(v)) * ufl.dx
    zero = dolfinx.fem.Constant(msh, np.zeros(gdim, dtype=_compat.ScalarType))
    L = ufl.inner(zero, v) * ufl.dx
    if body_force is not None:
        f = dolfinx.fem.Constant(msh, np.asarray(body_force, dtype=_compat.ScalarType))
        L = L + w * ufl.inner(f, v) * ufl.dx
    # Grips on real nodes.
    xg = V.tabulate_dof_coordinates()[:, :gdim]
    real = real_node_dofs(body, V)
    bcs = []
    held = np.zeros(len(xg), dtype=bool)
    for g in grips:
        sel = np.flatnonzero(real & np.asarray(g.where(xg), dtype=bool))
        held[sel] = True
        ubc = dolfinx.fem.Function(V)
        disp = (
            g.displacement(xg)
            if callable(g.displacement)
            else np.broadcast_to(np.asarray(g.displacement, dtype=float), (len(xg), gdim))
        )
        ubc.x.array[:] = np.asarray(disp, dtype=float).reshape(-1)
        bcs.append(dolfinx.fem.dirichletbc(ubc, sel.astype(np.int32)))

    # Free fragments: no held dof.
    labels, nfrag = body.fragment_labels()
    dofs = _compat.dofmap_array(V)
    dof_frag = np.full(len(xg), -1, dtype=np.int64)
    dof_frag[dofs.ravel()] = np.repeat(labels, dofs.shape[1])
    held_frag = np.zeros(nfrag, dtype=bool)
    held_frag[dof_frag[held]] = True
    held_frag = comm.allreduce(held_frag.astype(np.int64), op=MPI.SUM) > 0
    free = np.flatnonzero(~held_frag)

    with timed("vnode: quasistatic assemble", _log) as t:
        fp = _compat.fem_petsc()
        af, Lf = _compat.form(a), _compat.form(L)
        A = fp.assemble_matrix(af, bcs=bcs)
        A.assemble()
        b = fp.assemble_vector(Lf)
        _compat.apply_lifting(b, [af], bcs=[bcs])
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        n_own = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
        for tr in tractions:
            b.array[:] += traction_load(body, V, tr.value, tr.where).x.array[:n_own]
        _compat.set_bc(b, bcs)
    timings["assemble"] = t.seconds

    near = rigid_body_modes(V)
    A.setNearNullSpace(PETSc.NullSpace().create(vectors=near, comm=comm))
    null_vecs = fragment_modes(V, dof_frag, free, comm)
    finish = None
    if augment is not None:
        A, b, null_vecs, finish = augment(V, A, b, null_vecs)
    ns = None
    unbalanced = 0.0
    if null_vecs:
        ns = PETSc.NullSpace().create(vectors=null_vecs, comm=comm)
        A.setNullSpace(ns)
        before = b.norm()
        ns.remove(b)
        unbalanced = float(np.sqrt(max(before**2 - b.norm() ** 2, 0.0)))

    ksp = PETSc.KSP().create(comm)
    prefix = f"vnode_qs_{next(_count)}_"
    ksp.setOptionsPrefix(prefix)
    opts = PETSc.Options()
    if pc == "lu":
        settings = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        if null_vecs:
            settings.update({"mat_mumps_icntl_24": 1, "mat_mumps_icntl_25": 0})
    else:
        settings = {"ksp_type": "cg", "ksp_rtol": rtol, "ksp_atol": 0.0, "ksp_max_it": max_it}
        if pc == "gamg":
            settings.update(
                {
                    "pc_type": "gamg",
                    "pc_gamg_type": "agg",
                    "mg_levels_ksp_type": "chebyshev",
                    "mg_levels_pc_type": "jacobi",
                    **(
                        {"mg_coarse_pc_type": "svd", "mg_coarse_sub_pc_type": "svd"}
                        if null_vecs
                        else {}
                    ),
                }
            )
        else:
            settings.update({"pc_type": "hypre", "pc_hypre_type": "boomeramg"})
    for key, val in settings.items():
        opts[prefix + key] = val
    ksp.setFromOptions()
    for key in settings:
        del opts[prefix + key]
    ksp.setOperators(A)
    uh = dolfinx.fem.Function(V, name="displacement")
    with timed("vnode: quasistatic solve", _log) as t:
        x = _compat.petsc_vec(uh) if finish is None else A.createVecRight()
        ksp.solve(b, x)
        if ns is not None:
            ns.remove(x)
        if finish is not None:
            energy = finish(x, uh)
            x.destroy()
        uh.x.scatter_forward()
    timings["solve"] = t.seconds
    reason, its = ksp.getConvergedReason(), ksp.getIterationNumber()
    if reason < 0:
        raise RuntimeError(
            f"the elasticity solver did not converge (reason {reason}, {its} iterations)"
        )
    if finish is None:
        energy_form = _compat.form(0.5 * w * ufl.inner(sigma(uh), eps(uh)) * ufl.dx)
        energy = comm.allreduce(dolfinx.fem.assemble_scalar(energy_form), op=MPI.SUM)
    ndofs = V.dofmap.index_map.size_global * V.dofmap.index_map_bs
    for obj in (ksp, A, b, *near, *null_vecs):
        obj.destroy()
    return QuasiStaticResult(
        u=uh,
        iterations=int(its),
        energy=float(energy),
        num_dofs=ndofs,
        free_fragments=free.tolist(),
        unbalanced_load=unbalanced,
        timings=timings,
    )


def fragment_modes(V, dof_frag, free, comm) -> list:
    """Orthonormal rigid modes of the free fragments (collective).

    Args:
        V: P1 vector space (block size 2 or 3).
        dof_frag: ``(num_local_blocks,)`` global fragment label of each dof block.
        free: global labels of the fragments no grip holds.
        comm: the communicator.

    Returns:
        PETSc vectors (owned dofs), orthonormal within each fragment (fragments are
        disjoint, so all of them together are orthonormal); the caller destroys them.
    """
    if len(free) == 0:
        return []
    im = V.dofmap.index_map
    bs = V.dofmap.index_map_bs
    n = im.size_local
    x = V.tabulate_dof_coordinates()[:n]
    fr = dof_frag[:n]
    vecs = []
    rot = [(0, 1)] if bs == 2 else [(0, 1), (1, 2), (2, 0)]
    for f in free:
        m = fr == f
        cols = []
        for d in range(bs):
            c = np.zeros((n, bs))
            c[m, d] = 1.0
            cols.append(c)
        # rotations about the fragment's centroid (better conditioned)
        cnt = comm.allreduce(int(m.sum()), op=MPI.SUM)
        cen = comm.allreduce(x[m].sum(axis=0), op=MPI.SUM) / max(cnt, 1)
        xc = x - cen
        for i, j in rot:
            c = np.zeros((n, bs))
            c[m, i] = -xc[m, j]
            c[m, j] = xc[m, i]
            cols.append(c)
        # modified Gram-Schmidt within the fragment (fragments are disjoint)
        group = []
        for c in cols:
            vec = PETSc.Vec().createMPI((n * bs, im.size_global * bs), bsize=bs, comm=comm)
            vec.array[:] = c.ravel()
            for u in group:
                vec.axpy(-vec.dot(u), u)
            nv = vec.norm()
            if nv > 1e-12:
                vec.scale(1.0 / nv)
                group.append(vec)
            else:
                vec.destroy()
        vecs.extend(group)
    return vecs
