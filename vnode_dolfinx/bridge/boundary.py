"""The material part of a cut body's boundary: exact surface loads and measures.

On the simulation mesh every replica of a cut cell is a whole element, so its exterior
facets are whole facets too, although only part of them (or none) holds the
replica's material. ``ufl.ds`` on ``body.mesh`` therefore counts void: a traction
on a face that a cut has separated from a piece still pulls on that piece.

The material surface (:func:`vnode_dolfinx.core.material_surface`) already
triangulates each replica's parent facets with their embedded nodes and keeps the
material parts only. Its faces that lie on a facet of the parent's boundary, with
their replica, are exactly the material part of the boundary (a *boundary face*):
:class:`MaterialBoundary` holds them. A P1 field restricted to a boundary face is
linear and equal, at the face's vertices, to ``W`` times its dof values, so

.. math::

    \\int_{\\Gamma_{mat}} t \\cdot v \\, dA
      = \\sum_{faces} \\sum_q w_q\\, |f|\\, t(x_q) \\cdot \\sum_i \\lambda_i(x_q) (W v)_i

is exact for tractions linear in the rest position (a degree-2 rule per face), and
the load reaches only the dofs of the replica that holds the material.

Numbering: faces are this rank's (owned replicas only, so every face is counted
once over all ranks); face vertices are the surface vertices of ``body.surface()``;
loads are returned on the local dof blocks of ``V`` (owned, then ghosts), with ghost
contributions already summed into their owners.

Why an assembled vector and not a weighted ``ds``: a facet-fraction weight makes the
*area* of a partly material facet exact, but not its first moment, so a load against
P1 test functions would still be wrong at O(h) on such facets and would still reach
dofs of the wrong replica's shape functions in the wrong proportion. The facet tags
of :func:`material_facet_tags` give an exact ``ds`` on fully material facets; for
partly material ones use :func:`traction_load` (or :func:`boundary_integral` for
scalars).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass

from mpi4py import MPI

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

import dolfinx
import dolfinx.fem
import dolfinx.mesh

from vnode_dolfinx import _compat
from vnode_dolfinx._mpi import collective_errors

__all__ = [
    "FULL",
    "PARTIAL",
    "MaterialBoundary",
    "Traction",
    "boundary_integral",
    "material_area",
    "material_boundary",
    "material_facet_tags",
    "traction_load",
]

#: facet tag of an exterior facet of ``body.mesh`` whose replica's material covers it.
FULL = 1
#: facet tag of an exterior facet of ``body.mesh`` partly covered by its replica's
#: material (``ds`` over it counts void: use :func:`traction_load`).
PARTIAL = 2

_cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class Traction:
    """A traction [Pa] on the material part of the parent boundary: the one surface
    load of the package (quasi-static solves, the dynamics, shells).

    Only the material of each replica is loaded (:func:`traction_load`): a piece that
    a cut has separated from the loaded face carries none of it, and a partly material
    facet carries exactly its material's share. On a shell the load acts on its
    boundary edges, over the edge length times the thickness.

    Attributes:
        where: dolfinx locator ``x (3, n) -> (n,) bool``: the parent boundary facets
            whose vertices are all marked are loaded (found again after every cut).
        value: ``(gdim,)`` constant traction, or a callable ``(t, X (n, gdim)) -> (n,
            gdim)`` of time [s] and rest position (integrated exactly when linear in
            ``X``).
    """

    where: Callable
    value: npt.ArrayLike | Callable

    def value_at(self, t: float) -> npt.ArrayLike | Callable:
        """The traction at time ``t``: the constant, or ``X (n, gdim) -> (n, gdim)``
        (what :func:`traction_load` takes)."""
        if callable(self.value):
            value = self.value
            return lambda X: value(t, X)
        return self.value


# degree-2 rules on the reference simplex: barycentric points (q, p) and weights (sum 1)
_TRI_BARY = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
_TRI_W = np.full(3, 1 / 3)
_g = 0.5 / np.sqrt(3.0)
_SEG_BARY = np.array([[0.5 + _g, 0.5 - _g], [0.5 - _g, 0.5 + _g]])
_SEG_W = np.full(2, 0.5)


@dataclass(frozen=True, eq=False)
class MaterialBoundary:
    """The material part of the parent boundary on this rank's owned replicas.

    Attributes:
        faces: ``(num_faces, 3|2)`` boundary faces (triangles in 3D, segments in 2D),
            in surface-vertex numbering, outward oriented.
        face_replica: ``(num_faces,)`` local replica holding each face's material.
        face_cell: ``(num_faces,)`` local dolfinx cell of that replica.
        face_facet: ``(num_faces,)`` local dolfinx facet of ``body.mesh`` the face lies
            on.
        face_parent_vertices: ``(num_faces, 3|2)`` local parent vertices of the parent
            facet the face lies on.
        x: ``(num_surface_vertices, gdim)`` rest positions of the surface vertices.
        W: ``(num_surface_vertices, num_sim_nodes)`` CSR, the surface map (sim nodes).
        parent_x: ``(num_local_parent_vertices, gdim)`` rest positions of the local
            parent vertices.
        numbering: the body's numbering it was built for.
    """

    faces: npt.NDArray[np.int64]
    face_replica: npt.NDArray[np.int64]
    face_cell: npt.NDArray[np.int64]
    face_facet: npt.NDArray[np.int64]
    face_parent_vertices: npt.NDArray[np.int64]
    x: npt.NDArray[np.float64]
    W: sp.csr_matrix
    parent_x: npt.NDArray[np.float64]
    numbering: object

    @property
    def num_faces(self) -> int:
        return len(self.faces)

    def face_areas(self) -> npt.NDArray[np.float64]:
        """``(num_faces,)`` area (length in 2D) of each boundary face."""
        x, f = self.x, self.faces
        if f.shape[1] == 2:
            return np.linalg.norm(x[f[:, 1]] - x[f[:, 0]], axis=1)
        e1, e2 = x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]
        if x.shape[1] == 2:  # pragma: no cover - triangles live in 3D here
            return 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)

    def select(
        self, where: Callable | None, facets: npt.ArrayLike | None = None
    ) -> npt.NDArray[np.bool_]:
        """``(num_faces,)`` the faces whose parent facet lies in a region and/or on
        given facets of ``body.mesh``.

        Args:
            where: a dolfinx locator ``x (3, n) -> (n,) bool`` (as for
                ``dolfinx.mesh.locate_entities_boundary``): a face is selected when
                every vertex of its parent facet is marked. None selects all.
            facets: local facets of ``body.mesh`` (e.g.
                ``body.facet_tags.find(tag)``); None selects all.
        """
        keep = np.ones(self.num_faces, dtype=bool)
        if facets is not None:
            keep = np.isin(self.face_facet, np.asarray(facets, dtype=np.int64))
        if where is None:
            return keep
        p = self.face_parent_vertices.shape[1]
        pts = self.parent_x[self.face_parent_vertices.ravel()]
        x3 = np.zeros((3, len(pts)))
        x3[: pts.shape[1]] = pts.T
        marked = np.asarray(where(x3), dtype=bool).reshape(-1, p)
        return keep & marked.all(axis=1)

    def quadrature(
        self, sel: npt.NDArray[np.bool_] | None = None
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Degree-2 quadrature on the selected faces.

        Returns:
            ``(points, weights, bary)``: ``(m, q, gdim)`` rest positions,
            ``(m, q)`` weights (area included) and ``(q, 3|2)`` barycentric
            coordinates of the points in their face's vertices.
        """
        f = self.faces if sel is None else self.faces[sel]
        area = self.face_areas() if sel is None else self.face_areas()[sel]
        bary, w = (_SEG_BARY, _SEG_W) if f.shape[1] == 2 else (_TRI_BARY, _TRI_W)
        pts = np.einsum("qp,mpd->mqd", bary, self.x[f])
        return pts, area[:, None] * w[None, :], bary


