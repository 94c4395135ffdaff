"""The rank check of a fuzz campaign: a cut sequence through a CutBody on a communicator.

Kept apart from :mod:`vnode_dolfinx.study.fuzz` so that a serial campaign never loads
dolfinx. See :func:`rank_failures`.
"""

from __future__ import annotations

from collections.abc import Sequence

from mpi4py import MPI

import numpy as np

import dolfinx

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import CutState, build_topology, swept_blade

from .fuzz import apply_op, body_arrays, fuzz_mesh

__all__ = ["apply_to_body", "rank_failures"]


def apply_to_body(body: CutBody, op: tuple):
    """Apply one operation of :func:`~vnode_dolfinx.study.fuzz.sequence_ops` (not a
    ``repeat``) to ``body`` (collective; serial parent numbering = global numbering).

    Returns:
        The :class:`~vnode_dolfinx.bridge.cutbody.Transfer` to the new mesh.
    """
    name = op[0]
    if name == "plane":
        return body.cut_plane(op[1], op[2])
    if name == "level_set":
        return body.cut_level_set(op[1])
    if name == "sculpt":
        return body.sculpt(op[1], indelible=op[2])
    if name == "blade":
        return body.cut_blade(swept_blade(op[1]))
    if name == "cells":
        return body.apply_cut(_cells_on(body), op[1], op[2], op[3])
    raise ValueError(f"op must be plane, level_set, sculpt, blade or cells, got {name!r}")


def _cells_on(body: CutBody):
    """The core cut of per-cell planes given in global cell ids, on this rank's cells."""
    lp = body.local

    def cut_cells_with_planes(state: CutState, cells, points, normals) -> CutState:
        gid = np.asarray(cells, dtype=np.int64)
        if len(lp.cell_gid) == 0:
            return state
        pos = np.minimum(np.searchsorted(lp.cell_gid, gid), len(lp.cell_gid) - 1)
        here = lp.cell_gid[pos] == gid
        op = ("cells", pos[here], np.asarray(points)[here], np.asarray(normals)[here])
        return apply_op(state, op)[0]

    return cut_cells_with_planes


def _fields(body: CutBody):
    """A P1 field of the rest positions and a DG0 field of the parent cell ids."""
    msh = body.mesh
    gdim = msh.geometry.dim
    V = _compat.vector_function_space(msh, "Lagrange", 1)
    u = dolfinx.fem.Function(V)
    # the corners' geometry nodes, cell by cell (P1 and the geometry share the local
    # corner order): exact rest positions, no interpolation round-off
    u.x.array.reshape(-1, gdim)[_compat.dofmap_array(V)] = msh.geometry.x[
        _compat.geometry_dofmap(msh)
    ][:, :, :gdim]
    Q = _compat.function_space(msh, "DG", 0)
    w = dolfinx.fem.Function(Q)
    n_own = msh.topology.index_map(msh.topology.dim).size_local
    dofs = _compat.dofmap_array(Q)[:n_own, 0]
    w.x.array[dofs] = body.cell_parent_gid[:n_own].astype(np.float64)
    w.x.scatter_forward()
    return u, w, n_own, dofs


def rank_failures(comm: MPI.Comm, kind: str, variant: int, ops: Sequence[tuple]) -> dict[str, str]:
    """See :func:`vnode_dolfinx.study.fuzz.rank_failures` (collective)."""
    x, cells = body_arrays(kind, variant)
    root = comm.rank == 0
    body = CutBody.from_arrays(comm, x if root else None, cells if root else None)
    state = CutState.empty(fuzz_mesh(kind, variant))
    topo = build_topology(state)
    out: dict[str, str] = {}
    for i, op in enumerate(ops):
        o = op
        while o[0] == "repeat":
            o = ops[o[1]]
        state = apply_op(state, o)[0]
        topo = build_topology(state, previous=topo)
        u, w, _, _ = _fields(body)
        try:
            tr = apply_to_body(body, o)
        except Exception as e:
            return {"ranks": f"step {i} ({op[0]}): the CutBody raised {type(e).__name__}: {e}"}
        got, ref = body.summary(), topo.summary()
        if got != ref:
            return {"ranks": f"step {i} ({op[0]}): CutBody {got} != serial {ref}"}
        vol, ref_vol = body.material_volume(), float(topo.material_volume.sum())
        if abs(vol - ref_vol) > 1e-12 * max(abs(ref_vol), 1e-300):
            return {"ranks": f"step {i} ({op[0]}): material volume {vol!r} != serial {ref_vol!r}"}
        un, wn = tr(u), tr(w)
        ref_u, ref_w, n_own, dofs = _fields(body)
        ok = np.array_equal(un.x.array, ref_u.x.array) and np.array_equal(
            wn.x.array[dofs], ref_w.x.array[dofs]
        )
        if not comm.allreduce(ok, op=MPI.LAND):
            out.setdefault("transfer", f"step {i} ({op[0]}): the bridge Transfer is not exact")
    return out
