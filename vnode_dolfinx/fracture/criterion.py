"""Fracture criterion: smoothed Cauchy stress, control bias and the Rankine condition.

Pure NumPy on a :class:`~vnode_dolfinx.core.ParentMesh` / :class:`~vnode_dolfinx.core.CutState`
(paper section 7; REFERENCE.md section 3). All arrays are in the parent cell numbering
of the mesh they are given with.

The condition is applied to the biased tensor ::

    S = beta0 * sigma_s + beta1 * p p^T + beta2 * g g^T

with ``sigma_s`` the stress after ``passes`` of volume-weighted averaging over face
neighbours, ``p`` the unit, sign-aligned sum of the normals of the cuts of face-adjacent
cells (propagation bias, only for cells that have no cut yet) and ``g`` a unit grain
direction per cell. A cell breaks when the larger of the tensile excess
``lambda_max(S) - T[c, n]`` and the compressive excess ``-lambda_min(S) - C[c, n]``
is positive, ``n`` being the number of cuts the cell already has. The fracture normal is
the eigenvector of the deciding eigenvalue.
"""

from __future__ import annotations

import weakref

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from ..core.cutstate import CutState
from ..core.mesh import ParentMesh
from ..core.tables import QUAD_SPLITS, CellTables

__all__ = [
    "bit_edge_order",
    "face_adjacency",
    "ordered_neighbours",
    "normals_from_points",
    "smooth_stress",
    "cut_normals",
    "propagation_direction",
    "crack_adjacency",
    "rankine",
    "per_cut_threshold",
    "per_cell",
    "unit_directions",
]


def _opt_error(name: str, msg: str) -> ValueError:
    return ValueError(f"{name}: {msg}")


def per_cell(
    name: str, value, num_cells: int, *, positive: bool = False, allow_none: bool = False
) -> npt.NDArray[np.float64] | None:
    """A scalar or ``(num_cells,)`` option as a ``(num_cells,)`` array.

    Raises:
        ValueError: naming ``name`` for a wrong size, a non-finite or (with
            ``positive``) a non-positive value.
    """
    if value is None:
        if allow_none:
            return None
        raise _opt_error(name, "a value is required")
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(num_cells, float(a))
    if a.shape != (num_cells,):
        raise _opt_error(name, f"must be a scalar or have shape ({num_cells},), got {a.shape}")
    if not np.isfinite(a).all():
        raise _opt_error(name, "must be finite")
    if positive and (a <= 0).any():
        raise _opt_error(
            name,
            f"must be positive, got {float(a[a <= 0][0])!r} "
            f"(cell {int(np.flatnonzero(a <= 0)[0])})",
        )
    return a


def per_cut_threshold(
    name: str, value, num_cells: int, max_cuts: int, allow_none: bool = False
) -> npt.NDArray[np.float64] | None:
    """A threshold per cut number as a ``(num_cells, max_cuts)`` array.

    ``value`` is a scalar (all cuts), a sequence of 1 to 3 values (first, second,
    third cut; the last entry repeats, entries beyond ``max_cuts`` are ignored: a
    triangle takes at most 2 cuts), or ``(num_cells, max_cuts)``.

    Raises:
        ValueError: naming ``name`` for a wrong shape or a value that is not positive.
    """
    if value is None:
        if allow_none:
            return None
        raise _opt_error(name, "a value is required")
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full((num_cells, max_cuts), float(a))
    elif a.ndim == 1:
        if not 1 <= len(a) <= 3:
            raise _opt_error(
                name,
                f"a threshold per cut number needs 1 to 3 values "
                f"(first, second, third cut), got {len(a)}",
            )
        a = np.r_[a, np.full(max(max_cuts - len(a), 0), a[-1])][:max_cuts]
        a = np.broadcast_to(a, (num_cells, max_cuts)).copy()
    elif a.shape != (num_cells, max_cuts):
        raise _opt_error(
            name,
            f"must be a scalar, a sequence per cut number or have shape "
            f"({num_cells}, {max_cuts}), got {a.shape}",
        )
    if not np.isfinite(a).all() or (a <= 0).any():
        bad = a[~(np.isfinite(a) & (a > 0))][0]
        raise _opt_error(name, f"thresholds must be positive and finite, got {float(bad)!r}")
    return a


