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
3. Connected components never mix vertices. A component of ``w`` holding ``w``'s
   own corner pieces (its *core*) is a real node (the first of them is
   ``real_of_vertex[w]``); every other component is a virtual node.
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
from .mesh import ParentMesh

__all__ = [
    "SimTopology",
    "build_topology",
    "sub_simplex_barycentric",
    "sub_simplex_points",
    "sub_simplex_fractions",
    "sub_simplex_measures",
    "region_fractions",
]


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
def sub_simplex_barycentric(
    parent: ParentMesh, state: CutState, cells: npt.NDArray[np.int64]
) -> npt.NDArray[np.float64]:
    """Barycentric coordinates of the local points of cells (corners, edge points,
    centre), in each cell's local vertex order.

    Edges without an embedded node get a dummy point at their midpoint (region
    volumes do not depend on it). The tetrahedron centre is the one stored in
    ``state.centre`` when the cell was first cut (see
    :class:`~vnode_dolfinx.core.cutstate.CutState`); it never moves afterwards. Uncut
    cells use the centroid of the six edge points.

    Args:
        parent: the parent mesh.
        state: its cut state.
        cells: ``(m,)`` parent cell ids.

    Returns:
        ``(m, n_points, k)`` with ``n_points`` 6 (triangles) or 11 (tetrahedra).
    """
    tab = parent.tables
    k = tab.k
    cells = np.asarray(cells, dtype=np.int64)
    m = len(cells)
    cv = parent.cells[cells]  # (m, k)
    le = tab.local_edges
    lam = state.lam[parent.cell_edges[cells]]
    lam = np.where(np.isnan(lam), 0.5, lam)
    # lam is measured from the lower vertex id of the edge
    t = np.where(cv[:, le[:, 0]] < cv[:, le[:, 1]], lam, 1.0 - lam)  # (m, ne)
    ne = len(le)
    b = np.zeros((m, k + ne + (1 if k == 4 else 0), k))
    b[:, np.arange(k), np.arange(k)] = 1.0
    b[:, k + np.arange(ne), le[:, 0]] = 1.0 - t
    b[:, k + np.arange(ne), le[:, 1]] = t
    if k == 4:
        c = state.centre[cells]
        unset = np.isnan(c).any(axis=1)
        c[unset] = b[unset, 4:10].mean(axis=1)
        b[:, 10] = c
    return b


def sub_simplex_points(
    parent: ParentMesh, state: CutState, cells: npt.NDArray[np.int64]
) -> npt.NDArray[np.float64]:
    """Rest positions of the local points of cells (corners, edge points, centre).

    The positions of :func:`sub_simplex_barycentric`.

    Args:
        parent: the parent mesh.
        state: its cut state.
        cells: ``(m,)`` parent cell ids.

    Returns:
        ``(m, n_points, gdim)`` with ``n_points`` 6 (triangles) or 11 (tetrahedra).
    """
    b = sub_simplex_barycentric(parent, state, cells)
    return np.einsum("mpk,mkd->mpd", b, parent.x[parent.cells[np.asarray(cells, np.int64)]])


def sub_simplex_fractions(
    parent: ParentMesh, state: CutState, cells: npt.NDArray[np.int64]
) -> npt.NDArray[np.float64]:
    """``(m, n_sub)`` signed measures of the sub-simplices of cells, as fractions of
    their parent cell's measure.

    Computed from barycentric coordinates, so they do not depend on the size or the
    position of the cell; corner pieces are the exact products of the fractions along
    their edges (never negative), centre pieces determinants.
    """
    tab = parent.tables
    k = tab.k
    b = sub_simplex_barycentric(parent, state, cells)
    m = b.shape[0]
    frac = np.empty((m, tab.n_sub))
    # centre pieces: the determinant of the k barycentric rows (each summing to 1) is
    # (-1)^(k-1) times that of the differences to the first row in the first k-1
    # coordinates, written out (a batched LU is several times slower)
    sp_ = tab.sub_points[k:]
    B = b[:, sp_, :]  # (m, n_centre, k, k)
    d = B[:, :, 1:, : k - 1] - B[:, :, :1, : k - 1]  # (m, n_centre, k-1, k-1)
    if k == 4:
        det = (
            d[..., 0, 0] * (d[..., 1, 1] * d[..., 2, 2] - d[..., 1, 2] * d[..., 2, 1])
            - d[..., 0, 1] * (d[..., 1, 0] * d[..., 2, 2] - d[..., 1, 2] * d[..., 2, 0])
            + d[..., 0, 2] * (d[..., 1, 0] * d[..., 2, 1] - d[..., 1, 1] * d[..., 2, 0])
        )
        frac[:, k:] = -det
    else:
        frac[:, k:] = d[..., 0, 0] * d[..., 1, 1] - d[..., 0, 1] * d[..., 1, 0]
    # corner piece i: (i, e_ij, e_ik, ...); its fraction is the product of the
    # barycentric coordinates of the edge points away from corner i
    for i in range(k):
        p = tab.sub_points[i]
        others = [int(q) for q in p if q != i]
        prod = np.ones(m)
        for q in others:
            a, bb = tab.local_edges[q - k]
            prod = prod * b[:, q, bb if a == i else a]
        frac[:, i] = prod
    return frac


