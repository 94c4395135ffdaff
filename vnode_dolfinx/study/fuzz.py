"""Fuzz campaigns of the cut core: random and degenerate cut sequences, checked step by step.

A *sequence* is a list of cut operations (planes, level sets, sculpting, blades and
per-cell planes) drawn from a seeded NumPy generator on a tiny parent mesh of one
*kind* (``"tet"``: tetrahedra, ``"tri"``: 2D triangles, ``"shell"``: triangles in 3D).
The draws favour the degenerate cases: planes and blades through vertices, edge
midpoints and face centroids, normals along the axes, the diagonals, the edges and the
faces; edge fractions ``lam`` down to ``1e-12`` from 0 and 1; the same cut repeated;
blades that stop inside and blades that branch off an earlier cut; level sets with
ties (quantised values, zeros at vertices).

After every cut the new :class:`~vnode_dolfinx.core.SimTopology` is checked against
the previous one with :func:`step_failures` (the guarantees of docs/architecture.md,
"What is guaranteed"): volume fractions in (0, 1], every replica's material kept
(1e-12), exact new-to-old maps, exact transfer of nodal and cell fields, corner
material on real nodes only, a closed material surface enclosing each fragment's
volume (1e-9; for shells, the sheet's area), and a repeated cut changing nothing.
Pinched vertices and non-manifold edges are counted apart (:func:`surface_pinches`):
after a partial (blade) cut they are documented (docs/cutting.md), after complete
cuts they are the open defect of issue 15.

:func:`run_campaign` runs ``n`` sequences (sequence ``i`` from seed ``(seed, i)``, so
any one can be rerun alone with :func:`sequence_ops`) and, for every
``rank_every``-th, the same cuts through a :class:`~vnode_dolfinx.bridge.CutBody` on
the communicator (:func:`rank_failures`: the same counts and volume as the serial core,
and the bridge's Transfer exact). The ``vnode-study fuzz`` command prints and writes
the report; tests use the checkers directly.

Numbering: everything here is in the serial parent numbering of the tiny mesh (which
is also the global numbering of the CutBody built from the same arrays).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vnode_dolfinx._lazy import module
from vnode_dolfinx.core import (
    CutState,
    ParentMesh,
    SimTopology,
    build_topology,
    cut_blade,
    cut_cells_with_planes,
    cut_level_set,
    cut_plane,
    material_surface,
    sculpt,
    swept_blade,
)
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles, sheet_triangles

__all__ = [
    "CHECKS",
    "KINDS",
    "CampaignReport",
    "SequenceResult",
    "apply_op",
    "body_arrays",
    "format_table",
    "fuzz_mesh",
    "rank_failures",
    "run_campaign",
    "run_malformed",
    "run_sequence",
    "sequence_ops",
    "step_failures",
    "surface_pinches",
    "write_outputs",
]

#: Mesh kinds of a campaign.
KINDS = ("tet", "tri", "shell")

#: The checks of :func:`step_failures` and :func:`rank_failures`, in report order.
CHECKS = (
    "raised",
    "fractions",
    "volume",
    "maps",
    "transfer",
    "real_nodes",
    "surface_closed",
    "surface_volume",
    "shell_area",
    "repeat",
    "ranks",
)

#: Fraction tolerance of volumes per replica (of the parent cell's volume).
VOLUME_RTOL = 1e-12
#: Tolerance of a fragment's enclosed volume against its material volume.
ENCLOSED_RTOL = 1e-9

# (kind, variant) -> ParentMesh; variant 0 structured, 1 jittered interior vertices
_MESHES: dict[tuple[str, int], ParentMesh] = {}
_ARRAYS: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = {}


def _mesh_arrays(kind: str, variant: int) -> tuple[np.ndarray, np.ndarray]:
    if kind == "tet":
        x, cells = box_tetrahedra(2)
    elif kind == "tri":
        x, cells = rectangle_triangles(4)
    elif kind == "shell":
        x, cells = sheet_triangles(4)
    else:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    x = np.array(x, dtype=np.float64)
    if variant:
        g = 2 if kind == "tri" else 3
        inner = np.all((x[:, :g] > 1e-9) & (x[:, :g] < 1 - 1e-9), axis=1)
        if kind == "shell":
            inner = np.all((x[:, :2] > 1e-9) & (x[:, :2] < 1 - 1e-9), axis=1)
        h = 0.5 if kind == "tet" else 0.25
        jit = np.random.default_rng(7).uniform(-0.2 * h, 0.2 * h, size=x.shape)
        if kind == "shell":
            jit[:, 2] *= 0.5  # a gently warped sheet
        x[inner] += jit[inner]
    return x, np.asarray(cells, dtype=np.int64)


def fuzz_mesh(kind: str, variant: int = 0) -> ParentMesh:
    """The tiny parent mesh of a campaign (cached).

    Args:
        kind: ``"tet"`` (a unit cube of 48 tetrahedra), ``"tri"`` (a unit square of 32
            triangles) or ``"shell"`` (the same square as a sheet in 3D).
        variant: 0 structured, 1 with interior vertices jittered (seeded; for the
            shell, also out of plane).

    Returns:
        The parent mesh (serial parent numbering = the input numbering).
    """
    key = (kind, int(variant))
    if key not in _MESHES:
        x, cells = _mesh_arrays(kind, int(variant))
        _ARRAYS[key] = (x, cells)
        _MESHES[key] = ParentMesh.from_arrays(x, cells, reorient=True)
    return _MESHES[key]


# ------------------------------------------------------------------ operations
def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 0 else np.eye(len(v))[0]


def _facet_points(parent: ParentMesh) -> np.ndarray:
    """Centroids of the facets (triangles of tets, edges of triangles)."""
    k = parent.k
    fac = np.concatenate([np.delete(parent.cells, j, axis=1) for j in range(k)])
    return parent.x[fac].mean(axis=1)


def _anchor(rng: np.random.Generator, parent: ParentMesh) -> np.ndarray:
    """A point on a vertex, an edge midpoint, a facet or cell centroid, or free."""
    kind = rng.integers(5)
    if kind == 0:
        return parent.x[rng.integers(parent.num_vertices)]
    if kind == 1:
        return parent.x[parent.edges[rng.integers(parent.num_edges)]].mean(axis=0)
    if kind == 2:
        f = _facet_points(parent)
        return f[rng.integers(len(f))]
    if kind == 3:
        return parent.x[parent.cells[rng.integers(parent.num_cells)]].mean(axis=0)
    return np.full(parent.gdim, 0.5) + rng.uniform(-0.35, 0.35, parent.gdim)


def _normal(rng: np.random.Generator, parent: ParentMesh) -> np.ndarray:
    """A plane normal: random, along an axis or a diagonal, normal to an edge, or
    (3D) in the plane of a face or normal to it."""
    g = parent.gdim
    kind = rng.integers(6)
    if kind == 0:
        n = np.eye(g)[rng.integers(g)]
    elif kind == 1:
        n = rng.choice([-1.0, 1.0], g) * (rng.random(g) < 0.8)
    elif kind == 2:  # the plane contains an edge
        e = parent.edges[rng.integers(parent.num_edges)]
        d = parent.x[e[1]] - parent.x[e[0]]
        r = rng.normal(size=g)
        n = r - d * (r @ d) / (d @ d)
    elif kind == 3:  # normal along an edge
        e = parent.edges[rng.integers(parent.num_edges)]
        n = parent.x[e[1]] - parent.x[e[0]]
    elif kind == 4 and g == 3:  # a face's plane (tets: a facet; shells: the cell)
        c = parent.x[parent.cells[rng.integers(parent.num_cells)]]
        n = np.cross(c[1] - c[0], c[2] - c[0])
    else:
        n = rng.normal(size=g)
    if parent.is_shell:
        n = n + np.r_[rng.normal(scale=1e-3, size=2), 0.0]  # never the sheet's plane
    if np.linalg.norm(n) < 1e-9:
        n = np.eye(g)[0]
    return n


def _near_vertex_plane(rng: np.random.Generator, parent: ParentMesh) -> tuple:
    """A plane a fraction ``lam`` (1e-12 .. 1e-3, or as close to 1) of an edge from a
    vertex, normal to the edge: the crossings sit at ``lam`` near 0 and 1."""
    e = parent.edges[rng.integers(parent.num_edges)]
    a, b = parent.x[e[0]], parent.x[e[1]]
    lam = 10.0 ** rng.uniform(-12, -3)
    if rng.random() < 0.5:
        lam = 1.0 - lam
    n = b - a
    if parent.is_shell:
        n = n + np.r_[rng.normal(scale=1e-3, size=2), 0.0]
    return ("plane", a + lam * (b - a), n)


def _level_set_values(rng: np.random.Generator, parent: ParentMesh) -> np.ndarray:
    """Nodal values with ties: a sphere or a tilted plane, quantised (many equal values
    and zeros at vertices), or a sphere through a vertex."""
    g = parent.gdim
    x = parent.x
    c = np.full(g, 0.5) + rng.uniform(-0.3, 0.3, g)
    kind = rng.integers(3)
    if kind == 0:
        r = rng.uniform(0.15, 0.6)
        phi = np.linalg.norm(x - c, axis=1) - r
    elif kind == 1:
        phi = (x - c) @ _normal(rng, parent)
    else:  # through a vertex, exactly zero there
        d = np.linalg.norm(x - c, axis=1)
        phi = d - d[rng.integers(len(d))]
    if rng.random() < 0.6:
        q = rng.choice([2.0, 4.0, 8.0])
        phi = np.round(phi * q) / q  # ties and exact zeros
    return phi


def _blade(rng: np.random.Generator, parent: ParentMesh, start=None) -> tuple:
    """A blade that crosses the body or stops inside it, from ``start`` if given (a
    branch off an earlier cut); its ends are often vertices or edge midpoints."""
    g = 2 if parent.gdim == 2 else 3
    p0 = (
        _anchor(rng, parent)[:2]
        if start is None and rng.random() < 0.5
        else (np.asarray(start)[:2] if start is not None else rng.uniform(-0.1, 1.1, 2))
    )
    d = _unit(rng.normal(size=2))
    length = rng.choice([0.3, 0.6, 1.5])
    if rng.random() < 0.5:
        d = _unit(np.round(d * 2.0))  # along a grid line or a diagonal
    path = [p0, p0 + length * d]
    if rng.random() < 0.3:
        path.append(path[-1] + 0.4 * _unit(rng.normal(size=2)))  # a kinked path
    path = np.asarray(path)
    if g == 2:
        return ("blade", path)
    if parent.is_shell:
        z0, z1 = -0.5, 0.5
    else:
        z0, z1 = -0.1, 1.1
    poses = np.stack([np.array([[p[0], p[1], z0], [p[0], p[1], z1]]) for p in path])
    if not parent.is_shell and rng.random() < 0.3:
        poses[:, 1, :2] += rng.normal(scale=0.1, size=(len(path), 2))  # a tilted blade
    return ("blade", poses)


def _cells_op(rng: np.random.Generator, parent: ParentMesh) -> tuple:
    """Per-cell planes (as fracture cuts): through the centroid of each chosen cell."""
    m = int(rng.integers(1, 5))
    cells = rng.choice(parent.num_cells, size=m, replace=False)
    c = parent.x[parent.cells[cells]].mean(axis=1)
    n = np.stack([_normal(rng, parent) for _ in range(m)])
    return ("cells", cells, c, n)


def sequence_ops(kind: str, seed: int, index: int) -> tuple[int, list[tuple]]:
    """The operations of sequence ``index`` of a campaign with ``seed``.

    Args:
        kind: the mesh kind (:data:`KINDS`).
        seed: the campaign's seed.
        index: the sequence number.

    Returns:
        ``(variant, ops)``: the mesh variant of :func:`fuzz_mesh` and 1 to 5
        operations, each a tuple ``(name, *arguments)`` for :func:`apply_op`:
        ``("plane", point, normal)``, ``("level_set", phi)``, ``("sculpt", phi,
        indelible)``, ``("blade", poses)``, ``("cells", cells, points, normals)`` or
        ``("repeat", i)`` (repeat operation ``i``).
    """
    rng = np.random.default_rng([int(seed), KINDS.index(kind), int(index)])
    variant = int(rng.integers(2))
    parent = fuzz_mesh(kind, variant)
    ops: list[tuple] = []
    for _ in range(int(rng.integers(1, 6))):
        r = rng.random()
        if ops and r < 0.08:
            ops.append(("repeat", int(rng.integers(len(ops)))))
        elif r < 0.38:
            ops.append(("plane", _anchor(rng, parent), _normal(rng, parent)))
        elif r < 0.48:
            ops.append(_near_vertex_plane(rng, parent))
        elif r < 0.60:
            ops.append(("level_set", _level_set_values(rng, parent)))
        elif r < 0.68:
            ind = rng.choice(parent.num_vertices, size=int(rng.integers(0, 3)), replace=False)
            ops.append(("sculpt", _level_set_values(rng, parent), ind))
        elif r < 0.88:
            prev = [o for o in ops if o[0] in ("plane", "blade")]
            start = None
            if prev and rng.random() < 0.5:  # branch off an earlier cut
                o = prev[int(rng.integers(len(prev)))]
                start = o[1] if o[0] == "plane" else np.asarray(o[1]).reshape(-1, _point_dim(o))[0]
            ops.append(_blade(rng, parent, start))
        else:
            ops.append(_cells_op(rng, parent))
    return variant, ops


def _point_dim(op: tuple) -> int:
    """Coordinates per point of a blade operation's poses (2 or 3)."""
    return np.asarray(op[1]).shape[-1]


