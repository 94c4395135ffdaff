"""Simplex meshes into dolfinx: from NumPy arrays, from a mesh file, from a gmsh model.

All three end in one collective call, :func:`mesh_from_arrays`, which validates the
arrays on the root rank first (dolfinx 0.5.2 hangs on out-of-range indices and
accepts NaN coordinates, degenerate cells, repeated vertices and facets shared by
three cells) and raises the same :class:`ValueError` on every rank.

Shapes: ``x`` is ``(num_nodes, gdim)`` float64, ``cells`` is
``(num_cells, tdim + 1)`` int64 (triangles: 3 nodes, tetrahedra: 4 nodes).
"""

from __future__ import annotations

import typing
from pathlib import Path

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

from vnode_dolfinx import _compat
from vnode_dolfinx._lazy import optional
from vnode_dolfinx._log import get_logger, timed
from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.core.meshgen import add_gmsh_box, structured_simplices

__all__ = [
    "MESH_DIR",
    "box_simplices",
    "gmsh_box",
    "mesh_from_arrays",
    "mesh_from_file",
    "mesh_from_gmsh",
    "read_mesh_arrays",
    "validate_simplices",
]

_log = get_logger(__name__)

#: ``meshes/`` of a source checkout (where the shipped meshes live).
MESH_DIR: Path = Path(__file__).resolve().parents[2] / "meshes"