def unit_directions(name: str, value, num_cells: int, gdim: int) -> npt.NDArray[np.float64] | None:
    """A direction ``(gdim,)`` or per cell ``(num_cells, gdim)``, normalised.

    Raises:
        ValueError: naming ``name`` for a wrong shape or a zero-length direction.
    """
    if value is None:
        return None
    a = np.asarray(value, dtype=np.float64)
    if a.shape == (gdim,):
        a = np.broadcast_to(a, (num_cells, gdim)).copy()
    if a.shape != (num_cells, gdim):
        raise _opt_error(name, f"must have shape ({gdim},) or ({num_cells}, {gdim}), got {a.shape}")
    ln = np.linalg.norm(a, axis=1)
    bad = ~np.isfinite(ln) | (ln <= 1e-300)
    if bad.any():
        raise _opt_error(name, f"direction of zero length (cell {int(np.flatnonzero(bad)[0])})")
    return a / ln[:, None]


def face_adjacency(parent: ParentMesh) -> sp.csr_matrix:
    """``(num_cells, num_cells)`` symmetric 0/1 matrix of cells sharing a facet."""
    f = parent.interior_facets
    a, b = parent.facet_cells[f, 0], parent.facet_cells[f, 1]
    n = parent.num_cells
    data = np.ones(2 * len(f))
    return sp.csr_matrix((data, (np.r_[a, b], np.r_[b, a])), shape=(n, n))


def ordered_neighbours(
    parent: ParentMesh, key: npt.ArrayLike | None = None
) -> npt.NDArray[np.int64]:
    """Each cell and its face neighbours in ascending ``key`` order.

    Args:
        parent: the parent mesh.
        key: ``(num_cells,)`` distinct sort keys (global cell ids); default the cell
            ids (a :class:`~vnode_dolfinx.bridge.cutbody.LocalParent` numbers its
            cells in global id order, so the default is the global order there too).

    Returns:
        ``(num_cells, width)`` parent cell ids, self included, ``width`` = most face
        neighbours + 1; rows padded at the end with ``num_cells`` (no cell).
    """
    nc = parent.num_cells
    A = (face_adjacency(parent) + sp.identity(nc, format="csr")).tocoo()
    k = np.arange(nc) if key is None else np.asarray(key)
    o = np.lexsort((k[A.col], A.row))
    rows, cols = A.row[o], A.col[o]
    cnt = np.bincount(rows, minlength=nc)
    width = int(cnt.max()) if nc else 1
    start = np.r_[0, np.cumsum(cnt)[:-1]]
    pos = np.arange(len(rows)) - start[rows]
    table = np.full((nc, width), nc, dtype=np.int64)
    table[rows, pos] = cols
    return table


_neighbour_cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _cached_neighbours(parent: ParentMesh, key) -> npt.NDArray[np.int64]:
    """:func:`ordered_neighbours`, kept per parent mesh for the last key seen."""
    k = np.arange(parent.num_cells) if key is None else np.asarray(key)
    hit = _neighbour_cache.get(parent)
    if hit is not None and np.array_equal(hit[0], k):
        return hit[1]
    table = ordered_neighbours(parent, k)
    _neighbour_cache[parent] = (k.copy(), table)
    return table


def smooth_stress(
    parent: ParentMesh,
    sigma: npt.ArrayLike,
    passes: int = 4,
    weight: npt.ArrayLike | None = None,
    exchange=None,
    key: npt.ArrayLike | None = None,
) -> npt.NDArray[np.float64]:
    """Volume-weighted averaging of cell stresses over face neighbours.

    One pass: ``s_c <- (w_c s_c + sum_n w_n s_n) / (w_c + sum_n w_n)`` over the face
    neighbours ``n`` of ``c``. Both sums run over ``c`` and its neighbours in
    ascending ``key`` (global id) order (:func:`ordered_neighbours`), one term after
    the other, so a cell's value is a fixed sequence of floating-point operations on
    its neighbours' values: the same bits on every partition that gives it the same
    inputs.

    Args:
        parent: the parent mesh.
        sigma: ``(num_cells, d, d)`` Cauchy stress per parent cell.
        passes: number of passes (0: no smoothing).
        weight: ``(num_cells,)`` weights, default the cell volumes.
        exchange: optional callable ``(num_cells, d * d) -> (num_cells, d * d)``
            applied to the flattened array before every pass (the MPI wrapper uses it
            to refresh the ghost cells next to owned cells from their owners).
        key: ``(num_cells,)`` global cell ids fixing the summation order (default
            the cell ids).

    Returns:
        ``(num_cells, d, d)`` smoothed stress.
    """
    s = np.asarray(sigma, dtype=np.float64)
    nc = parent.num_cells
    if s.ndim != 3 or s.shape[0] != nc or s.shape[1] != s.shape[2]:
        raise _opt_error("sigma", f"must have shape ({nc}, d, d), got {s.shape}")
    if int(passes) != passes or passes < 0:
        raise _opt_error("passes", f"must be a non-negative integer, got {passes!r}")
    w = parent.volume if weight is None else np.asarray(weight, dtype=np.float64)
    flat = s.reshape(nc, -1)
    if passes == 0:
        return flat.reshape(s.shape).copy()
    A, denom = _smoothing_operator(parent, key, w)
    for _ in range(int(passes)):
        if exchange is not None:
            flat = exchange(flat)
        flat = _ordered_matvec(A, np.ascontiguousarray(flat)) / denom[:, None]
    return flat.reshape(s.shape)


