"""Thin-shell mechanics on a cut triangle surface in 3D: membrane plus hinge bending.

:class:`ShellMechanics` has the interface of :class:`~vnode_dolfinx.dynamics.Mechanics`
(state ``u``, ``v``, lumped mass, ``internal_force``, tangent ``K``, grips, energy,
KSP), so every integrator (:class:`~vnode_dolfinx.dynamics.PaperNewmark`,
:class:`~vnode_dolfinx.dynamics.ImplicitNewmark`,
:class:`~vnode_dolfinx.dynamics.BackwardEuler`) and the
:class:`~vnode_dolfinx.dynamics.Scene` (``shell=ShellModel(...)``) run shells.

- Membrane (:mod:`.membrane`): per replica triangle, ``h w A psi(F)`` with the
  plane-stress invertible model, ``w`` the stiffness weight of the mass rule.
- Bending (:mod:`.bending`): per hinge, ``k_b w_h |e|^2 / (2 (A_A + A_B)) (theta -
  theta_rest)^2``.
- Hinges are pairs of replica triangles of *different* parent cells that share both
  sim nodes of an edge **and whose material meets across it**: some end node ``u`` of
  the edge has its corner piece in the material of both replicas (the rule by which
  the virtual node algorithm links material, so a crack — which gives each side its
  own virtual nodes — never carries a hinge, and a replica whose material does not
  reach the edge never bends about it). Under the ``"fraction"`` rule the hinge is
  weighted by the fraction ``f`` of the edge length where both sides are material
  times the smaller weight of its two replicas (``max(f min(w_A, w_B), floor)``), so
  mass and stiffness scale together as for the membrane; under ``"paper"`` by 1.
- MPI: a hinge whose two parent cells are owned by one rank is handled there;
  otherwise its two half-edges are sent to a directory rank chosen from the parent
  edge's global vertex ids, which pairs them. Each hinge is counted once; its
  contributions are summed by global dof index (:mod:`._parallel`), so results do not
  depend on the number of ranks (to round-off).

Numbering: ``(num_local_blocks, 3)`` arrays follow the P1 space of ``body.mesh``
(owned blocks first, then ghosts); per-cell arrays follow the local dolfinx cells, the
corners in the *parent's* orientation (not dolfinx's).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt

from vnode_dolfinx import _compat
from vnode_dolfinx._mpi import collective_errors, exchange_rows
from vnode_dolfinx.dynamics.loads import BodyForce, Gravity, Grip
from vnode_dolfinx.dynamics.system import Mechanics
from vnode_dolfinx.physics import materials as _materials

from . import bending as _bending
from . import membrane as _membrane
from ._parallel import BlockGather, BlockRowSum, RowSum, ownership_ranges

__all__ = ["ShellMechanics", "ShellModel", "check_shell_orientation"]


@dataclass(frozen=True)
class ShellModel:
    """Shell parameters.

    Attributes:
        thickness: ``h`` [m], positive.
        bending_stiffness: ``k_b`` [J]; default the plate rigidity
            ``D = E h^3 / (12 (1 - nu^2))`` (with this default a cylindrical bend of
            an equilateral mesh has the plate's energy ``D/2 kappa^2`` per area).
        bending_damping: ``c_b`` [J s]: hinge damping force ``-2 c_h (dtheta/dt)
            grad theta`` with ``c_h = c_b w_h |e|^2/(2 (A_A + A_B))`` (Bridson et al. 2003).
        bending_yield: yield angle [rad] of bending plasticity, or None (elastic): the
            rest angle follows the angle wherever they differ by more than this.

    Raises:
        ValueError: zero, negative or non-finite thickness; negative stiffness,
            damping or yield angle.
    """

    thickness: float
    bending_stiffness: float | None = None
    bending_damping: float = 0.0
    bending_yield: float | None = None

    def __post_init__(self) -> None:
        h = self.thickness
        if not (isinstance(h, (int, float, np.floating)) and np.isfinite(h) and h > 0):
            raise ValueError(f"shell thickness must be a positive number, got {h!r}")
        kb = self.bending_stiffness
        if kb is not None and not (np.isfinite(kb) and kb >= 0):
            raise ValueError(f"bending_stiffness must be >= 0, got {kb!r}")
        if not (np.isfinite(self.bending_damping) and self.bending_damping >= 0):
            raise ValueError(f"bending_damping must be >= 0, got {self.bending_damping!r}")
        y = self.bending_yield
        if y is not None and not (np.isfinite(y) and y > 0):
            raise ValueError(f"bending_yield must be a positive angle [rad], got {y!r}")

    def stiffness(self, material) -> float:
        """``k_b`` [J] for a material (the plate rigidity unless given)."""
        if self.bending_stiffness is not None:
            return float(self.bending_stiffness)
        E, nu = float(material.E), float(material.nu)
        return E * self.thickness**3 / (12.0 * (1.0 - nu * nu))


def check_shell_orientation(body) -> None:
    """ValueError on every rank if two parent triangles sharing an edge traverse it in
    the same direction (the surface is not consistently oriented, which the signed
    hinge angle needs); names the edge and cells by global ids (collective)."""
    lp = body.local
    parent = lp.parent
    fc = parent.facet_cells
    inner = np.flatnonzero(
        (fc[:, 1] >= 0) & (lp.owned[fc[:, 0]] | lp.owned[np.maximum(fc[:, 1], 0)])
    )
    with collective_errors(body.comm, (ValueError,)):
        if len(inner):
            loc = parent.facet_local[inner]  # (m, 2 sides, 2 facet vertices)
            forward = (loc[:, :, 0] + 1) % 3 == loc[:, :, 1]  # side traverses v0 -> v1
            bad = forward[:, 0] == forward[:, 1]
            if bad.any():
                f = inner[np.flatnonzero(bad)[0]]
                ev = lp.vertex_gid[parent.facets[f]].tolist()
                cg = lp.cell_gid[fc[f]].tolist()
                raise ValueError(
                    f"inconsistent orientation: triangles {cg[0]} and {cg[1]} "
                    f"traverse their common edge {ev} in the same direction; "
                    "orient the surface consistently (bending needs it)"
                )


class _ShellForms:
    """Membrane and bending energy of a :class:`ShellMechanics` (the ``forms`` role)."""

    kind = "shell"

    def __init__(self, sys: ShellMechanics):
        self.sys = sys
        self.kin = sys.kin
        self._u = None

    def update(self, u, Fp=None, tangent: bool = False):
        self._u = u
        return self.kin.F(u)

    def strain_energy(self, F, Fp=None) -> float:
        """This rank's membrane energy (owned cells) plus its hinges' energy [J]
        (collective: hinge nodes are gathered)."""
        sys = self.sys
        n = self.kin.num_owned_cells
        psi, _ = _membrane.membrane_stress(sys.membrane_material, F[:n])
        e = float(np.sum(sys._cell_scale[:n] * psi))
        if sys.hinges.num > 0 or sys.comm.size > 1:
            x = sys._hinge_positions(self._u)
            e += float(np.sum(_bending.bending_energy(x, sys.hinges.k, sys.hinges.rest)))
        return e


class _ShellKinematics:
    """Per-cell kinematics of the shell mesh (corners in parent orientation).

    Attributes:
        dofs: ``(num_local_cells, 3)`` dof block of each corner.
        X: ``(num_local_blocks, 3)`` rest positions.
        frame: :class:`~vnode_dolfinx.shells.membrane.MembraneFrame` of the cells.
        volume: ``(num_local_cells,)`` rest areas.
    """

    d = 3

    def __init__(self, V, body):
        msh = V.mesh
        num = body.numbering
        self.sim_to_dof = num.sim_to_dof(V)
        self.dofs = self.sim_to_dof[body.topology.cells[num.cell_replica]]
        if (self.dofs < 0).any():  # pragma: no cover - a bridge bug
            raise RuntimeError("a shell cell corner has no dof")
        self.X = V.tabulate_dof_coordinates()[:, :3].copy()
        self.Xc = self.X[self.dofs]  # (num_local_cells, 3, 3) rest corners
        self.frame = _membrane.MembraneFrame(self.Xc)
        self.volume = self.frame.area
        self.num_owned_cells = msh.topology.index_map(msh.topology.dim).size_local

    def F(self, u: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """``(num_local_cells, 3, 2)`` membrane deformation gradients."""
        return self.frame.F(self.Xc + np.take(u, self.dofs, axis=0))


@dataclass
class _Hinges:
    """This rank's hinges: ``blocks (h, 4)`` global dof blocks (x0, x1 edge, x2, x3
    flaps), ``X (h, 4, 3)`` rest positions, ``k (h,)``, ``rest (h,)`` rest angles,
    ``key (h,)`` parent-pair key, ``damp (h,)`` damping coefficients."""

    blocks: np.ndarray
    X: np.ndarray
    k: np.ndarray
    rest: np.ndarray
    key: np.ndarray
    damp: np.ndarray

    @property
    def num(self) -> int:
        return len(self.k)


# half-edge record columns (float64 payload)
_LO, _HI, _FLAP, _BLO, _BHI, _BFLAP, _SIGN, _PCELL, _HLO, _HHI, _FLO, _W = range(12)
_XLO, _XHI, _XFLAP = 12, 15, 18
_NREC = 21


class ShellMechanics(Mechanics):
    """State and operators of a cut thin shell (collective on ``body.comm``).

    Args:
        body: a :class:`~vnode_dolfinx.bridge.cutbody.CutBody` of triangles in 3D.
        material: a :class:`~vnode_dolfinx.physics.DiagonalizedMaterial` (used in plane
            stress for the membrane; ``E``, ``nu`` also give the default bending
            stiffness); ``density`` per volume [kg/m^3].
        shell: the :class:`ShellModel`.
        mass_rule, floor, damping, loads, grips, pc, ksp_rtol, definite: as for
            :class:`~vnode_dolfinx.dynamics.Mechanics` (Rayleigh ``beta`` uses the
            whole shell tangent).

    Raises:
        ValueError: on every rank, before anything is built: not a shell mesh, a bad
            shell model or material, inconsistent orientation, membrane plasticity.
    """

    def __init__(
        self,
        body,
        material,
        shell: ShellModel,
        *,
        mass_rule: str = "paper",
        floor: float = 1e-3,
        damping: _materials.RayleighDamping | None = None,
        plasticity=None,
        loads: Sequence[Gravity | BodyForce] = (),
        grips: Sequence[Grip] = (),
        pc: str = "lu",
        ksp_rtol: float = 1e-10,
        definite: bool = True,
    ):
        with collective_errors(body.comm, (ValueError,)):
            msh = body.mesh
            if not (msh.topology.dim == 2 and msh.geometry.dim == 3):
                raise ValueError(
                    "ShellMechanics needs a triangle mesh in 3D (tdim 2, gdim 3), "
                    f"got tdim {msh.topology.dim}, gdim {msh.geometry.dim}"
                )
            if not isinstance(shell, ShellModel):
                raise ValueError(f"shell must be a ShellModel, got {type(shell).__name__}")
            self.membrane_material = _membrane.membrane_material(material)
            if plasticity is not None:
                raise ValueError(
                    "shells have no membrane plasticity; use "
                    "ShellModel(bending_yield=...) for bending plasticity"
                )
            for i, g in enumerate(grips):
                if getattr(g, "components", None) is not None:
                    raise ValueError(
                        f"grip {i}: components={g.components!r}: a shell grip holds whole "
                        "nodes (all components); component grips are for volumes"
                    )
        check_shell_orientation(body)
        self.shell = shell
        self.bending_stiffness = shell.stiffness(material)
        self._hinges_old = None
        super().__init__(
            body,
            material,
            mass_rule=mass_rule,
            floor=floor,
            damping=damping,
            plasticity=None,
            loads=loads,
            grips=grips,
            pc=pc,
            ksp_rtol=ksp_rtol,
            definite=definite,
        )

    # ------------------------------------------------------------ setup hooks
    def _make_forms(self, V) -> None:
        """Membrane kinematics and energy per replica triangle."""
        self.kin = _ShellKinematics(V, self.body)
        self.forms = _ShellForms(self)
        wd = _compat.dofmap_array(self.weight.function_space)[:, 0]
        self._cell_weight = self.weight.x.array[wd]
        self._cell_scale = float(self.shell.thickness) * self._cell_weight * self.kin.volume

    def _make_plastic(self, transfer) -> None:
        """No membrane plasticity (bending plasticity lives in the hinges)."""
        self.plastic = None

    def _measure_factor(self) -> float:
        """The thickness: mass and body forces per area are ``h`` times per volume."""
        return float(self.shell.thickness)

    def _index_dofs(self, V) -> None:
        super()._index_dofs(V)
        im = V.dofmap.index_map
        n_local = im.size_local + im.num_ghosts
        self._l2g = np.asarray(
            im.local_to_global(np.arange(n_local, dtype=np.int32)), dtype=np.int64
        )
        self._block_ranges = ownership_ranges(self.comm, im.size_local)

    def _grip_bcs(self, V) -> list:
        """None: grips are eliminated in the hand-assembled shell tangent."""
        return []

    def _reset_operators(self) -> None:
        for name in ("_mat_sum", "_damp_sum"):
            old = getattr(self, name, None)
            if old is not None and old.mat is not None:
                old.mat.destroy()
        self._damp_sum = None
        self._K = None
        self._C = None

    def _finish_setup(self) -> None:
        """Hinges and the assembly patterns of the new mesh."""
        self._build_hinges()
        self._build_patterns()

    # ------------------------------------------------------------------ hinges
    def _half_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Records of the 3 half-edges of every local cell and, per record, the
        destination: this rank (-1) when the parent cell across is owned here, else a
        directory rank; boundary half-edges are dropped."""
        body, kin = self.body, self.kin
        topo, lp = body.topology, body.local
        parent = lp.parent
        rep = body.cell_replica
        pc = topo.cell_parent[rep]
        n = len(rep)
        gid = body.numbering.node_gid[topo.cells[rep]]  # (n, 3) global sim node ids
        pvg = lp.vertex_gid[parent.cells[pc]]  # (n, 3) parent vertex gids
        gblk = self._l2g[kin.dofs]  # (n, 3)
        Xc = kin.X[kin.dofs]  # (n, 3, 3)
        held = (topo.cell_material[rep][:, None] >> np.arange(3)[None, :]) & 1
        le = np.array([[0, 1], [0, 2], [1, 2]])
        recs, dests = [], []
        size = self.comm.size
        for j in range(3):  # the 3 local edges (a loop over 3, not over cells)
            a, b, f = j, (j + 1) % 3, (j + 2) % 3
            nb_facet = parent.cell_facets[pc, f]
            fcells = parent.facet_cells[nb_facet]
            other = np.where(fcells[:, 0] == pc, fcells[:, 1], fcells[:, 0])
            lo_is_a = pvg[:, a] < pvg[:, b]
            lo = np.where(lo_is_a, a, b)
            hi = np.where(lo_is_a, b, a)
            rows = np.arange(n)
            # embedded node fraction measured from the lower parent vertex (local ids
            # follow global ids, so lam is measured from the lower id on every rank)
            k_edge = np.flatnonzero((le[:, 0] == min(a, b)) & (le[:, 1] == max(a, b)))[0]
            lam = body.state.lam[parent.cell_edges[pc, k_edge]]
            flo = np.where(np.isnan(lam), 0.5, lam)
            rec = np.empty((n, _NREC))
            rec[:, _LO] = gid[rows, lo]
            rec[:, _HI] = gid[rows, hi]
            rec[:, _FLAP] = gid[:, f]
            rec[:, _BLO] = gblk[rows, lo]
            rec[:, _BHI] = gblk[rows, hi]
            rec[:, _BFLAP] = gblk[:, f]
            rec[:, _SIGN] = np.where(lo_is_a, 1.0, -1.0)
            rec[:, _PCELL] = lp.cell_gid[pc]
            rec[:, _HLO] = held[rows, lo]
            rec[:, _HHI] = held[rows, hi]
            rec[:, _FLO] = flo
            rec[:, _W] = self._cell_weight
            rec[:, _XLO : _XLO + 3] = Xc[rows, lo]
            rec[:, _XHI : _XHI + 3] = Xc[rows, hi]
            rec[:, _XFLAP : _XFLAP + 3] = Xc[:, f]
            keep = other >= 0
            plo = np.minimum(pvg[:, a], pvg[:, b])
            phi = np.maximum(pvg[:, a], pvg[:, b])
            here = lp.owned[np.maximum(other, 0)]
            dest = np.where(here, -1, (plo * 7919 + phi) % size)
            recs.append(rec[keep])
            dests.append(dest[keep])
        return np.concatenate(recs), np.concatenate(dests)

    def _build_hinges(self) -> None:
        recs, dest = self._half_edges()
        local = recs[dest < 0]
        got, _ = exchange_rows(self.comm, dest[dest >= 0], recs[dest >= 0])
        allr = np.concatenate([local, got]) if len(got) else local
        with collective_errors(self.comm, (ValueError,)):
            pairs = self._pair(allr)
        ia, ib = pairs
        A, B = allr[ia], allr[ib]
        blocks = np.column_stack([A[:, _BLO], A[:, _BHI], A[:, _BFLAP], B[:, _BFLAP]]).astype(
            np.int64
        )
        X = np.stack(
            [
                A[:, _XLO : _XLO + 3],
                A[:, _XHI : _XHI + 3],
                A[:, _XFLAP : _XFLAP + 3],
                B[:, _XFLAP : _XFLAP + 3],
            ],
            axis=1,
        )
        both_lo = A[:, _HLO] * B[:, _HLO]
        both_hi = A[:, _HHI] * B[:, _HHI]
        frac = both_lo * A[:, _FLO] + both_hi * (1.0 - A[:, _FLO])
        # fraction rule: the length fraction where both sides are material, times the
        # smaller replica weight (a hinge never outweighs the replicas it joins)
        w = (
            np.ones(len(A))
            if self.mass_rule == "paper"
            else np.maximum(frac * np.minimum(A[:, _W], B[:, _W]), self.floor)
        )
        k = _bending.hinge_stiffness(X, self.bending_stiffness, w) if len(A) else np.zeros(0)
        damp = _bending.hinge_stiffness(X, self.shell.bending_damping, w) if len(A) else np.zeros(0)
        key = A[:, _PCELL].astype(np.int64) * (2**31) + B[:, _PCELL].astype(np.int64)
        rest = _bending.dihedral_angle(X) if len(A) else np.zeros(0)
        old = self._hinges_old
        if old is not None and old.num and len(key):
            # plastic rest angles follow the parent pair (handled on the same rank)
            uk, first = np.unique(old.key, return_index=True)
            pos = np.searchsorted(uk, key)
            pos = np.minimum(pos, len(uk) - 1)
            hit = uk[pos] == key
            rest = np.where(hit, old.rest[first[pos]], rest)
        self.hinges = _Hinges(blocks=blocks, X=X, k=k, rest=rest, key=key, damp=damp)
        self._gather = BlockGather(self.comm, self._block_ranges, blocks.ravel())
        self.num_hinges = int(self.comm.allreduce(len(k), op=MPI.SUM))

    @staticmethod
    def _pair(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hinges among half-edge records: same sim edge, different parent cells,
        material meeting across the edge; opposite traversal required."""
        if len(r) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        o = np.lexsort((r[:, _PCELL], r[:, _HI], r[:, _LO]))
        r_s = r[o]
        start = np.r_[True, (r_s[1:, _LO] != r_s[:-1, _LO]) | (r_s[1:, _HI] != r_s[:-1, _HI])]
        grp = np.cumsum(start) - 1
        largest = int(np.bincount(grp).max())
        ia, ib = [], []
        for gap in range(1, largest):  # group sizes are 1-4: a loop over gaps only
            i = np.flatnonzero(grp[:-gap] == grp[gap:])
            j = i + gap
            a, b = r_s[i], r_s[j]
            ok = (a[:, _PCELL] != b[:, _PCELL]) & (
                (a[:, _HLO] * b[:, _HLO] + a[:, _HHI] * b[:, _HHI]) > 0
            )
            same_dir = ok & (a[:, _SIGN] == b[:, _SIGN])
            if same_dir.any():
                t = np.flatnonzero(same_dir)[0]
                raise ValueError(
                    f"inconsistent orientation: parent triangles {int(a[t, _PCELL])} and "
                    f"{int(b[t, _PCELL])} traverse a common edge in the same direction"
                )
            ia.append(np.where(a[:, _SIGN] > 0, i, j)[ok])
            ib.append(np.where(a[:, _SIGN] > 0, j, i)[ok])
        ia = np.concatenate(ia) if ia else np.zeros(0, np.int64)
        ib = np.concatenate(ib) if ib else np.zeros(0, np.int64)
        return o[ia], o[ib]

    def _build_patterns(self) -> None:
        """Global scalar rows/cols of membrane, hinge and diagonal entries (once per
        mesh), and the row sums that assemble them."""
        d = 3
        comp = np.arange(d)
        cell_rows = (self._l2g[self.kin.dofs][:, :, None] * d + comp).reshape(-1, 9)
        hinge_rows = (self.hinges.blocks[:, :, None] * d + comp).reshape(-1, 12)
        self._cell_rows, self._hinge_rows = cell_rows, hinge_rows
        ranges = self._block_ranges * d
        self._vec_sum = RowSum(
            self.comm, ranges, np.concatenate([cell_rows.ravel(), hinge_rows.ravel()])
        )
        # block pattern: 3 x 3 node pairs per cell, 4 x 4 per hinge, the owned diagonal
        cb = self._l2g[self.kin.dofs]
        hb = self.hinges.blocks
        own = np.arange(
            self._block_ranges[self.comm.rank],
            self._block_ranges[self.comm.rank + 1],
            dtype=np.int64,
        )
        rows = np.concatenate(
            [np.repeat(cb, 3, axis=1).ravel(), np.repeat(hb, 4, axis=1).ravel(), own]
        )
        cols = np.concatenate([np.tile(cb, (1, 3)).ravel(), np.tile(hb, (1, 4)).ravel(), own])
        self._pattern = (rows, cols)
        # the matrix pattern is built at the first tangent (never, for the paper's
        # explicit scheme without Rayleigh beta or bending damping: a cut's rebuild
        # then skips it)
        self._mat_sum = None
        # held flags of the hinge nodes (grips act on owned and ghost blocks alike)
        held_owned = self.held[: self.n_owned].astype(np.float64)[:, None]
        self._hinge_held = self._gather(held_owned)[:, 0].reshape(-1, 4) > 0.5

    # ------------------------------------------------------------------ forces
    def _hinge_positions(self, u: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """``(num_hinges, 4, 3)`` current positions of this rank's hinge nodes
        (collective)."""
        uh = self._gather(u[: self.n_owned])
        return self.hinges.X + uh.reshape(-1, 4, 3)

    def _to_local(self, owned_values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        f = self._f
        f.x.array[:] = 0.0
        f.x.array[: self.n_owned * 3] = owned_values
        f.x.scatter_forward()
        return self.arr(f).copy()

    def internal_force(
        self, u: npt.NDArray[np.float64], tangent: bool = False
    ) -> npt.NDArray[np.float64]:
        """``f_int(u) = dE/du`` (membrane + bending), ``(num_local_blocks, 3)``; with
        ``tangent`` also assembles :attr:`K` (grip rows and columns eliminated)."""
        F = self.kin.F(u)
        self._F = F
        self.forms._u = u
        mm, fr = self.membrane_material, self.kin.frame
        if tangent:
            _, P, C = _membrane.membrane_stress_and_tangent(mm, F, self.definite)
        else:
            _, P = _membrane.membrane_stress(mm, F, energy=False)
        fc = _membrane.element_force(P, fr.grad_N, self._cell_scale)
        xh = self._hinge_positions(u)
        hg = self.hinges
        _, gh, Hh = _bending.bending_force_and_hessian(
            xh, hg.k, hg.rest, hessian=tangent, definite=self.definite
        )
        f_owned = self._vec_sum.sum(np.concatenate([fc.ravel(), gh.ravel()]))
        if tangent:
            Kc = _membrane.element_stiffness(C, fr.grad_N, self._cell_scale)
            self._assemble(Kc, Hh)
            if self.shell.bending_damping > 0:
                self._assemble_damping(xh)
        return self._to_local(f_owned)

    def _eliminate(self, Kc, Hh, diag_value: float) -> npt.NDArray[np.float64]:
        """``(m, 3, 3)`` blocks in the order of the pattern: cell and hinge blocks with
        grip rows and columns zeroed, then ``diag_value`` on held owned diagonals."""
        n, h = len(Kc), len(Hh)
        Kb = Kc.reshape(n, 3, 3, 3, 3).transpose(0, 1, 3, 2, 4)  # (cell, a, b, i, k)
        hc = self.held[self.kin.dofs]
        Kb = np.where((hc[:, :, None] | hc[:, None, :])[:, :, :, None, None], 0.0, Kb)
        Hb = Hh.reshape(h, 4, 3, 4, 3).transpose(0, 1, 3, 2, 4)
        hh = self._hinge_held
        Hb = np.where((hh[:, :, None] | hh[:, None, :])[:, :, :, None, None], 0.0, Hb)
        diag = (self.held[: self.n_owned] * diag_value)[:, None, None] * np.eye(3)
        return np.concatenate([Kb.reshape(-1, 3, 3), Hb.reshape(-1, 3, 3), diag])

    def _assemble(self, Kc, Hh) -> None:
        if self._mat_sum is None:
            self._mat_sum = BlockRowSum(self.comm, self._block_ranges, *self._pattern)
        self._K = self._mat_sum.matrix(self._eliminate(Kc, Hh, 1.0))

    def assemble_tangent(self) -> PETSc.Mat:
        """Assemble the tangent at the last :meth:`internal_force` state into :attr:`K`."""
        self.internal_force(self.forms._u, tangent=True)
        return self._K

    # ------------------------------------------------------------ damping
    def _assemble_damping(self, xh) -> None:
        """``C_b = sum_h 2 c_h grad theta grad theta^T`` at ``xh`` into :attr:`C`."""
        _, g, _ = _bending.dihedral_angle_derivatives(xh, hessian=False)
        Ch = (2 * self.hinges.damp)[:, None, None] * np.einsum("ni,nj->nij", g, g)
        Kc = np.zeros((len(self.kin.dofs), 9, 9))
        if self._damp_sum is None:
            self._damp_sum = BlockRowSum(self.comm, self._block_ranges, *self._pattern)
        self._C = self._damp_sum.matrix(self._eliminate(Kc, Ch, 0.0))

    @property
    def has_extra_damping(self) -> bool:
        return self.shell.bending_damping > 0

    def extra_damping_force(self, v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Bending damping ``C_b v`` with the hinge modes at the last tangent
        assembly, ``(num_local_blocks, 3)``."""
        if self._C is None:
            self.internal_force(self.forms._u, tangent=True)
        xv, yv = self._C.createVecs()
        xv.array[:] = v[: self.n_owned].ravel()
        self._C.mult(xv, yv)
        out = self._to_local(yv.array)
        xv.destroy()
        yv.destroy()
        return out

    def system_matrix(self, cK: float, cM: float, cC: float = 0.0) -> PETSc.Mat:
        """``cK K + cM M + cC C_b`` (grip rows keep a positive diagonal)."""
        A = super().system_matrix(cK, cM)
        if cC and self._C is not None:
            A.axpy(cC, self._C, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        return A

    # ------------------------------------------------------------ plasticity
    def plastic_update(self, u: npt.NDArray[np.float64]) -> int:
        """Bending plasticity at ``u``: rest angles follow past the yield angle;
        returns the global number of hinges that yielded."""
        y = self.shell.bending_yield
        if y is None:
            return 0
        theta = _bending.dihedral_angle(self._hinge_positions(u))
        rest, yielded = _bending.plastic_rest_angle(theta, self.hinges.rest, y)
        self.hinges.rest = rest
        return int(self.comm.allreduce(int(yielded.sum()), op=MPI.SUM))

    def _hinge_ids(self) -> np.ndarray:
        """``(num_hinges_here, 8)`` rank-independent name of each hinge: the
        :meth:`block_ids` of its four blocks (edge, edge, flap, flap; collective)."""
        owned = self.block_ids()[: self.n_owned].astype(np.float64)
        return self._gather(owned).reshape(-1, 8).astype(np.int64)

    def extra_state(self) -> dict:
        """The hinges' rest angles (plastic with ``bending_yield``), by hinge."""
        return {"hinge_rest": (self._hinge_ids(), self.hinges.rest)}

    def load_extra_state(self, state: dict) -> None:
        ids, rest = state["hinge_rest"]
        here = self._hinge_ids()
        with collective_errors(self.comm, (ValueError,)):
            self.hinges.rest = np.array(self.scatter_rows(ids, rest, here, "hinge"), dtype=float)

    def on_topology_change(self, transfer) -> None:
        """Move the state to ``body.mesh`` after a cut (exact copy); hinges are
        rebuilt (none across the cut) and keep their plastic rest angles."""
        if transfer is None or not transfer.changed:
            return
        self._hinges_old = self.hinges
        super().on_topology_change(transfer)
        self._hinges_old = None

    # ------------------------------------------------------------ queries
    def cauchy_stress(self, j_min: float = 1e-6) -> npt.NDArray[np.float64]:
        """``(num_local_cells, 3, 3)`` in-plane membrane Cauchy stress in world
        coordinates, ``P F^T / J`` with ``J = s1 s2`` the area ratio (guarded by
        ``j_min``) [Pa]."""
        F = self.kin.F(self.arr(self.u))
        _, P = _membrane.membrane_stress(self.membrane_material, F)
        J = np.maximum(np.sqrt(np.maximum(np.linalg.det(np.swapaxes(F, 1, 2) @ F), 0.0)), j_min)
        return P @ np.swapaxes(F, 1, 2) / J[:, None, None]

    def deformation_gradient(self) -> npt.NDArray[np.float64]:
        """``(num_local_cells, 3, 2)`` membrane ``F`` of the current state."""
        return self.kin.F(self.arr(self.u))

    def element_critical_step(self, F=None) -> float:
        """A safe critical explicit step ``2 / sqrt(lambda)`` without assembling a
        tangent (global, equal on all ranks).

        ``lambda`` bounds the largest eigenvalue of ``M^-1 K`` (membrane plus bending
        tangent at ``F`` or the current state, grip nodes excluded) from above by the
        element eigenvalue theorem, for each part separately (``lambda_max(K_m + K_b)
        <= lambda_max(K_m) + lambda_max(K_b)`` in the ``M`` inner product):

        - membrane: each node's lumped mass ``m_i`` is split among its triangles in
          proportion to their ``h w A`` (``D_e,i = m_i c_e / sum_e' c_e'``, so
          ``sum_e D_e = M``); then ``x^T K_m x = sum_e x_e^T K_e x_e <= max_e
          lambda_max(D_e^-1/2 K_e D_e^-1/2) x^T M x``;
        - bending: each node's mass is split equally among its hinges, the same bound
          over the hinges' Gauss-Newton Hessians ``2 k_h g g^T`` (``g = grad
          theta``), whose eigenvalue is ``2 k_h |D_h^-1/2 g|^2`` in closed form. The
          curvature term ``2 k_h (theta - theta_rest) grad^2 theta`` is left out
          (zero at the rest angle); the bending part is about ``h^2 / (12 h_e^2)``
          of the membrane's (0.2 % for the 1 mm panel of 40K triangles), well inside
          the integrator's ``cfl`` factor.

        The membrane part is one batched ``eigvalsh`` of the ``9 x 9`` element
        matrices (no global matrix, no Python loop over cells); see
        :meth:`element_eigenvalue_bound`. tests/shells checks the bound against the
        largest eigenvalue of the assembled ``M^-1 K``.

        Args:
            F: ``(num_local_cells, 3, 2)`` membrane gradients (None: current state).
        """
        lam = self.element_eigenvalue_bound(F)
        return 2.0 / np.sqrt(lam) if lam > 0 else np.inf

    def element_eigenvalue_bound(self, F=None) -> float:
        """Upper bound of ``lambda_max(M^-1 K)`` [1/s^2] from element eigenvalues
        (see :meth:`element_critical_step`; collective, equal on all ranks)."""
        u = self.arr(self.u)
        if F is None:
            F = self.kin.F(u)
        d = 3
        # membrane: the mass share of each triangle corner
        c = self._cell_scale
        n = len(c)
        zeros_h = np.zeros(self.hinges.num * 12)
        share = self._vec_sum.sum(np.concatenate([np.repeat(c, 9), zeros_h]))
        share = self._to_local(share)[:, 0]  # (num_local_blocks,) sum of c_e per node
        m = self.mass
        free = ~self.held.astype(bool)
        lam_m = 0.0
        if n:
            _, _, C = _membrane.membrane_stress_and_tangent(
                self.membrane_material, F, self.definite
            )
            dofs = self.kin.dofs
            De = m[dofs] * c[:, None] / np.where(share[dofs] > 0, share[dofs], np.inf)
            ok = free[dofs] & (De > 0)
            s2 = np.where(ok, 1.0 / np.where(ok, De, 1.0), 0.0)  # (n, 3) inverse shares
            lam_m = float(
                np.max(_membrane.scaled_element_eigenvalue(C, self.kin.frame.grad_N, c, s2))
            )
        # bending: the mass of a node split equally among its hinges
        lam_b = 0.0
        if self.hinges.num > 0 or self.comm.size > 1:
            count = self._vec_sum.sum(np.concatenate([np.zeros(n * 9), np.ones(len(zeros_h))]))
            owned = np.column_stack([m[: self.n_owned], count.reshape(-1, 3)[:, 0]])
            mh = self._gather(owned).reshape(-1, 4, 2)
            xh = self._hinge_positions(u)
            hg = self.hinges
            if hg.num:
                # Gauss-Newton hinge Hessian 2 k g g^T: its eigenvalue is 2 k |S g|^2
                _, g, _ = _bending.dihedral_angle_derivatives(xh, hessian=False)
                Dh = mh[:, :, 0] / np.maximum(mh[:, :, 1], 1.0)
                ok = ~self._hinge_held & (Dh > 0)
                s = np.where(ok, 1.0 / np.sqrt(np.where(ok, Dh, 1.0)), 0.0)
                sg = np.repeat(s, d, axis=1) * g  # (h, 12)
                lam_b = float(np.max(2.0 * hg.k * np.einsum("ni,ni->n", sg, sg)))
        both = np.array([max(lam_m, 0.0), max(lam_b, 0.0)])
        self.comm.Allreduce(MPI.IN_PLACE, both, op=MPI.MAX)
        return float(both.sum())

    def gershgorin_critical_step(self) -> float:
        """The former estimate, for comparison: ``2 / sqrt(lambda)`` with ``lambda``
        the largest Gershgorin row sum of the *assembled* ``M^-1/2 K M^-1/2``
        (membrane and bending tangent at the current state, grip rows excluded;
        assembles the tangent; global)."""
        self.internal_force(self.arr(self.u), tangent=True)
        ai, aj, av = self._K.getValuesCSR()  # the owned rows
        rows = np.repeat(np.arange(len(ai) - 1), np.diff(ai))
        mcol = self._mass_of_cols(aj)
        mrow = np.repeat(self.mass[: self.n_owned], 3)[rows]
        held_row = np.repeat(self.held[: self.n_owned], 3)[rows]
        vals = np.where(held_row, 0.0, np.abs(av) / np.sqrt(mrow * mcol))
        lam = np.bincount(rows, weights=vals, minlength=len(ai) - 1)
        lam_max = float(lam.max()) if len(lam) else 0.0
        lam_max = self.comm.allreduce(lam_max, op=MPI.MAX)
        return 2.0 / np.sqrt(lam_max) if lam_max > 0 else np.inf

    def _mass_of_cols(self, cols) -> npt.NDArray[np.float64]:
        blocks = np.asarray(cols, dtype=np.int64) // 3
        gather = BlockGather(self.comm, self._block_ranges, blocks)
        m = gather(self.mass[: self.n_owned, None])[:, 0]
        held = gather(self.held[: self.n_owned, None].astype(np.float64))[:, 0] > 0.5
        return np.where(held, np.inf, np.where(m > 0, m, np.inf))