def box_simplices(
    n: typing.Sequence[int],
    lower: typing.Sequence[float] | None = None,
    upper: typing.Sequence[float] | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Structured simplex mesh of a box: triangles in 2D, tetrahedra in 3D.

    The mesh of :func:`~vnode_dolfinx.core.meshgen.structured_simplices` (each square
    split along its ``(0,0)-(1,1)`` diagonal; each cube into the six Kuhn tetrahedra
    around its main diagonal, conforming between neighbouring cubes), numbered with the
    first index running fastest, the cells of each box together, every simplex the
    path from the box's lowest corner adding one unit step at a time (axis order
    ``(0, 1)``, ``(1, 0)`` in 2D; the six permutations of ``(0, 1, 2)`` in
    lexicographic order in 3D; so half of them are negatively oriented).

    Args:
        n: Cells per direction, ``(nx, ny)`` or ``(nx, ny, nz)``.
        lower: Lower corner (default zeros).
        upper: Upper corner (default ones).

    Returns:
        ``x`` with shape ``(prod(n + 1), gdim)`` and ``cells`` with shape
        ``(2 nx ny, 3)`` or ``(6 nx ny nz, 4)``; node ``(i, j, k)`` has index
        ``i + (nx + 1) * (j + (ny + 1) * k)``.
    """
    n = np.asarray(n, dtype=np.int64)
    dim = len(n)
    if dim not in (2, 3) or np.any(n < 1):
        raise ValueError(f"n must be 2 or 3 positive integers, got {n.tolist()}")
    lo = np.zeros(dim) if lower is None else np.asarray(lower, dtype=np.float64)
    hi = np.ones(dim) if upper is None else np.asarray(upper, dtype=np.float64)
    axes = [np.linspace(lo[d], hi[d], n[d] + 1) for d in range(dim)]
    xc, cc = structured_simplices(axes)  # last index fastest, oriented
    # vertices: first index fastest (position f holds core vertex perm[f])
    perm = np.arange(len(xc)).reshape(tuple(n + 1)).ravel(order="F")
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    k = dim + 1
    if dim == 2:
        nb = int(n[0] * n[1])
        per_box = np.stack([cc[:nb], cc[nb:][:, [0, 2, 1]]], axis=1)  # (nb, 2, 3)
    else:
        per_box = cc.reshape(-1, 6, 4).copy()
        swapped = per_box[:, :, 1] < per_box[:, :, 0]  # oriented by a swap of 0 and 1
        per_box[swapped, :2] = per_box[swapped][:, [1, 0]]
    order = tuple(range(dim))[::-1] + (dim, dim + 1)
    per_box = per_box.reshape(*n, -1, k).transpose(order)  # boxes: first index fastest
    return xc[perm], inv[per_box.reshape(-1, k)].astype(np.int64)


def validate_simplices(x: npt.ArrayLike, cells: npt.ArrayLike, rtol: float = 1e-12) -> str | None:
    """Check a simplex mesh before it goes to dolfinx.

    Vectorized; local to the calling rank.

    Args:
        x: Shape ``(num_nodes, gdim)``.
        cells: Shape ``(num_cells, tdim + 1)``, node indices.
        rtol: A cell is degenerate when its volume is below ``rtol * h**tdim``, ``h``
            its longest edge.

    Returns:
        ``None`` if the mesh is valid, else a message naming the first offending
        node, cell or facet.
    """
    x = np.asarray(x)
    cells = np.asarray(cells)
    if x.ndim != 2 or x.shape[1] not in (1, 2, 3):
        return f"x must have shape (num_nodes, gdim) with gdim in 1..3, got {x.shape}"
    if cells.ndim != 2 or cells.shape[1] not in (3, 4):
        return f"cells must have shape (num_cells, 3 or 4), got {cells.shape}"
    if not np.issubdtype(cells.dtype, np.integer):
        return f"cells must hold integers, got dtype {cells.dtype}"
    tdim = cells.shape[1] - 1
    if tdim > x.shape[1]:
        return f"cells with {tdim + 1} nodes need gdim >= {tdim}, got gdim {x.shape[1]}"
    if len(cells) == 0:
        return "the mesh has no cells"
    bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
    if bad.size:
        return f"node {bad[0]} has a non-finite coordinate {x[bad[0]].tolist()}"
    bad = np.flatnonzero(((cells < 0) | (cells >= len(x))).any(axis=1))
    if bad.size:
        c = bad[0]
        return f"cell {c} {cells[c].tolist()} refers to a node outside 0..{len(x) - 1}"
    srt = np.sort(cells, axis=1)
    bad = np.flatnonzero((srt[:, 1:] == srt[:, :-1]).any(axis=1))
    if bad.size:
        c = bad[0]
        return f"cell {c} {cells[c].tolist()} repeats a vertex"
    # Volume (length, area) of each simplex from its edge vectors (Gram determinant).
    pts = x[cells]
    edges = pts[:, 1:] - pts[:, :1]  # (num_cells, tdim, gdim)
    gram = np.einsum("cid,cjd->cij", edges, edges)
    vol = np.sqrt(np.clip(np.linalg.det(gram), 0.0, None))
    all_edges = pts[:, :, None, :] - pts[:, None, :, :]
    h = np.sqrt((all_edges**2).sum(axis=-1).max(axis=(1, 2)))
    bad = np.flatnonzero(vol <= rtol * h**tdim)
    if bad.size:
        c = bad[0]
        return f"cell {c} {cells[c].tolist()} is degenerate (measure {vol[c]:.3e})"
    _, first, counts = np.unique(srt, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        c = first[np.flatnonzero(counts > 1)[0]]
        return f"cell {c} {cells[c].tolist()} appears more than once"
    facets = np.concatenate([np.delete(srt, i, axis=1) for i in range(tdim + 1)])
    owners = np.tile(np.arange(len(cells)), tdim + 1)
    uniq, inverse, counts = np.unique(facets, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    if np.any(counts > 2):
        f = np.flatnonzero(counts > 2)[0]
        sharing = np.sort(owners[inverse == f])
        return f"facet {uniq[f].tolist()} is shared by {counts[f]} cells {sharing.tolist()}"
    return None


def mesh_from_arrays(
    comm: MPI.Comm,
    x: npt.ArrayLike | None,
    cells: npt.ArrayLike | None,
    *,
    root: int = 0,
    partitioner: typing.Callable | None = None,
    ghost: str = "none",
    validate: bool = True,
) -> typing.Any:
    """Distributed dolfinx mesh from arrays held on one rank (collective).

    Args:
        comm: Communicator of the mesh.
        x: Shape ``(num_nodes, gdim)``, read on ``root`` only (others may pass ``None``).
        cells: Shape ``(num_cells, 3 | 4)``, node indices, read on ``root`` only.
        root: Rank that holds the arrays.
        partitioner: Passed to :func:`vnode_dolfinx._compat.create_mesh` (default:
            dolfinx's graph partitioner).
        ghost: Ghost mode (``"none"`` or ``"shared_facet"``).
        validate: Run :func:`validate_simplices` on ``root`` first.

    Returns:
        A :class:`dolfinx.mesh.Mesh` distributed over ``comm``. Input node ``i`` is
        ``_compat.input_global_indices(msh) == i``; input cell ``c`` is
        ``_compat.original_cell_index(msh) == c``.

    Raises:
        ValueError: On every rank, when the arrays on ``root`` are invalid.
    """
    with collective_errors(comm, (ValueError,)):
        if comm.rank == root:
            x = np.asarray(x, dtype=np.float64)
            cells = np.asarray(cells)
            message = validate_simplices(x, cells) if validate else None
            if message is not None:
                raise ValueError(f"invalid mesh: {message}")
    if comm.rank == root:
        x_local = np.asarray(x, dtype=np.float64)
        cells_local = np.asarray(cells, dtype=np.int64)
    else:
        x_local = np.empty((0, 0), dtype=np.float64)
        cells_local = np.empty((0, 0), dtype=np.int64)
    with timed("vnode: create_mesh", _log):
        msh = _compat.create_mesh(comm, cells_local, x_local, partitioner=partitioner, ghost=ghost)
    return msh


def read_mesh_arrays(
    path: str | Path, gdim: int | None = None
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Read the highest-dimensional simplices of a mesh file with meshio.

    Nodes used by no such simplex are dropped (gmsh files also hold nodes of points,
    curves and surfaces).

    Args:
        path: Any format meshio reads (``.msh``, ``.xdmf``, ``.vtu``, ...).
        gdim: Geometric dimension; default 2 for triangles whose z is all 0, else 3.

    Returns:
        ``x`` with shape ``(num_nodes, gdim)`` and ``cells`` with shape
        ``(num_cells, 3 | 4)``, nodes numbered in order of first use in the file.
    """
    meshio = optional(
        "meshio",
        needed_for="read_mesh_arrays",
        install="pip install meshio (Debian: python3-meshio)",
    )
    # .msh is gmsh's: meshio would try ANSYS first and print its failure (a blank line)
    m = meshio.read(str(path), file_format="gmsh" if str(path).endswith(".msh") else None)
    blocks = {name: [] for name in ("tetra", "triangle")}
    for block in m.cells:
        if block.type in blocks:
            blocks[block.type].append(np.asarray(block.data))
    kind = "tetra" if blocks["tetra"] else "triangle"
    if not blocks[kind]:
        raise ValueError(f"{path}: no tetrahedra or triangles")
    cells = np.concatenate(blocks[kind]).astype(np.int64)
    used, compact = np.unique(cells, return_inverse=True)
    cells = compact.reshape(cells.shape).astype(np.int64)
    x = np.asarray(m.points, dtype=np.float64)[used]
    if gdim is None:
        gdim = 2 if kind == "triangle" and np.all(x[:, 2:] == 0.0) else x.shape[1]
    return np.ascontiguousarray(x[:, :gdim]), cells


def mesh_from_file(
    comm: MPI.Comm,
    path: str | Path,
    *,
    root: int = 0,
    gdim: int | None = None,
    partitioner: typing.Callable | None = None,
    ghost: str = "none",
) -> typing.Any:
    """Distributed dolfinx mesh from a mesh file read with meshio on ``root`` (collective).

    Args:
        comm: Communicator of the mesh.
        path: Mesh file, e.g. ``MESH_DIR / "box.msh"``.
        root: Rank that reads the file.
        gdim: See :func:`read_mesh_arrays`.
        partitioner: See :func:`mesh_from_arrays`.
        ghost: See :func:`mesh_from_arrays`.

    Returns:
        A :class:`dolfinx.mesh.Mesh`.
    """
    x = cells = None
    with collective_errors(comm, (ValueError,)):
        if comm.rank == root:
            try:
                x, cells = read_mesh_arrays(path, gdim)
            except Exception as exc:  # any failure of the reader, raised on every rank
                raise ValueError(f"cannot read mesh file {path}: {exc}") from exc
    return mesh_from_arrays(comm, x, cells, root=root, partitioner=partitioner, ghost=ghost)


def gmsh_box(
    gmsh: typing.Any,
    lengths: typing.Sequence[float] = (2.0, 0.5, 0.5),
    h: float = 0.125,
    name: str = "box",
) -> None:
    """Build and mesh a box in the current gmsh model: the core's
    :func:`~vnode_dolfinx.core.meshgen.add_gmsh_box` (physical groups: the volume is
    group 1, ``"solid"``; its boundary surfaces 1..6, curves 1..4 in 2D), ready for
    :func:`mesh_from_gmsh`.

    Args:
        gmsh: The initialized ``gmsh`` module.
        lengths: Box edge lengths (2 or 3 of them).
        h: Target mesh size.
        name: Model name.
    """
    add_gmsh_box(gmsh, lengths, h, name)


def mesh_from_gmsh(
    comm: MPI.Comm, model: typing.Any = None, *, rank: int = 0, gdim: int = 3
) -> _compat.GmshMeshData:
    """Distributed dolfinx mesh from a gmsh model held on ``rank`` (collective).

    Args:
        comm: Communicator of the mesh.
        model: ``gmsh.model`` on ``rank`` (with physical groups); ignored elsewhere.
        rank: Rank that holds the model.
        gdim: Geometric dimension.

    Returns:
        ``(mesh, cell_tags, facet_tags)`` as :class:`vnode_dolfinx._compat.GmshMeshData`.
    """
    with timed("vnode: gmsh model_to_mesh", _log):
        return _compat.model_to_mesh(model, comm, rank, gdim=gdim)
