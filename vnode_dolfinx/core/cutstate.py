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

__all__ = ["CutState", "CutError", "DEFAULT_EPS"]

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
    """

    parent: ParentMesh
    lam: npt.NDArray[np.float64]
    mask: npt.NDArray[np.int64]
    void: npt.NDArray[np.int64]
    eps: float = DEFAULT_EPS

    @classmethod
    def empty(cls, parent: ParentMesh, eps: float = DEFAULT_EPS) -> CutState:
        """The uncut state of ``parent``."""
        if not (0.0 < eps < 0.5) or not np.isfinite(eps):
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
            and np.array_equal(np.isnan(self.lam), np.isnan(other.lam))
            and np.allclose(np.nan_to_num(self.lam), np.nan_to_num(other.lam), rtol=0, atol=0)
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
        cells_a = np.asarray(cells)
        bits_a = np.asarray(bits)
        if cells_a.ndim != 1 or bits_a.shape != cells_a.shape:
            raise CutError(
                f"cells and bits must be 1D of equal length, got shapes "
                f"{cells_a.shape} and {bits_a.shape}"
            )
        cells_a = cells_a.astype(np.int64)
        bits_a = bits_a.astype(np.int64)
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
        void_a = np.zeros_like(bits_a) if void is None else np.asarray(void).astype(np.int64)
        if void_a.shape != cells_a.shape:
            raise CutError(f"void must have shape {cells_a.shape}, got {void_a.shape}")
        if ((void_a < 0) | (void_a >= (1 << tab.k))).any():
            i = int(np.flatnonzero((void_a < 0) | (void_a >= (1 << tab.k)))[0])
            raise CutError(
                f"cell {int(cells_a[i])}: void corner mask {int(void_a[i])} out of range"
            )

        offered = np.full(parent.num_edges, np.nan)
        if edge_ids is not None:
            e_a = np.asarray(edge_ids).astype(np.int64).ravel()
            l_a = np.asarray(edge_lam, dtype=np.float64).ravel()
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
        return CutState(
            parent=parent,
            lam=_readonly(lam),
            mask=_readonly(mask),
            void=_readonly(voidm),
            eps=self.eps,
        )

    def merged(self, other: CutState) -> CutState:
        """The union of the cuts of two states on the same parent; where both have an
        embedded node on an edge, this state's node is kept."""
        if other.parent is not self.parent:
            raise CutError("cannot merge cut states of different parent meshes")
        cells = other.cut_cells
        e = np.flatnonzero(other.has_node)
        return self.with_cuts(cells, other.mask[cells], e, other.lam[e], void=other.void[cells])
