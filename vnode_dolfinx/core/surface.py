"""The embedded material surface and the map ``W`` from sim nodes to its vertices.

Paper section 4: for every replica, the boundary of its material is triangulated
and a triangle met twice with opposite orientations cancels ("surface
cancellation"). For triangles in 2D the surface is made of boundary segments; for
shells (triangles in 3D) it is the material sub-triangles themselves, quads split in
two.

Surface vertices are real nodes (every node that holds corner material is real, see
:func:`~vnode_dolfinx.core.build_topology`), embedded nodes and, for quad cuts, the
centre of the cut quad; never virtual nodes. Each is a fixed linear combination of sim node
positions, so one sparse matrix ``W`` of shape ``(num_surface_vertices, num_nodes)``
gives surface positions and velocities, ``x_surf = W @ x_sim`` (DESIGN.md section 4).

Vertex identity: a corner is its sim node; an embedded node is the pair of sim nodes
at the ends of its edge (so replicas that share both nodes share the embedded node,
and those that do not are split apart); a quad centre belongs to its replica.

Pinches: the paper keeps one embedded node per edge (section 4), so two cuts that
cross an edge snap to one node, and the pieces on either side can meet at that
point (the triangles round it form two fans) or along an edge (used by four
triangles). For volume surfaces every fan then gets its own copy of the vertex, at
the same position with the same row of ``W`` (:func:`split_pinches`), so the surface
is a closed 2-manifold; ``vertex_origin`` tells the copies of one point.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .algorithm import SimTopology, sub_simplex_barycentric
from .tables import FACE_PATTERNS

__all__ = ["MaterialSurface", "material_surface", "split_pinches"]

KIND_NODE, KIND_EMBEDDED, KIND_CENTRE = 0, 1, 2

# Outward faces of a positively oriented tetrahedron, by the local vertex opposite.
_TET_OUT = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
# Counter-clockwise boundary edges of a positively oriented triangle, by opposite vertex.
_TRI_OUT = np.array([[1, 2], [2, 0], [0, 1]])
# Local edge index of each local vertex pair, by cell size.
_PAIR_EDGE = {
    3: {(0, 1): 0, (0, 2): 1, (1, 2): 2},
    4: {(0, 1): 0, (0, 2): 1, (0, 3): 2, (1, 2): 3, (1, 3): 4, (2, 3): 5},
}


def _local_edge_table(k: int) -> npt.NDArray[np.int64]:
    t = np.full((k, k), -1, dtype=np.int64)
    for (a, b), e in _PAIR_EDGE[k].items():
        t[a, b] = t[b, a] = e
    return t


@dataclass(frozen=True, eq=False)
class MaterialSurface:
    """The boundary of the material, in surface-vertex numbering.

    Attributes:
        topology: the simulation topology it was built from.
        faces: ``(num_faces, 3)`` triangles (volumes and shells) or ``(num_faces, 2)``
            segments (2D), outward oriented (counter-clockwise seen from outside).
        face_replica: ``(num_faces,)`` replica each face belongs to.
        W: ``(num_surface_vertices, num_nodes)`` CSR map from sim node values to
            surface vertex values.
        vertex_kind: ``(num_surface_vertices,)`` 0 real node, 1 embedded node,
            2 quad centre.
        vertex_node: ``(num_surface_vertices,)`` the sim node of kind-0 vertices,
            -1 otherwise.
        vertex_origin: ``(num_surface_vertices,)`` the vertex this one is a copy of:
            itself, except at a pinch, where every fan of triangles after the first
            has its own copy of the vertex (same position, same row of ``W``;
            :func:`split_pinches`) that points to the first. ``faces`` on
            ``vertex_origin`` are the surface before the split.
    """

    topology: SimTopology
    faces: npt.NDArray[np.int64]
    face_replica: npt.NDArray[np.int64]
    W: sp.csr_matrix
    vertex_kind: npt.NDArray[np.int64]
    vertex_node: npt.NDArray[np.int64]
    vertex_origin: npt.NDArray[np.int64] | None = None

    def __post_init__(self):
        if self.vertex_origin is None:
            object.__setattr__(self, "vertex_origin", np.arange(self.W.shape[0]))

    @property
    def num_vertices(self) -> int:
        return self.W.shape[0]

    @property
    def num_faces(self) -> int:
        return self.faces.shape[0]

    @cached_property
    def rest_positions(self) -> npt.NDArray[np.float64]:
        """``(num_surface_vertices, gdim)`` positions in rest space."""
        return self.positions(self.topology.x)

    def positions(self, x_sim: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Surface vertex values from sim node values.

        Args:
            x_sim: ``(num_nodes, d)`` positions (or velocities) of the sim nodes.

        Returns:
            ``(num_surface_vertices, d)``.
        """
        x_sim = np.asarray(x_sim, dtype=np.float64)
        if x_sim.ndim != 2 or x_sim.shape[0] != self.W.shape[1]:
            raise ValueError(f"x_sim must have shape ({self.W.shape[1]}, d), got {x_sim.shape}")
        return np.asarray(self.W @ x_sim)

    @cached_property
    def face_fragment(self) -> npt.NDArray[np.int64]:
        """``(num_faces,)`` fragment of the replica of each face."""
        return self.topology.fragment[self.face_replica]

    # ------------------------------------------------------------ checks
    def edge_use(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Undirected edges of a triangle surface and how often each is used.

        Returns:
            ``(num_edges, 2)`` sorted vertex pairs and ``(num_edges,)`` counts.
        """
        f = self.faces
        if f.shape[1] == 2:  # segments: "edges" are the vertices
            v, c = np.unique(f.ravel(), return_counts=True)
            return v[:, None], c
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        return np.unique(np.sort(e, axis=1), axis=0, return_counts=True)

    def is_closed(self) -> bool:
        """Every directed edge (vertex for segments) is matched by its reverse."""
        f = self.faces
        if f.shape[1] == 2:
            out = np.bincount(f[:, 0], minlength=self.num_vertices)
            inn = np.bincount(f[:, 1], minlength=self.num_vertices)
            return bool(np.array_equal(out, inn))
        d = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        fw = np.unique(d, axis=0, return_counts=True)
        bw = np.unique(d[:, ::-1], axis=0, return_counts=True)
        return (
            len(fw[0]) == len(bw[0])
            and bool(np.array_equal(fw[0], bw[0]))
            and bool(np.array_equal(fw[1], bw[1]))
        )

    def nonmanifold_edges(self) -> npt.NDArray[np.int64]:
        """``(m, 2)`` sorted surface-vertex pairs of edges used by more than two
        triangles (for 2D segment surfaces: ``(m, 1)`` vertices used by more than two
        segments).

        Empty for volume surfaces (tetrahedra): where wedges of material meet along
        an edge, :func:`split_pinches` has given them separate vertices (see
        docs/architecture.md, "What is guaranteed"); the exception is a degenerate,
        coplanar ring of wedges, reported here. 2D segment and shell surfaces are not
        split: this says where they are pinched."""
        e, c = self.edge_use()
        return e[c > 2]

    def pinched_vertices(self) -> npt.NDArray[np.int64]:
        """``(m,)`` surface vertices where the surface is not vertex-manifold: the
        triangles around the vertex form more than one fan (sequence of triangles
        sharing edges at the vertex), so the material touches itself at a point.
        For 2D segment surfaces, the vertices of :meth:`nonmanifold_edges`.

        Empty for volume surfaces (tetrahedra), whose pinches :func:`split_pinches`
        has split into one vertex per fan (``vertex_origin`` tells the copies).

        Cost: linear in the number of faces (one connected-components pass).
        """
        f = self.faces
        if f.shape[1] == 2:
            return self.nonmanifold_edges()[:, 0]
        nf = len(f)
        if nf == 0:
            return np.zeros(0, dtype=np.int64)
        # corner c = 3 * face + position; the edge (i, i + 1) of a face joins the
        # corners at both of its ends with those of every face that uses the edge
        pos = np.array([[0, 1], [1, 2], [2, 0]])
        fe = np.repeat(np.arange(nf), 3)
        pa, pb = np.tile(pos[:, 0], nf), np.tile(pos[:, 1], nf)
        va, vb = f[fe, pa], f[fe, pb]
        lo = np.minimum(va, vb)
        hi = np.maximum(va, vb)
        _, eid = np.unique(np.column_stack([lo, hi]), axis=0, return_inverse=True)
        eid = eid.ravel()
        # corner of the lower and of the higher vertex of each (face, edge)
        c_lo = 3 * fe + np.where(va == lo, pa, pb)
        c_hi = 3 * fe + np.where(va == lo, pb, pa)
        first = np.full(eid.max() + 1, -1, dtype=np.int64)
        order = np.argsort(eid, kind="stable")
        starts = np.r_[True, eid[order][1:] != eid[order][:-1]]
        first[eid[order][starts]] = order[starts]
        anchor = first[eid]
        rows = np.concatenate([c_lo, c_hi])
        cols = np.concatenate([c_lo[anchor], c_hi[anchor]])
        g = sp.coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(3 * nf, 3 * nf))
        _, lab = connected_components(g.tocsr(), directed=False)
        vert = f.ravel()
        pairs = np.unique(np.column_stack([vert, lab]), axis=0)
        v, nfan = np.unique(pairs[:, 0], return_counts=True)
        return v[nfan > 1].astype(np.int64)

    def components(self) -> tuple[int, npt.NDArray[np.int64]]:
        """Connected components of the surface: count and ``(num_faces,)`` labels."""
        nf, p = self.faces.shape
        rows = np.repeat(np.arange(nf), p)
        g = sp.coo_matrix(
            (np.ones(nf * p), (rows, self.faces.ravel())), shape=(nf, self.num_vertices)
        ).tocsr()
        adj = g @ g.T
        return connected_components(adj, directed=False)

    def euler_characteristic(self, faces: npt.NDArray[np.int64] | None = None) -> int:
        """V - E + F of a set of triangles (default: the whole surface)."""
        f = self.faces if faces is None else faces
        if f.shape[1] == 2:
            return len(np.unique(f)) - len(f)
        v = len(np.unique(f))
        e = len(
            np.unique(
                np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0
            )
        )
        return v - e + len(f)

    def enclosed_measure(
        self,
        x_surf: npt.NDArray[np.float64] | None = None,
        faces: npt.NDArray[np.int64] | None = None,
    ) -> float:
        """Volume (area in 2D) enclosed by closed faces, by the divergence theorem."""
        x = self.rest_positions if x_surf is None else x_surf
        f = self.faces if faces is None else faces
        if f.shape[1] == 2:
            a, b = x[f[:, 0]], x[f[:, 1]]
            return float(0.5 * np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
        a, b, c = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
        return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)

    def area(self, x_surf: npt.NDArray[np.float64] | None = None) -> float:
        """Total area of a triangle surface (length of a segment surface)."""
        x = self.rest_positions if x_surf is None else x_surf
        f = self.faces
        if f.shape[1] == 2:
            return float(np.linalg.norm(x[f[:, 1]] - x[f[:, 0]], axis=1).sum())
        return float(
            0.5
            * np.linalg.norm(
                np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]), axis=1
            ).sum()
        )


class _Emitter:
    """Collects oriented faces as tuples of vertex keys, plus embedded fractions."""

    def __init__(self, n_nodes: int):
        self.N = np.int64(n_nodes)
        self.faces: list[np.ndarray] = []
        self.reps: list[np.ndarray] = []
        self.emb_keys: list[np.ndarray] = []
        self.emb_lam: list[np.ndarray] = []

    def emb_key(self, n_lo, n_hi, lam):
        key = self.N + n_lo * self.N + n_hi
        self.emb_keys.append(np.ravel(key))
        self.emb_lam.append(np.ravel(np.broadcast_to(lam, np.shape(key))))
        return key

    def centre_key(self, replica):
        return self.N + self.N * self.N + replica

    def add(self, faces: np.ndarray, reps: np.ndarray) -> None:
        if len(faces):
            self.faces.append(faces)
            self.reps.append(reps)


def _face_triangles(em: _Emitter, gv, nodes, eid, lam_e, mat, reps, flip):
    """Triangulate triangles (parent faces or shell cells) by their embedded nodes.

    Args:
        gv: ``(n, 3)`` global vertex ids, in the order whose counter-clockwise sense
            is the wanted orientation (``flip`` reverses it).
        nodes: ``(n, 3)`` sim nodes at those vertices.
        eid: ``(n, 3)`` parent edge ids of the vertex pairs (0,1), (1,2), (0,2).
        lam_e: fraction of every parent edge (NaN: no embedded node).
        mat: ``(n, 4)`` material flags of corner pieces 0, 1, 2 and the centre piece.
        reps: ``(n,)`` replica of each triangle.
        flip: ``(n,)`` bool, reverse the orientation.
    """
    perm = np.argsort(gv, axis=1, kind="stable")
    pe = np.array([[-1, 0, 2], [0, -1, 1], [2, 1, -1]])
    a, b, c = perm[:, 0], perm[:, 1], perm[:, 2]
    rows = np.arange(len(gv))
    ce = np.stack([eid[rows, pe[a, b]], eid[rows, pe[b, c]], eid[rows, pe[a, c]]], axis=1)
    has = ~np.isnan(lam_e[ce])
    pattern = has[:, 0] * 1 + has[:, 1] * 2 + has[:, 2] * 4
    # parity of the sorting permutation: odd means canonical order is reversed
    odd = (
        (perm[:, 0] > perm[:, 1]).astype(int)
        + (perm[:, 0] > perm[:, 2])
        + (perm[:, 1] > perm[:, 2])
    )
    rev = ((odd % 2) == 1) ^ flip
    cn = np.stack([nodes[rows, a], nodes[rows, b], nodes[rows, c]], axis=1)
    cmat = np.stack([mat[rows, a], mat[rows, b], mat[rows, c], mat[:, 3]], axis=1)
    for pat, tris in FACE_PATTERNS.items():
        sel = np.flatnonzero(pattern == pat)
        if not len(sel):
            continue
        n0, n1, n2 = cn[sel, 0], cn[sel, 1], cn[sel, 2]
        keys = [
            n0,
            n1,
            n2,
            em.emb_key(n0, n1, lam_e[ce[sel, 0]]) if pat & 1 else None,
            em.emb_key(n1, n2, lam_e[ce[sel, 1]]) if pat & 2 else None,
            em.emb_key(n0, n2, lam_e[ce[sel, 2]]) if pat & 4 else None,
        ]
        for p0, p1, p2, grp in tris:
            on = cmat[sel, grp]
            if not on.any():
                continue
            tri = np.stack([keys[p0][on], keys[p1][on], keys[p2][on]], axis=1)
            r = rev[sel][on]
            tri[r] = tri[r][:, [0, 2, 1]]
            em.add(tri, reps[sel][on])


def _cancel(faces: np.ndarray, reps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Surface cancellation: a face met with both orientations is removed (pairwise)."""
    if not len(faces):
        return faces, reps
    srt = np.sort(faces, axis=1)
    p = faces.shape[1]
    if p == 2:
        sign = np.where(faces[:, 0] < faces[:, 1], 1, -1)
    else:
        perm = np.argsort(faces, axis=1)
        inv = (
            (perm[:, 0] > perm[:, 1]).astype(int)
            + (perm[:, 0] > perm[:, 2])
            + (perm[:, 1] > perm[:, 2])
        )
        sign = np.where(inv % 2 == 0, 1, -1)
    (
        _,
        grp,
    ) = np.unique(srt, axis=0, return_inverse=True)[:2]
    grp = np.ravel(grp)
    net = np.bincount(grp, weights=sign).astype(np.int64)
    # keep, per group, |net| faces of the majority sign
    order = np.lexsort((-sign * np.sign(net[grp]), grp))
    g_sorted = grp[order]
    starts = np.r_[0, np.flatnonzero(g_sorted[1:] != g_sorted[:-1]) + 1]
    rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    keep = order[(rank < np.abs(net[g_sorted])) & (sign[order] == np.sign(net[g_sorted]))]
    keep = np.sort(keep)
    return faces[keep], reps[keep]


def _edge_groups(eid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half-edges grouped by undirected edge: ``order`` (half-edges sorted by edge),
    and per sorted position the offset of its group in ``order`` and the group's size."""
    order = np.argsort(eid, kind="stable")
    se = eid[order]
    new = np.r_[True, se[1:] != se[:-1]]
    starts = np.flatnonzero(new)
    sizes = np.diff(np.r_[starts, len(se)])
    grp = np.cumsum(new) - 1
    return order, starts[grp], sizes[grp]


def _edge_rings(faces, x, hes, lo, hi):
    """The triangles around each edge used by more than two triangles, in angular order.

    The angle of a triangle is that of its third vertex about the axis ``lo -> hi``
    (rest positions). The outward normal of a triangle that holds ``lo -> hi`` points
    towards increasing angle, so going round the edge, the sector after a *forward*
    triangle (``lo -> hi``) is outside the material and the sector after a *backward*
    one is material; on a closed oriented surface the two kinds alternate.

    Args:
        faces: ``(num_faces, 3)`` triangles.
        x: ``(num_vertices, 3)`` rest positions.
        hes: ``(m,)`` half-edges ``3 * face + position`` (from ``faces[face, position]``
            to the next vertex of the face), grouped by edge (consecutive).
        lo, hi: ``(m,)`` lower and higher vertex of each one's edge.

    Returns:
        ``(ring, nxt, edge, forward, regular)``: ``ring (m,)`` positions into ``hes``
        sorted by edge, then angle; ``nxt (m,)`` the next position round the same edge
        (into ``ring``); ``edge (m,)`` the edge (``0 .. num_edges-1``) of each ring
        position; ``forward (m,)`` of each ring position; ``regular (num_edges,)``
        whether the kinds alternate round the edge.
    """
    fi, pos = hes // 3, hes % 3
    third = faces[fi, (pos + 2) % 3]
    tiny = np.finfo(np.float64).tiny  # degenerate triangles give ties, not NaN
    u = x[hi] - x[lo]
    d = x[third] - x[lo]
    uu = np.maximum(np.einsum("ij,ij->i", u, u), tiny)
    d = d - (np.einsum("ij,ij->i", d, u) / uu)[:, None] * u
    edge = np.cumsum(np.r_[True, (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])]) - 1
    head = np.flatnonzero(np.r_[True, edge[1:] != edge[:-1]])
    e1 = d[head][edge]
    e1 = e1 / np.maximum(np.linalg.norm(e1, axis=1), tiny)[:, None]
    e2 = np.cross(u / np.sqrt(uu)[:, None], e1)
    ang = np.arctan2(np.einsum("ij,ij->i", d, e2), np.einsum("ij,ij->i", d, e1))
    ring = np.lexsort((ang, edge))
    es = edge[ring]
    fwd = faces[fi, pos][ring] == lo[ring]
    size = np.bincount(es)
    start = np.r_[0, np.cumsum(size)[:-1]]
    nxt = start[es] + (np.arange(len(ring)) - start[es] + 1) % size[es]
    regular = np.bincount(es, weights=fwd == fwd[nxt], minlength=len(size)) == 0
    return ring, nxt, es, fwd, regular


def _pair_rings(hes, ring, nxt, es, fwd, regular, across_material):
    """Twins of the half-edges round the edges of :func:`_edge_rings`: each triangle is
    paired with its neighbour across a sector of material (``across_material[edge]``)
    or across a sector outside it. Where the kinds do not alternate (coplanar,
    degenerate wedges) the ``k``-th backward triangle by angle takes the ``k``-th
    forward one."""
    twin = np.empty(len(hes), dtype=np.int64)
    start_kind = np.where(across_material[es], ~fwd, fwd) & regular[es]
    s = np.flatnonzero(start_kind)
    twin[ring[s]] = hes[ring[nxt[s]]]
    twin[ring[nxt[s]]] = hes[ring[s]]
    sel = np.flatnonzero(~regular[es])
    if len(sel):  # lexsort is stable: backward first, each kind by angle
        b = sel[np.lexsort((fwd[sel], es[sel]))]
        new = np.r_[True, es[b][1:] != es[b][:-1]]
        loc = np.arange(len(b)) - np.flatnonzero(new)[np.cumsum(new) - 1]
        size = np.bincount(es)
        low = loc < size[es[b]] // 2
        bk, fw = b[low], b[~low]
        twin[ring[bk]] = hes[ring[fw]]
        twin[ring[fw]] = hes[ring[bk]]
    return twin


def _fans(faces, twin, nv):
    """One vertex per fan of triangles round each vertex, fans followed through
    ``twin``; see :func:`split_pinches` for the numbering."""
    nf = len(faces)
    tail = faces.ravel()
    # corner 3 i + p sits at faces[i, p]; half-edge h = (i, p) and its twin (j, q) run
    # between the same two vertices in opposite directions, so the corner at h's tail
    # is the corner after q in face j
    h = np.flatnonzero(twin >= 0)
    t = twin[h]
    joined = 3 * (t // 3) + (t % 3 + 1) % 3
    g = sp.coo_matrix((np.ones(len(h), dtype=np.int8), (h, joined)), shape=(3 * nf, 3 * nf))
    _, lab = connected_components(g.tocsr(), directed=False)
    nfan = int(lab.max()) + 1
    first_corner = np.full(nfan, 3 * nf, dtype=np.int64)
    np.minimum.at(first_corner, lab, np.arange(3 * nf))
    fan_vertex = tail[first_corner]
    by_vertex = np.lexsort((first_corner, fan_vertex))
    fv = fan_vertex[by_vertex]
    keeps = np.r_[True, fv[1:] != fv[:-1]]
    new_id = np.empty(nfan, dtype=np.int64)
    new_id[by_vertex[keeps]] = fv[keeps]
    new_id[by_vertex[~keeps]] = nv + np.arange(int((~keeps).sum()))
    source = np.r_[np.arange(nv, dtype=np.int64), fv[~keeps]]
    return new_id[lab].reshape(nf, 3), source


def split_pinches(
    faces: npt.ArrayLike, x: npt.ArrayLike
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Make a closed, consistently oriented triangle surface a 2-manifold by giving
    each fan of triangles round a vertex its own copy of the vertex.

    Where two cuts snap to one embedded node, the triangles round that vertex can form
    several fans (the pieces on the other side touch at a point), and an edge can be
    used by four triangles (wedges that meet along it). Each fan gets its own vertex,
    at the same position. Round an edge of ``2 m`` triangles, the triangles are paired
    across the sectors outside the material, as at a pinched vertex (the material is
    taken as joined along the edge, the outside as parted); where that leaves the edge
    shared by more than two triangles (the outside is connected round both its ends),
    they are paired across the material sectors instead, which then parts the fans at
    an end. Fans are followed through these pairs. The order round an edge is taken
    from the rest positions; nothing else depends on them.

    Args:
        faces: ``(num_faces, 3)`` outward triangles on ``num_vertices`` vertices, every
            directed edge matched by its reverse (:meth:`MaterialSurface.is_closed`).
        x: ``(num_vertices, 3)`` rest positions of the vertices.

    Returns:
        ``(faces_new, source)``: ``faces_new (num_faces, 3)`` the same triangles on the
        new vertices and ``source (num_new_vertices,)`` the old vertex of each new one.
        The first fan of each vertex (the one holding its first corner in face order)
        keeps its number, so ``source[:num_vertices]`` is ``arange(num_vertices)``;
        further fans are appended, by old vertex, then by their first corner. The rows
        ``W[source]`` are the new map, and every edge of ``faces_new`` is used by exactly
        two triangles and every vertex by one fan, except where neither pairing parts
        an edge: a ring of coplanar wedges (the coincident faces of a partial crack's
        slits), reported by :meth:`MaterialSurface.nonmanifold_edges`.
    """
    f = np.asarray(faces, dtype=np.int64)
    x = np.asarray(x, dtype=np.float64)
    nv = max(int(f.max()) + 1 if f.size else 0, len(x))
    nf = len(f)
    if nf == 0:
        return f.reshape(0, 3).copy(), np.arange(nv, dtype=np.int64)
    tail = f.ravel()
    head = f[:, [1, 2, 0]].ravel()
    lo, hi = np.minimum(tail, head), np.maximum(tail, head)
    order, start, size = _edge_groups(lo * np.int64(nv) + hi)
    twin = np.full(3 * nf, -1, dtype=np.int64)
    pos = np.arange(3 * nf) - start
    two = np.flatnonzero(size == 2)
    a, b = order[two[pos[two] == 0]], order[two[pos[two] == 1]]
    twin[a], twin[b] = b, a
    many = np.flatnonzero(size > 2)
    if not len(many):
        return _fans(f, twin, nv)
    hes = order[many]
    ring, nxt, es, fwd, regular = _edge_rings(f, x, hes, lo[hes], hi[hes])
    across = np.zeros(len(regular), dtype=bool)
    for _ in range(4):  # edges left shared switch, once, to pairing across material
        twin[hes] = _pair_rings(hes, ring, nxt, es, fwd, regular, across)
        new, source = _fans(f, twin, nv)
        nt, nh = new.ravel()[hes[ring]], new[:, [1, 2, 0]].ravel()[hes[ring]]
        key = np.minimum(nt, nh) * np.int64(len(source)) + np.maximum(nt, nh)
        _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
        shared = np.bincount(es, weights=cnt[np.ravel(inv)] > 2, minlength=len(across)) > 0
        if not (shared & ~across).any():
            break
        across |= shared
    return new, source


def material_surface(topo: SimTopology) -> MaterialSurface:
    """Build the material surface of a simulation topology.

    Returns:
        The surface with its map ``W`` (see :class:`MaterialSurface`). Cost: the
        boundary faces of the parent plus the faces of cut cells.
    """
    if not isinstance(topo, SimTopology):
        raise TypeError(
            f"material_surface needs a SimTopology (from build_topology), got {type(topo).__name__}"
        )
    parent = topo.parent
    state = topo.state
    tab = parent.tables
    k = parent.k
    em = _Emitter(topo.num_nodes)
    lam_e = state.lam
    special_cell = (state.mask != 0) | (state.void != 0)
    rep_special = special_cell[topo.cell_parent]
    let = _local_edge_table(k)

    if parent.is_shell:
        reps = np.arange(topo.num_replicas)
        cp = topo.cell_parent
        gv = parent.cells[cp]
        ce = parent.cell_edges[cp]
        eid = ce[:, [let[0, 1], let[1, 2], let[0, 2]]]
        mat = ((topo.cell_material[:, None] >> np.arange(4)) & 1) == 1
        _face_triangles(em, gv, topo.cells, eid, lam_e, mat, reps, np.zeros(len(reps), dtype=bool))
        return _finish(topo, em, cancel=False)

    # Parent facets: boundary facets, and facets next to a cut cell.
    fc = parent.facet_cells
    boundary = fc[:, 1] < 0
    near_cut = special_cell[fc[:, 0]] | np.where(fc[:, 1] >= 0, special_cell[fc[:, 1]], False)
    f_emit = boundary | near_cut
    # (replica, local facet) instances to emit
    cf = parent.cell_facets[topo.cell_parent]  # (n_rep, k)
    emit = f_emit[cf]
    rr, ll = np.nonzero(emit)
    if k == 4:
        out = _TET_OUT[ll]  # (n, 3) local vertices, outward
        cp = topo.cell_parent[rr]
        gv = parent.cells[cp[:, None], out]
        nodes = topo.cells[rr[:, None], out]
        ce = parent.cell_edges[cp]
        eid = np.stack(
            [
                ce[np.arange(len(rr)), let[out[:, 0], out[:, 1]]],
                ce[np.arange(len(rr)), let[out[:, 1], out[:, 2]]],
                ce[np.arange(len(rr)), let[out[:, 0], out[:, 2]]],
            ],
            axis=1,
        )
        cm = topo.cell_material[rr]
        mat = (
            np.stack(
                [
                    (cm >> out[:, 0]) & 1,
                    (cm >> out[:, 1]) & 1,
                    (cm >> out[:, 2]) & 1,
                    (cm >> (8 + ll)) & 1,
                ],
                axis=1,
            )
            == 1
        )
        _face_triangles(em, gv, nodes, eid, lam_e, mat, rr, np.zeros(len(rr), dtype=bool))
    else:
        out = _TRI_OUT[ll]  # (n, 2)
        cp = topo.cell_parent[rr]
        ga, gb = parent.cells[cp, out[:, 0]], parent.cells[cp, out[:, 1]]
        na, nb = topo.cells[rr, out[:, 0]], topo.cells[rr, out[:, 1]]
        e = parent.cell_edges[cp, let[out[:, 0], out[:, 1]]]
        cm = topo.cell_material[rr]
        ma = ((cm >> out[:, 0]) & 1) == 1
        mb = ((cm >> out[:, 1]) & 1) == 1
        has = ~np.isnan(lam_e[e])
        lo_first = ga < gb
        n_lo = np.where(lo_first, na, nb)
        n_hi = np.where(lo_first, nb, na)
        mid = em.emb_key(n_lo[has], n_hi[has], lam_e[e[has]])
        whole = ~has & ma
        em.add(np.stack([na[whole], nb[whole]], axis=1), rr[whole])
        h = np.flatnonzero(has)
        s1 = ma[h]
        em.add(np.stack([na[h][s1], mid[s1]], axis=1), rr[h][s1])
        s2 = mb[h]
        em.add(np.stack([mid[s2], nb[h][s2]], axis=1), rr[h][s2])

    # Cut faces inside cut cells.
    srep = np.flatnonzero(rep_special)
    if len(srep):
        cp = topo.cell_parent[srep]
        mask = state.mask[cp]
        cm = topo.cell_material[srep]
        gcell = parent.cells[cp]
        ce = parent.cell_edges[cp]
        le = tab.local_edges
        for row, other in zip(tab.cut_faces, tab.cut_face_other):
            bit, s1, pts = row[0], row[1], row[2:]
            on = ((mask >> bit) & 1) == 1
            m1 = ((cm >> s1) & 1) == 1
            m2 = ((cm >> other) & 1) == 1
            sel = np.flatnonzero(on & (m1 != m2))
            if not len(sel):
                continue
            keys = []
            for p in pts:
                if p >= k + len(le):  # quad centre
                    keys.append(em.centre_key(srep[sel]))
                    continue
                la, lb = le[p - k]
                ga, gb = gcell[sel, la], gcell[sel, lb]
                na, nb = topo.cells[srep[sel], la], topo.cells[srep[sel], lb]
                lo = ga < gb
                keys.append(
                    em.emb_key(np.where(lo, na, nb), np.where(lo, nb, na), lam_e[ce[sel, p - k]])
                )
            f = np.stack(keys, axis=1)
            flip = ~m1[sel]
            if f.shape[1] == 3:
                f[flip] = f[flip][:, [0, 2, 1]]
            else:
                f[flip] = f[flip][:, ::-1]
            em.add(f, srep[sel])
    return _finish(topo, em, cancel=True)


def _finish(topo: SimTopology, em: _Emitter, cancel: bool) -> MaterialSurface:
    parent = topo.parent
    p = 2 if (parent.k == 3 and not parent.is_shell) else 3
    faces = np.concatenate(em.faces) if em.faces else np.zeros((0, p), dtype=np.int64)
    reps = np.concatenate(em.reps) if em.reps else np.zeros(0, dtype=np.int64)
    if cancel:
        faces, reps = _cancel(faces, reps)
    keys, inv = np.unique(faces, return_inverse=True)
    faces_v = inv.reshape(faces.shape).astype(np.int64)
    N = em.N
    nsv = len(keys)
    kind = np.where(keys < N, KIND_NODE, np.where(keys < N + N * N, KIND_EMBEDDED, KIND_CENTRE))
    rows, cols, vals = [], [], []
    iv = np.flatnonzero(kind == KIND_NODE)
    rows.append(iv), cols.append(keys[iv]), vals.append(np.ones(len(iv)))
    ie = np.flatnonzero(kind == KIND_EMBEDDED)
    if len(ie):
        ek = np.concatenate(em.emb_keys)
        el = np.concatenate(em.emb_lam)
        uk, ui = np.unique(ek, return_index=True)
        lam = el[ui][np.searchsorted(uk, keys[ie])]
        n_lo, n_hi = (keys[ie] - N) // N, (keys[ie] - N) % N
        rows += [ie, ie]
        cols += [n_lo, n_hi]
        vals += [1.0 - lam, lam]
    ic = np.flatnonzero(kind == KIND_CENTRE)
    if len(ic):
        rep = keys[ic] - N - N * N
        cp = topo.cell_parent[rep]
        # the centre stored with the cut state: barycentric in the cell's corners
        bc = sub_simplex_barycentric(parent, topo.state, cp)[:, 10, :]
        for j in range(parent.k):
            rows.append(ic)
            cols.append(topo.cells[rep, j])
            vals.append(bc[:, j])
    W = sp.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(nsv, topo.num_nodes),
    ).tocsr()
    W.sum_duplicates()
    W.eliminate_zeros()
    vnode = np.where(kind == KIND_NODE, keys, -1)
    origin = np.arange(nsv)
    if cancel and p == 3:  # closed volume surfaces: one vertex per fan at pinches
        faces_v, origin = split_pinches(faces_v, np.asarray(W @ topo.x))
        if len(origin) > nsv:
            W, kind, vnode = W[origin], kind[origin], vnode[origin]
    return MaterialSurface(
        topology=topo,
        faces=faces_v,
        face_replica=reps,
        W=W,
        vertex_kind=kind.astype(np.int64),
        vertex_node=vnode,
        vertex_origin=origin,
    )
