"""The virtual node algorithm (Molino, Bao, Fedkiw 2004, section 3), vectorized.

Read next to the paper. Every distinct piece ("scoop") of a node's one ring that
the cuts separate from the node gets its own virtual copy of the node; replicas of
each cut element are built from real and virtual nodes, one per material region,
the same element never twice.

The form used here (DESIGN.md section 3) works on whole arrays:

1. Graph nodes are *slots* ``(w, T, R)``: a vertex ``w`` of a cell ``T`` in the
   one ring of a cut cell, and a material region ``R`` of ``T``.
2. For every parent facet ``F`` shared by ``T1`` and ``T2``, every vertex ``w`` of
   ``F`` and every vertex ``u`` of ``F`` whose corner piece is material on both
   sides: link ``(w, T1, region of T1 holding u)`` with ``(w, T2, region of T2
   holding u)``. Only corner pieces of a shared facet connect material; the centre
   sub-triangle of a tetrahedron face never does (paper figure 12).
3. Connected components never mix vertices. The component of ``w`` holding
   ``w``'s own corner pieces (its *core*) is the real node; every other component
   is a virtual node.
4. The replica of ``(T, R)`` uses, at corner ``u``, the node of the component of
   ``(u, T, R)``. Identical node tuples within one ``T`` are one replica.

Only vertices of cut cells need slots: a vertex whose one ring has no cut cell keeps
its real node, so the cost grows with the cut region, not with the mesh.

Cuts only accumulate, so every new region lies in one old region and every new
component in one old component: this gives the exact maps new -> old of nodes and
replicas, through which state is inherited by copy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .cutstate import CutError, CutState
from .mesh import ParentMesh, simplex_measures
from .tables import CellTables

__all__ = ["SimTopology", "build_topology", "sub_simplex_points", "sub_simplex_measures"]


@dataclass(frozen=True, eq=False)
class SimTopology:
    """The simulation mesh made by the virtual node algorithm.

    Numbering: *sim nodes* are ``0 .. num_nodes-1``, real nodes first in increasing
    parent vertex order, then virtual nodes ordered by parent vertex. *Replicas*
    (simulation cells) are ordered by parent cell; the replicas of parent cell ``c``
    are ``cell_start[c]:cell_start[c + 1]``.

    Attributes:
        state: the cut state this topology was built from.
        cells: ``(num_replicas, k)`` sim node of each corner, in the local vertex
            order of the parent cell.
        cell_parent: ``(num_replicas,)`` parent cell of each replica.
        cell_material: ``(num_replicas,)`` bitmask of the sub-simplices
            (:mod:`~vnode_dolfinx.core.tables`) that hold this replica's material.
        cell_start: ``(num_parent_cells + 1,)`` offsets of the replicas of each parent
            cell.
        node_parent: ``(num_nodes,)`` parent vertex of each sim node.
        node_is_real: ``(num_nodes,)`` True for real nodes.
        real_of_vertex: ``(num_parent_vertices,)`` the real sim node of each parent
            vertex, ``-1`` where all its material was removed.
        volume_fraction: ``(num_replicas,)`` material volume (area) over parent cell
            volume (area).
        fragment: ``(num_replicas,)`` fragment label, ``0 .. num_fragments-1``.
        node_old: ``(num_nodes,)`` sim node of the previous topology this node
            inherits its state from, or None without a previous topology.
        cell_old: ``(num_replicas,)`` replica of the previous topology this replica
            inherits its state from, or None.
    """

    state: CutState
    cells: npt.NDArray[np.int64]
    cell_parent: npt.NDArray[np.int64]
    cell_material: npt.NDArray[np.int64]
    cell_start: npt.NDArray[np.int64]
    node_parent: npt.NDArray[np.int64]
    node_is_real: npt.NDArray[np.bool_]
    real_of_vertex: npt.NDArray[np.int64]
    volume_fraction: npt.NDArray[np.float64]
    fragment: npt.NDArray[np.int64]
    num_fragments: int
    node_old: npt.NDArray[np.int64] | None = None
    cell_old: npt.NDArray[np.int64] | None = None
    stats: dict = field(default_factory=dict, compare=False)

    @property
    def parent(self) -> ParentMesh:
        return self.state.parent

    @property
    def num_nodes(self) -> int:
        return self.node_parent.shape[0]

    @property
    def num_replicas(self) -> int:
        return self.cells.shape[0]

    @property
    def num_virtual(self) -> int:
        return int((~self.node_is_real).sum())

    @cached_property
    def x(self) -> npt.NDArray[np.float64]:
        """``(num_nodes, gdim)`` rest positions of the sim nodes (a virtual node sits
        on its real parent)."""
        return self.parent.x[self.node_parent]

    @cached_property
    def material_volume(self) -> npt.NDArray[np.float64]:
        """``(num_replicas,)`` material volume (area) of each replica."""
        return self.volume_fraction * self.parent.volume[self.cell_parent]

    def fragment_volumes(self) -> npt.NDArray[np.float64]:
        """``(num_fragments,)`` material volume of each fragment."""
        return np.bincount(
            self.fragment, weights=self.material_volume, minlength=self.num_fragments
        )

    def summary(self) -> dict[str, int]:
        """Counts that do not depend on numbering (for tests and MPI checks)."""
        return {
            "nodes": self.num_nodes,
            "virtual_nodes": self.num_virtual,
            "replicas": self.num_replicas,
            "fragments": self.num_fragments,
            "cut_cells": int(len(self.state.cut_cells)),
        }


# ----------------------------------------------------------------- geometry
def sub_simplex_points(
    parent: ParentMesh, state: CutState, cells: npt.NDArray[np.int64]
) -> npt.NDArray[np.float64]:
    """Rest positions of the local points of cells (corners, edge points, centre).

    Edges without an embedded node get a dummy point at their midpoint (region
    volumes do not depend on it). The tetrahedron centre is the centroid of the quad
    points when exactly one quad cut is present, else of the six edge points.

    Args:
        parent: the parent mesh.
        state: its cut state.
        cells: ``(m,)`` parent cell ids.

    Returns:
        ``(m, n_points, gdim)`` with ``n_points`` 6 (triangles) or 11 (tetrahedra).
    """
    tab = parent.tables
    cv = parent.cells[cells]  # (m, k)
    x = parent.x
    le = tab.local_edges
    e = parent.cell_edges[cells]  # (m, ne)
    lam = state.lam[e]
    lam = np.where(np.isnan(lam), 0.5, lam)
    a, b = cv[:, le[:, 0]], cv[:, le[:, 1]]
    # lam is measured from the lower vertex id of the edge
    t = np.where(a < b, lam, 1.0 - lam)[..., None]
    ep = (1.0 - t) * x[a] + t * x[b]
    pts = [x[cv], ep]
    if tab.k == 4:
        mask = state.mask[cells]
        quads = (mask >> 4) & 7
        one_quad = (quads == 1) | (quads == 2) | (quads == 4)
        c6 = ep.mean(axis=1)
        q = np.where(quads == 2, 1, np.where(quads == 4, 2, 0))
        qedges = tab.cut_edges[4 + q]  # (m,) local edge bitmask
        w = ((qedges[:, None] >> np.arange(6)) & 1).astype(np.float64)
        c4 = np.einsum("me,med->md", w, ep) / 4.0
        pts.append(np.where(one_quad[:, None], c4, c6)[:, None, :])
    return np.concatenate(pts, axis=1)


def sub_simplex_measures(
    parent: ParentMesh, state: CutState, cells: npt.NDArray[np.int64]
) -> npt.NDArray[np.float64]:
    """``(m, n_sub)`` measures of the sub-simplices of cells (see
    :func:`sub_simplex_points`)."""
    tab = parent.tables
    pts = sub_simplex_points(parent, state, cells)
    sp_ = pts[:, tab.sub_points, :]  # (m, n_sub, k, gdim)
    m = len(cells)
    return simplex_measures(sp_.reshape(m * tab.n_sub, tab.k, parent.gdim)).reshape(m, tab.n_sub)


def _bits_to_measure(
    meas: npt.NDArray[np.float64], bits: npt.NDArray[np.int64], n_sub: int
) -> npt.NDArray[np.float64]:
    sel = (bits[:, None] >> np.arange(n_sub)) & 1
    return (meas * sel).sum(axis=1)


def _lowest_bit(x: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    low = x & -x
    return np.log2(np.maximum(low, 1)).astype(np.int64)


# ---------------------------------------------------------------- algorithm
def build_topology(state: CutState, previous: SimTopology | None = None) -> SimTopology:
    """Run the virtual node algorithm on a cut state.

    Args:
        state: embedded nodes and cuts on the parent mesh.
        previous: the topology of an earlier state of the same parent whose cuts are
            a subset of ``state``'s; if given, the result carries exact maps
            ``node_old`` and ``cell_old`` into it.

    Returns:
        The simulation topology (see :class:`SimTopology` for the numbering).

    Raises:
        CutError: if ``previous`` belongs to another parent mesh or has cuts that
            ``state`` lacks.
    """
    parent = state.parent
    tab: CellTables = parent.tables
    k = parent.k
    nv, nc = parent.num_vertices, parent.num_cells
    if previous is not None:
        _check_previous(state, previous)

    special = state.cut_cells
    in_a = np.zeros(nv, dtype=bool)
    in_a[parent.cells[special].ravel()] = True
    a_vertices = np.flatnonzero(in_a)

    # Relevant cells: the one rings of the affected vertices.
    vc = parent.vertex_cells
    rel = np.unique(vc[a_vertices].indices) if len(a_vertices) else np.zeros(0, np.int64)
    m = len(rel)
    relpos = np.full(nc, -1, dtype=np.int64)
    relpos[rel] = np.arange(m)
    rmask, rvoid = state.mask[rel], state.void[rel]
    nreg = tab.n_regions[rmask, rvoid]  # (m,)
    roc = tab.region_of_corner[rmask, rvoid]  # (m, k)
    rcells = parent.cells[rel]  # (m, k)
    R = k  # at most one region per corner

    def slot(t, j, r):
        return (t * k + j) * R + r

    n_slots = m * k * R

    # Links across facets shared by two relevant cells (step 2).
    if m:
        cand = np.unique(parent.cell_facets[rel].ravel())
        fc = parent.facet_cells[cand]
        both = fc[:, 1] >= 0
        cand, fc = cand[both], fc[both]
        both = (relpos[fc[:, 0]] >= 0) & (relpos[fc[:, 1]] >= 0)
        cand, fc = cand[both], fc[both]
        t1, t2 = relpos[fc[:, 0]], relpos[fc[:, 1]]
        loc = parent.facet_local[cand]  # (nf, 2, k-1)
        fverts = parent.facets[cand]  # (nf, k-1)
        iw, iu = np.meshgrid(np.arange(k - 1), np.arange(k - 1), indexing="ij")
        iw, iu = iw.ravel(), iu.ravel()
        w = fverts[:, iw]  # (nf, p)
        j1w, j2w = loc[:, 0, iw], loc[:, 1, iw]
        r1 = roc[t1[:, None], loc[:, 0, iu]]
        r2 = roc[t2[:, None], loc[:, 1, iu]]
        ok = in_a[w] & (r1 >= 0) & (r2 >= 0)
        s1 = slot(t1[:, None], j1w, r1)[ok]
        s2 = slot(t2[:, None], j2w, r2)[ok]
        graph = sp.coo_matrix(
            (np.ones(len(s1), dtype=np.int8), (s1, s2)), shape=(n_slots, n_slots)
        ).tocsr()
        _, label = connected_components(graph, directed=False)
    else:
        label = np.zeros(0, dtype=np.int64)

    # Valid slots and their components (step 3).
    tt, jj, rr = np.meshgrid(np.arange(m), np.arange(k), np.arange(R), indexing="ij")
    tt, jj, rr = tt.ravel(), jj.ravel(), rr.ravel()
    vert = rcells[tt, jj]
    valid = (rr < nreg[tt]) & in_a[vert]
    vs = np.flatnonzero(valid)  # slot ids equal positions here
    vs_label = label[vs]
    vs_vert = vert[vs]
    vs_core = rr[vs] == roc[tt[vs], jj[vs]]
    vs_key = (rel[tt[vs]] * k + jj[vs]) * R + rr[vs]  # global, numbering-stable key

    comps, comp_of = np.unique(vs_label, return_inverse=True)
    ncomp = len(comps)
    comp_key = np.full(ncomp, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(comp_key, comp_of, vs_key)
    comp_core = np.zeros(ncomp, dtype=bool)
    comp_core[comp_of[vs_core]] = True
    comp_vert = np.zeros(ncomp, dtype=np.int64)
    comp_vert[comp_of] = vs_vert

    # First core component (smallest key) of each vertex is its real node.
    core_ids = np.flatnonzero(comp_core)
    order = np.lexsort((comp_key[core_ids], comp_vert[core_ids]))
    core_sorted = core_ids[order]
    firsts = np.ones(len(core_sorted), dtype=bool)
    firsts[1:] = comp_vert[core_sorted][1:] != comp_vert[core_sorted][:-1]
    comp_real = np.zeros(ncomp, dtype=bool)
    comp_real[core_sorted[firsts]] = True

    has_cells = np.zeros(nv, dtype=bool)
    has_cells[parent.cells.ravel()] = True
    has_real = has_cells & ~in_a
    has_real[comp_vert[comp_real]] = True
    real_of_vertex = np.full(nv, -1, dtype=np.int64)
    real_vertices = np.flatnonzero(has_real)
    n_real = len(real_vertices)
    real_of_vertex[real_vertices] = np.arange(n_real)

    virt = np.flatnonzero(~comp_real)
    virt = virt[np.lexsort((comp_key[virt], comp_vert[virt]))]
    comp_node = np.empty(ncomp, dtype=np.int64)
    comp_node[comp_real] = real_of_vertex[comp_vert[comp_real]]
    comp_node[virt] = n_real + np.arange(len(virt))
    node_parent = np.concatenate([real_vertices, comp_vert[virt]])
    node_is_real = np.zeros(len(node_parent), dtype=bool)
    node_is_real[:n_real] = True

    slot_node = np.full(n_slots, -1, dtype=np.int64)
    slot_node[vs] = comp_node[comp_of]

    # Replicas of relevant cells (step 4), duplicates merged.
    rt = np.repeat(np.arange(m), nreg)
    rreg = np.arange(len(rt)) - np.repeat(np.cumsum(nreg) - nreg, nreg)
    rsub = tab.region_sub[rmask[rt], rvoid[rt], rreg]
    rnodes = np.empty((len(rt), k), dtype=np.int64)
    for j in range(k):
        v = rcells[rt, j]
        rnodes[:, j] = np.where(in_a[v], slot_node[slot(rt, j, rreg)], real_of_vertex[v])
    if len(rt):
        keyrows = np.column_stack([rt, rnodes])
        uniq, inv = np.unique(keyrows, axis=0, return_inverse=True)
        inv = inv.ravel()
        usub = np.zeros(len(uniq), dtype=np.int64)
        np.bitwise_or.at(usub, inv, rsub)
        rt, rnodes, rsub = uniq[:, 0], uniq[:, 1:], usub
        # order the replicas of each cell by their lowest material sub-simplex
        o = np.lexsort((_lowest_bit(rsub), rt))
        rt, rnodes, rsub = rt[o], rnodes[o], rsub[o]

    counts = np.ones(nc, dtype=np.int64)
    counts[rel] = np.bincount(rt, minlength=m) if m else 0
    cell_start = np.zeros(nc + 1, dtype=np.int64)
    np.cumsum(counts, out=cell_start[1:])
    n_rep = int(cell_start[-1])
    cells = np.empty((n_rep, k), dtype=np.int64)
    cell_parent = np.repeat(np.arange(nc), counts)
    cell_material = np.full(n_rep, tab.full_sub, dtype=np.int64)
    plain = relpos < 0
    cells[cell_start[:-1][plain]] = real_of_vertex[parent.cells[plain]]
    if len(rt):
        first = cell_start[rel]
        pos = first[rt] + (
            np.arange(len(rt)) - np.repeat(np.cumsum(counts[rel]) - counts[rel], counts[rel])
        )
        cells[pos] = rnodes
        cell_material[pos] = rsub
    else:
        pos = np.zeros(0, dtype=np.int64)

    # Material fraction of partial replicas.
    volume_fraction = np.ones(n_rep)
    partial = np.flatnonzero(cell_material != tab.full_sub)
    if len(partial):
        pc = cell_parent[partial]
        uc, ui = np.unique(pc, return_inverse=True)
        meas = sub_simplex_measures(parent, state, uc)
        volume_fraction[partial] = (
            _bits_to_measure(meas[ui.ravel()], cell_material[partial], tab.n_sub)
            / parent.volume[pc]
        )

    # Fragments: material-connected replicas share sim nodes and vice versa.
    nn = len(node_parent)
    rows = np.repeat(cells[:, 0], k - 1)
    cols = cells[:, 1:].ravel()
    g = sp.coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(nn, nn))
    _, nlabel = connected_components(g.tocsr(), directed=False)
    used, fragment = np.unique(nlabel[cells[:, 0]], return_inverse=True)
    fragment = fragment.ravel().astype(np.int64)

    node_old = cell_old = None
    if previous is not None:
        node_old, cell_old = _maps_to_previous(
            previous,
            state,
            k,
            in_a,
            vs_key,
            comp_of,
            comp_node,
            node_parent,
            cell_parent,
            cell_material,
        )

    stats = {
        "affected_vertices": int(len(a_vertices)),
        "relevant_cells": int(m),
        "slots": int(n_slots),
        "components": int(ncomp),
    }
    return SimTopology(
        state=state,
        cells=cells,
        cell_parent=cell_parent,
        cell_material=cell_material,
        cell_start=cell_start,
        node_parent=node_parent,
        node_is_real=node_is_real,
        real_of_vertex=real_of_vertex,
        volume_fraction=volume_fraction,
        fragment=fragment,
        num_fragments=int(len(used)),
        node_old=node_old,
        cell_old=cell_old,
        stats=stats,
    )


def _check_previous(state: CutState, previous: SimTopology) -> None:
    old = previous.state
    if old.parent is not state.parent:
        raise CutError("previous topology belongs to a different parent mesh")
    lost = (old.mask & ~state.mask) | (old.void & ~state.void)
    if lost.any():
        c = int(np.flatnonzero(lost)[0])
        raise CutError(
            f"cell {c}: the previous topology has cuts the new state lacks; cuts only accumulate"
        )
    had = ~np.isnan(old.lam)
    if had.any() and not np.array_equal(old.lam[had], state.lam[had]):
        e = int(np.flatnonzero(had)[np.flatnonzero(old.lam[had] != state.lam[had])[0]])
        raise CutError(f"edge {e}: its embedded node moved since the previous topology")


def _old_replica(
    previous: SimTopology, cells: npt.NDArray[np.int64], sub: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    """Replica of ``previous`` of parent cell ``cells[i]`` holding sub-simplex
    ``sub[i]``."""
    start = previous.cell_start[cells]
    count = previous.cell_start[cells + 1] - start
    out = np.full(len(cells), -1, dtype=np.int64)
    for off in range(int(count.max()) if len(cells) else 0):
        cand = start + off
        ok = (off < count) & (out < 0)
        ok[ok] = ((previous.cell_material[cand[ok]] >> sub[ok]) & 1) == 1
        out[ok] = cand[ok]
    return out


def _maps_to_previous(
    previous, state, k, in_a, vs_key, comp_of, comp_node, node_parent, cell_parent, cell_material
):
    """Exact maps new -> old of nodes and replicas (see the module docstring)."""
    tab = state.parent.tables
    R = k
    n_nodes = len(node_parent)
    node_old = np.full(n_nodes, -1, dtype=np.int64)
    # Nodes of vertices outside the cut region: their real node, as before.
    outside = ~in_a[node_parent]
    node_old[outside] = previous.real_of_vertex[node_parent[outside]]
    # Nodes made from components: a representative slot (cell, corner j, region r),
    # whose lowest material sub-simplex lies in exactly one old replica.
    imax = np.iinfo(np.int64).max
    best = np.full(n_nodes, imax, dtype=np.int64)
    np.minimum.at(best, comp_node[comp_of], vs_key)
    from_comp = np.flatnonzero(best < imax)
    key = best[from_comp]
    cell, j, r = key // (k * R), (key // R) % k, key % R
    sub = _lowest_bit(tab.region_sub[state.mask[cell], state.void[cell], r])
    rep = _old_replica(previous, cell, sub)
    node_old[from_comp] = previous.cells[rep, j]
    cell_old = _old_replica(previous, cell_parent, _lowest_bit(cell_material))
    return node_old, cell_old
