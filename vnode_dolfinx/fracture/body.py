"""Fracture on a distributed :class:`~vnode_dolfinx.bridge.cutbody.CutBody` (collective).

The cut decisions must be the same on every rank for the cells several ranks hold,
and the same as a serial run. So:

1. the stress is smoothed pass by pass on all local cells, and after every pass the
   ghost cells take their owner's value (exact: an owned cell's face neighbours are
   all local);
2. each rank decides for the cells it owns only (an owned cell's crack neighbours
   are local, so its propagation bias is exact);
3. initiation candidates of all ranks are gathered and the budget is spent on the
   same cells everywhere (largest excess first, ties by global id);
4. all decisions are gathered (cells by global id, edges by global vertex pairs) and
   every rank applies the ones that touch its cells. The existing nodes a cut snaps
   to travel with it (a rank may hold a ghost cell without the cell that made the
   node); a new node proposed for one edge by several cells comes from the smallest
   global cell id, as in the serial step with ``key`` = global ids.

The gathers are ``O(global number of cells)`` per smoothing pass (simple, exact; fine
for the meshes of the tests and demos; a neighbour-only exchange is the scalable
replacement).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._mpi import collective_errors

from ..core.cutstate import CutState
from .criterion import smooth_stress
from .fracture import Decisions, Fracture

__all__ = ["fracture_body_step", "owner_to_ghost"]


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


def _apply_global(
    state: CutState, cell_gid, vertex_gid, cgid, bits, e_vgid, e_lam, e_key
) -> CutState:
    """Apply globally numbered decisions to a local state (same arguments on every
    rank)."""
    parent = state.parent
    ci = np.searchsorted(cell_gid, cgid)
    ci = np.minimum(ci, len(cell_gid) - 1)
    here = cell_gid[ci] == cgid
    va = np.minimum(np.searchsorted(vertex_gid, e_vgid[:, 0]), len(vertex_gid) - 1)
    vb = np.minimum(np.searchsorted(vertex_gid, e_vgid[:, 1]), len(vertex_gid) - 1)
    vok = (vertex_gid[va] == e_vgid[:, 0]) & (vertex_gid[vb] == e_vgid[:, 1])
    nv = parent.num_vertices
    ekey = parent.edges[:, 0] * nv + parent.edges[:, 1]
    o = np.argsort(ekey)
    lo, hi = np.minimum(va, vb), np.maximum(va, vb)
    want = lo * nv + hi
    e_lam = np.where(va <= vb, e_lam, 1.0 - e_lam)  # from the lower local vertex id
    pos = np.minimum(np.searchsorted(ekey[o], want), len(o) - 1)
    eok = vok & (ekey[o][pos] == want)
    eid = o[pos]
    m, p = int(here.sum()), int(eok.sum())
    dec = Decisions(
        cells=ci[here],
        bits=bits[here],
        excess=np.zeros(m),
        initiation=np.zeros(m, dtype=bool),
        edge_ids=eid[eok],
        edge_lam=e_lam[eok],
        edge_cell=np.zeros(p, dtype=np.int64),
        edge_existing=e_key[eok] < 0,
    )
    return Fracture.apply(state, dec, edge_key=e_key[eok])


def fracture_body_step(
    body,
    fracture: Fracture,
    sigma_cells: npt.ArrayLike,
    deformation_gradient: npt.ArrayLike | None = None,
):
    """One fracture step on a distributed body (collective).

    Args:
        body: the :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        fracture: a :class:`Fracture` built on ``body.local.parent`` (per-cell options
            in the local numbering, identical for a cell on every rank that holds it).
        sigma_cells: ``(num_local_cells, d, d)`` Cauchy stress per local parent cell;
            only owned rows are read.
        deformation_gradient: optional ``(num_local_cells, d, d)`` per local parent
            cell (owned rows read), for the grain in world space.

    Returns:
        The :class:`~vnode_dolfinx.bridge.cutbody.Transfer` of the rebuild, or None
        when nothing broke (no rebuild).
    """
    loc = body.local
    nc, d = loc.parent.num_cells, loc.parent.gdim
    s = np.asarray(sigma_cells, dtype=np.float64)
    with collective_errors(body.comm, (ValueError,)):
        if fracture.parent is not loc.parent:
            raise ValueError("fracture: must be built on body.local.parent")
        if s.shape != (nc, d, d):
            raise ValueError(f"sigma_cells: must have shape ({nc}, {d}, {d}), got {s.shape}")
        F = fracture.check_deformation_gradient(deformation_gradient)
    if F is not None:
        F = owner_to_ghost(body, F.reshape(nc, -1)).reshape(nc, d, d)

    def exch(flat):
        return owner_to_ghost(body, flat)

    s = owner_to_ghost(body, s.reshape(nc, -1)).reshape(nc, d, d)
    ss = smooth_stress(loc.parent, s, fracture.passes, exchange=exch)
    dec = fracture.evaluate(body.state, ss, active=loc.owned, deformation_gradient=F)

    # initiation budget, the same choice on every rank
    ini = np.flatnonzero(dec.initiation)
    reg = (
        np.zeros(len(ini), dtype=np.int64)
        if fracture.region is None
        else fracture.region[dec.cells[ini]]
    )
    parts = body.comm.allgather((loc.cell_gid[dec.cells[ini]], dec.excess[ini], reg))
    g = np.concatenate([p[0] for p in parts]).astype(np.int64)
    ex = np.concatenate([p[1] for p in parts])
    rg = np.concatenate([p[2] for p in parts]).astype(np.int64)
    o = np.argsort(g)
    g, ex, rg = g[o], ex[o], rg[o]
    take = fracture.select_initiations(ex, g, rg if fracture.region is not None else None)
    chosen = g[take]
    keep = ~dec.initiation
    keep[ini[np.isin(loc.cell_gid[dec.cells[ini]], chosen)]] = True
    dec = dec.subset(keep)

    # gather all decisions in global numbering (sorted, so identical on every rank)
    # edges as (lower gid, higher gid), fractions from the lower gid
    vg = loc.vertex_gid
    ev = vg[loc.parent.edges[dec.edge_ids]].reshape(-1, 2)
    swap = ev[:, 0] > ev[:, 1]
    ev = np.sort(ev, axis=1)
    elam = np.where(swap, 1.0 - dec.edge_lam, dec.edge_lam)
    ekey = np.where(dec.edge_existing, -1, loc.cell_gid[dec.edge_cell])
    parts = body.comm.allgather((loc.cell_gid[dec.cells], dec.bits, ev, elam, ekey))
    cg = np.concatenate([p[0] for p in parts]).astype(np.int64)
    bits = np.concatenate([p[1] for p in parts]).astype(np.int64)
    evg = np.concatenate([p[2] for p in parts]).astype(np.int64).reshape(-1, 2)
    lam = np.concatenate([p[3] for p in parts]).astype(np.float64)
    ek = np.concatenate([p[4] for p in parts]).astype(np.int64)
    oc = np.argsort(cg, kind="stable")
    oe = np.lexsort((ek, evg[:, 1], evg[:, 0]))
    if len(cg) == 0:
        return None

    def fracture_cuts(state, cgid, b, e_vgid, e_lam, e_key):
        return _apply_global(state, loc.cell_gid, vg, cgid, b, e_vgid, e_lam, e_key)

    return body.apply_cut(fracture_cuts, cg[oc], bits[oc], evg[oe], lam[oe], ek[oe])