def sub_simplex_measures(
    parent: ParentMesh, state: CutState, cells: npt.NDArray[np.int64]
) -> npt.NDArray[np.float64]:
    """``(m, n_sub)`` measures of the sub-simplices of cells (see
    :func:`sub_simplex_fractions`)."""
    cells = np.asarray(cells, dtype=np.int64)
    return sub_simplex_fractions(parent, state, cells) * parent.volume[cells][:, None]


def region_fractions(
    parent: ParentMesh,
    state: CutState,
    cells: npt.NDArray[np.int64],
    sub_bits: npt.NDArray[np.int64],
) -> npt.NDArray[np.float64]:
    """Material fraction of regions: the sum of their sub-simplex fractions, clamped.

    The sum is clamped to ``[corner, 1]``, where ``corner`` is the (exact, positive)
    fraction of the region's corner pieces: every region holds a corner, so the
    result lies in ``(0, 1]`` even for slivers where round-off makes the signed sum
    of the centre pieces negative. The clamp changes a fraction only by round-off of
    the centre pieces (about ``1e-16``).

    Args:
        parent: the parent mesh.
        state: its cut state.
        cells: ``(n,)`` parent cell of each region.
        sub_bits: ``(n,)`` bitmask of the region's sub-simplices.

    Returns:
        ``(n,)`` fractions of the parent cell's measure, in ``(0, 1]``.
    """
    tab = parent.tables
    uc, ui = np.unique(cells, return_inverse=True)
    frac = sub_simplex_fractions(parent, state, uc)[ui.ravel()]
    sel = (sub_bits[:, None] >> np.arange(tab.n_sub)) & 1 == 1
    total = np.where(sel, frac, 0.0).sum(axis=1)
    corner = np.where(sel[:, : tab.k], frac[:, : tab.k], 0.0).sum(axis=1)
    return np.minimum(np.maximum(total, corner), 1.0)


