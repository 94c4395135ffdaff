"""Fracture on a distributed :class:`~vnode_dolfinx.bridge.cutbody.CutBody` (collective).

The cut decisions must be the same on every rank for the cells several ranks hold,
and the same as a serial run, for any partition. Each rank exchanges data only with
the ranks it shares parent vertices with (its neighbours), and only about the cells
of the partition boundary (:class:`GhostExchange`):

1. smoothing (:func:`~vnode_dolfinx.fracture.criterion.smooth_stress`): before every
   pass, the ghost cells that are face neighbours of owned cells take their owner's
   value (one neighbour exchange of those rows), so every owned cell's pass sees
   exact neighbour values, summed in ascending global id order: the owned values
   are the serial ones, bit for bit, whatever the partition;
2. each rank decides for the cells it owns only (an owned cell's crack neighbours
   are local, so its propagation bias is exact), with the tie rule of
   :class:`~vnode_dolfinx.fracture.Fracture` (``tie_tolerance``);
3. initiation budget: each rank offers its best candidates (at most the number that
   may start this step), all ranks pick the same ones (largest quantised excess
   first, ties by global id); with no limit nothing is exchanged;
4. decisions go to the neighbours that hold the decided cells as ghosts (round 1);
   the owner of each decided cell, which holds every cell at its edges, resolves each
   new embedded node (an existing node wins, else the proposal of the smallest global
   cell id, as the serial step with ``key`` = global ids) and sends the resolved
   nodes of its cells to the same neighbours (round 2); every rank applies the cuts of
   its owned and ghost cells;
5. with ``max_rings_per_step > 1``, steps 2 and 4 repeat for the owned cells next to
   the new cuts (extension only) until no cell breaks or the bound is reached; the
   mesh is rebuilt once, at the end.

Bytes sent per step: ``passes`` times the face-ghost rows (``d * d`` floats each) plus
the decisions: they grow with the partition boundary, not with the mesh.
"""

from __future__ import annotations

import weakref

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._mpi import collective_errors, exchange_rows

from ..core.cutstate import CutState
from .criterion import face_adjacency, smooth_stress
from .fracture import Decisions, Fracture

__all__ = ["GhostExchange", "fracture_body_step", "ghost_exchange", "owner_to_ghost"]

_TAG_ROWS, _TAG_OBJ = 7101, 7102
_plans: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _nbytes(obj) -> int:
    """Payload bytes of a message made of numpy arrays (tuples, lists, None)."""
    if obj is None:
        return 0
    if isinstance(obj, np.ndarray):
        return int(obj.nbytes)
    if isinstance(obj, (tuple, list)):
        return sum(_nbytes(o) for o in obj)
    return 8


