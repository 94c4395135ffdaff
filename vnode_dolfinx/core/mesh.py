"""The parent mesh: rest positions and simplices, validated, with edges and facets.

The parent mesh is never mutated. Everything the virtual node algorithm needs about
its connectivity (edges, facets, vertex-to-cell adjacency) is computed once here,
vectorized, and reused by every rebuild.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from .tables import CellTables, tables_for

__all__ = ["ParentMesh", "MeshError", "simplex_measures"]


def unique_rows(a: npt.NDArray[np.int64]):
    """``np.unique(a, axis=0, return_index, return_inverse, return_counts)`` for small
    non-negative integer rows, fast: rows are packed into one int64 key when they fit.

    Args:
        a: ``(n, p)`` non-negative integers.

    Returns:
        ``(uniq (m, p), first (m,), inverse (n,), counts (m,))``.
    """
    n, p = a.shape
    top = int(a.max()) + 1 if n else 1
    if top**p < 2**62:
        key = np.zeros(n, dtype=np.int64)
        for j in range(p):
            key = key * top + a[:, j]
        _, first, inv, counts = np.unique(
            key, return_index=True, return_inverse=True, return_counts=True
        )
        return a[first], first, inv.ravel(), counts
    uniq, first, inv, counts = np.unique(
        a, axis=0, return_index=True, return_inverse=True, return_counts=True
    )
    return uniq, first, inv.ravel(), counts


class MeshError(ValueError):
    """Bad parent mesh input; the message names the offending cell, edge or node."""


def simplex_measures(points: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Signed measure of simplices given by their points.

    Args:
        points: ``(n, k, gdim)`` vertex positions. For ``k == gdim + 1`` the signed
            volume (area) is returned; for triangles in 3D (``k == 3, gdim == 3``)
            the unsigned area.

    Returns:
        ``(n,)`` measures.
    """
    n, k, gdim = points.shape
    d = points[:, 1:, :] - points[:, :1, :]
    if k == 4 and gdim == 3:
        return np.einsum("ij,ij->i", d[:, 0], np.cross(d[:, 1], d[:, 2])) / 6.0
    if k == 3 and gdim == 2:
        return 0.5 * (d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0])
    if k == 3 and gdim == 3:
        return 0.5 * np.linalg.norm(np.cross(d[:, 0], d[:, 1]), axis=1)
    raise MeshError(f"unsupported simplex: {k} vertices in {gdim} dimensions")


