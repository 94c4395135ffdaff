"""The numbering of a cut body's simulation mesh: the one seam between the virtual
node algorithm's numbers and dolfinx's.

A :class:`Numbering` is rebuilt with every simulation mesh (``body.numbering``) and
never changes afterwards (its arrays are read-only). It answers, on this rank:

- which local *sim node* (a node of ``body.topology``: real and virtual nodes of the
  owned and ghost-layer replicas) each dolfinx geometry node and each dof block of a
  P1 space is, and back;
- which local *replica* (a cell of ``body.topology``) each local dolfinx cell is, and
  which parent cell (global id) each replica comes from;
- whether a node is real (holds its parent vertex's own corner: material) or virtual,
  and whether this rank owns it.

Numberings (DESIGN.md section 5):

- *sim*: local node and replica ids of ``body.topology`` (``(num_sim_nodes,)``,
  ``(num_replicas,)`` arrays);
- *dolfinx local*: geometry nodes, cells (owned first, then ghosts) and dof blocks of a
  space ``V`` on ``body.mesh``;
- *global*: ``node_gid``, the sim node's row in the input of ``create_mesh``
  (numbered rank by rank, so it depends on the number of ranks), parent vertex and
  cell ids (input numbering of the parent mesh, independent of the number of ranks),
  and :attr:`Numbering.node_index`, a node's index among the nodes of its parent vertex
  (real node first), which with the parent vertex id names a sim node independently
  of the number of ranks.

A user's Dirichlet condition on a cut body: ``dolfinx.fem.locate_dofs_geometrical``
finds virtual nodes too (they sit at their real node's rest position); keep the real
ones with :meth:`Numbering.real_dofs` (``body.real_dofs(V, dofs)``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.fem

from vnode_dolfinx import _compat

from .output import geometry_to_dof

__all__ = ["Numbering", "space_kind"]


def space_kind(V: dolfinx.fem.FunctionSpace) -> str:
    """``"P1"`` (one dof block per vertex) or ``"DG0"`` (one per cell), any block size.

    Raises:
        ValueError: for any other space (naming its dofs per cell).
    """
    layout = V.dofmap.dof_layout
    tdim = V.mesh.topology.dim
    n = layout.num_dofs
    if n == tdim + 1 and _compat.num_entity_dofs(layout, 0) == 1:
        return "P1"
    if n == 1 and _compat.num_entity_dofs(layout, tdim) == 1:
        return "DG0"
    raise ValueError(
        f"only P1 and DG0 spaces are supported (numbering, transfer), not a space with {n} "
        "dofs per cell"
    )


@dataclass(frozen=True, eq=False)
class Numbering:
    """This rank's numbering of one simulation mesh of a cut body (immutable).

    Attributes:
        mesh: the dolfinx simulation mesh it describes.
        node_gid: ``(num_sim_nodes,)`` int64 global sim node id (row of the input of
            ``create_mesh``; numbered rank by rank); -1 for ghost-layer nodes no local
            cell uses.
        node_parent_gid: ``(num_sim_nodes,)`` int64 global parent vertex id.
        node_index: ``(num_sim_nodes,)`` int64 index of the node among the nodes of its
            parent vertex (0: the real node; the same on every rank count).
        node_is_real: ``(num_sim_nodes,)`` bool, a real node (material at its parent
            vertex's own corner) rather than a virtual one.
        node_owned: ``(num_sim_nodes,)`` bool, this rank owns the node (owns its parent
            vertex).
        geometry_node: ``(num_geometry_nodes,)`` int64 local sim node of each dolfinx
            geometry node (``body.mesh.geometry.x[i]`` is the rest position of sim node
            ``geometry_node[i]``).
        cell_replica: ``(num_cells,)`` int64 local replica of each local dolfinx cell.
        replica_cell: ``(num_replicas,)`` int64 local dolfinx cell of each replica; -1
            for replicas of ghost-layer parent cells.
        replica_parent_gid: ``(num_replicas,)`` int64 global parent cell id.
        replica_owned: ``(num_replicas,)`` bool, the replica is a local dolfinx cell
            (its parent cell is owned here).
        owned_replicas: ``(num_cells,)`` int64 the owned replicas, in the order handed
            to ``create_mesh``.
        cell_parent_vertex: ``(num_cells, k)`` int64 global parent vertex of each
            corner of each local dolfinx cell (dolfinx's corner order).
        num_global_nodes: number of sim nodes over all ranks.
        num_global_replicas: number of replicas (dolfinx cells) over all ranks.
    """

    mesh: dolfinx.mesh.Mesh
    node_gid: npt.NDArray[np.int64]
    node_parent_gid: npt.NDArray[np.int64]
    node_index: npt.NDArray[np.int64]
    node_is_real: npt.NDArray[np.bool_]
    node_owned: npt.NDArray[np.bool_]
    geometry_node: npt.NDArray[np.int64]
    cell_replica: npt.NDArray[np.int64]
    replica_cell: npt.NDArray[np.int64]
    replica_parent_gid: npt.NDArray[np.int64]
    replica_owned: npt.NDArray[np.bool_]
    owned_replicas: npt.NDArray[np.int64]
    cell_parent_vertex: npt.NDArray[np.int64]
    num_global_nodes: int
    num_global_replicas: int

    def __post_init__(self) -> None:
        for f in fields(self):
            a = getattr(self, f.name)
            if isinstance(a, np.ndarray):
                a = np.array(a, copy=True)
                a.flags.writeable = False
                object.__setattr__(self, f.name, a)

    # ------------------------------------------------------------ counts
    @property
    def num_sim_nodes(self) -> int:
        """Local sim nodes (owned and ghost layer)."""
        return len(self.node_gid)

    @property
    def num_replicas(self) -> int:
        """Local replicas (owned and ghost layer)."""
        return len(self.replica_cell)

    @property
    def num_cells(self) -> int:
        """Local dolfinx cells (the owned replicas)."""
        return len(self.cell_replica)

    # ------------------------------------------------------------ geometry and cells
    @property
    def geometry_sim_gid(self) -> npt.NDArray[np.int64]:
        """``(num_geometry_nodes,)`` global sim node id of each geometry node."""
        return self.node_gid[self.geometry_node]

    @property
    def geometry_parent_gid(self) -> npt.NDArray[np.int64]:
        """``(num_geometry_nodes,)`` global parent vertex of each geometry node."""
        return self.node_parent_gid[self.geometry_node]

    def cell_parent_gid(self) -> npt.NDArray[np.int64]:
        """``(num_cells,)`` global parent cell id of each local dolfinx cell."""
        return self.replica_parent_gid[self.cell_replica]

    # ------------------------------------------------------------ spaces
    def _check_space(self, V: dolfinx.fem.FunctionSpace, kinds: Sequence[str]) -> str:
        if V.mesh is not self.mesh and _compat.cpp_mesh(V.mesh) is not _compat.cpp_mesh(self.mesh):
            raise ValueError(
                "the space lives on another mesh than this numbering's (an old "
                "simulation mesh? the numbering is rebuilt with every mesh: use "
                "body.numbering of the current body)"
            )
        kind = space_kind(V)
        if kind not in kinds:
            raise ValueError(f"this question needs a {' or '.join(kinds)} space, got {kind}")
        return kind

    @staticmethod
    def num_blocks(V: dolfinx.fem.FunctionSpace) -> int:
        """Local dof blocks of ``V`` (owned, then ghosts)."""
        im = V.dofmap.index_map
        return im.size_local + im.num_ghosts

    def sim_to_dof(self, V: dolfinx.fem.FunctionSpace) -> npt.NDArray[np.int64]:
        """``(num_sim_nodes,)`` dof block of ``V`` (P1, any block size) of each local
        sim node; -1 where the node is on no local cell.

        Raises:
            ValueError: (this rank) for a space not P1 or on another mesh.
        """
        self._check_space(V, ("P1",))
        out = np.full(self.num_sim_nodes, -1, dtype=np.int64)
        out[self.geometry_node] = geometry_to_dof(V)
        return out

    def dof_to_sim(self, V: dolfinx.fem.FunctionSpace) -> npt.NDArray[np.int64]:
        """``(num_blocks,)`` local sim node of each dof block of ``V`` (P1)."""
        self._check_space(V, ("P1",))
        out = np.full(self.num_blocks(V), -1, dtype=np.int64)
        out[geometry_to_dof(V)] = self.geometry_node
        return out

    def replica_to_dof(self, V: dolfinx.fem.FunctionSpace) -> npt.NDArray[np.int64]:
        """``(num_replicas,)`` dof block of ``V`` (DG0) of each local replica; -1 for
        replicas of ghost-layer parent cells."""
        self._check_space(V, ("DG0",))
        dm = _compat.dofmap_array(V)[:, 0]
        out = np.full(self.num_replicas, -1, dtype=np.int64)
        out[self.cell_replica] = dm[: self.num_cells]
        return out

    def dof_to_replica(self, V: dolfinx.fem.FunctionSpace) -> npt.NDArray[np.int64]:
        """``(num_blocks,)`` local replica of each dof block of ``V`` (DG0); -1 for
        ghost cells' dofs (the meshes have no ghost cells)."""
        self._check_space(V, ("DG0",))
        dm = _compat.dofmap_array(V)[: self.num_cells, 0]
        out = np.full(self.num_blocks(V), -1, dtype=np.int64)
        out[dm] = self.cell_replica
        return out

    def real_dof_mask(self, V: dolfinx.fem.FunctionSpace) -> npt.NDArray[np.bool_]:
        """``(num_blocks,)`` True for the dof blocks of ``V`` whose node is real (P1),
        or for every block (DG0: every replica holds material)."""
        if self._check_space(V, ("P1", "DG0")) == "DG0":
            return np.ones(self.num_blocks(V), dtype=bool)
        out = np.zeros(self.num_blocks(V), dtype=bool)
        out[geometry_to_dof(V)] = self.node_is_real[self.geometry_node]
        return out

    def real_dofs(self, V: dolfinx.fem.FunctionSpace, dofs, unrolled: bool = False):
        """Keep the dofs of real nodes from a dof list of ``V``.

        Args:
            V: the space the dofs number (P1; DG0 keeps everything).
            dofs: ``(m,)`` local dof blocks of ``V`` (what
                ``dolfinx.fem.locate_dofs_geometrical(V, marker)`` and
                ``locate_dofs_topological`` return), or a pair of arrays as they return
                for ``(V.sub(i), W)``: then the first array holds unrolled dofs of
                ``V`` (``block * bs + component``) and both are filtered alike.
            unrolled: a single array of unrolled dofs of ``V``.

        Returns:
            The kept dofs, same dtype and order (a list of two arrays for a pair).
        """
        mask = self.real_dof_mask(V)
        bs = V.dofmap.index_map_bs
        if isinstance(dofs, (list, tuple)) and len(dofs) == 2 and np.ndim(dofs[0]) == 1:
            first = np.asarray(dofs[0])
            keep = mask[first // bs]
            return [np.asarray(d)[keep] for d in dofs]
        d = np.asarray(dofs)
        if d.size and not np.issubdtype(d.dtype, np.integer):
            raise ValueError(f"dofs must be integers, got dtype {d.dtype}")
        blocks = d // bs if unrolled else d
        return d[mask[blocks.astype(np.int64)]]