def _resolve(ops: Sequence[tuple], i: int) -> tuple:
    op = ops[i]
    while op[0] == "repeat":
        op = ops[op[1]]
    return op


def apply_op(state: CutState, op: tuple) -> tuple[CutState, bool]:
    """Apply one operation of :func:`sequence_ops` (``repeat`` resolved by the caller).

    Returns:
        The new state and whether the operation can remove material (sculpting).
    """
    name = op[0]
    if name == "plane":
        return cut_plane(state, op[1], op[2]), False
    if name == "level_set":
        return cut_level_set(state, op[1]), False
    if name == "sculpt":
        return sculpt(state, op[1], indelible=op[2]), True
    if name == "blade":
        return cut_blade(state, swept_blade(op[1])), False
    if name == "cells":
        return cut_cells_with_planes(state, op[1], op[2], op[3], on_conflict="skip"), False
    raise ValueError(f"op must be plane, level_set, sculpt, blade or cells, got {name!r}")


# ------------------------------------------------------------------ checkers
def _fail(out: dict[str, str], name: str, message: str) -> None:
    out.setdefault(name, message)


def step_failures(
    new: SimTopology,
    old: SimTopology,
    removed: bool = False,
    surface=None,
) -> dict[str, str]:
    """Check one cut step (vectorised; no assertion).

    Args:
        new: the topology after the cut, built with ``previous=old``.
        old: the topology before it.
        removed: whether the cut may remove material (sculpting): then each old
            replica's material is at least its new replicas'.
        surface: ``material_surface(new)`` if already made.

    Returns:
        ``{check: message}`` for each failed check of :data:`CHECKS` (empty: all
        passed).
    """
    out: dict[str, str] = {}
    parent = new.parent
    k = parent.k
    vf = new.volume_fraction
    if not (np.all(np.isfinite(vf)) and np.all(vf > 0) and np.all(vf <= 1 + 1e-15)):
        _fail(out, "fractions", f"volume fractions outside (0, 1]: [{vf.min()}, {vf.max()}]")
    # --- volume, per replica and per parent cell
    scale = old.parent.volume[old.cell_parent]
    moved = np.bincount(new.cell_old, weights=new.material_volume, minlength=old.num_replicas)
    diff = moved - old.material_volume
    tol = VOLUME_RTOL * scale
    bad = diff > tol if removed else np.abs(diff) > tol
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        _fail(
            out, "volume", f"old replica {r}: material {old.material_volume[r]!r} -> {moved[r]!r}"
        )
    if not new.state.void.any():
        per_cell = np.bincount(new.cell_parent, weights=vf, minlength=parent.num_cells)
        if np.abs(per_cell - 1.0).max() > VOLUME_RTOL * 10:
            c = int(np.argmax(np.abs(per_cell - 1.0)))
            _fail(out, "volume", f"parent cell {c}: replica fractions sum to {per_cell[c]!r}")
    # --- exact maps new -> old
    if new.num_replicas and (np.any(new.node_old < 0) or np.any(new.cell_old < 0)):
        _fail(out, "maps", "a new node or replica has no old one")
    else:
        if not np.array_equal(old.node_parent[new.node_old], new.node_parent):
            _fail(out, "maps", "node_old changes a node's parent vertex")
        if not np.array_equal(old.cell_parent[new.cell_old], new.cell_parent):
            _fail(out, "maps", "cell_old changes a replica's parent cell")
        if np.any(new.cell_material & ~old.cell_material[new.cell_old]):
            _fail(out, "maps", "a new replica holds material its old replica did not")
        # --- transfer: a nodal field and a cell field copied through the maps
        f_old = np.arange(old.num_nodes, dtype=np.float64) * 1.5 + 0.25
        g_old = np.arange(old.num_replicas, dtype=np.float64) - 0.5
        f_new, g_new = f_old[new.node_old], g_old[new.cell_old]
        if not np.array_equal(f_new[new.cells], f_old[old.cells[new.cell_old]]):
            _fail(out, "transfer", "a replica's corner values differ from its old replica's")
        if not np.array_equal(g_new, g_old[new.cell_old]) or not np.array_equal(
            old.cell_parent[(g_new + 0.5).astype(np.int64)], new.cell_parent
        ):
            _fail(out, "transfer", "a cell value did not come from the replica's parent")
    # --- corner material on real nodes; every fragment has a real node
    corner = (new.cell_material[:, None] >> np.arange(k)) & 1 == 1
    if not new.node_is_real[new.cells[corner]].all():
        _fail(out, "real_nodes", "corner material held by a virtual node")
    if new.num_replicas:
        has_real = np.bincount(
            new.fragment,
            weights=new.node_is_real[new.cells].any(axis=1),
            minlength=new.num_fragments,
        )
        if np.any(has_real == 0):
            _fail(
                out, "real_nodes", f"fragment {int(np.flatnonzero(has_real == 0)[0])} no real node"
            )
    # --- the material surface
    s = material_surface(new) if surface is None else surface
    vn = s.vertex_node[s.vertex_node >= 0]
    if not new.node_is_real[vn].all():
        _fail(out, "real_nodes", "a virtual node lies on the material surface")
    if parent.is_shell:
        area = s.area()
        total = float(new.material_volume.sum())
        if abs(area - total) > 1e-12 * max(parent.volume.sum(), 1e-300):
            _fail(out, "shell_area", f"surface area {area!r} != material area {total!r}")
        return out
    if not s.is_closed():
        _fail(out, "surface_closed", "the material surface is not closed")
        return out
    x = s.rest_positions
    f = s.faces
    if f.shape[1] == 2:
        a, b = x[f[:, 0]], x[f[:, 1]]
        w = 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    else:
        w = np.einsum("ij,ij->i", x[f[:, 0]], np.cross(x[f[:, 1]], x[f[:, 2]])) / 6.0
    enc = np.bincount(s.face_fragment, weights=w, minlength=new.num_fragments)
    fv = new.fragment_volumes()
    err = np.abs(enc - fv) - (ENCLOSED_RTOL * np.abs(fv) + 1e-12 * parent.volume.sum())
    if np.any(err > 0):
        i = int(np.argmax(err))
        _fail(out, "surface_volume", f"fragment {i}: encloses {enc[i]!r}, holds {fv[i]!r}")
    return out


