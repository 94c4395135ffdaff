"""The mechanical system on a cut body: state, mass, forces, tangent, constraints.

:class:`Mechanics` holds what every integrator needs on the current simulation mesh
(``body.mesh``), and moves it exactly to the next mesh after a topology change
(:meth:`Mechanics.on_topology_change`, copy through the :class:`Transfer` maps):

- the state: displacement ``u`` and velocity ``v`` (P1 vector Functions; positions
  are ``X + u`` with ``X`` the rest positions of the sim nodes), the time ``t``, the
  plastic state ``Fp`` per cell;
- the lumped mass ``m`` and the DG0 stiffness weight ``w`` of the mass rule
  (:mod:`.mass`);
- internal forces ``f_int(u) = int w P(F) : grad v`` and the tangent
  ``K = int w (dP/dF : grad du) : grad v`` (:mod:`.forms`, assembled by dolfinx);
- loads (:mod:`.loads`), Rayleigh damping ``C = alpha M + beta K`` and grips.

Arrays called ``u``, ``v``, ``f`` below have shape ``(num_local_blocks, gdim)``: every
local dof block of the P1 space (owned first, then ghosts), with ghosts consistent
with their owners. Scalars that are sums (energies, norms) are global and equal on
all ranks. Every method is collective.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.fem
import ufl

from vnode_dolfinx import _compat
from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.bridge.boundary import traction_load
from vnode_dolfinx.bridge.embedding import EmbeddedNodes
from vnode_dolfinx.bridge.nullspace import elasticity_ksp, rigid_body_modes
from vnode_dolfinx.bridge.quasistatic import grip_real_dofs, select_grips, warn_about_grips
from vnode_dolfinx.physics import materials as _materials
from vnode_dolfinx.physics.plasticity import HenckyPlasticity, PlasticState

from . import forms as _forms
from . import mass as _mass
from .loads import BodyForce, Gravity, Grip, Traction, grip_components

__all__ = ["Energy", "Mechanics", "check_dt", "match_rows"]


def check_dt(dt: float) -> float:
    """``dt`` as a float, or ValueError if it is not a finite positive number."""
    try:
        val = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"time step must be a positive number, got {dt!r}") from None
    if not (np.isfinite(val) and val > 0):
        raise ValueError(f"time step must be positive and finite, got {dt!r}")
    return val


def match_rows(ids, wanted) -> npt.NDArray[np.int64]:
    """For each row of ``wanted (m, q)``, the index of the equal row of ``ids (n, q)``
    (int64 rows, no repeats), or -1 where there is none: ``(m,)``."""
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    wanted = np.ascontiguousarray(wanted, dtype=np.int64)
    q = ids.shape[1] if ids.ndim == 2 else 1
    ids, wanted = ids.reshape(-1, q), wanted.reshape(-1, q)
    dt = np.dtype([(f"f{i}", np.int64) for i in range(q)])
    a = ids.view(dt).ravel()
    b = wanted.view(dt).ravel()
    order = np.argsort(a, kind="stable")
    sa = a[order]
    pos = np.minimum(np.searchsorted(sa, b), max(len(sa) - 1, 0))
    out = np.full(len(b), -1, dtype=np.int64)
    if len(sa):
        hit = sa[pos] == b
        out[hit] = order[pos[hit]]
    return out


@dataclass(frozen=True)
class Energy:
    """Global energies [J] (equal on all ranks).

    Attributes:
        kinetic: ``1/2 sum m |v|^2``.
        strain: ``sum w psi |cell|``.
        potential: gravity potential ``-sum m g . u``.
    """

    kinetic: float
    strain: float
    potential: float

    @property
    def total(self) -> float:
        return self.kinetic + self.strain + self.potential


def _material_checks(material, d: int) -> None:
    if isinstance(material, _forms.UFLMaterial):
        return
    if not isinstance(material, _materials.Material):
        raise ValueError(
            f"material must be a physics Material or a UFLMaterial, got {type(material).__name__}"
        )
    for name in ("E", "nu", "density"):
        if np.ndim(getattr(material, name)) != 0:
            raise ValueError(
                f"dynamics needs a scalar {name}: cellwise material parameters "
                "do not follow topology changes"
            )
    if material.plane_stress and d != 2:
        raise ValueError("plane_stress applies to 2D bodies only")


class Mechanics:
    """State and operators of a deforming cut body (collective on ``body.comm``).

    Args:
        body: the :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        material: a :mod:`vnode_dolfinx.physics` material (scalar parameters) or a
            :class:`~vnode_dolfinx.dynamics.forms.UFLMaterial`.
        mass_rule: ``"paper"`` (default) or ``"fraction"`` (:mod:`.mass`).
        floor: weight floor of the fraction rule.
        damping: :class:`~vnode_dolfinx.physics.RayleighDamping` or None.
        plasticity: :class:`~vnode_dolfinx.physics.HenckyPlasticity` or None.
        loads: :class:`Gravity`, :class:`BodyForce` and :class:`Traction` instances
            (tractions act on the material boundary only; a shell's: its edges).
        grips: :class:`Grip` instances (on real nodes).
        pc: preconditioner of the implicit solves: ``"gamg"`` (CG + GAMG with rigid
            near-nullspace), ``"jacobi"`` (CG + Jacobi), ``"lu"`` (MUMPS).
        ksp_rtol: relative tolerance of CG.

    Raises:
        ValueError: on every rank, before anything is built, for bad parameters.
    """

    def __init__(
        self,
        body,
        material,
        *,
        mass_rule: str = "paper",
        floor: float = 1e-3,
        damping: _materials.RayleighDamping | None = None,
        plasticity: HenckyPlasticity | None = None,
        loads: Sequence[Gravity | BodyForce | Traction] = (),
        grips: Sequence[Grip] = (),
        pc: str = "gamg",
        ksp_rtol: float = 1e-10,
        definite: bool = True,
    ):
        comm = body.comm
        with collective_errors(comm, (ValueError,)):
            d = body.mesh.geometry.dim
            _material_checks(material, d)
            _mass.check_rule(mass_rule, floor)
            if damping is not None and not isinstance(damping, _materials.RayleighDamping):
                raise ValueError("damping must be a RayleighDamping")
            if plasticity is not None and not isinstance(plasticity, HenckyPlasticity):
                raise ValueError("plasticity must be a HenckyPlasticity")
            if pc not in ("gamg", "jacobi", "lu"):
                raise ValueError(f"pc must be 'gamg', 'jacobi' or 'lu', got {pc!r}")
            if not (0 < ksp_rtol < 1):
                raise ValueError(f"ksp_rtol must lie in (0, 1), got {ksp_rtol!r}")
            for ld in loads:
                if isinstance(ld, Gravity):
                    ld.vector(d)
                elif isinstance(ld, Traction) and not callable(ld.value):
                    v = np.asarray(ld.value, dtype=float).ravel()
                    if v.shape != (d,) or not np.isfinite(v).all():
                        raise ValueError(
                            f"traction must be a finite ({d},) vector, got {ld.value!r}"
                        )
                elif not isinstance(ld, (BodyForce, Traction)):
                    raise ValueError(f"unknown load {ld!r}")
            for i, g in enumerate(grips):
                if not isinstance(g, Grip):
                    raise ValueError(f"grips must be Grip instances, got {g!r}")
                grip_components(g, d, i)
        self.body = body
        self.comm = comm
        self.material = material
        self.mass_rule = mass_rule
        self.floor = float(floor)
        self.damping = damping or _materials.RayleighDamping()
        self.plasticity = plasticity
        self.loads = tuple(loads)
        self.grips = tuple(grips)
        self.pc = pc
        self.ksp_rtol = float(ksp_rtol)
        self.definite = definite
        self.density = float(material.density)
        self.t = 0.0
        self.step_count = 0
        self.gdim = body.mesh.geometry.dim
        self.u: dolfinx.fem.Function | None = None
        self.v: dolfinx.fem.Function | None = None
        self.plastic: PlasticState | None = None
        self.embedded: EmbeddedNodes | None = None  # see embedded_nodes()
        self._ksp = None
        self._A_cache = None  # (K, kept system matrix), see system_matrix(reuse=True)
        self._grip_warned: set = set()
        self._setup(None)

    # ------------------------------------------------------------------ setup
    def _setup(self, transfer) -> None:
        """Build everything that lives on ``body.mesh``: state, forms, mass, grips,
        loads (collective). Subclasses override the small hooks it calls
        (:meth:`_make_forms`, :meth:`_measure_factor`, :meth:`_make_plastic`,
        :meth:`_index_dofs`, :meth:`_grip_bcs`, :meth:`_reset_operators`,
        :meth:`_finish_setup`), not this method."""
        body, d = self.body, self.gdim
        V = self._state_space(body.mesh, transfer)
        self.weight = _mass.stiffness_weight(body, self.mass_rule, self.floor)
        self._make_forms(V)
        self._make_plastic(transfer)
        h = self._measure_factor()
        mass = _mass.lumped_mass(body, V, self.density, self.mass_rule, self.floor, self.weight)
        self.mass = mass if h == 1.0 else h * mass
        if self.mass_rule == "fraction":
            self.nominal = self.mass
        else:
            nominal = _mass.nominal_mass(V, self.weight, self.density)
            self.nominal = nominal if h == 1.0 else h * nominal
        self._index_dofs(V)
        self._select_grips(body, V)
        self._zero = dolfinx.fem.Function(V)
        self.bcs = self._grip_bcs(V)
        # body forces per unit volume: assembled with the stiffness weight
        self._bf_forms = []
        vt = ufl.TestFunction(V)
        wh = self.weight if h == 1.0 else h * self.weight
        for ld in self.loads:
            if isinstance(ld, BodyForce):
                bf = dolfinx.fem.Function(V)
                self._bf_forms.append((ld, bf, _compat.form(wh * ufl.inner(bf, vt) * ufl.dx)))
        self._g = sum((ld.vector(d) for ld in self.loads if isinstance(ld, Gravity)), np.zeros(d))
        # surface loads on the material boundary: constant ones assembled once per mesh
        # (a shell's edge: the mid-surface edge times the thickness h)
        self._tr_const = np.zeros_like(self.arr(self._zero))
        self._tr_moving = []
        for ld in self.loads:
            if isinstance(ld, Traction) and not callable(ld.value):
                self._tr_const += h * self.arr(traction_load(body, V, ld.value, ld.where))
            elif isinstance(ld, Traction):
                self._tr_moving.append(ld)
        self._f = dolfinx.fem.Function(V)
        self._F = None
        self._F_state = None
        self._destroy_solver()
        self._reset_operators()
        self._finish_setup()

    # -------------------------------------------------------- setup hooks
    def _make_forms(self, V) -> None:
        """Set :attr:`kin` (per-cell kinematics) and :attr:`forms` (energy, residual,
        tangent) on ``V``; the volume version: UFL or NumPy cell forms."""
        self.forms = _forms.make_forms(V, self.material, self.weight, self.definite)
        self.kin = self.forms.kin

    def _make_plastic(self, transfer) -> None:
        """Set :attr:`plastic`: identity on a new body, copied cell by cell by
        ``transfer`` after a cut."""
        if self.plasticity is None:
            return
        n_cells = len(self.kin.dofs)
        if transfer is None or self.plastic is None:
            self.plastic = PlasticState.identity(n_cells, self.gdim)
        else:
            self.plastic = self.plastic.take(np.asarray(transfer.cell_old, dtype=np.int64))

    def _measure_factor(self) -> float:
        """The factor that turns the mesh measure into volume for mass and body forces
        (1 for volumes; a shell's thickness)."""
        return 1.0

    def _index_dofs(self, V) -> None:
        """Set :attr:`n_owned` (owned dof blocks) and :attr:`num_dofs` (global dofs)."""
        self.n_owned = V.dofmap.index_map.size_local
        self.num_dofs = V.dofmap.index_map.size_global * self.gdim

    def _reset_operators(self) -> None:
        """Drop the operators of the previous mesh (the tangent :attr:`K`)."""
        if getattr(self, "_K", None) is not None:
            self._K.destroy()
        self._K = None

    def _finish_setup(self) -> None:
        """Anything a subclass builds last on a new mesh (shells: hinges)."""

    def _state_space(self, msh, transfer):
        """Make ``V`` (P1 vectors on ``msh``) and the state ``u``, ``v`` on it: zero, or
        moved from the old mesh by ``transfer`` (exact copy). Returns ``V``."""
        V = _compat.vector_function_space(msh)
        self.V = V
        if transfer is None:
            self.u = dolfinx.fem.Function(V, name="displacement")
            self.v = dolfinx.fem.Function(V, name="velocity")
        else:
            self.u = transfer(self.u, "displacement", space=V)
            self.v = transfer(self.v, "velocity", space=V)
        return V

    def _select_grips(self, body, V) -> None:
        """Grips hold the real nodes in their region, found again on every mesh: sets
        ``_grip_sel`` (one array of local node blocks per grip), ``_grip_comp`` (one
        ``(gdim,)`` bool mask of held components per grip), ``held_dofs (n_blocks,
        gdim)`` (the held components) and ``held (n_blocks,)`` (all components held)."""
        sel = select_grips(body, V, self.grips, self.kin.X)
        if self.grips:  # warned once per cause over all meshes of this system
            warn_about_grips(self.comm, V, sel, grip_real_dofs(body, V), self._grip_warned)
        self._grip_sel, self._grip_comp = sel.blocks, sel.components
        self.held_dofs = sel.held_dofs
        self.held = sel.held

    def _grip_bcs(self, V) -> list:
        """Dirichlet conditions of the held dofs for the tangent's assembly: whole blocks
        on ``V``, single components on ``V.sub(c)``."""
        if not self.grips:
            return []
        bcs = [dolfinx.fem.dirichletbc(self._zero, np.flatnonzero(self.held).astype(np.int32))]
        partial = self.held_dofs & ~self.held[:, None]
        for c in np.flatnonzero(partial.any(axis=0)):
            bcs.append(_compat.component_dirichletbc(V, int(c), np.flatnonzero(partial[:, c])))
        return bcs

    def on_topology_change(self, transfer) -> None:
        """Move the state to ``body.mesh`` after a cut (exact copy) and rebuild mass,
        forms and grips there (collective); nothing for None or an identity Transfer."""
        if transfer is None or not transfer.changed:
            return
        self._setup(transfer)
        if self.embedded is not None:
            self.embedded.rebuild(self.V)
            self.embedded.update(self.arr(self.u), self.arr(self.v))

    def embedded_nodes(self) -> EmbeddedNodes:
        """The embedded material surface of the state (:attr:`embedded`), created on
        first use and kept up to date by the integrators and topology changes from
        then on (collective on first use)."""
        if self.embedded is None:
            self.embedded = EmbeddedNodes(self.body, self.V)
            self.embedded.update(self.arr(self.u), self.arr(self.v))
        return self.embedded

    # ------------------------------------------------------------------ views
    def arr(self, f: dolfinx.fem.Function) -> npt.NDArray[np.float64]:
        """``(num_local_blocks, gdim)`` view of a P1 vector Function."""
        return f.x.array.reshape(-1, self.gdim)

    def owners_values(self, a: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """``a (num_local_blocks, gdim)`` with every ghost row replaced by its owner's
        (collective): the ghost consistency the state keeps, restored after a
        component that computed ghost rows on its own (collisions)."""
        if self.comm.size == 1:
            return np.array(a, dtype=np.float64)
        f = dolfinx.fem.Function(self.V)
        f.x.array[:] = np.asarray(a, dtype=np.float64).ravel()
        f.x.scatter_forward()
        return self.arr(f).copy()

    @property
    def positions(self) -> npt.NDArray[np.float64]:
        """``(num_local_blocks, gdim)`` current positions ``X + u``."""
        return self.kin.X + self.arr(self.u)

    def gsum(self, value) -> float:
        return float(self.comm.allreduce(float(value), op=MPI.SUM))

    def norm(self, a: npt.NDArray[np.float64]) -> float:
        """Global Euclidean norm of an ``(num_local_blocks, gdim)`` array (owned rows)."""
        return float(np.sqrt(self.gsum(np.sum(a[: self.n_owned] ** 2))))

    # ------------------------------------------------------------ checks
    def check_state(self) -> None:
        """ValueError on every rank if ``u`` or ``v`` has a NaN or inf (naming a node)."""
        with collective_errors(self.comm, (ValueError,)):
            for name, f in (("displacement", self.u), ("velocity", self.v)):
                bad = ~np.isfinite(self.arr(f)).all(axis=1)
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    node = int(self.body.numbering.dof_to_sim(self.V)[i])
                    gid = int(self.body.numbering.node_gid[node]) if node >= 0 else -1
                    raise ValueError(f"the state has a NaN or inf {name} at sim node {gid}")

    def block_keys(self) -> npt.NDArray[np.int64]:
        """``(num_local_blocks,)`` a key of each dof block's sim node that does not
        depend on the number of ranks: ``parent_vertex_gid * stride + rho``, with
        ``rho`` the node's index among the nodes of its parent vertex (real node
        first) and ``stride`` the global maximum of ``rho`` plus one (collective).
        Sim node ids themselves are numbered rank by rank, so they do not qualify."""
        num = self.body.numbering
        rho = num.node_index
        used = rho[num.node_gid >= 0]
        stride = int(self.comm.allreduce(int(used.max()) + 1 if len(used) else 1, op=MPI.MAX))
        node = num.dof_to_sim(self.V)
        return num.node_parent_gid[node] * stride + rho[node]

    # ------------------------------------------------------------ restart
    def block_ids(self) -> npt.NDArray[np.int64]:
        """``(num_local_blocks, 2)`` rank-independent name of each dof block's sim
        node: ``(parent vertex global id, index among its vertex's nodes)`` (real node
        first; see :class:`~vnode_dolfinx.bridge.numbering.Numbering`)."""
        num = self.body.numbering
        node = num.dof_to_sim(self.V)
        return np.column_stack([num.node_parent_gid[node], num.node_index[node]]).astype(np.int64)

    def cell_ids(self) -> npt.NDArray[np.int64]:
        """``(num_local_cells, 2)`` rank-independent name of each dolfinx cell's
        replica: ``(parent cell global id, corner mask of its material)`` (replicas of
        one parent cell hold disjoint corners)."""
        body = self.body
        mat = body.topology.cell_material[body.cell_replica]
        n = len(self.kin.dofs)
        return np.column_stack([body.cell_parent_gid[:n], mat[:n]]).astype(np.int64)

    def gather_rows(self, ids, values, n_owned: int, root: int = 0):
        """Gather the first ``n_owned`` rows of ``ids (n, q)`` and ``values (n, ...)``
        of every rank on ``root``, sorted by ``ids`` (collective).

        Returns:
            ``(ids, values)`` on ``root`` (rows in lexicographic order of the ids),
            None on the other ranks.
        """
        ids = np.asarray(ids, dtype=np.int64)[:n_owned]
        values = np.asarray(values)[:n_owned]
        parts = self.comm.gather((ids, values), root=root)
        if self.comm.rank != root:
            return None
        ids = np.concatenate([p[0] for p in parts]).reshape(-1, ids.shape[1])
        values = np.concatenate([p[1] for p in parts]).reshape(-1, *values.shape[1:])
        order = np.lexsort(ids.T[::-1])
        return ids[order], values[order]

    def gather_blocks(self, a, root: int = 0):
        """``(ids, values)`` of the owned dof blocks of ``a (num_local_blocks, ...)``
        on ``root`` in rank-independent order (:meth:`block_ids`; collective)."""
        return self.gather_rows(self.block_ids(), a, self.n_owned, root)

    def gather_cells(self, a, root: int = 0):
        """``(ids, values)`` of the owned cells of ``a (num_local_cells, ...)`` on
        ``root`` in rank-independent order (:meth:`cell_ids`; collective)."""
        return self.gather_rows(self.cell_ids(), a, self.kin.num_owned_cells, root)

    def scatter_rows(self, ids, values, local_ids, what: str) -> npt.NDArray:
        """The rows of ``values`` whose ``ids (n, q)`` equal each row of
        ``local_ids (m, q)``: ``(m, ...)`` (not collective).

        Raises:
            ValueError: naming the first ``what`` (e.g. ``"sim node"``) of this rank
                that ``ids`` lacks (raise it on every rank with ``collective_errors``).
        """
        pos = match_rows(ids, local_ids)
        if (pos < 0).any():
            i = int(np.flatnonzero(pos < 0)[0])
            raise ValueError(f"no value for the {what} {tuple(int(k) for k in local_ids[i])}")
        return np.asarray(values)[pos]

    def extra_state(self) -> dict:
        """State a subclass keeps beyond ``u``, ``v`` and the plastic state, for
        checkpoints: ``{name: (ids (n, q) int64, values (n, ...))}`` rows of this rank
        (owned ones; each row named independently of the rank count). None here."""
        return {}

    def load_extra_state(self, state: dict) -> None:
        """Put back what :meth:`extra_state` gave, as global ``{name: (ids, values)}``
        (every rank gets all rows; collective)."""

    def reset(self) -> None:
        """Rebuild everything on the current ``body.mesh`` with a zero state (no map
        from the previous mesh; collective): the first half of a restart, after
        :meth:`~vnode_dolfinx.bridge.cutbody.CutBody.reset_state`."""
        self._setup(None)
        if self.embedded is not None:
            self.embedded.rebuild(self.V)
            self.embedded.update(self.arr(self.u), self.arr(self.v))

    # ------------------------------------------------------------ forces
    def internal_force(
        self, u: npt.NDArray[np.float64], tangent: bool = False
    ) -> npt.NDArray[np.float64]:
        """``f_int(u)``, ``(num_local_blocks, gdim)``; with ``tangent`` also assembles
        the tangent stiffness (:attr:`K`, grip rows and columns eliminated)."""
        Fp = self.plastic.Fp if self.plastic is not None else None
        self._F = self.forms.update(u, Fp, tangent=tangent)
        self._F_state = (self.forms, np.array(u, copy=True), Fp)
        f = self._f
        f.x.array[:] = 0.0
        dolfinx.fem.assemble_vector(f.x.array, self.forms.residual_form)
        _compat.scatter_reverse_add(f)
        f.x.scatter_forward()
        if tangent:
            self.assemble_tangent()
        return self.arr(f).copy()

    def assemble_tangent(self) -> PETSc.Mat:
        """Assemble the tangent at the last :meth:`internal_force` state into :attr:`K`.

        A new matrix (first use on a mesh) is assembled twice: on more than one rank
        the first assembly of a PETSc matrix sums off-process contributions in another
        order than every later one (measured: a restored 2-rank run then differed from
        the uninterrupted one by 3e-16 after one step), so that the result depends on
        the state only, never on how long the matrix has existed.
        """
        fp = _compat.fem_petsc()
        fresh = self._K is None
        if fresh:
            self._K = fp.create_matrix(self.forms.tangent_form)
        K = self._K
        for _ in range(2 if fresh and self.comm.size > 1 else 1):
            K.zeroEntries()
            fp.assemble_matrix(K, self.forms.tangent_form, bcs=self.bcs)
            K.assemble()
        return K

    @property
    def K(self) -> PETSc.Mat:
        return self._K

    def external_force(self, t: float) -> npt.NDArray[np.float64]:
        """Gravity ``m g`` plus body forces and tractions at time ``t``,
        ``(num_local_blocks, gdim)``."""
        f = self.mass[:, None] * self._g[None, :] + self._tr_const
        for ld in self._tr_moving:
            load = traction_load(self.body, self.V, ld.value_at(t), ld.where)
            f = f + self._measure_factor() * self.arr(load)
        for ld, bf, form in self._bf_forms:
            X = self.kin.X
            val = (
                ld.f(t, X)
                if callable(ld.f)
                else np.broadcast_to(np.asarray(ld.f, dtype=float), X.shape)
            )
            bf.x.array[:] = np.asarray(val, dtype=float).ravel()
            g = self._f
            g.x.array[:] = 0.0
            dolfinx.fem.assemble_vector(g.x.array, form)
            _compat.scatter_reverse_add(g)
            g.x.scatter_forward()
            f = f + self.arr(g)
        return f

    def K_mult(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """``K x`` with the last assembled tangent (ghosts updated)."""
        K = self._K
        xv, yv = K.createVecs()
        xv.array[:] = x[: self.n_owned].ravel()
        K.mult(xv, yv)
        out = dolfinx.fem.Function(self.V)
        out.x.array[: self.n_owned * self.gdim] = yv.array
        out.x.scatter_forward()
        xv.destroy()
        yv.destroy()
        return self.arr(out).copy()

    # ------------------------------------------------------------ grips
    def apply_grips(self, u: np.ndarray | None, v: np.ndarray | None, t: float) -> None:
        """Overwrite the held entries of ``u`` and ``v`` ``(n_blocks, gdim)`` (in place)
        with the grips' motion at ``t`` (only the components each grip holds)."""
        X = self.kin.X
        for g, sel, comp in zip(self.grips, self._grip_sel, self._grip_comp):
            ug, vg = g.motion(t, X[sel])
            rows = np.ix_(sel, comp)
            if u is not None:
                u[rows] = ug[:, comp]
            if v is not None:
                v[rows] = vg[:, comp]

    # ------------------------------------------------------------ energy
    def energy(self) -> Energy:
        """Kinetic, strain and gravity potential energy of the current state (global)."""
        u, v = self.arr(self.u), self.arr(self.v)
        n = self.n_owned
        ke = 0.5 * np.sum(self.mass[:n, None] * v[:n] ** 2)
        Fp = self.plastic.Fp if self.plastic is not None else None
        F = self.forms.update(u, Fp, tangent=False)
        se = self.forms.strain_energy(F, Fp)
        pe = -np.sum(self.mass[:n, None] * self._g[None, :] * u[:n])
        vals = self.comm.allreduce(np.array([ke, se, pe]), op=MPI.SUM)
        return Energy(float(vals[0]), float(vals[1]), float(vals[2]))

    def deformation_gradient(self) -> npt.NDArray[np.float64]:
        """``(num_local_cells, d, d)`` ``F`` of the current state."""
        return self.kin.F(self.arr(self.u))

    def cauchy_stress(self, j_min: float = 1e-6) -> npt.NDArray[np.float64]:
        """``(num_local_cells, d, d)`` Cauchy stress ``P(Fe) Fe^T / J_e`` of the current
        state, ``Fe = F Fp^{-1}`` the elastic part (``F`` without plasticity); ``J_e``
        is clamped below at ``j_min`` (see ``Material.cauchy_stress``). Not collective.

        Raises:
            ValueError: for a :class:`~vnode_dolfinx.dynamics.forms.UFLMaterial` (its
                stress lives in UFL only).
        """
        if not isinstance(self.material, _materials.Material):
            raise ValueError(
                "cauchy_stress: needs a physics Material (a UFLMaterial has no NumPy stress)"
            )
        cached = self._cached_stress()
        F = self.deformation_gradient() if cached is None else cached[0]
        if self.plastic is not None:
            F = F @ self.plastic.Fp_inverse()
        if cached is None:
            return self.material.cauchy_stress(F, j_min=j_min)
        if not j_min > 0:
            raise ValueError(f"j_min must be positive, got {j_min!r}")
        P = cached[1]
        if type(self.material).cauchy_stress is not _materials.Material.cauchy_stress:
            return P  # small strain without plasticity: sigma = P
        # P = P_e(Fe) Fp^-T, so P F^T = P_e(Fe) Fe^T: the material's sigma, without
        # evaluating P again (without plasticity the same bits as the material's)
        Fc = cached[0]
        J = np.maximum(np.linalg.det(F), j_min)
        return P @ np.swapaxes(Fc, 1, 2) / J[:, None, None]

    def _cached_stress(self):
        """``(F, P)`` ``(num_local_cells, d, d)`` of the last :meth:`internal_force`
        when it was evaluated at the current ``u`` and plastic state on this mesh
        (the step has just computed them), else None. Not collective."""
        st = self._F_state
        if st is None or self._F is None or st[0] is not self.forms:
            return None
        if not hasattr(self.forms, "first_piola"):
            return None
        Fp = self.plastic.Fp if self.plastic is not None else None
        if st[2] is not Fp or not np.array_equal(st[1], self.arr(self.u)):
            return None
        small = type(self.material).cauchy_stress is not _materials.Material.cauchy_stress
        if small and Fp is not None:
            return None  # sigma = P_e(Fe) there, not P
        return self._F, self.forms.first_piola()

    # ------------------------------------------------------------ plasticity
    def plastic_update(self, u: npt.NDArray[np.float64]) -> int:
        """Return mapping at ``u``; returns the global number of cells that yielded."""
        if self.plasticity is None:
            return 0
        F = self.kin.F(u)
        upd = self.plasticity.return_mapping(F, self.plastic)
        self.plastic = upd.state
        n = self.kin.num_owned_cells
        return int(self.comm.allreduce(int(upd.yielded[:n].sum()), op=MPI.SUM))

    # ------------------------------------------------------------ linear solves
    def solver(self) -> PETSc.KSP:
        """The KSP of the implicit solves (created on first use, per mesh)."""
        if self._ksp is not None:
            return self._ksp
        ksp = elasticity_ksp(
            self.comm, self.pc, rtol=self.ksp_rtol, atol=1e-300, max_it=2000, name="dyn"
        )
        self._ksp = ksp
        self._near = None
        return ksp

    def solve(self, A: PETSc.Mat, rhs: npt.NDArray[np.float64]) -> tuple[np.ndarray, int]:
        """Solve ``A x = rhs`` (owned rows of ``rhs`` used; ghosts of ``x`` updated).

        Returns:
            ``(x, krylov_iterations)``.

        Raises:
            RuntimeError: on every rank if the solver diverges.
        """
        ksp = self.solver()
        if self.pc == "gamg" and self._near is None:
            self._near = rigid_body_modes(self.V)
        if self.pc == "gamg":
            A.setNearNullSpace(PETSc.NullSpace().create(vectors=self._near, comm=self.comm))
        ksp.setOperators(A)
        b, x = A.createVecs()
        b.array[:] = rhs[: self.n_owned].ravel()
        ksp.solve(b, x)
        reason, its = ksp.getConvergedReason(), ksp.getIterationNumber()
        out = dolfinx.fem.Function(self.V)
        out.x.array[: self.n_owned * self.gdim] = x.array
        out.x.scatter_forward()
        b.destroy()
        x.destroy()
        if reason < 0:
            raise RuntimeError(
                f"the linear solver did not converge (reason {reason}, {its} iterations)"
            )
        return self.arr(out).copy(), int(its)

    def system_matrix(self, cK: float, cM: float, *, reuse: bool = False) -> PETSc.Mat:
        """``cK K + cM M`` from the last assembled tangent (grip rows keep a positive
        diagonal).

        Args:
            cK, cM: the coefficients.
            reuse: with ``pc="lu"``, write into one matrix kept by this system (same
                sparsity as ``K``, until the next topology change) instead of a new
                one: the caller must not destroy it (:meth:`owns_matrix`). MUMPS given
                the same matrix again keeps its analysis and ordering; only the
                numeric factorisation is redone. Krylov preconditioners get a new
                matrix: a kept one made a restored 2-rank run (whose first matrix is
                new) differ from the uninterrupted run in the last bits, and saves
                only a copy there.

        Returns:
            A new matrix (the caller destroys it), or the kept one.
        """
        K = self._K
        if reuse and self.pc == "lu":
            cache = self._A_cache
            if cache is not None and cache[0] is K:
                A = K.copy(cache[1], PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            else:
                self._drop_matrix_cache()
                A = K.copy()
                self._A_cache = (K, A)
        else:
            A = K.copy()
        A.scale(cK)
        dvec = A.createVecs()[0]
        dvec.array[:] = np.repeat(cM * self.mass[: self.n_owned], self.gdim)
        A.setDiagonal(dvec, addv=PETSc.InsertMode.ADD)
        dvec.destroy()
        return A

    def owns_matrix(self, A: PETSc.Mat) -> bool:
        """True when ``A`` is the matrix :meth:`system_matrix` keeps (``reuse=True``;
        not to be destroyed by the caller)."""
        return self._A_cache is not None and self._A_cache[1] is A

    def _drop_matrix_cache(self) -> None:
        if self._A_cache is not None:
            self._A_cache[1].destroy()
        self._A_cache = None

    def _destroy_solver(self) -> None:
        self._drop_matrix_cache()
        if getattr(self, "_ksp", None) is not None:
            self._ksp.destroy()
        self._ksp = None
        for vec in getattr(self, "_near", None) or []:
            vec.destroy()
        self._near = None
