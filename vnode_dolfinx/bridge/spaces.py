"""Version-independent dolfinx calls that users of a cut body need (public).

Every version branch of dolfinx lives in :mod:`vnode_dolfinx._compat`, which is
internal; this module is the public face of the few calls a user's own script needs
on a ``body.mesh`` or on any mesh from :mod:`vnode_dolfinx.bridge.meshes`, with the
same behaviour on dolfinx 0.5.2 and 0.11:

- :func:`function_space`: ``dolfinx.fem.functionspace(msh, (family, degree, shape))``;
- :func:`cell_dofs`, :func:`cell_geometry_nodes`: the cell-to-dof and cell-to-geometry
  maps as ``(num_cells, k)`` arrays;
- :func:`input_node_index`, :func:`input_cell_index`: back to the input numbering of
  ``create_mesh``;
- :func:`create_mesh`, :func:`keep_in_place_partitioner`: a mesh from this rank's block
  of cells and nodes, cells kept where they are.

For the numbering of a cut body (sim nodes, replicas, real and virtual nodes) use
``body.numbering`` (:class:`~vnode_dolfinx.bridge.numbering.Numbering`).
"""

from __future__ import annotations

import typing

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.fem
import dolfinx.mesh

from vnode_dolfinx import _compat

__all__ = [
    "cell_dofs",
    "cell_geometry_nodes",
    "create_mesh",
    "function_space",
    "input_cell_index",
    "input_node_index",
    "keep_in_place_partitioner",
]


def function_space(
    msh: dolfinx.mesh.Mesh,
    family: str = "Lagrange",
    degree: int = 1,
    shape: tuple[int, ...] | None = None,
) -> dolfinx.fem.FunctionSpace:
    """A function space on ``msh``.

    Args:
        msh: the mesh (e.g. ``body.mesh``).
        family: element family (``"Lagrange"``, ``"DG"``).
        degree: polynomial degree.
        shape: value shape: None (scalar), ``(n,)`` (vector, blocked with block size
            ``n``), ``(n, m)`` (tensor).

    Returns:
        The space.
    """
    if shape is None or len(shape) == 0:
        return _compat.function_space(msh, family, degree)
    if len(shape) == 1:
        return _compat.vector_function_space(msh, family, degree, dim=int(shape[0]))
    return _compat.tensor_function_space(msh, family, degree, shape=tuple(shape))


def cell_dofs(V: dolfinx.fem.FunctionSpace) -> npt.NDArray[np.int32]:
    """``(num_local_cells, dofs_per_cell)`` int32 local dof blocks of every local cell
    (owned first, then ghosts); component ``k`` of block ``b`` is ``b * bs + k``."""
    return _compat.dofmap_array(V)


def cell_geometry_nodes(msh: dolfinx.mesh.Mesh) -> npt.NDArray[np.int32]:
    """``(num_local_cells, nodes_per_cell)`` int32 rows of ``msh.geometry.x`` of every
    local cell's nodes."""
    return _compat.geometry_dofmap(msh)


def input_node_index(msh: dolfinx.mesh.Mesh) -> npt.NDArray[np.int64]:
    """``(num_local_geometry_nodes,)`` int64 row of the global input ``x`` of
    ``create_mesh`` that became ``msh.geometry.x[i]``."""
    return _compat.input_global_indices(msh)


def input_cell_index(msh: dolfinx.mesh.Mesh) -> npt.NDArray[np.int64]:
    """``(num_local_cells,)`` int64 position of each local cell in the concatenation
    (in rank order) of the cells passed to ``create_mesh``."""
    return _compat.original_cell_index(msh)


def keep_in_place_partitioner(
    ghost_offsets: npt.ArrayLike | None = None, ghost_ranks: npt.ArrayLike | None = None
) -> typing.Callable:
    """A partitioner that leaves every cell on the rank that passed it (for
    :func:`create_mesh`); the destinations of local cell ``c`` are this rank and
    ``ghost_ranks[ghost_offsets[c]:ghost_offsets[c + 1]]``."""
    return _compat.keep_in_place_partitioner(ghost_offsets, ghost_ranks)


def create_mesh(
    comm: MPI.Comm,
    cells: npt.ArrayLike,
    x: npt.ArrayLike,
    *,
    partitioner: typing.Callable | None = None,
    ghost: str = "none",
) -> dolfinx.mesh.Mesh:
    """A distributed P1 simplex mesh from this rank's block of cells and nodes
    (collective; no validation: see :func:`vnode_dolfinx.bridge.meshes.mesh_from_arrays`).

    Args:
        comm: communicator.
        cells: ``(m, tdim + 1)`` global node ids of this rank's cells.
        x: ``(n, gdim)`` this rank's block of the global nodes (blocks in rank order).
        partitioner: e.g. :func:`keep_in_place_partitioner`; default dolfinx's.
        ghost: ghost mode, ``"none"`` or ``"shared_facet"``.
    """
    return _compat.create_mesh(comm, cells, x, partitioner=partitioner, ghost=ghost)
