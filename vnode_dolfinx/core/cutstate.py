"""Cut state: embedded nodes on parent edges and the cuts present in each cell.

A :class:`CutState` is immutable. Cuts only accumulate: every method returns a new
state, and a call that fails raises before anything is built, so the state a user
holds is never half-modified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .mesh import ParentMesh

__all__ = ["CutState", "CutError", "DEFAULT_EPS", "integer_ids", "real_values"]

#: Default clamp of interpolation fractions to ``[eps, 1 - eps]``. The paper's claim is
#: that slivers of material are harmless (they live inside well-shaped elements), so
#: the default is far below the 0.1 the original implementation used.
DEFAULT_EPS = 1e-10


class CutError(ValueError):
    """Bad cut input; the message names the offending cell, edge or option."""


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class CutState:
    """Embedded nodes and per-cell cuts on a parent mesh.

    Attributes:
        parent: the parent mesh.
        lam: ``(num_edges,)`` interpolation fraction of the embedded node of each
            parent edge, measured from ``parent.edges[e, 0]`` (the lower vertex id):
            position ``(1 - lam) x[a] + lam x[b]``. NaN where the edge has none.
        mask: ``(num_cells,)`` bitmask of the cut types present (see
            :mod:`vnode_dolfinx.core.tables`).
        void: ``(num_cells,)`` bitmask of corners whose material region was removed
            (sculpting).
        eps: interpolation fractions are clamped to ``[eps, 1 - eps]``.
        centre: ``(num_cells, 4)`` for tetrahedra (``(num_cells, 0)`` for triangles):
            barycentric coordinates, in the cell's local vertex order, of the centre
            point of the octahedron of the universal decomposition
            (:mod:`~vnode_dolfinx.core.tables`). Set when the cell gets its first
            quad cut (the centroid of that quad's four points; the centroid of the
            six edge points if several quads come at once) and never changed
            afterwards, so later cuts never move the pieces of earlier ones. NaN
            before: without a quad cut the whole octahedron is one region whatever
            its centre, and the centre is the centroid of the current edge points
            (:func:`~vnode_dolfinx.core.algorithm.sub_simplex_barycentric`). Either
            way the centre lies in the kernel of the octahedron, so no sub-simplex
            is inverted.
    """

    parent: ParentMesh
    lam: npt.NDArray[np.float64]
    mask: npt.NDArray[np.int64]
    void: npt.NDArray[np.int64]
    eps: float = DEFAULT_EPS
    centre: npt.NDArray[np.float64] | None = None

    def __post_init__(self):
        nc = self.parent.num_cells
        width = 4 if self.parent.k == 4 else 0
        if self.centre is None:
            object.__setattr__(self, "centre", _readonly(np.full((nc, width), np.nan)))
        elif np.shape(self.centre) != (nc, width):
            raise CutError(f"centre must have shape ({nc}, {width}), got {np.shape(self.centre)}")

    @classmethod
    def empty(cls, parent: ParentMesh, eps: float = DEFAULT_EPS) -> CutState:
        """The uncut state of ``parent``."""
        if (
            isinstance(eps, (bool, np.bool_))
            or not isinstance(eps, (int, float, np.integer, np.floating))
            or not (0.0 < eps < 0.5)
        ):
            raise CutError(f"eps must lie in (0, 0.5), got {eps!r}")
        return cls(
            parent=parent,
            lam=_readonly(np.full(parent.num_edges, np.nan)),
            mask=_readonly(np.zeros(parent.num_cells, dtype=np.int64)),
            void=_readonly(np.zeros(parent.num_cells, dtype=np.int64)),
            eps=float(eps),
        )

    # ---------------------------------------------------------------- queries
    @property
    def cut_cells(self) -> npt.NDArray[np.int64]:
        """Ids of cells with at least one cut or a void region."""
        return np.flatnonzero((self.mask != 0) | (self.void != 0))

    @property
    def has_node(self) -> npt.NDArray[np.bool_]:
        """``(num_edges,)`` True where the edge has an embedded node."""
        return ~np.isnan(self.lam)

    def embedded_positions(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """Edge ids with an embedded node and their rest positions ``(m, gdim)``."""
        e = np.flatnonzero(self.has_node)
        a, b = self.parent.edges[e, 0], self.parent.edges[e, 1]
        t = self.lam[e][:, None]
        return e, (1 - t) * self.parent.x[a] + t * self.parent.x[b]

    def is_same(self, other: CutState) -> bool:
        """True when both states hold the same cuts (same nodes, masks and voids)."""
        return (
            self.parent is other.parent
            and np.array_equal(self.mask, other.mask)
            and np.array_equal(self.void, other.void)
            and np.array_equal(self.lam, other.lam, equal_nan=True)
            and np.array_equal(self.centre, other.centre, equal_nan=True)
        )

    # ---------------------------------------------------------------- updates
    def with_cuts(
        self,
        cells: npt.ArrayLike,
        bits: npt.ArrayLike,
        edge_ids: npt.ArrayLike | None = None,
        edge_lam: npt.ArrayLike | None = None,
        *,
        void: npt.ArrayLike | None = None,
        on_conflict: str = "raise",
    ) -> CutState:
        """A new state with cuts added to cells.

        An edge that already has an embedded node keeps it (the new cut snaps to it);
        ``edge_lam`` only creates nodes on edges that have none. Only the nodes a cut
        of this call needs are created.

        Args:
            cells: ``(m,)`` cell ids.
            bits: ``(m,)`` cut-type bitmask to add to each cell.
            edge_ids: ``(p,)`` parent edge ids offering new embedded nodes.
            edge_lam: ``(p,)`` their fractions, in (0, 1), from the lower vertex id.
            void: ``(m,)`` corner bitmask of regions to remove (sculpting).
            on_conflict: ``"raise"`` (default): a combination that is not allowed
                raises; ``"skip"``: such cells keep their previous cuts.

        Raises:
            CutError: naming the first offending cell, edge or option.
        """
        parent = self.parent
        tab = parent.tables
        if on_conflict not in ("raise", "skip"):
            raise CutError(f"on_conflict must be 'raise' or 'skip', got {on_conflict!r}")
        cells_a = integer_ids(cells, "cells")
        bits_a = integer_ids(bits, "bits")
        if cells_a.ndim != 1 or bits_a.shape != cells_a.shape:
            raise CutError(
                f"cells and bits must be 1D of equal length, got shapes "
                f"{cells_a.shape} and {bits_a.shape}"
            )
        nc = parent.num_cells
        bad = (cells_a < 0) | (cells_a >= nc)
        if bad.any():
            raise CutError(f"cell id {int(cells_a[bad][0])} out of range [0, {nc})")
        bad = (bits_a < 0) | (bits_a >= tab.n_masks)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise CutError(
                f"cell {int(cells_a[i])}: cut bitmask {int(bits_a[i])} out of "
                f"range [0, {tab.n_masks})"
            )
        void_a = np.zeros_like(bits_a) if void is None else integer_ids(void, "void")
        if void_a.shape != cells_a.shape:
            raise CutError(f"void must have shape {cells_a.shape}, got {void_a.shape}")
        if ((void_a < 0) | (void_a >= (1 << tab.k))).any():
            i = int(np.flatnonzero((void_a < 0) | (void_a >= (1 << tab.k)))[0])
            raise CutError(
                f"cell {int(cells_a[i])}: void corner mask {int(void_a[i])} out of range"
            )

        offered = np.full(parent.num_edges, np.nan)
        if edge_ids is not None:
            e_a = integer_ids(edge_ids, "edge_ids").ravel()
            l_a = real_values(edge_lam, "edge_lam").ravel()
            if e_a.shape != l_a.shape:
                raise CutError("edge_ids and edge_lam must have equal length")
            bad = (e_a < 0) | (e_a >= parent.num_edges)
            if bad.any():
                raise CutError(f"edge id {int(e_a[bad][0])} out of range [0, {parent.num_edges})")
            bad = ~((l_a > 0) & (l_a < 1))
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise CutError(
                    f"edge {int(e_a[i])}: interpolation fraction {float(l_a[i])!r} is not in (0, 1)"
                )
            offered[e_a] = np.clip(l_a, self.eps, 1.0 - self.eps)

        # Merge duplicate cell entries.
        order = np.argsort(cells_a, kind="stable")
        cs = cells_a[order]
        starts = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]]) if len(cs) else order
        ucells = cs[starts]
        ubits = np.bitwise_or.reduceat(bits_a[order], starts) if len(cs) else bits_a
        uvoid = np.bitwise_or.reduceat(void_a[order], starts) if len(cs) else void_a

        new_mask = self.mask[ucells] | ubits
        new_void = self.void[ucells] | uvoid
        ok = tab.allowed[new_mask, new_void]
        if not ok.all():
            if on_conflict == "raise":
                i = int(np.flatnonzero(~ok)[0])
                names = [tab.cut_name(b) for b in range(tab.n_cut_types) if (new_mask[i] >> b) & 1]
                raise CutError(
                    f"cell {int(ucells[i])}: cut combination {names} with void corners "
                    f"{int(new_void[i]):#b} is not allowed (every material region must "
                    "keep a corner: at most 2 cuts per triangle, at most 3 per "
                    "tetrahedron as in the paper's figures 9 and 11)"
                )
            ucells, ubits, uvoid = ucells[ok], ubits[ok], uvoid[ok]
            new_mask, new_void = new_mask[ok], new_void[ok]

        # Edges each added cut needs.
        need_local = np.zeros(len(ucells), dtype=np.int64)
        for b in range(tab.n_cut_types):
            has = (ubits >> b) & 1 == 1
            need_local[has] |= tab.cut_edges[b]
        n_le = len(tab.local_edges)
        need = (need_local[:, None] >> np.arange(n_le)) & 1 == 1  # (m, n_le)
        need_edges = parent.cell_edges[ucells][need]
        lam = self.lam.copy()
        missing = np.isnan(lam[need_edges]) & np.isnan(offered[need_edges])
        if missing.any():
            rows = np.nonzero(need)[0]
            i = int(np.flatnonzero(missing)[0])
            e = int(need_edges[i])
            raise CutError(
                f"cell {int(ucells[rows[i]])}: a cut needs an embedded node on edge {e} "
                f"(vertices {parent.edges[e].tolist()}) and none exists or was given"
            )
        fresh = np.isnan(lam[need_edges])
        lam[need_edges[fresh]] = offered[need_edges[fresh]]

        mask = self.mask.copy()
        voidm = self.void.copy()
        mask[ucells] = new_mask
        voidm[ucells] = new_void
        centres = self.centre
        first = ((new_mask >> tab.k) != 0) & np.isnan(self.centre[ucells]).any(axis=1)
        if tab.k == 4 and first.any():
            fc = ucells[first]
            c = _first_centre(parent, lam, new_mask[first], fc)
            centres = self.centre.copy()
            centres[fc] = c
            centres = _readonly(centres)
        return CutState(
            parent=parent,
            lam=_readonly(lam),
            mask=_readonly(mask),
            void=_readonly(voidm),
            eps=self.eps,
            centre=centres,
        )

    def merged(self, other: CutState) -> CutState:
        """The union of the cuts of two states on the same parent; where both have an
        embedded node on an edge, this state's node is kept, and so is its octahedron
        centre where both have one (else it is computed from the merged nodes)."""
        if other.parent is not self.parent:
            raise CutError("cannot merge cut states of different parent meshes")
        cells = other.cut_cells
        e = np.flatnonzero(other.has_node)
        return self.with_cuts(
            cells,
            other.mask[cells],
            e,
            other.lam[e],
            void=other.void[cells],
        )


def integer_ids(values: npt.ArrayLike, name: str) -> npt.NDArray[np.int64]:
    """Ids (or bitmasks) as an ``int64`` array; booleans and non-integer values raise.

    Args:
        values: array-like of integers (any integer dtype, or floats that are whole
            numbers).
        name: argument name for the error message.

    Raises:
        CutError: naming ``name`` and the first bad value.
    """
    try:
        a = np.asarray(values)
    except (TypeError, ValueError) as e:
        raise CutError(f"{name} must be an array of integer ids: {e}") from None
    if a.dtype == bool:
        raise CutError(f"{name} must hold integer ids, not booleans (got {a.ravel()[:3]})")
    if a.size == 0:
        return np.zeros(a.shape, dtype=np.int64)
    if a.dtype.kind in "iu":
        return a.astype(np.int64)
    if a.dtype.kind == "f":
        bad = ~np.isfinite(a) | (a != np.round(a))
        if bad.any():
            raise CutError(f"{name} must hold integer ids, got {a[bad].ravel()[0].item()!r}")
        return a.astype(np.int64)
    first = a.ravel()[0] if a.size else None
    raise CutError(f"{name} must hold integer ids, got {first!r} ({a.dtype})")


def real_values(values: npt.ArrayLike, name: str) -> npt.NDArray[np.float64]:
    """Real numbers as a ``float64`` array; complex, boolean or non-numeric raise.

    Raises:
        CutError: naming ``name``.
    """
    try:
        a = np.asarray(values)
    except (TypeError, ValueError) as e:
        raise CutError(f"{name} must be an array of real numbers: {e}") from None
    if a.dtype.kind not in "iuf":
        raise CutError(f"{name} must hold real numbers, got dtype {a.dtype}")
    return a.astype(np.float64)


def _first_centre(
    parent: ParentMesh, lam: npt.NDArray[np.float64], mask: npt.NDArray[np.int64], cells
) -> npt.NDArray[np.float64]:
    """``(m, 4)`` barycentric octahedron centres of tetrahedra that get their first
    quad cut, with cut masks ``mask``: the centroid of the quad's points for a single
    quad, else of the six edge points (all of which then have embedded nodes)."""
    tab = parent.tables
    le = tab.local_edges
    cv = parent.cells[cells]
    lv = lam[parent.cell_edges[cells]]
    lv = np.where(np.isnan(lv), 0.5, lv)
    t = np.where(cv[:, le[:, 0]] < cv[:, le[:, 1]], lv, 1.0 - lv)  # from local le[:, 0]
    quads = (mask >> 4) & 7
    one_quad = (quads == 1) | (quads == 2) | (quads == 4)
    q = np.where(quads == 2, 1, np.where(quads == 4, 2, 0))
    w = np.where(
        one_quad[:, None], ((tab.cut_edges[4 + q][:, None] >> np.arange(6)) & 1) / 4.0, 1.0 / 6
    )
    b = np.zeros((len(cells), 4))
    for i, (la, lb) in enumerate(le):
        b[:, la] += w[:, i] * (1.0 - t[:, i])
        b[:, lb] += w[:, i] * t[:, i]
    return b