@dataclass(frozen=True, eq=False)
class ParentMesh:
    """A validated simplicial parent mesh in rest (material) space.

    Construct with :meth:`from_arrays`. Numbering is the caller's: vertex ``i`` is
    row ``i`` of ``x``, cell ``c`` is row ``c`` of ``cells``.

    Attributes:
        x: ``(num_vertices, gdim)`` rest positions.
        cells: ``(num_cells, k)`` vertex ids; ``k = 3`` (triangles, in 2D or 3D) or
            ``k = 4`` (tetrahedra). Volume cells are positively oriented.
        edges: ``(num_edges, 2)`` sorted vertex pairs (``edges[:, 0] < edges[:, 1]``).
        cell_edges: ``(num_cells, n_local_edges)`` edge id of each local edge
            (``tables.local_edges``).
        facets: ``(num_facets, k - 1)`` sorted vertex ids of the facets.
        facet_cells: ``(num_facets, 2)`` the cells on each side, ``-1`` on the
            boundary (second column).
        cell_facets: ``(num_cells, k)`` facet opposite each local vertex.
        volume: ``(num_cells,)`` cell measures (volume, or area for triangles).
    """

    x: npt.NDArray[np.float64]
    cells: npt.NDArray[np.int64]
    edges: npt.NDArray[np.int64]
    cell_edges: npt.NDArray[np.int64]
    facets: npt.NDArray[np.int64]
    facet_cells: npt.NDArray[np.int64]
    cell_facets: npt.NDArray[np.int64]
    volume: npt.NDArray[np.float64]
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_arrays(
        cls,
        x: npt.ArrayLike,
        cells: npt.ArrayLike,
        *,
        reorient: bool = False,
        degenerate_tol: float = 1e-12,
    ) -> ParentMesh:
        """Validate and build a parent mesh.

        Args:
            x: ``(num_vertices, gdim)`` rest positions, ``gdim`` 2 or 3.
            cells: ``(num_cells, 3 | 4)`` vertex ids.
            reorient: if True, negatively oriented volume cells get two vertices
                swapped; if False (default) they are an error.
            degenerate_tol: a cell whose measure is below ``degenerate_tol * h**tdim``
                (``h`` its longest edge) is degenerate, an error.

        Raises:
            MeshError: naming the first offending node or cell.
        """
        if not (
            isinstance(degenerate_tol, (int, float, np.integer, np.floating))
            and not isinstance(degenerate_tol, (bool, np.bool_))
            and np.isfinite(degenerate_tol)
            and degenerate_tol >= 0
        ):
            raise MeshError(f"degenerate_tol must be a finite number >= 0, got {degenerate_tol!r}")
        try:
            x_in = np.asarray(x)
            cells_in = np.asarray(cells)
        except (TypeError, ValueError) as e:
            raise MeshError(f"x and cells must be arrays: {e}") from None
        if x_in.dtype.kind not in "iuf":
            raise MeshError(f"x must hold real coordinates, got dtype {x_in.dtype}")
        x = np.array(x_in, dtype=np.float64, copy=True)
        if x.ndim != 2 or x.shape[1] not in (2, 3):
            raise MeshError(f"x must have shape (num_vertices, 2|3), got {x.shape}")
        if cells_in.ndim != 2 or cells_in.shape[1] not in (3, 4):
            raise MeshError(f"cells must have shape (num_cells, 3|4), got {cells_in.shape}")
        if cells_in.shape[0] == 0:
            raise MeshError("cells is empty")
        if cells_in.dtype == bool or cells_in.dtype.kind not in "iuf":
            raise MeshError(f"cells must hold integer vertex ids, got dtype {cells_in.dtype}")
        if not np.issubdtype(cells_in.dtype, np.integer):
            if not (np.isfinite(cells_in).all() and np.all(np.equal(np.mod(cells_in, 1), 0))):
                raise MeshError("cells must hold integer vertex ids")
        cells_a = cells_in.astype(np.int64, copy=True)
        nv, gdim = x.shape
        k = cells_a.shape[1]
        if k == 4 and gdim != 3:
            raise MeshError("tetrahedra need gdim 3")
        bad = ~np.isfinite(x).all(axis=1)
        if bad.any():
            raise MeshError(f"node {int(np.flatnonzero(bad)[0])} has a non-finite coordinate")
        bad = ((cells_a < 0) | (cells_a >= nv)).any(axis=1)
        if bad.any():
            c = int(np.flatnonzero(bad)[0])
            raise MeshError(f"cell {c} has vertex ids {cells_a[c].tolist()} out of range [0, {nv})")
        srt = np.sort(cells_a, axis=1)
        bad = (srt[:, 1:] == srt[:, :-1]).any(axis=1)
        if bad.any():
            c = int(np.flatnonzero(bad)[0])
            raise MeshError(f"cell {c} repeats a vertex: {cells_a[c].tolist()}")
        _, first, _, counts = unique_rows(srt)
        if (counts > 1).any():
            c = int(first[np.flatnonzero(counts > 1)[0]])
            raise MeshError(f"cell {c} ({cells_a[c].tolist()}) appears more than once")

        vol = simplex_measures(x[cells_a])
        tdim = k - 1
        pts = x[cells_a]
        le = tables_for(k).local_edges
        h = np.sqrt(np.max(((pts[:, le[:, 0]] - pts[:, le[:, 1]]) ** 2).sum(axis=2), axis=1))
        small = np.abs(vol) <= degenerate_tol * h**tdim
        if small.any():
            c = int(np.flatnonzero(small)[0])
            raise MeshError(f"cell {c} is degenerate (measure {vol[c]:.3e})")
        if tdim == gdim:
            neg = vol < 0
            if neg.any():
                if not reorient:
                    c = int(np.flatnonzero(neg)[0])
                    raise MeshError(
                        f"cell {c} is inverted (signed measure {vol[c]:.3e}); pass "
                        "reorient=True to fix the orientation of input cells"
                    )
                cells_a[neg, 0], cells_a[neg, 1] = cells_a[neg, 1].copy(), cells_a[neg, 0].copy()
                vol = np.abs(vol)

        ev = np.sort(cells_a[:, le], axis=2).reshape(-1, 2)
        edges, _, inv, _ = unique_rows(ev)
        cell_edges = inv.reshape(cells_a.shape[0], len(le)).astype(np.int64)

        # Facets: facet opposite local vertex i.
        opp = np.array([[j for j in range(k) if j != i] for i in range(k)])
        fv = np.sort(cells_a[:, opp], axis=2).reshape(-1, k - 1)
        facets, _, finv, fcount = unique_rows(fv)
        finv = finv.reshape(-1)
        if (fcount > 2).any():
            f = int(np.flatnonzero(fcount > 2)[0])
            owners = np.flatnonzero(finv == f) // k
            raise MeshError(
                f"non-manifold input: facet {facets[f].tolist()} is shared by cells "
                f"{owners.tolist()}"
            )
        cell_facets = finv.reshape(cells_a.shape[0], k).astype(np.int64)
        order = np.argsort(finv, kind="stable")
        sf = finv[order]
        owner = order // k
        facet_cells = np.full((len(facets), 2), -1, dtype=np.int64)
        first_pos = np.r_[True, sf[1:] != sf[:-1]]
        facet_cells[sf[first_pos], 0] = owner[first_pos]
        facet_cells[sf[~first_pos], 1] = owner[~first_pos]
        return cls(
            x=x,
            cells=cells_a,
            edges=edges.astype(np.int64),
            cell_edges=cell_edges,
            facets=facets.astype(np.int64),
            facet_cells=facet_cells,
            cell_facets=cell_facets,
            volume=np.abs(vol),
        )

    # ------------------------------------------------------------- properties
    @property
    def num_vertices(self) -> int:
        return self.x.shape[0]

    @property
    def num_cells(self) -> int:
        return self.cells.shape[0]

    @property
    def num_edges(self) -> int:
        return self.edges.shape[0]

    @property
    def gdim(self) -> int:
        return self.x.shape[1]

    @property
    def k(self) -> int:
        """Vertices per cell."""
        return self.cells.shape[1]

    @property
    def tdim(self) -> int:
        return self.k - 1

    @property
    def is_shell(self) -> bool:
        """Triangles embedded in 3D."""
        return self.k == 3 and self.gdim == 3

    @property
    def tables(self) -> CellTables:
        return tables_for(self.k)

    @cached_property
    def vertex_cells(self) -> sp.csr_matrix:
        """``(num_vertices, num_cells)`` incidence, CSR: row ``v`` lists the cells of
        the one ring of ``v``."""
        nc, k = self.cells.shape
        data = np.ones(nc * k, dtype=np.int8)
        return sp.csr_matrix(
            (data, (self.cells.ravel(), np.repeat(np.arange(nc), k))), shape=(self.num_vertices, nc)
        )

    @cached_property
    def interior_facets(self) -> npt.NDArray[np.int64]:
        """Ids of facets with two cells."""
        return np.flatnonzero(self.facet_cells[:, 1] >= 0)

    @cached_property
    def facet_local(self) -> npt.NDArray[np.int64]:
        """``(num_facets, 2, k - 1)`` local index, in each side's cell, of each facet
        vertex (facet vertices in the sorted order of ``facets``); -1 for a missing
        side."""
        nf, km1 = self.facets.shape
        out = np.full((nf, 2, km1), -1, dtype=np.int64)
        for side in range(2):
            c = self.facet_cells[:, side]
            ok = c >= 0
            cv = self.cells[c[ok]]  # (m, k)
            fv = self.facets[ok]  # (m, k-1)
            match = cv[:, None, :] == fv[:, :, None]  # (m, k-1, k)
            out[ok, side, :] = np.argmax(match, axis=2)
        return out

    def fingerprint(self) -> tuple[int, int, int, int]:
        """A cheap identity of the mesh (sizes and a hash of the cells), used to catch
        a cut state or topology that belongs to a different parent mesh."""
        h = int(
            np.bitwise_xor.reduce(
                (self.cells * np.array([1, 1000003, 998244353, 7919][: self.k])).sum(axis=1)
                % (1 << 61)
            )
        )
        return (self.num_vertices, self.num_cells, self.gdim, h)