class GhostExchange:
    """Neighbour-only exchanges of per-cell data of a distributed parent mesh.

    Built once per :class:`~vnode_dolfinx.bridge.cutbody.LocalParent` (collective;
    :func:`ghost_exchange` caches it). Numbering: local parent cells of
    ``body.local`` (sorted by global id).

    Attributes:
        neighbours: ``(r,)`` the other ranks that have an owned cell at a vertex of
            this rank's owned cells (the only ranks messages go to or come from).
        ghost_send: rank -> ``(g,)`` owned cells that rank holds as ghosts (the
            vertex ghost layer), ascending global id.
        face_send: rank -> ``(f,)`` owned cells that are face neighbours of that
            rank's owned cells, ascending global id.
        face_recv: rank -> ``(f,)`` ghost cells owned there that are face neighbours
            of owned cells here, ascending global id.
        num_ghost_cells: ghost cells held here.
        bytes_sent: payload bytes this rank has sent through this object so far.
    """

    def __init__(self, comm: MPI.Comm, loc):
        self.comm = comm
        rank = comm.rank
        pm = loc.parent
        nc, k = pm.num_cells, pm.cells.shape[1]
        own = np.flatnonzero(loc.owned)
        off, sr = loc.share_offsets, loc.share_ranks
        v = pm.cells[own].ravel()
        cnt = off[v + 1] - off[v]
        cell_rep = np.repeat(np.repeat(own, k), cnt)
        idx = np.repeat(off[v], cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        pairs = np.unique(np.column_stack([sr[idx], cell_rep]), axis=0).reshape(-1, 2)
        self.neighbours = np.unique(sr).astype(np.int64)
        self.ghost_send = {
            int(r): pairs[pairs[:, 0] == r, 1] for r in np.unique(pairs[:, 0]).tolist()
        }
        # owners of the ghost cells: each owner announces the cells others ghost
        got, src = exchange_rows(comm, pairs[:, 0], loc.cell_gid[pairs[:, 1]][:, None])
        owner = np.full(nc, rank, dtype=np.int64)
        owner[np.searchsorted(loc.cell_gid, got[:, 0])] = src
        with collective_errors(comm, (RuntimeError,)):
            if (owner[~loc.owned] == rank).any():
                bad = int(loc.cell_gid[np.flatnonzero(~loc.owned & (owner == rank))[0]])
                raise RuntimeError(f"ghost_exchange: ghost cell {bad} (global id) has no owner")
        # ghost cells next to owned cells (face neighbours): the rows smoothing needs
        fg = np.flatnonzero(~loc.owned & (face_adjacency(pm) @ loc.owned.astype(float) > 0))
        req, rsrc = exchange_rows(comm, owner[fg], loc.cell_gid[fg][:, None])
        self.face_recv = {int(r): fg[owner[fg] == r] for r in np.unique(owner[fg]).tolist()}
        ri = np.searchsorted(loc.cell_gid, req[:, 0])
        self.face_send = {int(r): ri[rsrc == r] for r in np.unique(rsrc).tolist()}
        self.sends_to = {}
        for r, cells in self.ghost_send.items():
            m = np.zeros(nc, dtype=bool)
            m[cells] = True
            self.sends_to[r] = m
        self.num_ghost_cells = int((~loc.owned).sum())
        nv = pm.num_vertices
        self._ekey = pm.edges[:, 0].astype(np.int64) * nv + pm.edges[:, 1]
        self._eorder = np.argsort(self._ekey)
        self.bytes_sent = 0

    def refresh(self, values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """``values`` ``(num_local_cells, m)`` (float64) with the face ghosts' rows
        replaced by their owners' (collective over the neighbours)."""
        comm = self.comm
        out = np.array(values, dtype=np.float64, copy=True)
        if comm.size == 1:
            return out
        m = out.shape[1]
        reqs, bufs, keep = [], {}, []
        for r, cells in self.face_recv.items():
            bufs[r] = np.empty((len(cells), m))
            reqs.append(comm.Irecv(bufs[r], source=r, tag=_TAG_ROWS))
        for r, cells in self.face_send.items():
            sb = np.ascontiguousarray(out[cells])
            keep.append(sb)
            reqs.append(comm.Isend(sb, dest=r, tag=_TAG_ROWS))
            self.bytes_sent += sb.nbytes
        MPI.Request.Waitall(reqs)
        for r, cells in self.face_recv.items():
            out[cells] = bufs[r]
        return out

    def share(self, payload: dict) -> dict:
        """Send ``payload[r]`` (arrays, tuples of arrays or None) to every neighbour
        ``r`` and return what each neighbour sent here (collective over the
        neighbours)."""
        comm = self.comm
        if comm.size == 1:
            return {}
        reqs = []
        for r in self.neighbours.tolist():
            msg = payload.get(r)
            self.bytes_sent += _nbytes(msg)
            reqs.append(comm.isend(msg, dest=r, tag=_TAG_OBJ))
        got = {r: comm.recv(source=r, tag=_TAG_OBJ) for r in self.neighbours.tolist()}
        MPI.Request.waitall(reqs)
        return got

    def local_edges(self, loc, ev: npt.NDArray[np.int64]):
        """Local edge ids of edges given by global vertex pairs ``ev`` ``(p, 2)``
        (lower id first), and a mask of those held here."""
        vg = loc.vertex_gid
        nv = len(vg)
        if len(ev) == 0 or nv == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(len(ev), dtype=bool)
        va = np.minimum(np.searchsorted(vg, ev[:, 0]), nv - 1)
        vb = np.minimum(np.searchsorted(vg, ev[:, 1]), nv - 1)
        ok = (vg[va] == ev[:, 0]) & (vg[vb] == ev[:, 1])
        want = va * nv + vb  # local numbering follows global: va < vb
        ks = self._ekey[self._eorder]
        pos = np.minimum(np.searchsorted(ks, want), len(ks) - 1)
        ok &= ks[pos] == want
        return self._eorder[pos], ok


def ghost_exchange(body) -> GhostExchange:
    """The :class:`GhostExchange` of ``body.local`` (built on first use, collective)."""
    plan = _plans.get(body.local)
    if plan is None:
        plan = GhostExchange(body.comm, body.local)
        _plans[body.local] = plan
    return plan


def owner_to_ghost(body, values: npt.NDArray) -> npt.NDArray:
    """``values`` ``(num_local_cells, ...)`` with every ghost cell's row replaced by
    its owner's (collective)."""
    loc = body.local
    own = loc.owned
    parts = body.comm.allgather((loc.cell_gid[own], np.ascontiguousarray(values[own])))
    g = np.concatenate([p[0] for p in parts])
    v = np.concatenate([p[1] for p in parts])
    o = np.argsort(g)
    g, v = g[o], v[o]
    out = np.array(values, copy=True)
    gh = np.flatnonzero(~own)
    out[gh] = v[np.searchsorted(g, loc.cell_gid[gh])]
    return out


def _initiations(body, fracture: Fracture, dec: Decisions) -> Decisions:
    """The initiation budget of one step, the same choice on every rank."""
    comm, gid = body.comm, body.local.cell_gid
    ini = np.flatnonzero(dec.initiation)
    if fracture.auto_budget and comm.allreduce(bool((~dec.initiation).any()), op=MPI.LOR):
        return dec.subset(~dec.initiation)  # a crack grows somewhere: no new one
    left = fracture.initiations_left()
    if left is None and fracture.region is None:  # no limit: every candidate starts
        fracture.initiations_used += int(comm.allreduce(len(ini)))
        return dec
    if left == 0:
        return dec.subset(~dec.initiation)
    g, lv = gid[dec.cells[ini]], dec.level[ini]
    reg = (
        np.zeros(len(ini), dtype=np.int64)
        if fracture.region is None
        else fracture.region[dec.cells[ini]]
    )
    if fracture.region is None:  # only a rank's best `left` can be among the chosen
        o = np.lexsort((g, -lv))[:left]
        g, lv, reg = g[o], lv[o], reg[o]
    mine = (g.astype(np.int64), lv, reg.astype(np.int64))
    ghost_exchange(body).bytes_sent += _nbytes(mine) * max(comm.size - 1, 0)
    parts = comm.allgather(mine)
    ga = np.concatenate([p[0] for p in parts])
    la = np.concatenate([p[1] for p in parts])
    ra = np.concatenate([p[2] for p in parts])
    o = np.argsort(ga)
    ga, la, ra = ga[o], la[o], ra[o]
    take = fracture.select_initiations(la, ga, ra if fracture.region is not None else None)
    keep = ~dec.initiation
    keep[ini[np.isin(gid[dec.cells[ini]], ga[take])]] = True
    return dec.subset(keep)


def _resolve(eids, lam, key):
    """One node per edge: an existing node (key -1) wins, else the smallest key.

    Returns ``(edge ids, lam)``, unique edges, ascending."""
    o = np.lexsort((key, eids))
    e = eids[o]
    first = np.r_[True, e[1:] != e[:-1]] if len(e) else np.zeros(0, dtype=bool)
    return e[first], lam[o][first]


def _exchange_apply(body, plan: GhostExchange, state: CutState, dec: Decisions) -> CutState:
    """Round 1 and 2 of the module docstring: ``state`` with the decisions of every
    rank applied to the local cells (collective over the neighbours)."""
    loc = body.local
    gid, vg = loc.cell_gid, loc.vertex_gid
    pm = loc.parent
    # proposals, global: edge as (lower, higher) vertex gid, lam from the lower gid
    # (local numbering follows global, so that is the lower local id as well)
    ev = vg[pm.edges[dec.edge_ids]].reshape(-1, 2)
    ekey = np.where(dec.edge_existing, -1, gid[dec.edge_cell])
    msgs = {}
    for r, m in plan.sends_to.items():
        cs = m[dec.cells]
        es = m[dec.edge_cell]
        if cs.any():
            msgs[r] = (gid[dec.cells[cs]], dec.bits[cs], ev[es], dec.edge_lam[es], ekey[es])
    got = plan.share(msgs)
    cells, bits = [dec.cells], [dec.bits]
    eids, elam, ekeys = [dec.edge_ids], [dec.edge_lam], [ekey]
    for msg in got.values():
        if msg is None:
            continue
        cg, b, e, lam, kk = msg
        cells.append(np.searchsorted(gid, cg))
        bits.append(b)
        le, ok = plan.local_edges(loc, e)
        eids.append(le[ok])
        elam.append(lam[ok])
        ekeys.append(kk[ok])
    cells = np.concatenate(cells).astype(np.int64)
    bits = np.concatenate(bits).astype(np.int64)
    e_all, lam_all = _resolve(
        np.concatenate(eids).astype(np.int64),
        np.concatenate(elam),
        np.concatenate(ekeys).astype(np.int64),
    )
    # round 2: the owner of a decided cell knows every proposal for its edges
    own_edges = np.unique(pm.cell_edges[dec.cells].ravel())
    pos = np.searchsorted(e_all, own_edges)
    ok = pos < len(e_all)
    ok[ok] = e_all[pos[ok]] == own_edges[ok]
    r_e, r_lam = own_edges[ok], lam_all[pos[ok]]
    msgs = {}
    for r, m in plan.sends_to.items():
        cs = dec.cells[m[dec.cells]]
        if len(cs):
            mine = np.isin(r_e, pm.cell_edges[cs].ravel())
            msgs[r] = (vg[pm.edges[r_e[mine]]].reshape(-1, 2), r_lam[mine])
    got = plan.share(msgs)
    fe, fl, fk = [r_e], [r_lam], [np.zeros(len(r_e), dtype=np.int64)]
    for msg in got.values():
        if msg is None:
            continue
        le, ok = plan.local_edges(loc, msg[0])
        fe.append(le[ok])
        fl.append(msg[1][ok])
        fk.append(np.ones(int(ok.sum()), dtype=np.int64))
    fe_, fl_ = _resolve(
        np.concatenate(fe).astype(np.int64),
        np.concatenate(fl),
        np.concatenate(fk).astype(np.int64),
    )
    if len(cells) == 0:
        return state
    return state.with_cuts(cells, bits, fe_, fl_, on_conflict="skip")


def fracture_body_step(
    body,
    fracture: Fracture,
    sigma_cells: npt.ArrayLike,
    deformation_gradient: npt.ArrayLike | None = None,
):
    """One fracture step on a distributed body (collective).

    The same cuts, by global parent id, as :meth:`Fracture.step` on the whole
    parent mesh with ``key`` = global ids, on any number of ranks (the module
    docstring says how; docs/fracture.md states the tie rule).

    Args:
        body: the :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        fracture: a :class:`Fracture` built on ``body.local.parent`` (per-cell options
            in the local numbering, identical for a cell on every rank that holds it).
        sigma_cells: ``(num_local_cells, d, d)`` Cauchy stress per local parent cell;
            only owned rows are read.
        deformation_gradient: optional ``(num_local_cells, d, d)`` per local parent
            cell (owned rows read; the others must be finite), for the grain in
            world space.

    Returns:
        The :class:`~vnode_dolfinx.bridge.cutbody.Transfer` of the rebuild, or None
        when nothing broke on any rank (no rebuild).
    """
    loc = body.local
    comm = body.comm
    nc, d = loc.parent.num_cells, loc.parent.gdim
    s = np.asarray(sigma_cells, dtype=np.float64)
    with collective_errors(comm, (ValueError,)):
        if fracture.parent is not loc.parent:
            raise ValueError("fracture: must be built on body.local.parent")
        if s.shape != (nc, d, d):
            raise ValueError(f"sigma_cells: must have shape ({nc}, {d}, {d}), got {s.shape}")
        F = fracture.check_deformation_gradient(deformation_gradient)
    plan = ghost_exchange(body)
    if not comm.allreduce(fracture.may_break(s, loc.owned), op=MPI.LOR):
        return None  # a quiet step: no cell can reach its threshold (exact bound)
    s = np.where(loc.owned[:, None, None], s, 0.0)  # ghost rows come from their owners
    ss = smooth_stress(loc.parent, s, fracture.passes, exchange=plan.refresh, key=loc.cell_gid)
    state = new = body.state
    active = loc.owned.copy()
    cut_now = np.zeros(nc, dtype=bool)
    grew = False
    for ring in range(fracture.max_rings_per_step):
        dec = fracture.evaluate(new, ss, active=active, deformation_gradient=F, initiate=ring == 0)
        if ring == 0:
            dec = _initiations(body, fracture, dec)
        if not comm.allreduce(len(dec.cells) > 0, op=MPI.LOR):
            break
        grew = True
        nxt = _exchange_apply(body, plan, new, dec)
        cut_now |= nxt.mask != new.mask
        active = fracture.front(new, nxt) & ~cut_now & loc.owned
        new = nxt
    if not grew:
        return None

    def fracture_cuts(st: CutState) -> CutState:
        return new if st is state else st

    return body.apply_cut(fracture_cuts)