def _lowest_bit(x: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    low = x & -x
    return np.log2(np.maximum(low, 1)).astype(np.int64)


# ---------------------------------------------------------------- algorithm
def build_topology(state: CutState, previous: SimTopology | None = None) -> SimTopology:
    """Run the virtual node algorithm on a cut state.

    The paper (section 3): "For each distinct scoop cut out of a node's one ring, a
    virtual copy of the central node is created and donated to the nodes within the
    given scoop". It runs in two passes: first "for each node, we determine how many
    disjoint scoops have been taken out of its one ring and assign a virtual copy of
    the central node to each scoop"; then "we build the new mesh topology by
    constructing all the elements in the one ring of this central node using either
    the real neighbor or the assigned virtual copy", never "the same element (i.e.
    same exact nodes) more than once". The steps below follow that order:

    1. :func:`_cut_region`: the vertices whose one ring holds a cut cell, and those
       one rings (everything else keeps its real node and its single replica).
    2. :func:`_scoops`: the slot graph. A slot ``(w, T, R)`` is a corner ``w`` of a
       cell ``T`` and a material region ``R`` of ``T``; slots of the same ``w`` are
       linked across every facet whose corner pieces hold material on both sides.
       Its connected components are the pieces of ``w``'s one ring that hold
       together: the scoops.
    3. :func:`_nodes`: one simulation node per component. A component that holds
       ``w``'s own corner material (a "core of material" in the paper's words) is a
       real node; the first of them (in a numbering-independent order) is
       ``real_of_vertex[w]``. Several real nodes of one vertex arise where its
       corner material lies in pieces of its one ring that are no longer connected
       (a non-manifold input vertex, or after sculpting). Every other component is
       a virtual node.
    4. :func:`_replicas`: one replica per cell and region, with at corner ``u`` the
       node of the component of ``(u, T, R)``; identical node tuples in a cell are
       one replica (their regions merge).

    Then the volume fraction of every replica, its fragment, and the exact maps
    new -> old into ``previous``.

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
        TypeError: if ``state`` is not a CutState or ``previous`` not a SimTopology.
    """
    if not isinstance(state, CutState):
        raise TypeError(f"state must be a CutState, got {type(state).__name__}")
    if previous is not None:
        if not isinstance(previous, SimTopology):
            raise TypeError(
                f"previous must be a SimTopology or None, got {type(previous).__name__}"
            )
        _check_previous(state, previous)
    parent = state.parent
    region = _cut_region(state)
    scoops = _scoops(state, region)
    nodes = _nodes(state, region, scoops)
    reps = _replicas(state, region, scoops, nodes)

    cell_parent, cell_material = reps["cell_parent"], reps["cell_material"]
    volume_fraction = np.ones(len(cell_parent))
    partial = np.flatnonzero(cell_material != parent.tables.full_sub)
    if len(partial):
        volume_fraction[partial] = region_fractions(
            parent, state, cell_parent[partial], cell_material[partial]
        )
    fragment, num_fragments = _fragments(reps["cells"], len(nodes["node_parent"]))

    node_old = cell_old = None
    if previous is not None:
        node_old, cell_old = _maps_to_previous(
            previous,
            state,
            parent.k,
            region["in_a"],
            scoops["key"],
            scoops["comp_of"],
            nodes["comp_node"],
            nodes["node_parent"],
            cell_parent,
            cell_material,
        )
    stats = {
        "affected_vertices": int(len(region["vertices"])),
        "relevant_cells": int(len(region["cells"])),
        "slots": int(scoops["n_slots"]),
        "components": int(scoops["ncomp"]),
    }
    return SimTopology(
        state=state,
        cells=reps["cells"],
        cell_parent=cell_parent,
        cell_material=cell_material,
        cell_start=reps["cell_start"],
        node_parent=nodes["node_parent"],
        node_is_real=nodes["node_is_real"],
        real_of_vertex=nodes["real_of_vertex"],
        volume_fraction=volume_fraction,
        fragment=fragment,
        num_fragments=num_fragments,
        node_old=node_old,
        cell_old=cell_old,
        stats=stats,
    )


def _cut_region(state: CutState) -> dict:
    """Step 1: the affected vertices (``in_a (nv,)`` flags, ``vertices``) of the cut
    cells, their one rings (``cells (m,)``, ``relpos (nc,)`` position in it, -1 for a
    cell outside every one ring, -2 for a cell whose material was all removed), and
    the regions of those cells (``nreg (m,)``, ``roc (m, k)`` region of each corner,
    -1 where void).

    A cell whose material was all removed (sculpting) has no region, hence no slot
    and no replica: it is left out of the one rings (``relpos`` -2), which after
    sculpting a block is most of the mesh. Its vertices still count as affected, so
    the pieces of their one rings it separated stay apart.
    """
    parent = state.parent
    tab = parent.tables
    cut = (state.mask != 0) | (state.void != 0)
    dead = cut & (tab.n_regions[state.mask, state.void] == 0)
    in_a = np.zeros(parent.num_vertices, dtype=bool)
    in_a[parent.cells[cut].ravel()] = True
    a_vertices = np.flatnonzero(in_a)
    ring = in_a[parent.cells].any(axis=1)  # the one rings of the affected vertices
    rel = np.flatnonzero(ring & ~dead)
    relpos = np.full(parent.num_cells, -1, dtype=np.int64)
    relpos[dead] = -2
    relpos[rel] = np.arange(len(rel))
    rmask, rvoid = state.mask[rel], state.void[rel]
    return {
        "in_a": in_a,
        "vertices": a_vertices,
        "cells": rel,
        "relpos": relpos,
        "mask": rmask,
        "void": rvoid,
        "nreg": tab.n_regions[rmask, rvoid],
        "roc": tab.region_of_corner[rmask, rvoid],
    }


def _slot(t, j, r, k):
    """Slot id of corner ``j`` and region ``r`` of relevant cell ``t`` (``k`` corners,
    at most ``k`` regions per cell)."""
    return (t * k + j) * k + r


def _scoops(state: CutState, region: dict) -> dict:
    """Step 2: the slot graph and its connected components (the scoops).

    Returns a dict with ``n_slots``; ``valid`` slot ids, their ``label`` component,
    ``vert`` parent vertex, ``core`` flag (the slot's region holds the vertex's own
    corner), ``key`` a numbering-stable key ``(parent cell * k + j) * k + r``; and
    ``comp_of`` (component index of each valid slot, ``0 .. ncomp-1``), ``ncomp``.
    """
    parent = state.parent
    k = parent.k
    in_a, rel, relpos, roc, nreg = (
        region["in_a"],
        region["cells"],
        region["relpos"],
        region["roc"],
        region["nreg"],
    )
    m = len(rel)
    n_slots = m * k * k
    rcells = parent.cells[rel]
    if m:
        # links across facets shared by two relevant cells: corner pieces only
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
        r1 = roc[t1[:, None], loc[:, 0, iu]]
        r2 = roc[t2[:, None], loc[:, 1, iu]]
        ok = in_a[w] & (r1 >= 0) & (r2 >= 0)
        s1 = _slot(t1[:, None], loc[:, 0, iw], r1, k)[ok]
        s2 = _slot(t2[:, None], loc[:, 1, iw], r2, k)[ok]
        graph = sp.coo_matrix(
            (np.ones(len(s1), dtype=np.int8), (s1, s2)), shape=(n_slots, n_slots)
        ).tocsr()
        _, label = connected_components(graph, directed=False)
    else:
        label = np.zeros(0, dtype=np.int64)
    tt, jj, rr = np.meshgrid(np.arange(m), np.arange(k), np.arange(k), indexing="ij")
    tt, jj, rr = tt.ravel(), jj.ravel(), rr.ravel()
    vert = rcells[tt, jj]
    valid = np.flatnonzero((rr < nreg[tt]) & in_a[vert])  # slot ids equal positions
    comps, comp_of = np.unique(label[valid], return_inverse=True)
    return {
        "n_slots": n_slots,
        "valid": valid,
        "vert": vert[valid],
        "core": rr[valid] == roc[tt[valid], jj[valid]],
        "key": (rel[tt[valid]] * k + jj[valid]) * k + rr[valid],
        "comp_of": comp_of.ravel(),
        "ncomp": len(comps),
    }


def _nodes(state: CutState, region: dict, scoops: dict) -> dict:
    """Step 3: real and virtual nodes from the components.

    A component holding its vertex's own corner material is a real node; the first
    one per vertex (smallest key) is ``real_of_vertex``. Numbering: the first real
    node of every vertex that has one, in parent vertex order, then the other nodes
    (further real nodes and virtual nodes) ordered by parent vertex and key.
    """
    parent = state.parent
    nv = parent.num_vertices
    comp_of, ncomp = scoops["comp_of"], scoops["ncomp"]
    comp_key = np.full(ncomp, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(comp_key, comp_of, scoops["key"])
    comp_core = np.zeros(ncomp, dtype=bool)
    comp_core[comp_of[scoops["core"]]] = True
    comp_vert = np.zeros(ncomp, dtype=np.int64)
    comp_vert[comp_of] = scoops["vert"]

    # the first core component (smallest key) of each vertex is its real node
    core_ids = np.flatnonzero(comp_core)
    core_sorted = core_ids[np.lexsort((comp_key[core_ids], comp_vert[core_ids]))]
    firsts = np.ones(len(core_sorted), dtype=bool)
    firsts[1:] = comp_vert[core_sorted][1:] != comp_vert[core_sorted][:-1]
    comp_first = np.zeros(ncomp, dtype=bool)
    comp_first[core_sorted[firsts]] = True

    has_cells = np.zeros(nv, dtype=bool)
    has_cells[parent.cells.ravel()] = True
    has_real = has_cells & ~region["in_a"]
    has_real[comp_vert[comp_first]] = True
    real_of_vertex = np.full(nv, -1, dtype=np.int64)
    real_vertices = np.flatnonzero(has_real)
    n_first = len(real_vertices)
    real_of_vertex[real_vertices] = np.arange(n_first)

    rest = np.flatnonzero(~comp_first)
    rest = rest[np.lexsort((comp_key[rest], comp_vert[rest]))]
    comp_node = np.empty(ncomp, dtype=np.int64)
    comp_node[comp_first] = real_of_vertex[comp_vert[comp_first]]
    comp_node[rest] = n_first + np.arange(len(rest))
    node_parent = np.concatenate([real_vertices, comp_vert[rest]])
    node_is_real = np.concatenate([np.ones(n_first, dtype=bool), comp_core[rest]])
    slot_node = np.full(scoops["n_slots"], -1, dtype=np.int64)
    slot_node[scoops["valid"]] = comp_node[comp_of]
    return {
        "node_parent": node_parent,
        "node_is_real": node_is_real,
        "real_of_vertex": real_of_vertex,
        "comp_node": comp_node,
        "slot_node": slot_node,
    }


def _replicas(state: CutState, region: dict, scoops: dict, nodes: dict) -> dict:
    """Step 4: replica cells (``cells (n_rep, k)`` sim nodes), ``cell_parent``,
    ``cell_material`` (sub-simplex bitmask) and ``cell_start`` offsets; duplicates
    within a cell merged, replicas of a cell ordered by their lowest sub-simplex."""
    parent = state.parent
    tab = parent.tables
    k, nc = parent.k, parent.num_cells
    rel, relpos, nreg = region["cells"], region["relpos"], region["nreg"]
    in_a, real_of_vertex, slot_node = region["in_a"], nodes["real_of_vertex"], nodes["slot_node"]
    m = len(rel)
    rcells = parent.cells[rel]
    rt = np.repeat(np.arange(m), nreg)
    rreg = np.arange(len(rt)) - np.repeat(np.cumsum(nreg) - nreg, nreg)
    rsub = tab.region_sub[region["mask"][rt], region["void"][rt], rreg]
    rnodes = np.empty((len(rt), k), dtype=np.int64)
    for j in range(k):
        v = rcells[rt, j]
        rnodes[:, j] = np.where(in_a[v], slot_node[_slot(rt, j, rreg, k)], real_of_vertex[v])
    if len(rt):
        # the distinct rows (cell, nodes) in lexicographic order, their regions merged
        rows = np.column_stack([rt, rnodes])
        o = np.lexsort(rows.T[::-1])
        rows = rows[o]
        starts = np.flatnonzero(np.r_[True, (rows[1:] != rows[:-1]).any(axis=1)])
        usub = np.bitwise_or.reduceat(rsub[o], starts)
        rt, rnodes, rsub = rows[starts, 0], rows[starts, 1:], usub
        o = np.lexsort((_lowest_bit(rsub), rt))
        rt, rnodes, rsub = rt[o], rnodes[o], rsub[o]

    counts = np.ones(nc, dtype=np.int64)
    counts[relpos == -2] = 0  # all material removed: no replica
    counts[rel] = np.bincount(rt, minlength=m) if m else 0
    cell_start = np.zeros(nc + 1, dtype=np.int64)
    np.cumsum(counts, out=cell_start[1:])
    n_rep = int(cell_start[-1])
    cells = np.empty((n_rep, k), dtype=np.int64)
    cell_material = np.full(n_rep, tab.full_sub, dtype=np.int64)
    plain = relpos == -1
    cells[cell_start[:-1][plain]] = real_of_vertex[parent.cells[plain]]
    if len(rt):
        pos = cell_start[rel][rt] + (
            np.arange(len(rt)) - np.repeat(np.cumsum(counts[rel]) - counts[rel], counts[rel])
        )
        cells[pos] = rnodes
        cell_material[pos] = rsub
    return {
        "cells": cells,
        "cell_parent": np.repeat(np.arange(nc), counts),
        "cell_material": cell_material,
        "cell_start": cell_start,
    }


def _fragments(cells: npt.NDArray[np.int64], num_nodes: int) -> tuple[npt.NDArray[np.int64], int]:
    """Fragment label of every replica: replicas sharing sim nodes are connected."""
    k = cells.shape[1]
    rows = np.repeat(cells[:, 0], k - 1)
    cols = cells[:, 1:].ravel()
    g = sp.coo_matrix(
        (np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(num_nodes, num_nodes)
    )
    _, nlabel = connected_components(g.tocsr(), directed=False)
    used, fragment = np.unique(nlabel[cells[:, 0]], return_inverse=True)
    return fragment.ravel().astype(np.int64), int(len(used))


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