_operator_cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _smoothing_operator(parent: ParentMesh, key, w: npt.NDArray[np.float64]):
    """The weights of one smoothing pass as a CSR matrix whose rows list ``c`` and its
    face neighbours in ascending ``key`` order (not re-sorted by column: the row sums
    run in that order), and the ``(num_cells,)`` row sums, summed in the same order.
    Kept per parent mesh for the last key and weights seen."""
    nc = parent.num_cells
    k = np.arange(nc) if key is None else np.asarray(key)
    hit = _operator_cache.get(parent)
    if hit is not None and np.array_equal(hit[0], k) and np.array_equal(hit[1], w):
        return hit[2], hit[3]
    nb = _cached_neighbours(parent, k)
    real = nb < nc
    cnt = real.sum(axis=1)
    indptr = np.r_[0, np.cumsum(cnt)].astype(np.int64)
    cols = nb[real]  # row-major: each row's neighbours stay in key order
    data = np.asarray(w, dtype=np.float64)[cols]
    A = sp.csr_matrix((data, cols, indptr), shape=(nc, nc))
    denom = np.zeros(nc)
    wp = np.r_[w, 0.0]  # the padding entry weighs nothing: adding 0.0 changes no bit
    for j in range(nb.shape[1]):
        denom += wp[nb[:, j]]
    _operator_cache[parent] = (k.copy(), np.array(w, copy=True), A, denom)
    return A, denom


