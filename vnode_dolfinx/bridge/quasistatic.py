"""Quasi-static linear elasticity on a cut body, with PETSc (CG + GAMG, hypre or LU).

Weak form on the simulation mesh (replicas of cut cells included): find ``u`` with

.. math::

    \\int_\\Omega w\\, \\sigma(u) : \\varepsilon(v)\\, dx
      = \\int_\\Omega w\\, f \\cdot v\\, dx + \\int_{\\Gamma_N} t \\cdot v\\, ds

for all ``v`` vanishing on the grips. The DG0 weight ``w`` is the replica's material
volume fraction clamped below by ``floor`` (``weighting="fraction"``: for P1 the
strain is constant per cell, so this integrates the embedded material exactly up to
the floor) or 1 (``weighting="full"``: the paper's rule, every replica a full
element). On a plain dolfinx mesh (no cuts) ``w`` is 1 and every node is real.

Fragments that no grip holds float free: their rigid motions make the stiffness
singular. Those modes (3 in 2D, 6 in 3D per free fragment,
:mod:`~vnode_dolfinx.bridge.nullspace`) are handed to PETSc as the null space; the
load's component along them (an unbalanced load, which a quasi-static free body
cannot carry) is removed and reported, and CG returns the solution orthogonal to them.

This is the one linear elasticity solve of the package: :class:`QuasiStaticElasticity`
builds the matrix and preconditioner once and solves for any multiple of the load
(body force, tractions and grip displacements together);
:func:`solve_quasistatic` solves once. :class:`Grip` is the kinematic condition of
the quasi-static solves and of the dynamics alike.
"""

from __future__ import annotations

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
from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.physics.materials import lame_parameters

from .boundary import Traction, traction_load
from .cutbody import CutBody
from .nullspace import (
    dof_fragments,
    elasticity_ksp,
    fragment_rigid_modes,
    free_fragments,
    rigid_body_modes,
)

__all__ = [
    "Grip",
    "GripSelection",
    "QuasiStaticElasticity",
    "QuasiStaticResult",
    "Traction",
    "fixed_grip",
    "grip_components",
    "grip_real_dofs",
    "warn_about_grips",
    "moving_grip",
    "select_grips",
    "solve_quasistatic",
]

_log = get_logger(__name__)


