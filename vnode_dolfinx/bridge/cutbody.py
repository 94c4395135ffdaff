"""A cuttable body distributed over MPI ranks, and its dolfinx simulation mesh.

Each topology change (cut, fracture, sculpting) rebuilds the simulation mesh with the
virtual node algorithm and hands it to dolfinx; state moves to the new mesh by exact
copy through the new -> old maps (never by interpolation).

Distribution, without a root bottleneck (DESIGN.md section 5):

- Every rank keeps the parent cells dolfinx gave it (*owned*) plus a ghost layer: all
  cells that share a vertex with an owned cell. So the one ring of every vertex of an
  owned cell is complete locally, and the virtual node algorithm computes the same
  components for such a vertex on every rank that holds it.
- Local numbering follows global (input) numbering: local vertices and cells are
  sorted by their global ids, so every rank orders shared entities the same way and
  embedded-node fractions are measured from the lower global vertex id.
- A sim node belongs to the owner of its parent vertex (the lowest rank with an owned
  cell at that vertex). Owners number their nodes with an exclusive scan and send
  each vertex's first node id to the ranks that share it.
- Each rank hands only its owned replicas to ``create_mesh`` with a partitioner that
  keeps cells in place, so no rank gathers the mesh and nothing migrates.

Everything the results depend on (cut decisions, node order within a vertex, fragment
labels) is keyed by global ids, so counts and values do not depend on the number of
ranks.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

import dolfinx
import dolfinx.fem

from vnode_dolfinx import _compat
from vnode_dolfinx._log import get_logger, timed
from vnode_dolfinx._mpi import collective_errors, exchange_rows, exscan
from vnode_dolfinx.core import (
    DEFAULT_EPS,
    CutError,
    CutState,
    MeshError,
    ParentMesh,
    SimTopology,
    build_topology,
    material_surface,
)
from vnode_dolfinx.core import cutstate as _cutstate
from vnode_dolfinx.core import sources as _sources

from .meshes import mesh_from_arrays, mesh_from_file, mesh_from_gmsh
from .numbering import Numbering, space_kind
from .tags import ParentTags, parent_tags, sim_cell_tags, sim_facet_tags

__all__ = ["CutBody", "LocalParent", "Transfer", "distribute_parent"]

_log = get_logger(__name__)


@dataclass(frozen=True, eq=False)
class LocalParent:
    """This rank's part of the parent mesh: owned cells and a vertex ghost layer.

    Attributes:
        parent: the local parent mesh (local numbering; vertices and cells sorted by
            global id).
        vertex_gid: ``(num_local_vertices,)`` global (input) vertex ids.
        cell_gid: ``(num_local_cells,)`` global (input) cell ids.
        owned: ``(num_local_cells,)`` True for cells this rank owns.
        vertex_owner: ``(num_local_vertices,)`` owning rank of each vertex of an owned
            cell; -1 for vertices only in ghost cells.
        share_offsets, share_ranks: CSR over local vertices: the ranks other than this
            one that have an owned cell at the vertex.
        num_global_vertices, num_global_cells: sizes of the whole parent.
    """

    parent: ParentMesh
    vertex_gid: npt.NDArray[np.int64]
    cell_gid: npt.NDArray[np.int64]
    owned: npt.NDArray[np.bool_]
    vertex_owner: npt.NDArray[np.int64]
    share_offsets: npt.NDArray[np.int64]
    share_ranks: npt.NDArray[np.int64]
    num_global_vertices: int
    num_global_cells: int


def distribute_parent(
    comm: MPI.Comm, cells_gid: npt.ArrayLike, cell_vertex_gid: npt.ArrayLike, cell_x: npt.ArrayLike
) -> LocalParent:
    """Build this rank's :class:`LocalParent` from the cells it owns (collective).

    Args:
        comm: communicator.
        cells_gid: ``(n_owned,)`` global ids of the owned cells.
        cell_vertex_gid: ``(n_owned, k)`` global vertex ids of their corners.
        cell_x: ``(n_owned, k, gdim)`` corner coordinates.

    Raises:
        MeshError: on every rank, if the parent mesh is invalid anywhere.
    """
    cgid = np.asarray(cells_gid, dtype=np.int64).ravel()
    cv = np.asarray(cell_vertex_gid, dtype=np.int64)
    cx = np.asarray(cell_x, dtype=np.float64)
    empty = comm.allgather(len(cgid) == 0)
    if any(empty):
        raise MeshError(
            f"rank {empty.index(True)} of {comm.size} owns no cell of the parent mesh "
            f"({comm.allreduce(len(cgid))} cells in all): run on fewer ranks or use a "
            "finer mesh"
        )
    k = comm.allreduce(cv.shape[1] if len(cv) else 0, op=MPI.MAX)
    gdim = comm.allreduce(cx.shape[2] if len(cx) else 0, op=MPI.MAX)
    cv = cv.reshape(-1, k)
    cx = cx.reshape(-1, k, gdim)
    size, rank = comm.size, comm.rank

    # 1. Directory of vertex -> ranks with an owned cell there (directory rank gid % size).
    verts = np.unique(cv)
    recv, src = exchange_rows(comm, verts % size, verts[:, None])
    rv = recv[:, 0]
    o = np.lexsort((src, rv))
    rv, src = rv[o], src[o]
    # reply to each requester with every (gid, rank) pair of that gid
    starts = np.flatnonzero(np.r_[True, rv[1:] != rv[:-1]]) if len(rv) else np.zeros(0, int)
    counts = np.diff(np.r_[starts, len(rv)])
    grp = np.repeat(np.arange(len(starts)), counts)
    # pairs (requester i, member j) within a group
    gi = np.repeat(np.arange(len(rv)), counts[grp])
    within = np.arange(len(gi)) - np.repeat(np.cumsum(counts[grp]) - counts[grp], counts[grp])
    gj = starts[grp[gi]] + within
    reply, _ = exchange_rows(comm, src[gi], np.column_stack([rv[gi], src[gj]]))
    # reply rows: (gid, rank having it)
    o = np.lexsort((reply[:, 1], reply[:, 0]))
    reply = reply[o]

    # 2. Ghost layer: send every owned cell to the other ranks sharing one of its vertices.
    vcount = np.bincount(np.searchsorted(verts, reply[:, 0]), minlength=len(verts))
    vstart = np.r_[0, np.cumsum(vcount)[:-1]]
    vi = np.searchsorted(verts, cv)  # (n, k) index into verts
    cell_idx = np.repeat(np.arange(len(cv)), k)
    vflat = vi.ravel()
    nrep = vcount[vflat]
    c_rep = np.repeat(cell_idx, nrep)
    r_idx = np.repeat(vstart[vflat], nrep) + (
        np.arange(nrep.sum()) - np.repeat(np.cumsum(nrep) - nrep, nrep)
    )
    dest = reply[r_idx, 1]
    keep = dest != rank
    pairs = np.unique(np.column_stack([c_rep[keep], dest[keep]]), axis=0)
    payload = np.column_stack(
        [
            cgid[pairs[:, 0]].astype(np.float64),
            cv[pairs[:, 0]].astype(np.float64),
            cx[pairs[:, 0]].reshape(len(pairs), k * gdim),
        ]
    )
    got, _ = exchange_rows(comm, pairs[:, 1], payload.reshape(len(pairs), 1 + k + k * gdim))

    all_gid = np.concatenate([cgid, got[:, 0].astype(np.int64)])
    all_cv = np.concatenate([cv, got[:, 1 : 1 + k].astype(np.int64)])
    all_cx = np.concatenate([cx, got[:, 1 + k :].reshape(-1, k, gdim)])
    owned_flag = np.r_[np.ones(len(cgid), bool), np.zeros(len(got), bool)]
    # an owned copy wins over a received one (they are equal anyway)
    o = np.lexsort((~owned_flag, all_gid))
    first = o[np.r_[True, all_gid[o][1:] != all_gid[o][:-1]]]
    cell_gid = all_gid[first]
    lcv = all_cv[first]
    lcx = all_cx[first]
    owned = owned_flag[first]
    vertex_gid, inv = np.unique(lcv, return_inverse=True)
    inv = inv.reshape(lcv.shape)
    x = np.empty((len(vertex_gid), gdim))
    x[inv.ravel()] = lcx.reshape(-1, gdim)

    with collective_errors(comm, (MeshError,)):
        try:
            parent = ParentMesh.from_arrays(x, inv, reorient=True)
        except MeshError as e:
            raise MeshError(_global_message(str(e), cell_gid, vertex_gid)) from e

    # sharing info of local vertices (only vertices of owned cells have it)
    li = np.searchsorted(vertex_gid, reply[:, 0])
    vertex_owner = np.full(len(vertex_gid), -1, dtype=np.int64)
    mins = np.full(len(vertex_gid), np.iinfo(np.int64).max)
    np.minimum.at(mins, li, reply[:, 1])
    has = mins < np.iinfo(np.int64).max
    vertex_owner[has] = mins[has]
    other = reply[:, 1] != rank
    sh_v, sh_r = li[other], reply[other, 1]
    o = np.lexsort((sh_r, sh_v))
    sh_v, sh_r = sh_v[o], sh_r[o]
    share_offsets = np.zeros(len(vertex_gid) + 1, dtype=np.int64)
    np.cumsum(np.bincount(sh_v, minlength=len(vertex_gid)), out=share_offsets[1:])
    nv_glob = comm.allreduce(int(vertex_gid.max()) + 1 if len(vertex_gid) else 0, op=MPI.MAX)
    nc_glob = comm.allreduce(len(cgid), op=MPI.SUM)
    return LocalParent(
        parent=parent,
        vertex_gid=vertex_gid,
        cell_gid=cell_gid,
        owned=owned,
        vertex_owner=vertex_owner,
        share_offsets=share_offsets,
        share_ranks=sh_r.astype(np.int64),
        num_global_vertices=nv_glob,
        num_global_cells=nc_glob,
    )


def _digest(obj) -> str:
    """A digest of cut arguments as the user gave them, normalised: numbers and
    numeric arrays (lists or tuples of numbers included) by their value as ``float64``
    or ``int64`` contiguous arrays, so ``[1, 2]``, ``(1, 2)`` and ``np.array([1, 2])``
    agree; callables by name; dataclasses by their fields."""
    h = hashlib.sha1()

    def numeric(o):
        if isinstance(o, (bool, np.bool_)):
            return np.asarray(o, dtype=bool)
        if isinstance(o, (int, float, np.integer, np.floating)):
            return np.asarray(o)
        if isinstance(o, (np.ndarray, list, tuple)):
            try:
                a = np.asarray(o)
            except (TypeError, ValueError):
                return None
            return a if a.dtype.kind in "biufc" else None
        return None

    def feed(o):
        a = numeric(o)
        if a is not None:
            kind = a.dtype.kind
            a = a.astype(
                {"b": bool, "i": np.int64, "u": np.int64, "f": np.float64, "c": np.complex128}[kind]
            )
            h.update(b"a" + str(a.dtype).encode() + str(a.shape).encode())
            h.update(np.ascontiguousarray(a).tobytes())
        elif isinstance(o, (list, tuple)):
            h.update(b"(")
            for i in o:
                feed(i)
            h.update(b")")
        elif isinstance(o, dict):
            for key in sorted(o):
                h.update(str(key).encode())
                feed(o[key])
        elif callable(o):
            h.update(getattr(o, "__qualname__", type(o).__name__).encode())
        elif hasattr(o, "__dataclass_fields__"):
            feed({f: getattr(o, f) for f in o.__dataclass_fields__})
        else:
            h.update(repr(o).encode())

    feed(obj)
    return h.hexdigest()


def _global_message(msg: str, cell_gid, vertex_gid) -> str:
    """Rewrite local cell/node ids in a mesh error into global (input) ids."""
    msg = re.sub(r"cell (\d+)", lambda m: f"cell {int(cell_gid[int(m.group(1))])}", msg)
    msg = re.sub(r"node (\d+)", lambda m: f"node {int(vertex_gid[int(m.group(1))])}", msg)
    return msg


@dataclass(frozen=True, eq=False)
class Transfer:
    """Exact maps from the previous simulation mesh to the current one (this rank).

    Attributes:
        old_mesh, new_mesh: the dolfinx meshes.
        cell_old: ``(num_new_local_cells,)`` local dolfinx cell of the old mesh each new
            cell inherits from.
        vertex_pos: ``(num_new_local_cells, k)`` for each corner of a new cell, the
            corner of its old cell with the same parent vertex.
        changed: False for the identity Transfer a cut that changed nothing returns
            (``old_mesh is new_mesh``; calling it still copies).
    """

    old_mesh: dolfinx.mesh.Mesh
    new_mesh: dolfinx.mesh.Mesh
    cell_old: npt.NDArray[np.int64]
    vertex_pos: npt.NDArray[np.int64]
    changed: bool = True

    @classmethod
    def identity(cls, msh: dolfinx.mesh.Mesh) -> Transfer:
        """The Transfer of a mesh to itself (``changed`` False)."""
        tdim = msh.topology.dim
        n = msh.topology.index_map(tdim).size_local
        pos = np.tile(np.arange(tdim + 1, dtype=np.int64), (n, 1))
        return cls(msh, msh, np.arange(n, dtype=np.int64), pos, changed=False)

    def __call__(
        self,
        f_old: dolfinx.fem.Function,
        name: str | None = None,
        space: dolfinx.fem.FunctionSpace | None = None,
    ) -> dolfinx.fem.Function:
        """Copy a P1 or DG0 Function (any value shape) to the new mesh, exactly.

        Args:
            f_old: the Function on the previous mesh.
            name: name of the new Function (default: the old one's).
            space: the space on the new mesh to copy into (default: the old space's
                element on the new mesh); pass it to share one space between fields.

        Raises:
            ValueError: on every rank, for a Function on another mesh or on a space
                that is not P1 or DG0.
        """
        comm = self.new_mesh.comm
        V = f_old.function_space
        with collective_errors(comm, (ValueError,)):
            if V.mesh is not self.old_mesh and _compat.cpp_mesh(V.mesh) is not _compat.cpp_mesh(
                self.old_mesh
            ):
                raise ValueError(
                    "the Function lives on another mesh than the previous simulation mesh"
                )
            kind = space_kind(V)
        Vn = _compat.same_space(self.new_mesh, V) if space is None else space
        f = dolfinx.fem.Function(Vn, name=name or f_old.name)
        bs = V.dofmap.index_map_bs
        old = f_old.x.array.reshape(-1, bs)
        new = f.x.array.reshape(-1, bs)
        if kind == "P1":
            dn = _compat.dofmap_array(Vn)
            do = _compat.dofmap_array(V)
            src = do[self.cell_old[:, None], self.vertex_pos]
            new[dn.ravel()] = old[src.ravel()]
        else:
            dn = _compat.dofmap_array(Vn)[:, 0]
            do = _compat.dofmap_array(V)[:, 0]
            new[dn] = old[do[self.cell_old]]
        f.x.scatter_forward()
        return f


def _level_set_values(
    values, n: int, vertex_gid, name: str, shape_message: str, vertex: str = "node"
) -> npt.NDArray[np.float64]:
    """``(n,)`` contiguous real, finite level-set values, or a CutError: ``shape_message``
    plus the expected and given shapes for a wrong shape, the ``vertex`` id (from
    ``vertex_gid (n,)``) of the first non-finite value."""
    a = _cutstate.real_values(values, name)
    if a.shape not in ((n,), (n, 1)):
        raise CutError(f"{shape_message} ({n},), got shape {a.shape}")
    a = np.ascontiguousarray(a.reshape(n))
    bad = ~np.isfinite(a)
    if bad.any():
        raise CutError(
            f"{name} is not finite at {vertex} {int(vertex_gid[np.flatnonzero(bad)[0]])}"
        )
    return a


class CutBody:
    """A parent body, its accumulated cuts and its current dolfinx simulation mesh.

    Collective on ``comm``: every method is called on all ranks with the same
    arguments. Create with :meth:`from_mesh`, :meth:`from_arrays`, :meth:`from_file`
    or :meth:`from_gmsh`.

    Attributes:
        comm: the communicator.
        local: this rank's part of the parent mesh (:class:`LocalParent`).
        state: the local cut state (owned and ghost cells).
        topology: the local simulation topology (owned and ghost replicas).
        mesh: the current dolfinx simulation mesh (owned replicas of every rank).
        epoch: number of topology changes so far.
        parent_tags: the parent mesh's cell and facet tags in global numbering
            (:class:`~vnode_dolfinx.bridge.tags.ParentTags`; empty when none were
            given); :attr:`cell_tags` and :attr:`facet_tags` carry them to
            :attr:`mesh`.
    """

    def __init__(
        self,
        comm: MPI.Comm,
        local: LocalParent,
        eps: float = DEFAULT_EPS,
        cuts: tuple | None = None,
    ):
        """``cuts``: optional initial cuts ``(cells, points, normals)`` as in
        :meth:`cut_cells`, applied before the first simulation mesh is made (one
        ``create_mesh`` instead of two)."""
        self.comm = comm
        self.local = local
        self.parent_tags: ParentTags | None = None
        self._tags_cache: tuple | None = None
        # one-time parent connectivity (cached on the parent), not paid per event
        _ = (local.parent.vertex_cells, local.parent.facet_local)
        self.state = CutState.empty(local.parent, eps=eps)
        if cuts is not None:
            self._cut_cells(*cuts)
        self.topology: SimTopology = build_topology(self.state)
        self.epoch = 0
        self.mesh = None
        self.numbering: Numbering | None = None
        self.parent_mesh = None
        self._counts: tuple | None = None
        self._make_mesh()
        self._count()

    # ------------------------------------------------------------ construction
    @classmethod
    def from_mesh(
        cls,
        msh: dolfinx.mesh.Mesh,
        eps: float = DEFAULT_EPS,
        cuts: tuple | None = None,
        *,
        cell_tags=None,
        facet_tags=None,
    ) -> CutBody:
        """A body whose parent is a (distributed) dolfinx simplex mesh; global ids are
        its input (original) numbering (collective).

        Args:
            msh: the parent mesh.
            eps: snapping tolerance of the cuts.
            cuts: initial cuts (see :meth:`cut_cells`).
            cell_tags: dolfinx meshtags of cells of ``msh`` (e.g. materials), or None:
                :attr:`cell_tags` gives them on :attr:`mesh` after every rebuild
                (replicas inherit their parent cell's tag).
            facet_tags: dolfinx meshtags of facets of ``msh``, or None:
                :attr:`facet_tags` gives them on :attr:`mesh` (on the facets that
                hold their replica's material).
        """
        comm = msh.comm
        tdim = msh.topology.dim
        n_own = msh.topology.index_map(tdim).size_local
        gdm = _compat.geometry_dofmap(msh)[:n_own]
        gid_nodes = _compat.input_global_indices(msh)
        gdim = msh.geometry.dim
        x = msh.geometry.x[:, :gdim]
        cgid = _compat.original_cell_index(msh)[:n_own]
        tags = parent_tags(msh, cell_tags, facet_tags)
        local = distribute_parent(comm, cgid, gid_nodes[gdm], x[gdm])
        body = cls(comm, local, eps, cuts=cuts)
        body.parent_mesh = msh  # keeps msh.comm alive (dolfinx 0.5.2 owns it)
        body.parent_tags = tags
        return body

    @classmethod
    def from_arrays(
        cls,
        comm: MPI.Comm,
        x: npt.ArrayLike | None,
        cells: npt.ArrayLike | None,
        root: int = 0,
        eps: float = DEFAULT_EPS,
        cuts: tuple | None = None,
    ) -> CutBody:
        """A body from arrays held on ``root`` (``x (n, gdim)``, ``cells (m, 3|4)``);
        global ids are row numbers. ``cuts``: initial cuts (see :meth:`cut_cells`)."""
        return cls.from_mesh(mesh_from_arrays(comm, x, cells, root=root), eps, cuts=cuts)

    @classmethod
    def from_file(
        cls, comm: MPI.Comm, path: str | Path, eps: float = DEFAULT_EPS, gdim: int | None = None
    ) -> CutBody:
        """A body from a mesh file read with meshio (highest-dimensional simplices)."""
        return cls.from_mesh(mesh_from_file(comm, path, gdim=gdim), eps)

    @classmethod
    def from_gmsh(
        cls, comm: MPI.Comm, model=None, gdim: int = 3, root: int = 0, eps: float = DEFAULT_EPS
    ) -> CutBody:
        """A body from a gmsh model (``gmsh.model`` on ``root``, with physical groups
        for its cells), keeping its physical groups as :attr:`cell_tags` and
        :attr:`facet_tags` (collective)."""
        data = mesh_from_gmsh(comm, model, gdim=gdim, rank=root)
        return cls.from_mesh(data.mesh, eps, cell_tags=data.cell_tags, facet_tags=data.facet_tags)

    # ------------------------------------------------------------------ cuts
    def _same_on_all_ranks(self, name: str, args) -> None:
        digests = self.comm.allgather(_digest((name, args)))
        if len(set(digests)) > 1:  # every rank gathered the same digests: all raise
            bad = [r for r, d in enumerate(digests) if d != digests[0]]
            raise CutError(
                f"{name}: the arguments differ between ranks (rank 0 and rank "
                f"{bad[0]}); every rank must pass the same cut"
            )

    def _apply(self, fn, *args, compared=None, check=None, **kwargs) -> bool:
        """Apply a core cut source to the local state; collective error handling.

        Args:
            fn: the core function ``fn(state, *args, **kwargs)``.
            compared: the arguments as the user gave them (normalised, before they
                were localised to this rank's vertices), which must be the same on
                every rank (compared by a digest); default ``(args, kwargs)``.
            check: optional ``check(new_state) -> CutError | None``, collective and
                the same on every rank, run before the new state is kept.

        Returns:
            True on every rank if the state changed on any rank.
        """
        name = getattr(fn, "__name__", type(fn).__name__)  # e.g. a functools.partial
        compared = (args, kwargs) if compared is None else compared
        self._same_on_all_ranks(name, compared)
        with collective_errors(self.comm, (CutError,)):
            try:
                new = fn(self.state, *args, **kwargs)
            except CutError:
                raise
            except (ValueError, TypeError) as e:
                raise CutError(f"{name}: {e}") from e
        if check is not None and (failure := check(new)) is not None:
            raise failure  # the check is collective: every rank raises it
        changed = not new.is_same(self.state)
        self.state = new
        return bool(self.comm.allreduce(changed, op=MPI.LOR))

    def _global_phi(self, phi, name: str = "phi"):
        """A level set argument: a callable (kept) or one real value per global
        parent vertex, as a ``float64`` array in global numbering (raises on every
        rank for a wrong size, complex or non-finite values)."""
        if callable(phi):
            return phi
        n = self.local.num_global_vertices
        with collective_errors(self.comm, (CutError,)):
            a = _level_set_values(
                phi, n, np.arange(n), name, f"{name} must have one value per global parent vertex"
            )
        return a

    def _local_phi(self, phi, name: str = "phi"):
        """The global level set of :meth:`_global_phi` at this rank's vertices:
        ``(num_local_vertices,)`` values in local vertex numbering (collective).

        A callable is evaluated at the local parent vertices and checked by value: every
        rank holding a vertex (owned or ghost) must get the same value there (to a
        relative ``1e-12``), else a CutError naming the smallest such global vertex id
        is raised on every rank. The values kept are the smallest one found for each
        vertex, so all ranks cut exactly alike.
        """
        if not callable(phi):
            return phi[self.local.vertex_gid]
        lp = self.local
        vals = None
        with collective_errors(self.comm, (CutError,)):
            try:
                raw = phi(lp.parent.x)
            except Exception as e:
                raise CutError(
                    f"{name}: the level set callable raised {type(e).__name__}: {e}"
                ) from e
            vals = _level_set_values(
                raw,
                lp.parent.num_vertices,
                lp.vertex_gid,
                name,
                f"{name}: the level set callable must return one value per point, shape",
                vertex="global vertex",
            )
        return self._agreed_values(vals, name)

    def _agreed_values(self, vals, name: str):
        """Collective: the smallest value each global vertex gets on any rank, after
        checking that all ranks holding it agree (rendezvous at rank ``gid % size``)."""
        comm, gid = self.comm, self.local.vertex_gid
        if comm.size == 1:
            return vals
        rows = np.column_stack([gid.astype(np.float64), vals, np.full(len(gid), comm.rank)])
        got, _ = exchange_rows(comm, gid % comm.size, rows)
        g, v, r = got[:, 0].astype(np.int64), got[:, 1], got[:, 2].astype(np.int64)
        o = np.lexsort((v, g))
        g, v, r = g[o], v[o], r[o]
        start = np.r_[True, g[1:] != g[:-1]] if len(g) else np.zeros(0, bool)
        grp = np.cumsum(start) - 1
        first = np.flatnonzero(start)
        lo = v[first][grp]  # each row's group minimum (rows sorted by value in a group)
        tol = 1e-12 * np.maximum(1.0, np.maximum(np.abs(v), np.abs(lo)))
        wrong = np.flatnonzero(np.abs(v - lo) > tol)
        mine = (
            (
                int(g[wrong[0]]),
                float(lo[wrong[0]]),
                int(r[first][grp][wrong[0]]),
                float(v[wrong[0]]),
                int(r[wrong[0]]),
            )
            if len(wrong)
            else None
        )
        found = [m for m in comm.allgather(mine) if m is not None]
        if found:
            g0, a, ra, b, rb = min(found)
            raise CutError(
                f"{name}: the level set callable gives different values on different ranks "
                f"at global vertex {g0} ({a!r} on rank {ra}, {b!r} on rank {rb}); it must "
                "depend on the rest position only"
            )
        # send each vertex's agreed value back to every rank holding it
        back, _ = exchange_rows(comm, r, np.column_stack([g.astype(np.float64), lo]))
        out = vals.copy()
        out[np.searchsorted(gid, back[:, 0].astype(np.int64))] = back[:, 1]
        return out

    def _global_indelible(self, indelible):
        """Indelible global vertex ids (``(m,)`` integers or a ``(num_global_vertices,)``
        bool mask) as sorted unique ``int64`` ids; raises on every rank for
        non-integer or out-of-range ids."""
        if indelible is None:
            return None
        n = self.local.num_global_vertices
        with collective_errors(self.comm, (CutError,)):
            a = np.asarray(indelible)
            if a.dtype == bool:
                if a.shape != (n,):
                    raise CutError(
                        f"sculpt: an indelible mask needs one flag per global parent vertex "
                        f"({n},), got shape {a.shape}"
                    )
                g = np.flatnonzero(a).astype(np.int64)
            else:
                g = _cutstate.integer_ids(a, "indelible").ravel()
                out = (g < 0) | (g >= n)
                if out.any():
                    raise CutError(f"sculpt: indelible node {int(g[out][0])} out of range [0, {n})")
                g = np.unique(g)
        return g

    def cut_cells(self, cells, points, normals) -> Transfer | None:
        """Cut given parent cells, each by its own plane, and rebuild (see
        :func:`~vnode_dolfinx.core.cut_cells_with_planes`).

        Args:
            cells: ``(m,)`` global parent cell ids (the same on every rank; a rank
                cuts those it holds).
            points: ``(m, gdim)`` a point of each cell's plane.
            normals: ``(m, gdim)`` the plane normals.

        Raises:
            CutError: on every rank, for an id out of range, a bad shape, a zero
                normal or a plane that does not separate its cell's corners (the
                message names the global cell), before the state changes.
        """
        return self._after(self._cut_cells(cells, points, normals))

    def _cut_cells(self, cells, points, normals) -> bool:
        lp = self.local
        gdim = lp.parent.gdim
        with collective_errors(self.comm, (CutError,)):
            try:
                gid = _cutstate.integer_ids(cells, "cut_cells: cells").ravel()
                m = len(gid)
                pts = _cutstate.real_values(points, "cut_cells: points")
                nrm = _cutstate.real_values(normals, "cut_cells: normals")
                if pts.shape != (m, gdim) or nrm.shape != (m, gdim):
                    raise CutError(
                        f"cut_cells: points and normals must have shape ({m}, {gdim}), "
                        f"got {pts.shape} and {nrm.shape}"
                    )
                out = (gid < 0) | (gid >= lp.num_global_cells)
                if out.any():
                    raise CutError(
                        f"cut_cells: cell {int(gid[out][0])} out of range "
                        f"[0, {lp.num_global_cells})"
                    )
                # checked before the cells are localised, so the first bad cell is
                # named whichever rank holds it
                bad = ~(np.isfinite(pts).all(axis=1) & np.isfinite(nrm).all(axis=1))
                bad |= (nrm == 0).all(axis=1)
                if bad.any():
                    raise CutError(
                        f"cut_cells: cell {int(gid[bad][0])}: plane point and normal must "
                        "be finite and the normal non-zero"
                    )
            except CutError:
                raise
            except (ValueError, TypeError) as e:
                raise CutError(str(e)) from e
        self._same_on_all_ranks("cut_cells", (gid, pts, nrm))
        pos = np.minimum(np.searchsorted(lp.cell_gid, gid), max(len(lp.cell_gid) - 1, 0))
        here = np.flatnonzero(lp.cell_gid[pos] == gid) if len(lp.cell_gid) else pos[:0]
        with collective_errors(self.comm, (CutError,)):
            try:
                new = _sources.cut_cells_with_planes(self.state, pos[here], pts[here], nrm[here])
            except CutError as e:
                raise CutError(_global_message(str(e), lp.cell_gid, lp.vertex_gid)) from e
        changed = not new.is_same(self.state)
        self.state = new
        return bool(self.comm.allreduce(changed, op=MPI.LOR))

    def cut_plane(self, point, normal) -> Transfer | None:
        """Cut along an infinite plane and rebuild (see :func:`~vnode_dolfinx.core.cut_plane`)."""
        return self._after(self._apply(_sources.cut_plane, point, normal))

    def cut_level_set(self, phi) -> Transfer | None:
        """Cut along ``phi = 0``: a callable of rest positions ``(n, gdim) -> (n,)`` or
        values per global parent vertex ``(num_global_vertices,)``, the same on every
        rank (compared as given, before they are localised)."""
        g = self._global_phi(phi)
        return self._after(
            self._apply(_sources.cut_level_set, self._local_phi(g, "cut_level_set"), compared=(g,))
        )

    def cut_blade(self, blade) -> Transfer | None:
        """Cut the cells a finite blade crosses completely (partial cuts allowed)."""
        with collective_errors(self.comm, (TypeError,)):
            if not isinstance(blade, _sources.Blade):
                raise TypeError(f"cut_blade: blade must be a Blade, got {type(blade).__name__}")
        return self._after(self._apply(_sources.cut_blade, blade))

    def sculpt(self, phi, indelible=None) -> Transfer | None:
        """Keep the material where ``phi <= 0``.

        Args:
            phi: a callable of rest positions or values per global parent vertex
                (as in :meth:`cut_level_set`).
            indelible: ``(m,)`` global parent vertex ids (or a
                ``(num_global_vertices,)`` bool mask) whose material is kept.

        Raises:
            CutError: on every rank, for arguments that differ between ranks, bad
                values, an indelible id out of range, or a level set that would
                remove all the material (the body is left unchanged).
        """
        g = self._global_phi(phi)
        ind = self._global_indelible(indelible)
        local_ind = None
        if ind is not None:
            pos = np.searchsorted(ind, self.local.vertex_gid)
            pos = np.minimum(pos, max(len(ind) - 1, 0))
            local_ind = np.flatnonzero(ind[pos] == self.local.vertex_gid) if len(ind) else pos[:0]
        return self._after(
            self._apply(
                _sources.sculpt,
                self._local_phi(g, "sculpt"),
                indelible=local_ind,
                compared=(g, ind),
                check=self._keeps_material,
            )
        )

    def _keeps_material(self, state: CutState) -> CutError | None:
        """Collective: a CutError if ``state`` has no material left on any rank."""
        full = (1 << state.parent.k) - 1
        left = bool(((state.void != full) & self.local.owned).any())
        if self.comm.allreduce(left, op=MPI.LOR):
            return None
        return CutError(
            "sculpt: the level set removes all the material of the body (phi > 0 at "
            "every vertex that is not indelible); the body is unchanged"
        )

    def _after(self, changed: bool) -> Transfer:
        """The Transfer to the rebuilt mesh, or the identity (``changed`` False, same
        mesh, nothing rebuilt) when the cut changed nothing on any rank."""
        return self.rebuild() if changed else Transfer.identity(self.mesh)

    def apply_cut(self, fn, *args, **kwargs) -> Transfer | None:
        """Apply a core cut function and rebuild (collective).

        Args:
            fn: a cut function of :mod:`vnode_dolfinx.core` or your own with the same
                contract, ``fn(state, *args, **kwargs) -> CutState``: it receives this
                rank's local cut state (``body.state``, local numbering, see
                ``body.local``) and returns a new one (cuts only accumulate).
            *args, **kwargs: its arguments, the same on every rank (checked).

        Returns:
            The :class:`Transfer` to the new mesh, or the identity Transfer
            (``changed`` False) when nothing changed (as
            :meth:`cut_plane`).

        Raises:
            CutError: on every rank, when the arguments differ between ranks or ``fn``
                raises CutError or ValueError on any rank; the state is unchanged.
            TypeError: on every rank, when ``fn`` is not callable.
        """
        with collective_errors(self.comm, (TypeError,)):
            if not callable(fn):
                raise TypeError(f"apply_cut: fn must be a callable, got {type(fn).__name__}")
        return self._after(self._apply(fn, *args, **kwargs))

    def real_dofs(self, V, dofs, unrolled: bool = False):
        """Keep the dofs of real nodes from a dof list of a P1 space ``V`` on
        :attr:`mesh` (see :meth:`Numbering.real_dofs`): a Dirichlet condition on the
        dofs ``dolfinx.fem.locate_dofs_geometrical`` finds would hold virtual nodes too,
        gluing a cut next to the held face back together."""
        return self.numbering.real_dofs(V, dofs, unrolled=unrolled)

    @property
    def cell_tags(self) -> dolfinx.mesh.MeshTags:
        """The parent's cell tags on the current :attr:`mesh` (each replica has its
        parent cell's tag; empty tags when none were given). Built once per mesh,
        rank-local."""
        return self._tags()[0]

    @property
    def facet_tags(self) -> dolfinx.mesh.MeshTags:
        """The parent's facet tags on the current :attr:`mesh`: a facet has its parent
        facet's tag when its replica holds material on it (void sides of cut cells are
        untagged; empty tags when none were given). Built once per mesh, rank-local."""
        return self._tags()[1]

    def _tags(self) -> tuple:
        if self._tags_cache is None or self._tags_cache[0] is not self.numbering:
            t = self.parent_tags
            if t is None:
                empty = np.zeros(0, dtype=np.int64)
                t = ParentTags(
                    empty,
                    empty.astype(np.int32),
                    empty.reshape(0, self.mesh.topology.dim),
                    empty.astype(np.int32),
                    False,
                    False,
                )
            self._tags_cache = (self.numbering, sim_cell_tags(self, t), sim_facet_tags(self, t))
        return self._tags_cache[1:]

    # --------------------------------------------------------------- rebuild
    def rebuild(self) -> Transfer:
        """Rebuild the topology and the dolfinx mesh from the current cut state.

        Returns:
            The :class:`Transfer` from the previous mesh to the new one.
        """
        old_mesh = self.mesh
        old_num = self.numbering
        with timed("vnode: virtual node algorithm", _log):
            self.topology = build_topology(self.state, previous=self.topology)
        self._make_mesh()
        self.epoch += 1
        topo = self.topology
        # new local dolfinx cell -> local owned replica -> old replica -> old dolfinx cell
        rep_new = self.numbering.cell_replica
        rep_old = topo.cell_old[rep_new]
        cell_old = old_num.replica_cell[rep_old]
        # corner correspondence by parent vertex
        pv_new = self.numbering.cell_parent_vertex
        pv_old = old_num.cell_parent_vertex[cell_old]
        match = pv_new[:, :, None] == pv_old[:, None, :]
        vertex_pos = np.argmax(match, axis=2)
        self._count()
        return Transfer(
            old_mesh=old_mesh, new_mesh=self.mesh, cell_old=cell_old, vertex_pos=vertex_pos
        )

    def reset_state(self, state: CutState, epoch: int | None = None) -> None:
        """Replace the cut state by ``state`` and build the topology and the mesh from
        scratch, with no map to the previous mesh (collective; for restarts, see
        :mod:`vnode_dolfinx.dynamics.checkpoint`).

        The simulation topology is a function of the cut state alone, so the mesh is
        the one the cuts that made ``state`` built, in the same numbering.

        Args:
            state: a cut state of ``local.parent`` (this rank's cells, local numbering).
            epoch: the new :attr:`epoch` (default: unchanged).

        Raises:
            CutError: on every rank, for a state of another parent mesh or with a cut
                combination the tables do not allow (naming the global cell).
        """
        with collective_errors(self.comm, (CutError,)):
            if not isinstance(state, CutState) or state.parent is not self.local.parent:
                raise CutError("reset_state: the cut state must be one of body.local.parent")
            ok = state.parent.tables.allowed[state.mask, state.void]
            if not ok.all():
                i = int(np.flatnonzero(~ok)[0])
                raise CutError(
                    f"reset_state: cell {int(self.local.cell_gid[i])} has the cut mask "
                    f"{int(state.mask[i])} with void corners {int(state.void[i])}, which "
                    "is not allowed"
                )
        self.state = state
        with timed("vnode: virtual node algorithm", _log):
            self.topology = build_topology(state)
        self._make_mesh()
        self._tags_cache = None
        if epoch is not None:
            self.epoch = int(epoch)
        self._count()

    def _make_mesh(self) -> None:
        comm, lp, topo = self.comm, self.local, self.topology
        rank = comm.rank
        nv = lp.parent.num_vertices
        # within-vertex index of every local sim node (real first, then virtual)
        npar = topo.node_parent
        order = np.lexsort((np.arange(len(npar)), ~topo.node_is_real, npar))
        counts = np.bincount(npar, minlength=nv)
        starts = np.r_[0, np.cumsum(counts)[:-1]]
        rho = np.empty(len(npar), dtype=np.int64)
        rho[order] = np.arange(len(npar)) - starts[npar[order]]
        # number the nodes of the vertices this rank owns
        mine = lp.vertex_owner == rank
        my_v = np.flatnonzero(mine)
        offset, total = exscan(comm, int(counts[my_v].sum()))
        base = np.full(nv, -1, dtype=np.int64)
        base[my_v] = offset + np.r_[0, np.cumsum(counts[my_v])[:-1]]
        # send bases to the other ranks sharing each owned vertex
        so, sr = lp.share_offsets, lp.share_ranks
        nshare = np.diff(so)
        rows_v = np.repeat(np.arange(nv), nshare)
        sel = mine[rows_v]
        dest = sr[sel]
        payload = np.column_stack([lp.vertex_gid[rows_v[sel]], base[rows_v[sel]]])
        got, _ = exchange_rows(comm, dest, payload.reshape(-1, 2))
        if len(got):
            base[np.searchsorted(lp.vertex_gid, got[:, 0])] = got[:, 1]
        node_gid = np.where(base[npar] >= 0, base[npar] + rho, -1)
        owned_rep = np.flatnonzero(lp.owned[topo.cell_parent])
        rep_cells = node_gid[topo.cells[owned_rep]]
        if (rep_cells < 0).any():  # pragma: no cover - would be a bug in the ghost layer
            raise RuntimeError("a replica of an owned cell has a node without global id")
        # this rank's block of nodes, in global order
        my_nodes = np.flatnonzero(mine[npar])
        my_nodes = my_nodes[np.argsort(node_gid[my_nodes])]
        x_block = topo.x[my_nodes]
        # (on 0.5.2 the partitioner also lists the ranks sharing a node of each cell,
        # without which the ranks' meshes come out disconnected; see _compat)
        partitioner = _compat.keep_in_place_partitioner()
        with timed("vnode: create_mesh", _log):
            msh = _compat.create_mesh(comm, rep_cells, x_block, partitioner=partitioner)
        rep_offset, rep_total = exscan(comm, len(owned_rep))
        n_owned_cells = msh.topology.index_map(msh.topology.dim).size_local
        oci = _compat.original_cell_index(msh)[:n_owned_cells]
        cell_replica = owned_rep[oci - rep_offset]
        if (oci - rep_offset < 0).any() or (oci - rep_offset >= len(owned_rep)).any():
            raise RuntimeError("create_mesh moved cells between ranks")  # pragma: no cover
        replica_cell = np.full(topo.num_replicas, -1, dtype=np.int64)
        replica_cell[cell_replica] = np.arange(len(cell_replica))
        # parent vertex (global id) of each corner of each dolfinx cell, via geometry
        gdm = _compat.geometry_dofmap(msh)[:n_owned_cells]
        igi = _compat.input_global_indices(msh)
        valid = np.flatnonzero(node_gid >= 0)
        o = np.argsort(node_gid[valid])
        sorted_gid, gid_to_local = node_gid[valid][o], valid[o]
        geo_local_node = gid_to_local[np.searchsorted(sorted_gid, igi)]
        cell_parent_vertex = lp.vertex_gid[npar[geo_local_node[gdm]]]
        self.mesh = msh
        self.numbering = Numbering(
            mesh=msh,
            node_gid=node_gid,
            node_parent_gid=lp.vertex_gid[npar],
            node_index=rho,
            node_is_real=topo.node_is_real,
            node_owned=mine[npar],
            geometry_node=geo_local_node,
            cell_replica=cell_replica,
            replica_cell=replica_cell,
            replica_parent_gid=lp.cell_gid[topo.cell_parent],
            replica_owned=lp.owned[topo.cell_parent],
            owned_replicas=owned_rep,
            cell_parent_vertex=cell_parent_vertex,
            num_global_nodes=int(total),
            num_global_replicas=int(rep_total),
        )
        self._fragments = None

    # --------------------------------------------------------------- queries
    @property
    def cell_replica(self) -> npt.NDArray[np.int64]:
        """``(num_local_cells,)`` local topology replica of each dolfinx cell."""
        return self.numbering.cell_replica

    @property
    def cell_parent_gid(self) -> npt.NDArray[np.int64]:
        """``(num_local_cells,)`` global parent cell id of each dolfinx cell."""
        return self.local.cell_gid[self.topology.cell_parent[self.cell_replica]]

    @property
    def node_sim_gid(self) -> npt.NDArray[np.int64]:
        """``(num_geometry_nodes,)`` global sim node id of each dolfinx geometry node."""
        return self.numbering.geometry_sim_gid

    @property
    def node_parent_gid(self) -> npt.NDArray[np.int64]:
        """``(num_geometry_nodes,)`` global parent vertex of each dolfinx geometry node."""
        return self.numbering.geometry_parent_gid

    def fragment_labels(self) -> tuple[npt.NDArray[np.int64], int]:
        """Global fragment label of each local dolfinx cell and the number of fragments
        (collective). Labels are ordered by the smallest parent cell id of each
        fragment, so they do not depend on the number of ranks."""
        if self._fragments is not None:
            return self._fragments
        comm, topo = self.comm, self.topology
        rep = self.cell_replica
        lnodes = topo.cells[rep]  # (n, k) local sim nodes, one-to-one with global ids
        gnodes = self.numbering.node_gid[lnodes]
        n = len(rep)
        k = gnodes.shape[1]
        rows = np.repeat(np.arange(n), k)
        g = sp.coo_matrix(
            (np.ones(n * k), (rows, n + lnodes.ravel())), shape=(n + topo.num_nodes,) * 2
        )
        _, lab = connected_components(g.tocsr(), directed=False)
        _, loc = np.unique(lab[:n], return_inverse=True)
        loc = loc.ravel()
        n_loc = int(loc.max()) + 1 if n else 0
        key = self.cell_parent_gid * 64 + np.log2(
            (topo.cell_material[rep] & -topo.cell_material[rep]).clip(1)
        ).astype(np.int64)
        kmin = np.full(n_loc, np.iinfo(np.int64).max)
        np.minimum.at(kmin, loc, key)
        # interface nodes: nodes whose parent vertex is shared with another rank
        lp = self.local
        shared_v = np.diff(lp.share_offsets) > 0
        pv_local = topo.node_parent[topo.cells[rep]]
        on_iface = shared_v[pv_local]
        iface = np.column_stack([gnodes[on_iface], loc[np.nonzero(on_iface)[0]]])
        iface = np.unique(iface, axis=0) if len(iface) else iface.reshape(0, 2)
        all_iface = comm.allgather(iface)
        all_kmin = comm.allgather(kmin)
        offs = np.r_[0, np.cumsum([len(a) for a in all_kmin])]
        node_rows = (
            np.concatenate(
                [np.column_stack([a[:, 0], a[:, 1] + offs[r]]) for r, a in enumerate(all_iface)]
            )
            if any(len(a) for a in all_iface)
            else np.zeros((0, 2), dtype=np.int64)
        )
        ntot = int(offs[-1])
        if len(node_rows):
            o = np.argsort(node_rows[:, 0], kind="stable")
            nr = node_rows[o]
            same = nr[1:, 0] == nr[:-1, 0]
            a, b = nr[:-1, 1][same], nr[1:, 1][same]
        else:
            a = b = np.zeros(0, dtype=np.int64)
        gg = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(ntot, ntot))
        _, glab = connected_components(gg.tocsr(), directed=False)
        keys = np.concatenate(all_kmin) if ntot else np.zeros(0, np.int64)
        gmin = np.full(int(glab.max()) + 1 if ntot else 0, np.iinfo(np.int64).max)
        np.minimum.at(gmin, glab, keys)
        rank_of = np.argsort(np.argsort(gmin))
        labels = rank_of[glab[offs[comm.rank] + loc]] if n else np.zeros(0, np.int64)
        self._fragments = (labels.astype(np.int64), int(len(gmin)))
        return self._fragments

    def volume_fraction(self) -> dolfinx.fem.Function:
        """DG0 Function: material volume fraction of each simulation cell."""
        return self._dg0(self.topology.volume_fraction[self.cell_replica], "volume_fraction")

    def fragment(self) -> dolfinx.fem.Function:
        """DG0 Function: global fragment id of each simulation cell (collective)."""
        return self._dg0(self.fragment_labels()[0].astype(float), "fragment")

    def _dg0(self, values, name):
        V = _compat.function_space(self.mesh, "DG", 0)
        f = dolfinx.fem.Function(V, name=name)
        dm = _compat.dofmap_array(V)[:, 0]
        f.x.array[dm] = values
        f.x.scatter_forward()
        return f

    def _count(self) -> None:
        """Compute :meth:`summary` and :meth:`material_volume` for the current mesh
        (collective; called by every constructor and rebuild, so the getters are
        rank-local)."""
        comm, topo, lp = self.comm, self.topology, self.local
        owned_rep = self.numbering.owned_replicas
        mine = lp.vertex_owner[topo.node_parent] == comm.rank
        nvirt = comm.allreduce(int((mine & ~topo.node_is_real).sum()), op=MPI.SUM)
        ncut = comm.allreduce(
            int(((self.state.mask != 0) | (self.state.void != 0))[lp.owned].sum()), op=MPI.SUM
        )
        summary = {
            "nodes": int(self.numbering.num_global_nodes),
            "virtual_nodes": nvirt,
            "replicas": int(comm.allreduce(len(owned_rep), op=MPI.SUM)),
            "fragments": self.fragment_labels()[1],
            "cut_cells": ncut,
        }
        volume = float(comm.allreduce(topo.material_volume[owned_rep].sum(), op=MPI.SUM))
        self._counts = (self.numbering, summary, volume)

    def _counted(self) -> tuple:
        if self._counts is None or self._counts[0] is not self.numbering:
            self._count()  # pragma: no cover - every mesh change counts already
        return self._counts

    def summary(self) -> dict[str, int]:
        """Global counts, independent of the number of ranks: nodes, virtual nodes,
        replicas, fragments, cut cells.

        Computed (collectively) once with every simulation mesh and cached: calling
        it afterwards is rank-local, e.g. inside ``if comm.rank == 0:``. Returns a new
        dict each call.
        """
        return dict(self._counted()[1])

    def material_volume(self) -> float:
        """Total material volume (area) of the body; computed with every simulation
        mesh and cached like :meth:`summary` (rank-local)."""
        return self._counted()[2]

    def surface(self):
        """This rank's part of the material surface: ``(surface, faces_mask)`` where
        ``faces_mask`` selects the faces of owned replicas (after cancellation)."""
        surf = material_surface(self.topology)
        keep = self.local.owned[self.topology.cell_parent[surf.face_replica]]
        return surf, keep