def _ordered_matvec(A: sp.csr_matrix, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``A @ x`` for ``x (n, m)``: scipy's CSR kernel adds each row's terms one after
    the other, from zero, in the stored order of ``A`` (it never re-sorts the indices
    of a matrix built from ``(data, indices, indptr)``)."""
    return np.asarray(A @ x)


def bit_edge_order(tab: CellTables) -> list[npt.NDArray[np.int64]]:
    """Local edge indices of each cut type, in an order that makes the normal easy.

    Args:
        tab: Tables of the cell type (:func:`vnode_dolfinx.core.tables.tables_for`).

    Returns:
        One array per cut bit: corner ``i``: the local edges ``(i, j)`` for the other
        ``j``; quad ``{a,b}|{c,d}``: the cycle ``ac, ad, bd, bc``.
    """
    le = [tuple(e) for e in tab.local_edges.tolist()]

    def eid(i, j):
        return le.index((min(i, j), max(i, j)))

    out = []
    for i in range(tab.k):
        out.append(np.array([eid(i, j) for j in range(tab.k) if j != i], dtype=np.int64))
    if tab.k == 4:
        for ga, gb in QUAD_SPLITS:
            a, b = sorted(ga)
            c, d = sorted(gb)
            out.append(np.array([eid(a, c), eid(a, d), eid(b, d), eid(b, c)], dtype=np.int64))
    return out


def normals_from_points(
    parent: ParentMesh, cells: npt.NDArray[np.int64], bit: int, P: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Unit normals ``(m, gdim)`` of cut type ``bit`` from its edge points ``P``
    ``(m, n_bit_edges, gdim)`` (order of :func:`bit_edge_order`)."""
    if parent.k == 4:
        if bit < 4:
            n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        else:
            n = np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    else:
        t = P[:, 1] - P[:, 0]
        if parent.gdim == 2:
            n = np.stack([-t[:, 1], t[:, 0]], axis=1)
        else:
            xv = parent.x[parent.cells[cells]]
            tn = np.cross(xv[:, 1] - xv[:, 0], xv[:, 2] - xv[:, 0])
            n = np.cross(t, tn)
    ln = np.linalg.norm(n, axis=1)
    return n / np.where(ln > 0, ln, 1.0)[:, None]


def edge_points(
    parent: ParentMesh, cells: npt.NDArray[np.int64], lam_local: np.ndarray
) -> npt.NDArray[np.float64]:
    """``(m, n_local_edges, gdim)`` points at fractions ``lam_local`` ``(m, n_le)``
    measured from local vertex ``local_edges[:, 0]``."""
    le = parent.tables.local_edges
    xv = parent.x[parent.cells[cells]]
    t = lam_local[:, :, None]
    return (1 - t) * xv[:, le[:, 0]] + t * xv[:, le[:, 1]]


def local_lam(state: CutState, cells: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """``(m, n_local_edges)`` embedded-node fractions of the cells' local edges, from
    local vertex ``local_edges[:, 0]``; NaN where an edge has no node."""
    parent = state.parent
    le = parent.tables.local_edges
    cv = parent.cells[cells]
    lam = state.lam[parent.cell_edges[cells]]
    flip = cv[:, le[:, 0]] > cv[:, le[:, 1]]
    return np.where(flip, 1.0 - lam, lam)


def cut_normals(state: CutState) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Normals of the existing cuts.

    Returns:
        ``cells (m,)`` and unit ``normals (m, gdim)``: one row per (cell, cut type)
        present, from the embedded node positions.
    """
    parent = state.parent
    tab = parent.tables
    order = bit_edge_order(tab)
    cells_out, n_out = [], []
    cut = np.flatnonzero(state.mask != 0)
    if len(cut) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, parent.gdim))
    P = edge_points(parent, cut, local_lam(state, cut))
    for b in range(tab.n_cut_types):
        has = (state.mask[cut] >> b) & 1 == 1
        if has.any():
            c = cut[has]
            cells_out.append(c)
            n_out.append(normals_from_points(parent, c, b, P[has][:, order[b]]))
    return np.concatenate(cells_out), np.concatenate(n_out)


def crack_adjacency(state: CutState) -> sp.csr_matrix:
    """``(num_cells, num_cells)`` 0/1 matrix of distinct cells that share an edge
    carrying an embedded node (cells touching the same crack front)."""
    parent = state.parent
    nc, ne = parent.num_cells, parent.num_edges
    n_le = parent.cell_edges.shape[1]
    e = parent.cell_edges.ravel()
    keep = state.has_node[e]
    rows = np.repeat(np.arange(nc), n_le)[keep]
    Ic = sp.csr_matrix((np.ones(keep.sum()), (rows, e[keep])), shape=(nc, ne))
    A = (Ic @ Ic.T).tocsr()
    A = (A - sp.diags(A.diagonal())).tocsr()
    A.eliminate_zeros()
    A.data[:] = 1.0
    return A


def propagation_direction(
    state: CutState, adjacency: sp.csr_matrix | str | None = None
) -> npt.NDArray[np.float64]:
    """Propagation bias direction ``p`` per cell, ``(num_cells, gdim)``.

    For a cell without cuts, the unit sum of the normals of the cuts of its
    neighbours, each flipped to agree with the dominant direction (the leading
    eigenvector of ``sum n n^T``); zero for cut cells and cells with no cut neighbour.

    Args:
        adjacency: ``"crack"`` (default): neighbours are the cells sharing an edge
            that carries an embedded node with it (:func:`crack_adjacency`; a cell
            that touches a crack only along an edge is biased too); ``"face"``: face
            neighbours (the original implementation); or a ``(num_cells, num_cells)``
            sparse matrix.
    """
    parent = state.parent
    nc, d = parent.num_cells, parent.gdim
    if adjacency is None or (isinstance(adjacency, str) and adjacency == "crack"):
        A = crack_adjacency(state)
    elif isinstance(adjacency, str) and adjacency == "face":
        A = face_adjacency(parent)
    elif isinstance(adjacency, str):
        raise _opt_error("bias_adjacency", f"must be 'crack' or 'face', got {adjacency!r}")
    else:
        A = adjacency
    cells, nrm = cut_normals(state)
    p = np.zeros((nc, d))
    if len(cells) == 0:
        return p
    # (num_cells, m) incidence of neighbour cut normals
    Bm = A[:, cells].tocsr()
    outer = (nrm[:, :, None] * nrm[:, None, :]).reshape(len(cells), -1)
    M = (Bm @ outer).reshape(nc, d, d)
    ref = np.zeros((nc, d))  # (nc, d); only cells with cut neighbours need it
    near = np.flatnonzero(np.diff(Bm.indptr) > 0)
    if len(near):
        ref[near] = np.linalg.eigh(M[near])[1][:, :, -1]
    rows, cols = Bm.nonzero()
    sgn = np.sign(np.einsum("ij,ij->i", ref[rows], nrm[cols]))
    sgn[sgn == 0] = 1.0
    np.add.at(p, rows, sgn[:, None] * nrm[cols])
    ln = np.linalg.norm(p, axis=1)
    ok = (ln > 1e-12) & (state.mask == 0)
    p[~ok] = 0.0
    p[ok] /= ln[ok, None]
    return p


def _cluster(val: npt.NDArray[np.float64], scale: npt.NDArray[np.float64], top: bool):
    """``(m, d)`` eigenvalues (ascending) chained to the largest (``top``) or the
    smallest one by gaps ``<= scale`` ``(m,)``."""
    m, d = val.shape
    member = np.zeros((m, d), dtype=bool)
    if top:
        member[:, -1] = True
        for j in range(d - 2, -1, -1):
            member[:, j] = member[:, j + 1] & (val[:, j + 1] - val[:, j] <= scale)
    else:
        member[:, 0] = True
        for j in range(1, d):
            member[:, j] = member[:, j - 1] & (val[:, j] - val[:, j - 1] <= scale)
    return member


def _tie_normal(vec: npt.NDArray[np.float64], member: npt.NDArray[np.bool_]):
    """A normal in the span of the member eigenvectors that does not depend on how
    round-off split them: the normalised projection of the first coordinate axis
    among those whose projection is (within 1e-6) the longest."""
    V = vec * member[:, None, :]
    P = V @ np.swapaxes(V, 1, 2)  # (m, d, d) projector onto the cluster's eigenspace
    ln = np.linalg.norm(P, axis=1)  # (m, d): length of P e_i
    pick = np.argmax(ln >= ln.max(axis=1, keepdims=True) - 1e-6, axis=1)
    n = P[np.arange(len(P)), :, pick]
    return n / np.linalg.norm(n, axis=1)[:, None]


def rankine(
    S: npt.NDArray[np.float64],
    tensile: npt.NDArray[np.float64],
    compressive: npt.NDArray[np.float64] | None,
    tie_tolerance: float = 0.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The Rankine condition on biased tensors.

    With ``tie_tolerance`` ``t > 0`` the decisions use the tie rule of
    docs/fracture.md, so that round-off in ``S`` (``S`` assembled on another number
    of ranks) does not change them: the compressive branch decides only when its
    excess beats the tensile one by more than ``t T``; eigenvalues closer than
    ``t T`` to the deciding one (chained) count as one repeated eigenvalue, whose
    eigenspace gives the normal by a fixed rule (the projection of the first
    coordinate axis with the longest projection), not the eigenvector round-off
    happened to pick.

    Args:
        S: ``(m, d, d)`` symmetric tensors.
        tensile: ``(m,)`` tensile thresholds ``T`` for the cells' next cut.
        compressive: ``(m,)`` compressive thresholds (magnitudes), or None.
        tie_tolerance: ``t``, relative to ``tensile`` (0: plain comparisons).

    Returns:
        ``excess (m,)`` (positive: above the threshold) and unit ``normal (m, d)``,
        the eigenvector of the deciding eigenvalue.
    """
    Ssym = 0.5 * (S + np.swapaxes(S, 1, 2))
    val, vec = np.linalg.eigh(Ssym)
    te = val[:, -1] - tensile
    scale = tie_tolerance * np.asarray(tensile, dtype=np.float64)
    if compressive is None:
        use_c = np.zeros(len(te), dtype=bool)
        ex = te
    else:
        ce = -val[:, 0] - compressive
        use_c = ce > te + scale
        ex = np.where(use_c, ce, te)
    normal = np.where(use_c[:, None], vec[:, :, 0], vec[:, :, -1])
    if tie_tolerance > 0 and len(te):
        member = np.where(
            use_c[:, None], _cluster(val, scale, top=False), _cluster(val, scale, top=True)
        )
        rep = member.sum(axis=1) > 1
        if rep.any():
            normal[rep] = _tie_normal(vec[rep], member[rep])
    return ex, normal