def material_boundary(body) -> MaterialBoundary:
    """The :class:`MaterialBoundary` of the body's current simulation mesh (built once
    per mesh, then cached; rank-local, no communication).

    For a shell (triangles in 3D) the material surface is made of the material
    sub-triangles themselves; the boundary faces are then their edges that lie on
    boundary edges of the parent (segments in 3D).
    """
    num = body.numbering
    hit = _cache.get(num)
    if hit is not None:
        return hit
    topo = body.topology
    parent = topo.parent
    surf, keep = body.surface()
    faces = surf.faces[keep]
    reps = surf.face_replica[keep]
    if parent.is_shell:  # the edges of the material sub-triangles
        faces = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        reps = np.repeat(reps, 3)
    nf, p = faces.shape
    nsv = surf.num_vertices
    nv = parent.num_vertices
    # parent vertices each surface vertex depends on
    Wc = surf.W.tocoo()
    P = sp.csr_matrix((np.ones(len(Wc.row)), (Wc.row, topo.node_parent[Wc.col])), shape=(nsv, nv))
    F = sp.csr_matrix(
        (np.ones(nf * p), (np.repeat(np.arange(nf), p), faces.ravel())), shape=(nf, nsv)
    )
    U = (F @ P).tocsr()
    U.sum_duplicates()
    count = np.diff(U.indptr)
    cp = topo.cell_parent[reps]
    cv = parent.cells[cp]  # (nf, k) local parent vertices
    k = cv.shape[1]
    Ub = U.astype(bool).tocsr()
    inside = (
        np.asarray(Ub[np.repeat(np.arange(nf), k), cv.ravel()]).reshape(nf, k)
        if nf
        else np.zeros((0, k), dtype=bool)
    )
    # a face lies in a facet of its cell iff its vertices depend on that facet's
    # vertices only (the vertices of a cut face inside a cell span all its corners)
    on_facet = (count == p) & (inside.sum(axis=1) == p)
    lmiss = np.argmin(inside, axis=1)
    facet = parent.cell_facets[cp, lmiss]
    on_bnd = on_facet & (parent.facet_cells[facet, 1] < 0)
    sel = np.flatnonzero(on_bnd)
    faces, reps, cp, lmiss = faces[sel], reps[sel], cp[sel], lmiss[sel]
    # vertices of the parent facet: the cell's corners but the missing one
    allc = parent.cells[cp]
    keepc = np.arange(k)[None, :] != lmiss[:, None]
    fpv = allc[keepc].reshape(len(sel), k - 1)
    cell = num.replica_cell[reps]
    # dolfinx facet: the one opposite the dolfinx corner of the missing parent vertex
    msh = body.mesh
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim, tdim - 1)
    c2f = msh.topology.connectivity(tdim, tdim - 1)
    c2f_arr = np.asarray(c2f.array).reshape(-1, k)
    miss_gid = body.local.vertex_gid[allc[np.arange(len(sel)), lmiss]]
    corner = np.argmax(num.cell_parent_vertex[cell] == miss_gid[:, None], axis=1)
    dfacet = c2f_arr[cell, corner].astype(np.int64)
    gdim = parent.gdim
    if parent.is_shell:  # an edge shared by two sub-triangles of one replica: once
        _, first = np.unique(
            np.column_stack([reps, np.sort(faces, axis=1)]), axis=0, return_index=True
        )
        first = np.sort(first)
        faces, reps, cell, dfacet, fpv = (
            faces[first],
            reps[first],
            cell[first],
            dfacet[first],
            fpv[first],
        )
    mb = MaterialBoundary(
        faces=faces,
        face_replica=reps,
        face_cell=cell,
        face_facet=dfacet,
        face_parent_vertices=fpv,
        x=surf.rest_positions[:, :gdim],
        W=surf.W.tocsr(),
        parent_x=parent.x[:, :gdim],
        numbering=num,
    )
    _cache[num] = mb
    return mb


