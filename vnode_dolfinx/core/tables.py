"""Local tables of the virtual node algorithm: sub-simplices, cuts and material regions.

Every allowed cut of a simplex is a union of internal faces of one universal
sub-simplex decomposition (DESIGN.md section 2), so material regions, volumes and
surfaces of any cut element come from small tables computed once at import.

Local numbering (``k`` = vertices per cell, 3 for triangles, 4 for tetrahedra):

Points of a cell
    ``0 .. k-1`` corners; ``k .. k+n_edges-1`` one point per local edge
    (``LOCAL_EDGES``); for tetrahedra, point ``10`` is the centre ``c`` of the
    octahedron.

Triangle sub-triangles (4)
    ``i`` for ``i < 3``: the corner triangle ``(i, e_ij, e_ik)``; ``3``: the centre
    triangle of the three edge points.

Tetrahedron sub-tetrahedra (12)
    ``i`` for ``i < 4``: the corner tetrahedron ``(i, e_ij, e_ik, e_il)``;
    ``4 + i``: the octahedron piece ``c`` + the corner face of corner ``i``;
    ``8 + l``: the octahedron piece ``c`` + the centre sub-triangle of the parent
    face opposite vertex ``l``.

Cut types (bits of the per-cell mask)
    Triangle: bit ``i`` = "cut off corner i" (segment ``e_ij, e_ik``).
    Tetrahedron: bit ``i < 4`` = "cut off corner i" (triangle ``e_ij, e_ik, e_il``);
    bit ``4 + q`` = the quad cut ``QUAD_SPLITS[q]`` (fan of 4 triangles around ``c``).

A mask (optionally with *void corners*, used by sculpting) is allowed when every
material region contains at least one corner (paper figures 9 and 11). Regions are
numbered by their smallest corner.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "LOCAL_EDGES_TRI",
    "LOCAL_EDGES_TET",
    "QUAD_SPLITS",
    "CellTables",
    "TRI",
    "TET",
    "tables_for",
    "FACE_PATTERNS",
]

LOCAL_EDGES_TRI = np.array([(0, 1), (0, 2), (1, 2)], dtype=np.int64)
LOCAL_EDGES_TET = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)], dtype=np.int64)
# Quad cut q separates the corner pair QUAD_SPLITS[q][0] from QUAD_SPLITS[q][1].
QUAD_SPLITS = (
    (frozenset((0, 1)), frozenset((2, 3))),
    (frozenset((0, 2)), frozenset((1, 3))),
    (frozenset((0, 3)), frozenset((1, 2))),
)


def _edge_index(local_edges: npt.NDArray[np.int64]) -> dict[frozenset, int]:
    return {frozenset(map(int, e)): i for i, e in enumerate(local_edges)}


@dataclass(frozen=True)
class CellTables:
    """Precomputed tables for one cell type.

    Attributes:
        k: vertices per cell.
        local_edges: ``(n_edges, 2)`` local vertex pairs.
        n_sub: number of sub-simplices.
        sub_points: ``(n_sub, k)`` local point ids of each sub-simplex, positively
            oriented on a positively oriented parent.
        sub_corner: ``(n_sub,)`` corner held by a sub-simplex, -1 for centre pieces.
        n_cut_types: 3 (triangle) or 7 (tetrahedron).
        cut_edges: ``(n_cut_types,)`` bitmask over local edges each cut type needs.
        cut_faces: ``(n_cut_faces, 2 + k - 1)`` rows ``(cut bit, s1, p...)``: the
            internal face of the decomposition on that cut, oriented out of
            sub-simplex ``s1``; ``cut_face_other[f]`` is the sub-simplex on the
            other side.
        cut_face_other: ``(n_cut_faces,)``.
        allowed: ``(n_masks, 2**k)`` bool, by cut mask and void-corner mask.
        n_regions: ``(n_masks, 2**k)`` number of material regions.
        region_sub: ``(n_masks, 2**k, k)`` bitmask of the sub-simplices of each
            region (0 for unused region slots).
        region_of_corner: ``(n_masks, 2**k, k)`` material region holding each corner,
            -1 where the corner is void.
        sign_cut: ``(2**k,)`` the cut type bit that separates the corners of a side
            bitmask from the others (0 when all corners are on one side).
        full_sub: bitmask of all sub-simplices.
    """

    k: int
    local_edges: npt.NDArray[np.int64]
    n_sub: int
    sub_points: npt.NDArray[np.int64]
    sub_corner: npt.NDArray[np.int64]
    n_cut_types: int
    cut_edges: npt.NDArray[np.int64]
    cut_faces: npt.NDArray[np.int64]
    cut_face_other: npt.NDArray[np.int64]
    allowed: npt.NDArray[np.bool_]
    n_regions: npt.NDArray[np.int64]
    region_sub: npt.NDArray[np.int64]
    region_of_corner: npt.NDArray[np.int64]
    sign_cut: npt.NDArray[np.int64]
    full_sub: int

    @property
    def n_masks(self) -> int:
        return 1 << self.n_cut_types

    def cut_name(self, bit: int) -> str:
        """Human-readable name of cut type ``bit`` (for error messages)."""
        if bit < self.k:
            return f"corner {bit}"
        a, b = QUAD_SPLITS[bit - self.k]
        return f"quad {sorted(a)}|{sorted(b)}"


def _reference_points(k: int) -> npt.NDArray[np.float64]:
    """Reference positions of all local points (positively oriented simplex)."""
    if k == 3:
        corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        edges = LOCAL_EDGES_TRI
    else:
        corners = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        edges = LOCAL_EDGES_TET
    # Asymmetric fractions make the check of orientations generic.
    lam = np.array([0.3, 0.6, 0.45, 0.55, 0.35, 0.5])[: len(edges)]
    pts = [c for c in corners]
    for (a, b), t in zip(edges, lam):
        pts.append((1 - t) * corners[a] + t * corners[b])
    if k == 4:
        pts.append(np.mean(pts[4:10], axis=0))
    return np.array(pts)


def _signed_measure(p: npt.NDArray[np.float64]) -> float:
    d = p[1:] - p[0]
    return float(np.linalg.det(d))


def _build(k: int) -> CellTables:
    local_edges = LOCAL_EDGES_TRI if k == 3 else LOCAL_EDGES_TET
    eidx = _edge_index(local_edges)

    def ep(i: int, j: int) -> int:
        return k + eidx[frozenset((i, j))]

    ref = _reference_points(k)
    subs: list[list[int]] = []
    sub_corner: list[int] = []
    if k == 3:
        for i in range(3):
            j, l = [x for x in range(3) if x != i]
            subs.append([i, ep(i, j), ep(i, l)])
            sub_corner.append(i)
        subs.append([ep(0, 1), ep(1, 2), ep(0, 2)])
        sub_corner.append(-1)
    else:
        c = 10
        for i in range(4):
            o = [x for x in range(4) if x != i]
            subs.append([i] + [ep(i, j) for j in o])
            sub_corner.append(i)
        for i in range(4):
            o = [x for x in range(4) if x != i]
            subs.append([c] + [ep(i, j) for j in o])
            sub_corner.append(-1)
        for l in range(4):
            a, b, d = [x for x in range(4) if x != l]
            subs.append([c, ep(a, b), ep(b, d), ep(a, d)])
            sub_corner.append(-1)
    # Orient every sub-simplex positively.
    for s in subs:
        if _signed_measure(ref[s]) < 0:
            s[1], s[2] = s[2], s[1]
    n_sub = len(subs)
    sub_points = np.array(subs, dtype=np.int64)

    # Cut types: edges they need and the internal faces that make them up.
    n_cut = 3 if k == 3 else 7
    cut_edges = np.zeros(n_cut, dtype=np.int64)
    cut_face_sets: list[list[frozenset]] = []
    for i in range(k):
        o = [x for x in range(k) if x != i]
        cut_edges[i] = sum(1 << eidx[frozenset((i, j))] for j in o)
        cut_face_sets.append([frozenset(ep(i, j) for j in o)])
    if k == 4:
        for q, (ga, gb) in enumerate(QUAD_SPLITS):
            es = [frozenset((a, b)) for a in ga for b in gb]
            cut_edges[4 + q] = sum(1 << eidx[e] for e in es)
            pts = [k + eidx[e] for e in es]
            faces = []
            for p1, p2 in itertools.combinations(pts, 2):
                e1, e2 = local_edges[p1 - k], local_edges[p2 - k]
                if set(e1.tolist()) & set(e2.tolist()):
                    faces.append(frozenset((10, p1, p2)))
            assert len(faces) == 4
            cut_face_sets.append(faces)

    # Internal faces of the decomposition and the sub-simplices they separate.
    face_of: dict[frozenset, list[int]] = {}
    for si, s in enumerate(subs):
        for drop in range(k):
            f = frozenset(s[:drop] + s[drop + 1 :])
            face_of.setdefault(f, []).append(si)
    internal = {f: v for f, v in face_of.items() if len(v) == 2}

    cut_rows = []
    cut_other = []
    for bit, faces in enumerate(cut_face_sets):
        for f in faces:
            s1, s2 = internal[f]
            # Orient the face outward of s1: the face with the remaining vertex of s1.
            rest = next(p for p in subs[s1] if p not in f)
            fp = sorted(f)
            if _signed_measure(ref[[rest] + fp]) < 0:
                # det(rest; f) > 0 means the normal of f points away from rest
                fp[0], fp[1] = fp[1], fp[0]
            cut_rows.append([bit, s1] + fp)
            cut_other.append(s2)
    cut_faces = np.array(cut_rows, dtype=np.int64)
    cut_face_other = np.array(cut_other, dtype=np.int64)

    # Regions of every (mask, void) combination.
    adjacency: list[tuple[int, int, int]] = []  # (s1, s2, cut bit or -1)
    cut_of_face = {}
    for bit, faces in enumerate(cut_face_sets):
        for f in faces:
            cut_of_face[f] = bit
    for f, (s1, s2) in internal.items():
        adjacency.append((s1, s2, cut_of_face.get(f, -1)))

    n_masks = 1 << n_cut
    n_void = 1 << k
    allowed = np.zeros((n_masks, n_void), dtype=bool)
    n_regions = np.zeros((n_masks, n_void), dtype=np.int64)
    region_sub = np.zeros((n_masks, n_void, k), dtype=np.int64)
    region_of_corner = np.full((n_masks, n_void, k), -1, dtype=np.int64)
    for mask in range(n_masks):
        parent = list(range(n_sub))

        def find(x: int) -> int:
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        for s1, s2, bit in adjacency:
            if bit < 0 or not (mask >> bit) & 1:
                parent[find(s1)] = find(s2)
        comps: dict[int, list[int]] = {}
        for s in range(n_sub):
            comps.setdefault(find(s), []).append(s)
        comp_list = list(comps.values())
        corners_of = [frozenset(sub_corner[s] for s in c if sub_corner[s] >= 0) for c in comp_list]
        base_ok = all(len(cs) > 0 for cs in corners_of)
        for void in range(n_void):
            vset = {i for i in range(k) if (void >> i) & 1}
            ok = base_ok
            kept = []
            for comp, cs in zip(comp_list, corners_of):
                if cs <= vset:
                    continue  # whole region void
                if cs & vset:
                    ok = False  # a region cannot be partly void
                kept.append((min(cs), comp, cs))
            if not ok:
                continue
            allowed[mask, void] = True
            kept.sort()
            n_regions[mask, void] = len(kept)
            for r, (_, comp, cs) in enumerate(kept):
                region_sub[mask, void, r] = sum(1 << s for s in comp)
                for cnr in cs:
                    region_of_corner[mask, void, cnr] = r

    sign_cut = np.zeros(1 << k, dtype=np.int64)
    for side in range(1, (1 << k) - 1):
        grp = frozenset(i for i in range(k) if (side >> i) & 1)
        if len(grp) == 1:
            sign_cut[side] = 1 << next(iter(grp))
        elif len(grp) == k - 1:
            sign_cut[side] = 1 << next(iter(set(range(k)) - grp))
        else:
            for q, (ga, gb) in enumerate(QUAD_SPLITS):
                if grp in (ga, gb):
                    sign_cut[side] = 1 << (4 + q)

    return CellTables(
        k=k,
        local_edges=local_edges,
        n_sub=n_sub,
        sub_points=sub_points,
        sub_corner=np.array(sub_corner, dtype=np.int64),
        n_cut_types=n_cut,
        cut_edges=cut_edges,
        cut_faces=cut_faces,
        cut_face_other=cut_face_other,
        allowed=allowed,
        n_regions=n_regions,
        region_sub=region_sub,
        region_of_corner=region_of_corner,
        sign_cut=sign_cut,
        full_sub=(1 << n_sub) - 1,
    )


TRI = _build(3)
TET = _build(4)


def tables_for(k: int) -> CellTables:
    """Tables for cells with ``k`` vertices (3: triangle, 4: tetrahedron)."""
    if k == 3:
        return TRI
    if k == 4:
        return TET
    raise ValueError(f"cells must have 3 or 4 vertices, got {k}")


# Triangulation of a (parent) triangle face (a, b, c), given in canonical order of
# increasing global vertex id, by which of its edges ab, bc, ac carry an embedded
# node. Labels: 0 a, 1 b, 2 c, 3 e_ab, 4 e_bc, 5 e_ac. Each row: (p0, p1, p2, group)
# with group the sub-triangle whose material the triangle shows (0/1/2 corner a/b/c,
# 3 centre); where an edge has no embedded node, the pieces around it always share
# one region, so one representative stands for the merged polygon. Triangles are
# counter-clockwise in (a, b, c) order.
_AB, _BC, _AC = 1, 2, 4
FACE_PATTERNS: dict[int, npt.NDArray[np.int64]] = {
    _AB | _BC | _AC: np.array([[0, 3, 5, 0], [1, 4, 3, 1], [2, 5, 4, 2], [3, 4, 5, 3]]),
    _AB | _AC: np.array([[0, 3, 5, 0], [3, 1, 2, 1], [3, 2, 5, 1]]),
    _AB | _BC: np.array([[1, 4, 3, 1], [0, 3, 4, 0], [0, 4, 2, 0]]),
    _BC | _AC: np.array([[2, 5, 4, 2], [0, 1, 4, 0], [0, 4, 5, 0]]),
    _AB: np.array([[0, 3, 2, 0], [3, 1, 2, 0]]),
    _BC: np.array([[0, 1, 4, 0], [0, 4, 2, 0]]),
    _AC: np.array([[0, 1, 5, 0], [5, 1, 2, 0]]),
    0: np.array([[0, 1, 2, 0]]),
}
