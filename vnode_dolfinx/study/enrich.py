"""Crack-tip enrichment of the virtual node replicas (2D, P1).

The replicas of the virtual node algorithm already carry the jump across the crack
(the phantom-node form of Heaviside enrichment). This module adds the four Williams
branch functions of each tip, in the tip frame ``(r, t)``,

.. math::

    F = \\left[\\sqrt r \\sin\\tfrac t2,\\ \\sqrt r \\cos\\tfrac t2,\\
        \\sqrt r \\sin\\tfrac t2 \\sin t,\\ \\sqrt r \\cos\\tfrac t2 \\sin t\\right],

at the simulation nodes ``J`` near the tip:
``u = sum_i N_i u_i + sum_{i in J} N_i sum_k F_k b_ik`` (``b_ik`` in R^2).

- Which nodes: ``"tip"`` (topological) the nodes of the simulation cells that contain
  the tip; a radius ``r_e`` (geometric) adds every node within ``r_e`` of the tip.
  Real and virtual nodes alike: a virtual node carries the field of the side its
  replica holds.
- Angle branch: on each simulation cell the angle ``t`` is continued from the angle
  of the cell's material centroid, so a replica of a cut cell sees its own side of
  the crack (upper face ``t -> +pi``, lower face ``t -> -pi``) and an uncut cell the
  plain ``atan2``. The enriched field is then continuous across every edge the
  material crosses and free to jump across the crack.
- Integration over material only: the material simplices of each replica
  (:func:`~vnode_dolfinx.core.quadrature.material_simplices`); a simplex holding the tip is
  split into triangles with the tip as a corner and integrated with a collapsed
  (Duffy) Gauss rule in ``s = sigma^2``, which makes the ``1/r`` stiffness integrand
  smooth; the others take a degree-11 rule.
- Solve: the small blocks ``K_se, K_ee`` are assembled in NumPy and appended to the
  dolfinx matrix (the enrichment unknowns live on the last rank), then solved by the
  same solver (:func:`~vnode_dolfinx.bridge.quasistatic.solve_quasistatic`, MUMPS LU);
  the rigid modes get zeros on the enrichment unknowns (they stay exact null vectors).

Numbering of the enrichment unknowns: tip ``t``, node ``j`` of its (sorted global)
node list, function ``k``, component ``c``: ``N_s + offset_t + 8 j + 2 k + c``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from vnode_dolfinx import _compat
from vnode_dolfinx._mpi import collective_errors, exchange_rows
from vnode_dolfinx.core.quadrature import simplex_rule
from vnode_dolfinx.physics.materials import lame_parameters

from .sif import body_material_simplices, branch_angle, tip_frame

__all__ = ["TipEnrichment", "branch_functions", "check_enrich", "parse_enrich", "tip_rule"]

Array = npt.NDArray[np.float64]
NUM_BRANCH = 4


# ------------------------------------------------------------------- options
def parse_enrich(value) -> str | float:
    """``"none"``, ``"tip"`` or a positive radius (a number or its string).

    Raises:
        ValueError: naming the bad value.
    """
    if isinstance(value, str):
        if value in ("none", "tip"):
            return value
        try:
            value = float(value)
        except ValueError:
            raise ValueError(
                f"enrich must be 'none', 'tip' or a positive radius, got {value!r}"
            ) from None
    r = float(value)
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"enrich must be 'none', 'tip' or a positive radius, got {value!r}")
    return r


def check_enrich(value, inner_radius: float, half_length: float | None = None) -> str | float:
    """Validate an enrichment option against the crack geometry.

    Args:
        value: the option (see :func:`parse_enrich`).
        inner_radius: a radius the enrichment must stay inside (the plate's free
            distance around the tip).
        half_length: half the crack length (interior cracks: the two tips' regions
            must not meet), or None.

    Returns:
        The parsed option.
    """
    e = parse_enrich(value)
    if isinstance(e, float):
        if e >= inner_radius:
            raise ValueError(
                f"enrichment radius {e!r} must be below {inner_radius:.6g} (half the "
                "distance from the tip to the plate boundary)"
            )
        if half_length is not None and e >= half_length:
            raise ValueError(
                f"enrichment radius {e!r} must be below half the crack length "
                f"{half_length:.6g} (the regions of the two tips would meet)"
            )
    return e


# --------------------------------------------------------- branch functions
def branch_functions(xi: Array, theta: Array) -> tuple[Array, Array]:
    """The four Williams branch functions and their gradients in the tip frame.

    Args:
        xi: ``(P, 2)`` points in the tip frame.
        theta: ``(P,)`` their polar angles on the branch to use.

    Returns:
        ``F (P, 4)`` and ``dF (P, 4, 2)`` (``dF[p, k, j] = dF_k / dxi_j``).
    """
    r = np.hypot(xi[:, 0], xi[:, 1])
    sr = np.sqrt(r)
    h = 0.5 * theta
    s2, c2 = np.sin(h), np.cos(h)
    st, ct = np.sin(theta), np.cos(theta)
    g = np.stack([s2, c2, s2 * st, c2 * st], axis=1)
    dg = np.stack([0.5 * c2, -0.5 * s2, 0.5 * c2 * st + s2 * ct, -0.5 * s2 * st + c2 * ct], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        fr = g / (2 * sr)[:, None]  # dF/dr
        ft = dg / sr[:, None]  # (1/r) dF/dt
    dF = np.empty(g.shape + (2,))
    dF[..., 0] = ct[:, None] * fr - st[:, None] * ft
    dF[..., 1] = st[:, None] * fr + ct[:, None] * ft
    return sr[:, None] * g, dF


def tip_rule(n: int = 8) -> tuple[Array, Array]:
    """Collapsed Gauss rule on a triangle with a ``1/r`` singularity at corner 0.

    ``x = P0 + s ((1 - t)(P1 - P0) + t (P2 - P0))`` with ``s = sigma^2``: the
    Jacobian ``2 A s ds dt = 4 A sigma^3 dsigma dt`` cancels ``1/r`` and
    ``r^{-1/2}``, Gauss-Legendre in ``sigma`` and ``t``.

    Returns:
        Barycentric coordinates ``(n*n, 3)`` and weights ``(n*n,)`` summing to 1/2
        (the reference area; multiply by ``|det|``).
    """
    x, w = np.polynomial.legendre.leggauss(n)
    g, wg = (x + 1) / 2, w / 2
    S, T = np.meshgrid(g, g, indexing="ij")
    WS, WT = np.meshgrid(wg, wg, indexing="ij")
    s = (S**2).ravel()
    t = T.ravel()
    wt = (WS * WT * 2 * S**3).ravel()  # ds dt = 2 sigma dsigma dt, area element s
    bary = np.column_stack([1 - s, s * (1 - t), s * t])
    return bary, wt


def _split_at_tip(simp: Array, owner: npt.NDArray[np.int64], tip: Array, tol: float):
    """Split the triangles ``simp (S, 3, 2)`` that hold ``tip`` into triangles with
    the tip as corner 0. Returns ``(plain, plain_owner, at_tip, at_tip_owner)``."""
    d = simp[:, 1:, :] - simp[:, :1, :]
    det = np.linalg.det(d)
    lam12 = np.linalg.solve(np.swapaxes(d, 1, 2), (tip - simp[:, 0, :])[:, :, None])[:, :, 0]
    lam = np.column_stack([1 - lam12.sum(axis=1), lam12])
    hold = (lam >= -tol).all(axis=1) & (np.abs(det) > 0)
    plain = ~hold
    tri, own = [], []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        t = np.stack(
            [np.broadcast_to(tip, (int(hold.sum()), 2)), simp[hold, a], simp[hold, b]], axis=1
        )
        tri.append(t)
        own.append(owner[hold])
    tri = np.concatenate(tri) if tri else np.zeros((0, 3, 2))
    own = np.concatenate(own) if own else np.zeros(0, dtype=np.int64)
    area = np.abs(np.linalg.det(tri[:, 1:, :] - tri[:, :1, :]))
    big = area > 1e-12 * max(float(np.abs(det).max(initial=0.0)), 1e-300)
    return simp[plain], owner[plain], tri[big], own[big]


# ---------------------------------------------------------------- enrichment
class TipEnrichment:
    """Williams branch-function enrichment of the nodes near 2D crack tips
    (collective construction).

    Args:
        body: the cut body.
        V: the P1 vector space of the solve (``solve_quasistatic`` passes its own).
        tips: ``[(tip (2,), direction (2,)), ...]``: the discrete tips and the
            direction of growth.
        mode: ``"tip"`` (the nodes of the cells holding the tip) or a radius ``r_e``
            (those nodes and every node within ``r_e``).
        E, nu, plane_stress: the material of the solve.
        n_quad: points per direction of the rules (tip rule ``n_quad`` x ``n_quad``
            per triangle, elsewhere the conical rule with ``n_quad - 2`` points).
        min_fraction: a node is not enriched when the material in its support is
            below this fraction of the support's area (sliver pieces where the crack
            meets a vertex would make the system singular).

    Attributes:
        nodes: per tip, ``(n_t,)`` sorted global dof blocks of the enriched nodes.
        num_dofs: number of enrichment unknowns (``8 sum n_t``).
        coefficients: after the solve, ``(num_dofs,)`` the ``b_ik`` (every rank).
        info: numbers for the report (enriched and dropped nodes per tip, unknowns,
            ``build_time`` (selection, quadrature, blocks) and ``augment_time``
            (the combined matrix) [s], the solve's ``relative_residual``).
    """

    def __init__(
        self,
        body,
        V,
        tips: Sequence[tuple],
        mode: str | float,
        E: float,
        nu: float,
        plane_stress: bool = False,
        n_quad: int = 8,
        min_fraction: float = 1e-4,
    ):

        t0 = time.perf_counter()
        comm = body.comm
        self.comm = comm
        self.body = body
        self.V = V
        self.tips = [(np.asarray(p, dtype=np.float64), tip_frame(d)) for p, d in tips]
        self.mode = parse_enrich(mode)
        self.mu, self.lam = (float(p) for p in lame_parameters(E, nu, plane_stress))
        self.n_quad = int(n_quad)
        msh = body.mesh
        self.n_own = msh.topology.index_map(2).size_local
        im = V.dofmap.index_map
        nb = im.size_local + im.num_ghosts
        self.gblock = np.asarray(im.local_to_global(np.arange(nb, dtype=np.int32)), np.int64)
        self.dofs = _compat.dofmap_array(V)[: self.n_own]  # (m, 3) local dof blocks
        xd = V.tabulate_dof_coordinates()[:, :2]
        self.X = xd[self.dofs]  # (m, 3, 2)
        self.N_s = im.size_global * 2
        # nodes per tip
        self._lo, self._hi = self.X.min(axis=1), self.X.max(axis=1)  # (m, 2) cell boxes
        tol = 1e-9 * float(comm.allreduce((self._hi - self._lo).max(initial=0.0), op=MPI.MAX))
        self.nodes = []
        for p, _ in self.tips:
            held = self._holds(p, tol)
            sel = np.unique(self.dofs[held].ravel())
            if isinstance(self.mode, float):
                near = np.flatnonzero(np.linalg.norm(xd - p, axis=1) <= self.mode)
                sel = np.union1d(sel, near)
            allg = comm.allgather(self.gblock[sel])
            self.nodes.append(np.unique(np.concatenate(allg)).astype(np.int64))
        # drop nodes whose support holds (almost) no material: their branch functions
        # would have (almost) zero stiffness (slivers where a crack meets a vertex)
        dropped = []
        for t in range(len(self.tips)):
            self.nodes[t], nd = self._with_material(t, min_fraction)
            dropped.append(nd)
        enr_cells = [np.isin(self.gblock, n)[self.dofs].any(axis=1) for n in self.nodes]
        both = np.zeros(self.n_own, dtype=int)
        for c in enr_cells:
            both += c
        shared = comm.allreduce(int((both > 1).sum()), op=MPI.SUM)
        with collective_errors(comm, (ValueError,)):
            if any(len(n) == 0 for n in self.nodes):
                raise ValueError("enrichment: a tip lies in no simulation cell")
            if shared:
                raise ValueError(
                    "enrichment: the regions of two tips share a cell (crack too short)"
                )
        self.offsets = np.r_[0, np.cumsum([8 * len(n) for n in self.nodes])].astype(np.int64)
        self.num_dofs = int(self.offsets[-1])
        self.coefficients = np.zeros(self.num_dofs)
        self._triplets = self._assemble(enr_cells)
        self.info = {
            "enrich": self.mode,
            "enriched_nodes": [int(len(n)) for n in self.nodes],
            "dropped_nodes": dropped,
            "enrichment_dofs": self.num_dofs,
            "build_time": comm.allreduce(time.perf_counter() - t0, op=MPI.MAX),
        }

    # ----------------------------------------------------------- geometry
    def _holds(self, p: Array, tol: float) -> npt.NDArray[np.bool_]:
        """``(m,)`` owned cells whose closed triangle holds the point ``p``."""
        box = ((self._lo <= p + tol) & (self._hi >= p - tol)).all(axis=1)
        cand = np.flatnonzero(box)
        X = self.X[cand]
        d = X[:, 1:, :] - X[:, :1, :]
        lam12 = np.linalg.solve(np.swapaxes(d, 1, 2), (p - X[:, 0, :])[:, :, None])[:, :, 0]
        lam = np.column_stack([1 - lam12.sum(axis=1), lam12])
        h = np.abs(d).max(axis=(1, 2))
        out = np.zeros(self.n_own, dtype=bool)
        out[cand] = (lam >= -(tol / np.maximum(h, 1e-300))[:, None]).all(axis=1)
        return out

    def _with_material(self, t: int, min_fraction: float) -> tuple[npt.NDArray[np.int64], int]:
        """Tip ``t``'s nodes whose support's material is at least ``min_fraction`` of
        the support's area (collective), and the number dropped."""
        nodes = self.nodes[t]
        cells = np.flatnonzero(np.isin(self.gblock, nodes)[self.dofs].any(axis=1))
        pos = self._local_index(t, cells)
        simp, own = body_material_simplices(self.body, cells)
        vol = np.bincount(
            own,
            weights=np.abs(np.linalg.det(simp[:, 1:, :] - simp[:, :1, :])),
            minlength=len(cells),
        )
        X = self.X[cells]
        area = np.abs(np.linalg.det(X[:, 1:, :] - X[:, :1, :]))
        p = pos
        on = p >= 0
        mat = np.zeros(len(nodes))
        full = np.zeros(len(nodes))
        np.add.at(mat, p[on], np.broadcast_to(vol[:, None], p.shape)[on])
        np.add.at(full, p[on], np.broadcast_to(area[:, None], p.shape)[on])
        mat = self.comm.allreduce(mat, op=MPI.SUM)
        full = self.comm.allreduce(full, op=MPI.SUM)
        keep = mat >= min_fraction * full
        return nodes[keep], int((~keep).sum())

    def _local_index(self, t: int, cells: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """``(m, 3)`` position of each node of ``cells`` in tip ``t``'s node list, -1
        where the node is not enriched."""
        g = self.gblock[self.dofs[cells]]
        nodes = self.nodes[t]
        pos = np.searchsorted(nodes, g)
        pos = np.minimum(pos, len(nodes) - 1)
        return np.where(nodes[pos] == g, pos, -1)

    def _basis(self, t: int, cells, points: Array, owner, centroid: Array):
        """Standard and enriched scalar basis at ``points (P, 2)`` of ``cells``.

        Returns:
            ``gS (P, 3, 2)`` P1 gradients, ``gE (P, 3, 4, 2)`` gradients of
            ``N_a F_k`` (zero where node ``a`` is not enriched) and the node positions
            ``pos (m, 3)`` (see :meth:`_local_index`).
        """
        p0, R = self.tips[t]
        X = self.X[cells]
        d = X[:, 1:, :] - X[:, :1, :]  # rows: edge vectors
        Binv = np.linalg.inv(d)  # grad of (l1, l2) = columns of Binv
        gl12 = np.swapaxes(Binv, 1, 2)  # (m, 2, 2): [a-1, j]
        gN = np.concatenate([-gl12.sum(axis=1, keepdims=True), gl12], axis=1)  # (m, 3, 2)
        rel = points - X[owner, 0, :]
        l12 = np.einsum("pj,paj->pa", rel, gl12[owner])
        N = np.column_stack([1 - l12.sum(axis=1), l12])  # (P, 3)
        xi = (points - p0) @ R.T
        xi_ref = ((centroid - p0) @ R.T)[owner]
        th = branch_angle(xi, xi_ref)
        F, dF = branch_functions(xi, th)
        dFx = dF @ R  # (P, 4, 2) global-frame gradients
        pos = self._local_index(t, cells)
        on = (pos[owner] >= 0).astype(np.float64)  # (P, 3)
        gE = F[:, None, :, None] * gN[owner][:, :, None, :] + N[:, :, None, None] * dFx[:, None]
        gE *= on[:, :, None, None]
        return gN[owner], gE, pos

    def _quadrature(self, t: int, cells):
        """Points, weights, owners and material centroids over the material of
        ``cells`` (tip-split collapsed rule at the tip)."""
        simp, own = body_material_simplices(self.body, cells)
        det = np.abs(np.linalg.det(simp[:, 1:, :] - simp[:, :1, :]))
        keep = det > 1e-14 * float(det.max(initial=0.0))
        simp, own, det = simp[keep], own[keep], det[keep]
        m = len(cells)
        vol = np.bincount(own, weights=det, minlength=m)
        cen = (
            np.stack(
                [
                    np.bincount(own, weights=det * simp[:, :, j].mean(axis=1), minlength=m)
                    for j in (0, 1)
                ],
                axis=1,
            )
            / np.maximum(vol, 1e-300)[:, None]
        )
        plain, own_p, at, own_t = _split_at_tip(simp, own, self.tips[t][0], 1e-10)
        pts, wts, ows = [], [], []
        for s, o, (bary, wref) in (
            (plain, own_p, simplex_rule(2, max(self.n_quad - 2, 3))),
            (at, own_t, tip_rule(self.n_quad)),
        ):
            dd = np.abs(np.linalg.det(s[:, 1:, :] - s[:, :1, :]))
            pts.append(np.einsum("qk,skd->sqd", bary, s).reshape(-1, 2))
            wts.append((dd[:, None] * wref[None, :]).ravel())
            ows.append(np.repeat(o, len(wref)))
        return np.concatenate(pts), np.concatenate(wts), np.concatenate(ows), cen

    # ----------------------------------------------------------- assembly
    def _assemble(self, enr_cells) -> Array:
        """``(T, 3)`` rows ``[global row, global column, value]`` of ``K_se``,
        ``K_es`` and ``K_ee`` from the owned cells of this rank."""
        out = []
        mu, lam = self.mu, self.lam
        for t in range(len(self.tips)):
            cells = np.flatnonzero(enr_cells[t])
            if len(cells) == 0:
                continue
            pts, w, own, cen = self._quadrature(t, cells)
            gS, gE, pos = self._basis(t, cells, pts, own, cen)
            P = len(w)
            g_all = np.concatenate([gS, gE.reshape(P, 12, 2)], axis=1)  # (P, 15, 2)
            gEf = gE.reshape(P, 12, 2)
            T = ((g_all * w[:, None, None])[:, :, :, None, None] * gEf[:, None, None]).reshape(
                P, -1
            )
            S = sp.csr_matrix((np.ones(P), (own, np.arange(P))), shape=(len(cells), P))
            T = np.asarray(S @ T).reshape(len(cells), 15, 2, 12, 2)
            dot = np.einsum("micjc->mij", T)
            K = lam * T + mu * np.swapaxes(T, 2, 4)
            K += mu * dot[:, :, None, :, None] * np.eye(2)[None, None, :, None, :]
            # global indices
            gdof = self.gblock[self.dofs[cells]]  # (m, 3)
            rs = (2 * gdof[:, :, None] + np.arange(2)).reshape(-1, 6)  # (m, 6)
            base = self.N_s + self.offsets[t] + 8 * pos  # (m, 3)
            re = base[:, :, None, None] + 2 * np.arange(4)[:, None] + np.arange(2)
            valid_e = np.broadcast_to((pos >= 0)[:, :, None, None], re.shape).reshape(-1, 24)
            re = re.reshape(-1, 24)
            rows = np.concatenate([rs, re], axis=1)  # (m, 30)
            valid_r = np.concatenate([np.ones_like(rs, dtype=bool), valid_e], axis=1)
            K = K.reshape(len(cells), 30, 24)
            R_ = np.broadcast_to(rows[:, :, None], K.shape)
            C_ = np.broadcast_to(re[:, None, :], K.shape)
            ok = valid_r[:, :, None] & valid_e[:, None, :]
            out.append(np.column_stack([R_[ok], C_[ok], K[ok]]))
            # K_es: the transpose of the standard rows
            Ks = K[:, :6, :]
            ok = np.broadcast_to(valid_e[:, None, :], Ks.shape)
            Rt = np.broadcast_to(re[:, None, :], Ks.shape)
            Ct = np.broadcast_to(rs[:, :, None], Ks.shape)
            out.append(np.column_stack([Rt[ok], Ct[ok], Ks[ok]]))
        return np.concatenate(out) if out else np.zeros((0, 3))

    # -------------------------------------------------------------- solve
    def augment(self, V, A: PETSc.Mat, b: PETSc.Vec, null_vecs: list):
        """The enriched system from the dolfinx matrix and load (the
        ``solve_quasistatic(..., augment=...)`` hook; collective).

        Returns:
            ``(M, rhs, null_vectors, finish)``; ``finish(x, uh)`` writes the P1 part
            of the solution into ``uh``, keeps the enrichment coefficients and returns
            the strain energy ``x . M x / 2``. The inputs are destroyed.
        """

        t0 = time.perf_counter()
        comm = self.comm
        last = comm.size - 1
        rs, re = A.getOwnershipRange()
        nloc = re - rs
        starts = np.array(comm.allgather(rs), dtype=np.int64)
        trip = self._triplets
        row = trip[:, 0].astype(np.int64)
        dest = np.where(row >= self.N_s, last, np.searchsorted(starts, row, side="right") - 1)
        recv, _ = exchange_rows(comm, dest.astype(np.int64), trip)
        ai, aj, av = A.getValuesCSR()
        # rows of Dirichlet dofs hold only their diagonal: the enrichment must not
        # couple to them (no lifting of the enrichment block)
        lr = np.repeat(np.arange(nloc), np.diff(ai))
        off = (np.asarray(aj) != lr + rs) & (np.asarray(av) != 0)
        bc_row = np.bincount(lr[off], minlength=nloc) == 0
        r_in = recv[:, 0].astype(np.int64)
        std = r_in < self.N_s
        hit = int(bc_row[r_in[std] - rs].sum())
        if comm.allreduce(hit, op=MPI.SUM):  # a global sum: every rank raises
            raise ValueError(
                "enrichment: the enriched cells touch held (Dirichlet) nodes; use a "
                "smaller enrichment radius or keep the grips away from the tip"
            )
        n_new = nloc + (self.num_dofs if comm.rank == last else 0)
        N = self.N_s + self.num_dofs
        r_recv = recv[:, 0].astype(np.int64)
        lrow = np.where(r_recv >= self.N_s, r_recv - self.N_s + nloc, r_recv - rs)
        # the dolfinx rows as they are (padded with the empty enrichment rows), plus
        # the few enrichment entries
        indptr = np.concatenate([ai, np.full(n_new - nloc, ai[-1], dtype=ai.dtype)])
        C = sp.csr_matrix((av, aj, indptr), shape=(n_new, N))
        C = C + sp.csr_matrix((recv[:, 2], (lrow, recv[:, 1].astype(np.int64))), shape=(n_new, N))
        C.sort_indices()
        M = PETSc.Mat().createAIJ(
            size=((n_new, N), (n_new, N)),
            csr=(
                C.indptr.astype(PETSc.IntType),
                C.indices.astype(PETSc.IntType),
                C.data.astype(PETSc.ScalarType),
            ),
            bsize=2,
            comm=comm,
        )
        M.assemble()

        def widen(v: PETSc.Vec) -> PETSc.Vec:
            w = M.createVecLeft()
            w.array[:] = 0.0
            w.array[:nloc] = v.array_r[:nloc]
            return w

        rhs = widen(b)
        nulls = [widen(v) for v in null_vecs]
        for obj in (A, b, *null_vecs):
            obj.destroy()
        self.info["augment_time"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)

        def finish(x: PETSc.Vec, uh) -> float:
            arr = x.array_r
            uh.x.array[:nloc] = arr[:nloc]
            self.coefficients = comm.bcast(
                np.array(arr[nloc:]) if comm.rank == last else None, root=last
            )
            y = M.createVecLeft()
            M.mult(x, y)
            energy = 0.5 * x.dot(y)
            y.axpy(-1.0, rhs)
            self.info["relative_residual"] = float(y.norm() / max(rhs.norm(), 1e-300))
            y.destroy()
            return float(energy)

        return M, rhs, nulls, finish

    # ---------------------------------------------------------- extraction
    def point_gradients(self, cells, points: Array, owner, centroid: Array) -> Array:
        """Displacement gradient of the enrichment at quadrature points (rank-local).

        Args:
            cells: ``(m,)`` local owned dolfinx cells; points: ``(P, 2)``; owner:
                ``(P,)`` position in ``cells``; centroid: ``(m, 2)`` material
                centroid of each cell (the angle branch).

        Returns:
            ``(P, 2, 2)`` ``du_i/dx_j`` of ``sum N_a F_k b_ak``.
        """
        cells = np.asarray(cells, dtype=np.int64)
        out = np.zeros((len(points), 2, 2))
        for t in range(len(self.tips)):
            if len(cells) == 0:
                break
            pos = self._local_index(t, cells)
            hit = np.flatnonzero((pos[owner] >= 0).any(axis=1))
            if len(hit) == 0:
                continue
            _, gE, _ = self._basis(t, cells, points[hit], owner[hit], centroid)
            b = self.coefficients[self.offsets[t] : self.offsets[t + 1]].reshape(-1, 4, 2)
            bp = b[np.maximum(pos[owner[hit]], 0)]  # (P', 3, 4, 2) [., a, k, i]
            out[hit] += np.einsum("paki,pakj->pij", bp, gE)
        return out