def _values(value, X: npt.NDArray[np.float64], bs: int) -> npt.NDArray[np.float64]:
    """``(n, bs)`` values of a constant or a callable ``X (n, gdim) -> (n, bs)``."""
    n = len(X)
    if callable(value):
        return np.asarray(value(X), dtype=np.float64).reshape(n, bs)
    v = np.asarray(value, dtype=np.float64).ravel()
    if v.shape not in ((bs,), (1,)):
        raise ValueError(f"the traction must have {bs} components, got shape {v.shape}")
    return np.broadcast_to(v, (n, bs))


def traction_load(
    body,
    V: dolfinx.fem.FunctionSpace,
    value: npt.ArrayLike | Callable,
    where: Callable | None = None,
    facets: npt.ArrayLike | None = None,
) -> dolfinx.fem.Function:
    """Nodal forces of a surface load on the material part of the boundary (collective).

    ``F_j = int_{Gamma_mat ∩ where} t . phi_j dA`` for the dof blocks ``j`` of ``V``:
    exact for a constant traction or one linear in the rest position (degree-2 rule
    per material face), on uncut, fully and partly material facets alike; the load
    reaches only the replica that holds the material.

    Args:
        body: the :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        V: a P1 space on ``body.mesh`` (vector or scalar, block size ``bs``).
        value: ``(bs,)`` traction [Pa], or a callable ``X (n, gdim) -> (n, bs)`` of
            rest positions.
        where: dolfinx locator of the loaded parent facets (see
            :meth:`MaterialBoundary.select`); None loads the whole boundary.
        facets: or (and) local facets of ``body.mesh``, e.g. the facets of a tag,
            ``body.facet_tags.find(3)``; None: no restriction.

    Returns:
        A Function on ``V`` holding the nodal forces (owned entries final, ghosts
        updated): add ``F.x.array[:n_owned * bs]`` to the owned part of an assembled
        right-hand side (before ``set_bc``).

    Raises:
        ValueError: (every rank) for a space that is not P1 on ``body.mesh`` or a
            traction of the wrong size.
    """
    mb = material_boundary(body)
    bs = V.dofmap.index_map_bs
    with collective_errors(body.comm, (ValueError,)):
        s2d = body.numbering.sim_to_dof(V)
        sel = mb.select(where, facets)
        pts, wq, bary = mb.quadrature(sel)
        m, q, gdim = pts.shape
        t = _values(value, pts.reshape(m * q, gdim), bs).reshape(m, q, bs)
        # per face vertex: sum_q w_q lambda_i(x_q) t(x_q)
        g = np.einsum("mq,qp,mqb->mpb", wq, bary, t)
        G = np.zeros((mb.x.shape[0], bs))
        np.add.at(G, mb.faces[sel].ravel(), g.reshape(-1, bs))
    Wc = mb.W.tocoo()
    nb = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
    col = s2d[Wc.col]
    ok = col >= 0
    Wd = sp.csr_matrix((Wc.data[ok], (Wc.row[ok], col[ok])), shape=(mb.W.shape[0], nb))
    f = dolfinx.fem.Function(V, name="traction_load")
    f.x.array[:] = np.asarray(Wd.T @ G).ravel()
    _compat.scatter_reverse_add(f)
    f.x.scatter_forward()
    return f