# ------------------------------------------------------------------------ grips
@dataclass(frozen=True)
class Grip:
    """A kinematic (Dirichlet) condition on the *real* nodes of a rest-space region.

    One class for the quasi-static solves and the dynamics. Grips are defined in rest
    space, so after every topology change they are found again on the new mesh: a grip
    survives cuts (virtual copies of a gripped vertex are material of another piece
    and stay free).

    The callable convention: ``where(X)`` and ``displacement(t, X)`` take the rest
    positions ``X (n, gdim)`` of dof blocks (and the time ``t`` [s]; a quasi-static
    solve passes its ``t``, by default 0).

    Attributes:
        where: ``X (n, gdim) -> (n,) bool`` on rest positions.
        displacement: ``(gdim,)`` constant (or a scalar for every component), or a
            callable ``(t, X (n, gdim)) -> (n, gdim)`` [m].
        velocity: ``(gdim,)`` constant velocity added to a constant displacement
            (``u = displacement + velocity t``) [m/s]; ignored for a callable
            displacement.
        components: the held displacement components (e.g. ``(1,)``: a roller that
            holds ``u_y`` and lets ``u_x``, ``u_z`` slide), or None for all of them.
            Components that a grip does not hold keep their dynamics (or, in a
            quasi-static solve, are free).
    """

    where: Callable[[npt.NDArray[np.float64]], npt.ArrayLike]
    displacement: npt.ArrayLike | Callable = 0.0
    velocity: npt.ArrayLike | None = None
    components: tuple[int, ...] | None = None

    def displacement_at(self, t: float, X: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Prescribed displacement ``(n, gdim)`` at time ``t`` of the rest positions
        ``X (n, gdim)``."""
        n, d = X.shape
        if callable(self.displacement):
            return np.asarray(self.displacement(t, X), dtype=np.float64).reshape(n, d)
        u0 = np.broadcast_to(np.asarray(self.displacement, dtype=np.float64), (n, d))
        if self.velocity is None:
            return u0.copy()
        return u0 + t * np.broadcast_to(np.asarray(self.velocity, dtype=np.float64), (n, d))

    def motion(self, t: float, X: npt.NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray]:
        """Prescribed displacement and velocity at time ``t``.

        Args:
            t: time [s].
            X: ``(n, gdim)`` rest positions of the gripped dofs.

        Returns:
            ``(u, v)``, each ``(n, gdim)``; for a callable displacement ``v`` is its
            central difference in time.
        """
        n, d = X.shape
        if callable(self.displacement):
            u = self.displacement_at(t, X)
            h = 1e-6 * max(1.0, abs(t))
            up = self.displacement_at(t + h, X)
            um = self.displacement_at(t - h, X)
            return u, (up - um) / (2 * h)
        u0 = np.broadcast_to(np.asarray(self.displacement, dtype=np.float64), (n, d))
        vel = np.zeros(d) if self.velocity is None else np.asarray(self.velocity, float)
        v = np.broadcast_to(vel, (n, d))
        return u0 + t * v, v.copy()


def grip_components(grip: Grip, gdim: int, index: int = 0) -> tuple[int, ...]:
    """The sorted components that ``grip`` (number ``index``) holds in ``gdim``
    dimensions; ValueError naming the grip for a bad ``components``."""
    if grip.components is None:
        return tuple(range(gdim))
    try:
        comps = [int(c) for c in grip.components]
        exact = all(int(c) == c for c in grip.components)
    except (TypeError, ValueError):
        comps, exact = [], False
    if not exact or not comps or len(set(comps)) != len(comps):
        raise ValueError(
            f"grip {index}: components={grip.components!r} must be a non-empty tuple of "
            f"distinct integers in [0, {gdim})"
        )
    bad = [c for c in comps if not 0 <= c < gdim]
    if bad:
        raise ValueError(
            f"grip {index}: component {bad[0]} is outside [0, {gdim}) for a {gdim}D body"
        )
    return tuple(sorted(comps))


def fixed_grip(where: Callable) -> Grip:
    """A grip that holds its nodes at their rest positions."""
    return Grip(where)


def moving_grip(where: Callable, velocity: npt.ArrayLike) -> Grip:
    """A grip that moves its nodes at a constant velocity [m/s] from rest."""
    return Grip(where, 0.0, velocity=velocity)


@dataclass(frozen=True)
class GripSelection:
    """The dof blocks that grips hold on one function space (rank-local).

    Attributes:
        blocks: per grip, ``(k_i,)`` local dof blocks (dolfinx local numbering) of the
            real nodes in its region.
        components: per grip, ``(gdim,)`` bool mask of the held components.
        held_dofs: ``(num_local_dof_blocks, gdim)`` True where some grip holds the
            component.
        held: ``(num_local_dof_blocks,)`` True where every component is held.
    """

    blocks: list[npt.NDArray[np.int64]]
    components: list[npt.NDArray[np.bool_]]
    held_dofs: npt.NDArray[np.bool_]
    held: npt.NDArray[np.bool_]


def grip_real_dofs(body: CutBody | dolfinx.mesh.Mesh, V) -> npt.NDArray[np.bool_]:
    """``(num_local_dof_blocks,)`` True where a grip may hold the dof block: the real
    nodes of a cut body (``body.numbering.real_dof_mask(V)``), every block of a plain
    mesh. The one place where grips meet the body's numbering."""
    if isinstance(body, CutBody):
        return body.numbering.real_dof_mask(V)
    im = V.dofmap.index_map
    return np.ones(im.size_local + im.num_ghosts, dtype=bool)


def select_grips(
    body: CutBody | dolfinx.mesh.Mesh,
    V,
    grips: Sequence[Grip],
    X: npt.NDArray[np.float64] | None = None,
) -> GripSelection:
    """The dof blocks each grip holds on ``V`` (rank-local; no communication).

    Args:
        body: the cut body (or a plain mesh) ``V`` lives on.
        V: blocked P1 vector space.
        grips: the grips (validated with :func:`grip_components`).
        X: ``(num_local_dof_blocks, gdim)`` rest positions of the dof blocks; by
            default ``V``'s dof coordinates.

    Returns:
        The selection.

    Raises:
        ValueError: naming the first grip with bad ``components``.
    """
    if X is None:
        X = V.tabulate_dof_coordinates()[:, : V.mesh.geometry.dim]
    d = X.shape[1]
    real = grip_real_dofs(body, V)
    blocks, comps = [], []
    held_dofs = np.zeros((len(X), d), dtype=bool)
    for i, g in enumerate(grips):
        sel = np.flatnonzero(real & np.asarray(g.where(X), dtype=bool).ravel())
        comp = np.zeros(d, dtype=bool)
        comp[list(grip_components(g, d, i))] = True
        blocks.append(sel)
        comps.append(comp)
        held_dofs[np.ix_(sel, comp)] = True
    return GripSelection(blocks, comps, held_dofs, held_dofs.all(axis=1))


def warn_about_grips(
    comm: MPI.Comm,
    V,
    sel: GripSelection,
    real: npt.NDArray[np.bool_],
    warned: set | None = None,
) -> list[str]:
    """Warn about meaningless grips (collective; counts are global, the same on any
    number of ranks): a grip whose region selects no real node (it holds nothing and
    its motion is dropped), and a grip, or the grips together, holding every real node
    in every component (nothing is left to deform).

    The warnings go to the package logger on rank 0 of ``comm``, each cause once per
    ``warned`` set (pass the same set on every mesh of one problem).

    Args:
        comm: communicator of ``V``'s mesh.
        V: the blocked P1 space of the selection.
        sel: the selection of :func:`select_grips`.
        real: ``(num_local_dof_blocks,)`` True for blocks of real nodes
            (:func:`grip_real_dofs`).
        warned: causes already warned about (updated); None for a new set.

    Returns:
        The warning messages of this call (the same on every rank, also those already
        warned about before).
    """
    n_own = V.dofmap.index_map.size_local
    counts = np.array(
        [np.count_nonzero(b < n_own) for b in sel.blocks]
        + [
            int(real[:n_own].sum()),
            int((sel.held[:n_own] & real[:n_own]).sum()),
        ],
        dtype=np.int64,
    )
    counts = comm.allreduce(counts, op=MPI.SUM) if comm.size > 1 else counts
    per_grip, total, held = counts[:-2], int(counts[-2]), int(counts[-1])
    messages = []
    for i, (n, comp) in enumerate(zip(per_grip, sel.components)):
        if n == 0:
            messages.append(
                (
                    ("empty", i),
                    f"grip {i} selects no real node: its region holds nothing, so the "
                    "grip (and its displacement) has no effect",
                )
            )
        elif n == total and comp.all():
            messages.append(
                (
                    ("all", i),
                    f"grip {i} holds every real node of the body ({total}) in every "
                    "component: nothing is left to deform",
                )
            )
    if total and held == total and not any(k[0] == "all" for k, _ in messages):
        messages.append(
            (
                ("all", -1),
                f"the grips together hold every real node of the body ({total}) in every "
                "component: nothing is left to deform",
            )
        )
    warned = set() if warned is None else warned
    for key, text in messages:
        if key not in warned and comm.rank == 0:
            _log.warning(text)
        warned.add(key)
    return [text for _, text in messages]


@dataclass
class QuasiStaticResult:
    """Result of a quasi-static solve (scalars are global, equal on all ranks).

    Attributes:
        u: P1 vector displacement on ``body.mesh`` [m].
        iterations: Krylov iterations.
        energy: strain energy ``0.5 a(u, u)`` [J].
        num_dofs: global number of unknowns.
        free_fragments: ids of fragments no grip holds.
        unbalanced_load: norm of the load removed along the free rigid modes.
        max_displacement: largest nodal displacement magnitude [m].
        timings: wall time per stage on this rank [s].
    """

    u: dolfinx.fem.Function
    iterations: int
    energy: float
    num_dofs: int
    free_fragments: list[int]
    unbalanced_load: float
    max_displacement: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def uh(self) -> dolfinx.fem.Function:
        """The displacement (``u``; the name of dolfinx's demos)."""
        return self.u


def _weight(body: CutBody, weighting: str, floor: float) -> dolfinx.fem.Function:
    if weighting == "full":
        w = body.volume_fraction()
        w.x.array[:] = 1.0
        return w
    w = body.volume_fraction()
    w.x.array[:] = np.maximum(w.x.array, floor)
    return w


class QuasiStaticElasticity:
    """Linear quasi-static elasticity on a cut body (or a plain mesh), set up once.

    The forms, the grips, the matrix, the null spaces and the preconditioner are built
    by the constructor; :meth:`solve` solves for ``load_factor`` times the whole load
    (body force, tractions and grip displacements scale together, so the right-hand
    side is assembled once too): load steps are cheap.

    Args:
        body: the cut body, or a plain dolfinx triangle/tetrahedron mesh (no cuts:
            weight 1, every node real, one fragment).
        E, nu: Young's modulus [Pa] and Poisson's ratio
            (:func:`~vnode_dolfinx.physics.materials.lame_parameters`).
        grips: kinematic conditions on real nodes (:class:`Grip`, at time ``t``; a
            grip with ``components`` needs a constant displacement).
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
        t: time at which the grips' displacements are taken [s].

    Attributes:
        V: the P1 vector space; a: the compiled bilinear form; uh: the displacement
        (overwritten by every solve); free_fragments: ``(num_free,)`` fragment ids no
        grip holds; timings: set-up wall times on this rank [s].

    Raises:
        ValueError: bad parameters, on every rank, before anything is built.

    Collective on ``body.comm``.
    """

    def __init__(
        self,
        body: CutBody | dolfinx.mesh.Mesh,
        E: float,
        nu: float,
        grips: Sequence[Grip] = (),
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
        t: float = 0.0,
    ):
        cut = isinstance(body, CutBody)
        msh = body.mesh if cut else body
        comm = msh.comm
        gdim = msh.geometry.dim
        tdim = msh.topology.dim
        with collective_errors(comm, (ValueError,)):
            if tdim != gdim:
                raise ValueError(f"need a volume mesh (tdim == gdim), got tdim {tdim}, gdim {gdim}")
            mu, lam = (float(p) for p in lame_parameters(E, nu, plane_stress))
            if not (0 < floor <= 1):
                raise ValueError(f"floor must lie in (0, 1], got {floor!r}")
            if weighting not in ("fraction", "full"):
                raise ValueError(f"weighting must be 'fraction' or 'full', got {weighting!r}")
            if pc not in ("gamg", "hypre", "lu"):
                raise ValueError(f"pc must be 'gamg', 'hypre' or 'lu', got {pc!r}")
            for i, tr in enumerate(tractions):
                if not isinstance(tr, Traction):
                    raise ValueError(f"tractions must be Traction instances, got {tr!r}")
                if not cut and callable(tr.value):
                    raise ValueError(
                        f"traction {i}: a callable value needs a cut body (on a plain mesh "
                        "the traction is a constant (gdim,) vector)"
                    )
            for i, g in enumerate(grips):
                if not isinstance(g, Grip):
                    raise ValueError(f"grips must be Grip instances, got {g!r}")
                if grip_components(g, gdim, i) != tuple(range(gdim)) and callable(g.displacement):
                    raise ValueError(
                        f"grip {i}: a quasi-static grip with components needs a constant "
                        "displacement, not a callable"
                    )
        self.body, self.msh, self.comm = body, msh, comm
        self.timings: dict[str, float] = {}
        self.V = V = _compat.vector_function_space(msh)
        w = _weight(body, weighting, floor) if cut else None

        def eps(v):
            return ufl.sym(ufl.grad(v))

        def sigma(v):
            return 2 * mu * eps(v) + lam * ufl.tr(eps(v)) * ufl.Identity(gdim)

        def weighted(form):
            return form if w is None else w * form

        u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        self.uh = uh = dolfinx.fem.Function(V, name="displacement")
        a = weighted(ufl.inner(sigma(u), eps(v))) * ufl.dx
        zero = dolfinx.fem.Constant(msh, np.zeros(gdim, dtype=_compat.ScalarType))
        L = ufl.inner(zero, v) * ufl.dx
        if body_force is not None:
            f = dolfinx.fem.Constant(msh, np.asarray(body_force, dtype=_compat.ScalarType))
            L = L + weighted(ufl.inner(f, v)) * ufl.dx
        if tractions and not cut:
            fdim = tdim - 1
            msh.topology.create_connectivity(fdim, tdim)
            facets, tags = [], []
            for i, tr in enumerate(tractions):
                fa = dolfinx.mesh.locate_entities_boundary(msh, fdim, tr.where)
                facets.append(fa)
                tags.append(np.full(len(fa), i + 1, dtype=np.int32))
            fa = np.concatenate(facets)
            order = np.argsort(fa)
            mt = dolfinx.mesh.meshtags(
                msh, fdim, fa[order].astype(np.int32), np.concatenate(tags)[order]
            )
            ds = ufl.Measure("ds", domain=msh, subdomain_data=mt)
            for i, tr in enumerate(tractions):
                tv = dolfinx.fem.Constant(msh, np.asarray(tr.value, dtype=_compat.ScalarType))
                L = L + ufl.inner(tv, v) * ds(i + 1)
        # on a cut body only the material part of the boundary is loaded, exactly
        loads = [traction_load(body, V, tr.value_at(t), tr.where) for tr in tractions if cut]
        with timed("vnode: quasistatic forms", _log) as tm:
            self.a = af = _compat.form(a)
            Lf = _compat.form(L)
            self._energy = (
                None
                if augment is not None
                else _compat.form(0.5 * weighted(ufl.inner(sigma(uh), eps(uh))) * ufl.dx)
            )
        self.timings["forms"] = tm.seconds

        # Grips on real nodes.
        xg = V.tabulate_dof_coordinates()[:, :gdim]
        sel = select_grips(body, V, grips, xg)
        warn_about_grips(comm, V, sel, grip_real_dofs(body, V))
        bcs = []
        for g, blocks, comp in zip(grips, sel.blocks, sel.components):
            if comp.all():
                ubc = dolfinx.fem.Function(V)
                ubc.x.array[:] = g.displacement_at(t, xg).reshape(-1)
                bcs.append(dolfinx.fem.dirichletbc(ubc, blocks.astype(np.int32)))
            else:
                value = g.displacement_at(t, np.zeros((1, gdim)))[0]
                for c in np.flatnonzero(comp):
                    bcs.append(_compat.component_dirichletbc(V, int(c), blocks, value[c]))
        self.bcs = bcs

        # Free fragments: no held dof.
        if cut:
            labels, nfrag = body.fragment_labels()
        else:
            labels, nfrag = np.zeros(len(_compat.dofmap_array(V)), dtype=np.int64), 1
        dof_frag = dof_fragments(V, labels)
        self.free_fragments = free = free_fragments(
            dof_frag, sel.held_dofs.any(axis=1), nfrag, comm
        )

        fp = _compat.fem_petsc()
        with timed("vnode: quasistatic assemble matrix", _log) as tm:
            A = fp.assemble_matrix(af, bcs=bcs)
            A.assemble()
        self.timings["assemble_matrix"] = tm.seconds
        with timed("vnode: quasistatic assemble vector", _log) as tm:
            b = fp.assemble_vector(Lf)
            _compat.apply_lifting(b, [af], bcs=[bcs])
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            n_own = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
            for load in loads:
                b.array[:] += load.x.array[:n_own]
            _compat.set_bc(b, bcs)
        self.timings["assemble_vector"] = tm.seconds

        self._near = rigid_body_modes(V)
        A.setNearNullSpace(PETSc.NullSpace().create(vectors=self._near, comm=comm))
        null_vecs = fragment_rigid_modes(V, dof_frag, free, comm)
        self._finish = None
        if augment is not None:
            A, b, null_vecs, self._finish = augment(V, A, b, null_vecs)
        self._null = null_vecs
        self._ns = None
        self.unbalanced_load = 0.0
        if null_vecs:
            self._ns = PETSc.NullSpace().create(vectors=null_vecs, comm=comm)
            A.setNullSpace(self._ns)
            before = b.norm()
            self._ns.remove(b)
            self.unbalanced_load = float(np.sqrt(max(before**2 - b.norm() ** 2, 0.0)))
        self.A, self.b = A, b
        self.ksp = elasticity_ksp(
            comm, pc, rtol=rtol, atol=0.0, max_it=max_it, singular=bool(null_vecs), name="qs"
        )
        self.ksp.setOperators(A)
        with timed("vnode: quasistatic preconditioner", _log) as tm:
            self.ksp.setUp()
        self.timings["pc_setup"] = tm.seconds

    @property
    def num_dofs(self) -> int:
        """Global number of P1 unknowns."""
        return self.V.dofmap.index_map.size_global * self.V.dofmap.index_map_bs

    def solve(self, load_factor: float = 1.0) -> QuasiStaticResult:
        """Solve for ``load_factor`` times the load (collective).

        Returns:
            The result; its ``u`` is this object's :attr:`uh`, overwritten by the next
            solve (copy it to keep it).

        Raises:
            RuntimeError: on every rank if the solver does not converge.
        """
        comm, uh = self.comm, self.uh
        timings = dict(self.timings)
        b = self.b
        if load_factor != 1.0:
            b = self.b.copy()
            b.scale(load_factor)
        with timed("vnode: quasistatic solve", _log) as tm:
            x = _compat.petsc_vec(uh) if self._finish is None else self.A.createVecRight()
            self.ksp.solve(b, x)
            if self._ns is not None:
                self._ns.remove(x)
            if self._finish is not None:
                energy = self._finish(x, uh)
                x.destroy()
            uh.x.scatter_forward()
        timings["solve"] = tm.seconds
        if b is not self.b:
            b.destroy()
        reason, its = self.ksp.getConvergedReason(), self.ksp.getIterationNumber()
        if reason < 0:
            raise RuntimeError(
                f"the elasticity solver did not converge (reason {reason}, {its} iterations, "
                f"residual {self.ksp.getResidualNorm():.3e})"
            )
        if self._finish is None:
            energy = comm.allreduce(dolfinx.fem.assemble_scalar(self._energy), op=MPI.SUM)
        bs = self.V.dofmap.index_map_bs
        n_owned = self.V.dofmap.index_map.size_local
        u_owned = uh.x.array[: n_owned * bs].reshape(-1, bs)
        local_max = np.linalg.norm(u_owned, axis=1).max() if n_owned else 0.0
        max_u = comm.allreduce(local_max, op=MPI.MAX)
        _log.info(
            "quasi-static elasticity: %d dofs, %d iterations, energy %.6e J, max |u| %.6e m",
            self.num_dofs,
            its,
            energy,
            max_u,
        )
        return QuasiStaticResult(
            u=uh,
            iterations=int(its),
            energy=float(energy),
            num_dofs=self.num_dofs,
            free_fragments=self.free_fragments.tolist(),
            unbalanced_load=abs(load_factor) * self.unbalanced_load,
            max_displacement=float(max_u),
            timings=timings,
        )

    def destroy(self) -> None:
        """Free the PETSc objects (optional; garbage collection does it too)."""
        for obj in (self.ksp, self.A, self.b, *self._near, *self._null):
            obj.destroy()
        self._near, self._null = [], []


def solve_quasistatic(
    body: CutBody | dolfinx.mesh.Mesh,
    E: float,
    nu: float,
    grips: Sequence[Grip],
    **options,
) -> QuasiStaticResult:
    """Solve linear elasticity once on the current simulation mesh of a cut body.

    Args:
        body: the cut body (or a plain mesh).
        E, nu: Young's modulus [Pa] and Poisson's ratio.
        grips: kinematic conditions on real nodes.
        **options: the keyword arguments of :class:`QuasiStaticElasticity`
            (``tractions``, ``body_force``, ``weighting``, ``floor``,
            ``plane_stress``, ``pc``, ``rtol``, ``max_it``, ``augment``, ``t``).

    Returns:
        The result (a fresh displacement Function).

    Raises:
        ValueError: bad parameters, on every rank, before anything is built.
        RuntimeError: on every rank if the solver does not converge.
    """
    problem = QuasiStaticElasticity(body, E, nu, grips, **options)
    try:
        return problem.solve()
    finally:
        problem.destroy()