def surface_pinches(surface) -> int:
    """Pinched vertices plus non-manifold edges of a material surface (0: a
    2-manifold; shells: 0, their surface is the sheet)."""
    if surface.faces.shape[1] == 3 and surface.topology.parent.is_shell:
        return 0
    return int(len(surface.pinched_vertices()) + len(surface.nonmanifold_edges()))


# ------------------------------------------------------------------ sequences
@dataclass
class SequenceResult:
    """What one sequence gave.

    Attributes:
        kind, variant, index: which sequence.
        steps: number of cuts applied.
        failures: ``{check: message}`` of the first step where each check failed.
        pinches: pinched vertices + non-manifold edges after the last step.
        partial: whether the sequence had a blade (partial cuts are allowed to pinch).
        fragments: fragments after the last step.
    """

    kind: str
    variant: int
    index: int
    steps: int = 0
    failures: dict[str, str] = field(default_factory=dict)
    pinches: int = 0
    partial: bool = False
    fragments: int = 1


def run_sequence(kind: str, variant: int, ops: Sequence[tuple], index: int = -1) -> SequenceResult:
    """Apply ``ops`` one by one to the empty state of ``fuzz_mesh(kind, variant)``,
    checking every step (:func:`step_failures`) and, for a ``repeat``, that the state
    did not change.

    Returns:
        The result; an exception raised by a cut is a ``raised`` failure.
    """
    parent = fuzz_mesh(kind, variant)
    res = SequenceResult(kind, variant, index, partial=any(o[0] == "blade" for o in ops))
    state = CutState.empty(parent)
    topo = build_topology(state)
    surf = None
    for i, op in enumerate(ops):
        try:
            new_state, removed = apply_op(state, _resolve(ops, i))
            new = build_topology(new_state, previous=topo)
            surf = material_surface(new)
            fails = step_failures(new, topo, removed, surface=surf)
        except Exception as e:
            res.failures.setdefault("raised", f"step {i} ({op[0]}): {type(e).__name__}: {e}")
            return res
        if op[0] == "repeat" and not new_state.is_same(state):
            fails.setdefault("repeat", f"step {i}: repeating op {op[1]} changed the state")
        for c, m in fails.items():
            res.failures.setdefault(c, f"step {i} ({op[0]}): {m}")
        state, topo = new_state, new
        res.steps += 1
    res.fragments = topo.num_fragments
    res.pinches = surface_pinches(surf) if surf is not None else 0
    return res


