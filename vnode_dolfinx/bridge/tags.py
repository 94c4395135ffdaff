"""Cell and facet tags of a parent mesh, carried through cuts to ``body.mesh``.

A user's parent mesh often comes with dolfinx meshtags (gmsh physical groups:
materials, loaded or held faces). A cut body keeps them as tables keyed by global
(input) parent ids, which do not change with cuts, and makes dolfinx meshtags on the
current simulation mesh from them:

- cell tags: every replica inherits its parent cell's tag (a cut never changes the
  material a piece is made of);
- facet tags: a facet of ``body.mesh`` inherits the tag of its parent facet when its
  replica holds material on it (a corner piece or, in 3D, the centre piece of the
  facet is the replica's material); the void sides of cut cells are not tagged.

Numbering: :class:`ParentTags` holds global ids (parent cell ids, sorted global
parent vertex ids of facets); the meshtags index local dolfinx cells and facets of
``body.mesh``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.mesh

from vnode_dolfinx import _compat
from vnode_dolfinx._mpi import collective_errors

__all__ = ["ParentTags", "parent_tags", "sim_cell_tags", "sim_facet_tags"]


@dataclass(frozen=True, eq=False)
class ParentTags:
    """Tags of the parent mesh in global numbering.

    Attributes:
        cell_gid: ``(m,)`` sorted global parent cell ids of this rank's owned tagged
            cells; ``cell_value`` ``(m,)`` their tags.
        facet_key: ``(f, tdim)`` sorted global parent vertex ids of every tagged facet
            (all ranks', rows sorted); ``facet_value`` ``(f,)`` their tags.
        has_cells, has_facets: whether the user gave cell / facet tags.
    """

    cell_gid: npt.NDArray[np.int64]
    cell_value: npt.NDArray[np.int32]
    facet_key: npt.NDArray[np.int64]
    facet_value: npt.NDArray[np.int32]
    has_cells: bool
    has_facets: bool


def parent_tags(msh: dolfinx.mesh.Mesh, cell_tags=None, facet_tags=None) -> ParentTags:
    """Read dolfinx meshtags of ``msh`` into global numbering (collective).

    Args:
        msh: the parent mesh.
        cell_tags: meshtags of dimension ``tdim`` on ``msh``, or None.
        facet_tags: meshtags of dimension ``tdim - 1`` on ``msh``, or None.

    Raises:
        ValueError: (every rank) for tags of the wrong dimension or on another mesh.
    """
    comm = msh.comm
    tdim = msh.topology.dim
    with collective_errors(comm, (ValueError,)):
        for name, t, dim in (("cell_tags", cell_tags, tdim), ("facet_tags", facet_tags, tdim - 1)):
            if t is not None and t.dim != dim:
                raise ValueError(f"{name} must have dimension {dim}, got {t.dim}")
    n_own = msh.topology.index_map(tdim).size_local
    cgid = np.zeros(0, dtype=np.int64)
    cval = np.zeros(0, dtype=np.int32)
    if cell_tags is not None:
        idx = np.asarray(cell_tags.indices, dtype=np.int64)
        val = np.asarray(cell_tags.values, dtype=np.int32)
        own = idx < n_own
        cgid = _compat.original_cell_index(msh)[idx[own]].astype(np.int64)
        cval = val[own]
        o = np.argsort(cgid)
        cgid, cval = cgid[o], cval[o]
    fkey = np.zeros((0, tdim), dtype=np.int64)
    fval = np.zeros(0, dtype=np.int32)
    if facet_tags is not None:
        idx = np.asarray(facet_tags.indices, dtype=np.int32)
        val = np.asarray(facet_tags.values, dtype=np.int32)
        msh.topology.create_connectivity(tdim - 1, 0)
        geo = _compat.entities_to_geometry(msh, tdim - 1, idx)
        igi = _compat.input_global_indices(msh)
        key = np.sort(igi[geo].reshape(len(idx), tdim), axis=1)
        # tagged facets are few (a boundary's worth): every rank keeps all of them
        keys = comm.allgather(key)
        vals = comm.allgather(val)
        fkey = np.concatenate(keys).astype(np.int64).reshape(-1, tdim)
        fval = np.concatenate(vals).astype(np.int32)
        fkey, first = np.unique(fkey, axis=0, return_index=True)
        fval = fval[first]
    return ParentTags(
        cell_gid=cgid,
        cell_value=cval,
        facet_key=fkey,
        facet_value=fval,
        has_cells=cell_tags is not None,
        has_facets=facet_tags is not None,
    )


def sim_cell_tags(body, tags: ParentTags) -> dolfinx.mesh.MeshTags:
    """Cell meshtags on ``body.mesh``: every replica gets its parent cell's tag
    (untagged parents give untagged cells). Rank-local."""
    msh = body.mesh
    tdim = msh.topology.dim
    pg = body.numbering.cell_parent_gid()
    pos = np.minimum(np.searchsorted(tags.cell_gid, pg), max(len(tags.cell_gid) - 1, 0))
    hit = tags.cell_gid[pos] == pg if len(tags.cell_gid) else np.zeros(len(pg), dtype=bool)
    cells = np.flatnonzero(hit).astype(np.int32)
    return dolfinx.mesh.meshtags(msh, tdim, cells, tags.cell_value[pos[hit]].astype(np.int32))


def sim_facet_tags(body, tags: ParentTags) -> dolfinx.mesh.MeshTags:
    """Facet meshtags on ``body.mesh``: the facets on a tagged parent facet that hold
    their replica's material. Rank-local."""
    msh = body.mesh
    tdim = msh.topology.dim
    num = body.numbering
    topo = body.topology
    parent = topo.parent
    k = tdim + 1
    n = num.num_cells
    cpv = num.cell_parent_vertex  # (n, k) dolfinx corner order, global ids
    # parent local corner of each dolfinx corner
    rep = num.cell_replica
    pc_gid = body.local.vertex_gid[parent.cells[topo.cell_parent[rep]]]  # (n, k)
    corner = np.argmax(cpv[:, :, None] == pc_gid[:, None, :], axis=2)  # dolfinx j -> local l
    cm = topo.cell_material[rep]
    mat_corner = ((cm[:, None] >> corner) & 1) == 1  # (n, k) by dolfinx corner
    msh.topology.create_connectivity(tdim, tdim - 1)
    c2f = np.asarray(msh.topology.connectivity(tdim, tdim - 1).array).reshape(-1, k)[:n]
    facets, values = [], []
    if len(tags.facet_key) and n:
        for j in range(k):
            others = np.delete(np.arange(k), j)
            key = np.sort(cpv[:, others], axis=1)
            holds = mat_corner[:, others].any(axis=1)
            if tdim == 3:
                holds |= ((cm >> (8 + corner[:, j])) & 1) == 1
            # look the facet keys up among the tagged ones
            allk = np.concatenate([tags.facet_key, key])
            _, inv = np.unique(allk, axis=0, return_inverse=True)
            inv = np.ravel(inv)
            lookup = np.full(inv.max() + 1, -1, dtype=np.int64)
            lookup[inv[: len(tags.facet_key)]] = np.arange(len(tags.facet_key))
            t = lookup[inv[len(tags.facet_key) :]]
            ok = (t >= 0) & holds
            facets.append(c2f[ok, j])
            values.append(tags.facet_value[t[ok]])
    f = np.concatenate(facets).astype(np.int32) if facets else np.zeros(0, np.int32)
    v = np.concatenate(values).astype(np.int32) if values else np.zeros(0, np.int32)
    f, first = np.unique(f, return_index=True)
    return dolfinx.mesh.meshtags(msh, tdim - 1, f.astype(np.int32), v[first])