def boundary_integral(
    body, value: Callable | float = 1.0, where: Callable | None = None, facets=None
) -> float:
    """``int_{Gamma_mat ∩ where} g(X) dA`` over the material boundary (collective, the
    same on every rank): exact for ``g`` of degree 2 or less in the rest position.

    Args:
        value: a constant, or a callable ``X (n, gdim) -> (n,)``.
        where: dolfinx locator of the parent facets (None: the whole boundary).
        facets: local facets of ``body.mesh`` to restrict to (None: all).
    """
    mb = material_boundary(body)
    sel = mb.select(where, facets)
    pts, wq, _ = mb.quadrature(sel)
    m, q, gdim = pts.shape
    g = _values(value, pts.reshape(m * q, gdim), 1).reshape(m, q)
    return float(body.comm.allreduce(float((wq * g).sum()), op=MPI.SUM))


def material_area(body, where: Callable | None = None, facets=None) -> float:
    """Area (length in 2D) of the material boundary on the parent facets ``where``
    selects and the local ``facets`` of ``body.mesh`` (None: no restriction; collective,
    the same on every rank)."""
    mb = material_boundary(body)
    a = float(mb.face_areas()[mb.select(where, facets)].sum())
    return float(body.comm.allreduce(a, op=MPI.SUM))


def material_facet_tags(body) -> dolfinx.mesh.MeshTags:
    """Meshtags of the exterior facets of ``body.mesh`` that hold material (rank-local,
    no communication).

    Facets on the parent's boundary whose replica's material covers them get
    :data:`FULL`, those partly covered :data:`PARTIAL`; void facets (and the facets
    along cuts) are not tagged. ``ufl.ds(FULL)`` with these tags is exact; for a load
    on partly material facets use :func:`traction_load`.
    """
    mb = material_boundary(body)
    msh = body.mesh
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    area = mb.face_areas()
    facets, inv = np.unique(mb.face_facet, return_inverse=True)
    mat = np.bincount(np.ravel(inv), weights=area, minlength=len(facets))
    # area of each whole facet, from its parent facet's vertices
    first = np.zeros(len(facets), dtype=np.int64)
    first[np.ravel(inv)[::-1]] = np.arange(len(inv))[::-1]
    fx = mb.parent_x[mb.face_parent_vertices[first]]
    if fx.shape[1] == 2:
        whole = np.linalg.norm(fx[:, 1] - fx[:, 0], axis=1)
    else:
        whole = 0.5 * np.linalg.norm(np.cross(fx[:, 1] - fx[:, 0], fx[:, 2] - fx[:, 0]), axis=1)
    vals = np.where(mat >= whole * (1 - 1e-10), FULL, PARTIAL).astype(np.int32)
    return dolfinx.mesh.meshtags(msh, tdim - 1, facets.astype(np.int32), vals)