def body_arrays(kind: str, variant: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``(x, cells)`` arrays :func:`fuzz_mesh` was made from (for a CutBody)."""
    fuzz_mesh(kind, variant)
    return _ARRAYS[(kind, int(variant))]


def rank_failures(comm, kind: str, variant: int, ops: Sequence[tuple]) -> dict[str, str]:
    """Run ``ops`` through a CutBody on ``comm`` and compare with the serial core.

    Collective. After every cut the body's global counts (:meth:`CutBody.summary`) and
    material volume must equal the serial topology's, and the bridge's
    :class:`~vnode_dolfinx.bridge.Transfer` must copy a P1 field (the node rest
    positions) and a DG0 field (the parent cell ids) exactly.

    Returns:
        ``{check: message}``, the same on every rank (empty: all passed).
    """
    # the bridge is loaded here only: the serial campaign needs no dolfinx
    return module("vnode_dolfinx.study.fuzz_ranks").rank_failures(comm, kind, variant, ops)


# ------------------------------------------------------------------ campaigns
@dataclass
class CampaignReport:
    """The figures of a campaign.

    Attributes:
        n: sequences run in all.
        seed: the seed.
        kinds: the kinds run.
        steps: ``{kind: cuts checked}``.
        sequences: ``{kind: sequences run}``.
        failed: ``{kind: {check: sequences failing it}}``.
        examples: up to 5 failing ``(kind, variant, index, check, message)``.
        pinched_complete: ``{kind: sequences of complete cuts only (no blade) whose
            surface is pinched}`` (issue 15, counted, not failed).
        pinched_partial: ``{kind: sequences with a blade whose surface is pinched}``.
        rank_sequences: sequences also run through a CutBody on ``ranks`` ranks.
        rank_failed: those that differed.
        ranks: the communicator size.
        seconds: wall time.
        malformed: the figures of :func:`run_malformed` (empty if not run).
    """

    n: int
    seed: int
    kinds: tuple[str, ...]
    steps: dict[str, int] = field(default_factory=dict)
    sequences: dict[str, int] = field(default_factory=dict)
    failed: dict[str, dict[str, int]] = field(default_factory=dict)
    examples: list[tuple] = field(default_factory=list)
    pinched_complete: dict[str, int] = field(default_factory=dict)
    pinched_partial: dict[str, int] = field(default_factory=dict)
    rank_sequences: int = 0
    rank_failed: int = 0
    ranks: int = 1
    seconds: float = 0.0
    malformed: dict = field(default_factory=dict)

    @property
    def num_failed(self) -> int:
        """Sequences with at least one failed check (over all kinds)."""
        return sum(self._failed_sequences.values()) + self.rank_failed

    _failed_sequences: dict[str, int] = field(default_factory=dict, repr=False)

    def rows(self) -> list[dict]:
        """One row per kind: sequences, steps, failures per check, pinches."""
        out = []
        for kind in self.kinds:
            row = {
                "kind": kind,
                "sequences": self.sequences.get(kind, 0),
                "cuts": self.steps.get(kind, 0),
                "failed": self._failed_sequences.get(kind, 0),
                "pinched_complete": self.pinched_complete.get(kind, 0),
                "pinched_partial": self.pinched_partial.get(kind, 0),
            }
            for c in CHECKS:
                if c != "ranks":
                    row[c] = self.failed.get(kind, {}).get(c, 0)
            out.append(row)
        return out

    def as_dict(self) -> dict:
        """JSON-ready figures."""
        return {
            "n": self.n,
            "seed": self.seed,
            "kinds": list(self.kinds),
            "ranks": self.ranks,
            "rank_sequences": self.rank_sequences,
            "rank_failed": self.rank_failed,
            "failed_sequences": self.num_failed,
            "seconds": round(self.seconds, 2),
            "rows": self.rows(),
            "examples": [list(e) for e in self.examples],
            "malformed": self.malformed,
        }


def _merge(report: CampaignReport, res: SequenceResult) -> None:
    k = res.kind
    report.sequences[k] = report.sequences.get(k, 0) + 1
    report.steps[k] = report.steps.get(k, 0) + res.steps
    if res.failures:
        report._failed_sequences[k] = report._failed_sequences.get(k, 0) + 1
        per = report.failed.setdefault(k, {})
        for c, m in res.failures.items():
            per[c] = per.get(c, 0) + 1
            if len(report.examples) < 5:
                report.examples.append((k, res.variant, res.index, c, m))
    if res.pinches:
        d = report.pinched_partial if res.partial else report.pinched_complete
        d[k] = d.get(k, 0) + 1


def run_campaign(
    n: int,
    seed: int = 0,
    kinds: Sequence[str] = KINDS,
    comm=None,
    rank_every: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> CampaignReport:
    """Run ``n`` random cut sequences and check every step.

    Args:
        n: sequences in all, cycling over ``kinds`` (sequence ``i`` is sequence
            ``i // len(kinds)`` of kind ``kinds[i % len(kinds)]``).
        seed: the campaign's seed (sequence ``index`` of a kind is the same for any
            ``n``, so a failure is rerun with :func:`sequence_ops` alone).
        kinds: the mesh kinds.
        comm: an MPI communicator or None (serial). With one, the ranks share the
            serial sequences (sequence ``i`` on rank ``i % size``) and the figures are
            summed on every rank.
        rank_every: if > 0 and ``comm`` is given, every ``rank_every``-th sequence
            is also run collectively through a CutBody (:func:`rank_failures`).
        progress: called as ``progress(done, total)`` on rank 0 now and then.

    Returns:
        The report (the same on every rank).
    """
    t0 = time.perf_counter()
    size = 1 if comm is None else comm.size
    rank = 0 if comm is None else comm.rank
    report = CampaignReport(int(n), int(seed), tuple(kinds), ranks=size)
    nk = len(kinds)
    for i in range(n):
        kind, index = kinds[i % nk], i // nk
        if i % size == rank:
            variant, ops = sequence_ops(kind, seed, index)
            _merge(report, run_sequence(kind, variant, ops, index))
        if comm is not None and rank_every > 0 and i % rank_every == 0:
            variant, ops = sequence_ops(kind, seed, index)
            report.rank_sequences += 1
            fails = rank_failures(comm, kind, variant, ops)
            if fails:
                report.rank_failed += 1
                if len(report.examples) < 5:
                    c, m = next(iter(fails.items()))
                    report.examples.append((kind, variant, index, c, m))
        if progress is not None and rank == 0 and (i + 1) % max(n // 10, 25) == 0:
            progress(i + 1, n)
    if comm is not None and size > 1:
        report = _reduce(comm, report)
    report.seconds = time.perf_counter() - t0
    return report


def run_malformed(n: int, seed: int = 0, kinds: Sequence[str] = KINDS) -> dict:
    """``n`` random malformed calls of the core per kind
    (:func:`vnode_dolfinx.study.fuzz_args.core_cases`, on a state cut by one plane).

    Returns:
        ``{"calls", "refused", "by_category": {category: calls}, "failures": [...]}``.
    """
    fa = module("vnode_dolfinx.study.fuzz_args")
    calls, failures, by_cat = 0, [], {}
    for kind in kinds:
        parent = fuzz_mesh(kind)
        g = parent.gdim
        state = cut_plane(CutState.empty(parent), np.full(g, 0.5), np.r_[1.0, np.full(g - 1, 0.2)])
        for case in fa.core_cases(seed, state, n):
            calls += 1
            by_cat[case.category] = by_cat.get(case.category, 0) + 1
            f = fa.refusal_failure(case, state)
            if f is not None:
                failures.append(f"{kind}: {f}")
    return {
        "calls": calls,
        "refused": calls - len(failures),
        "by_category": dict(sorted(by_cat.items())),
        "failures": failures,
    }


def _reduce(comm, report: CampaignReport) -> CampaignReport:
    """Sum the serial figures of every rank (the rank figures are already global)."""
    parts = comm.allgather(
        (
            report.steps,
            report.sequences,
            report.failed,
            report._failed_sequences,
            report.pinched_complete,
            report.pinched_partial,
            report.examples,
        )
    )
    out = CampaignReport(
        report.n,
        report.seed,
        report.kinds,
        rank_sequences=report.rank_sequences,
        rank_failed=report.rank_failed,
        ranks=report.ranks,
    )
    for steps, seqs, failed, fseq, pc, pp, ex in parts:
        for d_out, d_in in (
            (out.steps, steps),
            (out.sequences, seqs),
            (out._failed_sequences, fseq),
            (out.pinched_complete, pc),
            (out.pinched_partial, pp),
        ):
            for key, v in d_in.items():
                d_out[key] = d_out.get(key, 0) + v
        for kind, per in failed.items():
            o = out.failed.setdefault(kind, {})
            for c, v in per.items():
                o[c] = o.get(c, 0) + v
        out.examples.extend(ex)
    seen = set()
    uniq = []
    for e in out.examples:
        key = (e[0], e[2], e[3])
        if key not in seen:
            seen.add(key)
            uniq.append(e)
    out.examples = uniq[:5]
    return out


# ------------------------------------------------------------------ output
_COLUMNS = ("kind", "sequences", "cuts", "failed", "pinched_complete", "pinched_partial")


def format_table(report: CampaignReport, markdown: bool = False) -> str:
    """The report as a table: one row per kind, then the failures by check.

    Args:
        report: the campaign's report.
        markdown: a Markdown table instead of aligned text.
    """
    rows = report.rows()
    head = list(_COLUMNS) + [c for c in CHECKS if c != "ranks"]
    cells = [[str(r[c]) for c in head] for r in rows]
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(c) + " |" for c in cells]
    else:
        w = [max(len(h), *(len(c[j]) for c in cells)) for j, h in enumerate(head)]
        lines = ["  ".join(h.rjust(w[j]) for j, h in enumerate(head))]
        lines += ["  ".join(c[j].rjust(w[j]) for j in range(len(head))) for c in cells]
    return "\n".join(lines)


def write_outputs(report: CampaignReport, out, comm=None) -> None:
    """Write ``fuzz.csv`` (the rows) and ``fuzz.json`` (everything) into ``out``
    (rank 0 only when ``comm`` is given)."""
    if comm is not None and comm.rank != 0:
        return
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = report.rows()
    with open(out / "fuzz.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else list(_COLUMNS))
        w.writeheader()
        w.writerows(rows)
    (out / "fuzz.json").write_text(json.dumps(report.as_dict(), indent=1, default=str) + "\n")
