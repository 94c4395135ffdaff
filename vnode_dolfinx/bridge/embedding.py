"""The embedded material surface on a function space: ``x_surf = W x_blocks``.

The material surface of a cut body (:func:`vnode_dolfinx.core.material_surface`) maps
sim nodes to surface vertices with a sparse ``W (num_surface_vertices,
num_sim_nodes)`` (DESIGN.md section 4). On a P1 space ``V`` of the simulation mesh
the same map acts on dof blocks: :func:`embedded_node_map` renumbers its columns by
:meth:`~vnode_dolfinx.bridge.numbering.Numbering.sim_to_dof`, and
:class:`EmbeddedNodes` keeps the surface positions and velocities of a state on ``V``.

Numbering: surface vertices are this rank's (those of ``body.surface()``); the faces
are those of owned replicas; columns are the local dof blocks of ``V`` (owned, then
ghosts).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

import dolfinx.fem

__all__ = ["EmbeddedNodes", "embedded_node_map"]


def embedded_node_map(body, V: dolfinx.fem.FunctionSpace) -> tuple[sp.csr_matrix, np.ndarray]:
    """The surface map on the dof blocks of a P1 space ``V`` on ``body.mesh``.

    Args:
        body: the :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        V: a P1 space (scalar or vector) on ``body.mesh``.

    Returns:
        ``(W, faces)``: ``W`` CSR ``(num_surface_vertices, num_local_blocks)``, each row
        the weights of a surface vertex's parents (sum 1; entries on sim nodes no local
        cell holds are dropped: no owned face uses those vertices); ``faces``
        ``(num_faces, 3|2)`` the surface faces of owned replicas (rows of ``W``).
    """
    surf, keep = body.surface()
    s2d = body.numbering.sim_to_dof(V)
    W = surf.W.tocoo()
    col = s2d[W.col]
    ok = col >= 0
    im = V.dofmap.index_map
    nb = im.size_local + im.num_ghosts
    Wd = sp.csr_matrix((W.data[ok], (W.row[ok], col[ok])), shape=(W.shape[0], nb))
    return Wd, surf.faces[keep]


class EmbeddedNodes:
    """Embedded material surface vertices ``x_surf = W (X + u)``, ``v_surf = W v`` of a
    state on a P1 vector space (this rank's faces).

    Args:
        body: the cut body.
        V: the P1 vector space of the state (on ``body.mesh``).

    Attributes:
        W: ``(num_surface_vertices, num_local_blocks)`` CSR (:func:`embedded_node_map`).
        faces: ``(num_faces, 2|3)`` surface faces of owned replicas (surface numbering).
        X: ``(num_local_blocks, gdim)`` rest positions of the dof blocks.
        x, v: ``(num_surface_vertices, gdim)`` positions and velocities of the last
            :meth:`update` (None before the first).
    """

    def __init__(self, body, V: dolfinx.fem.FunctionSpace):
        self.body = body
        self.x = None
        self.v = None
        self.rebuild(V)

    def rebuild(self, V: dolfinx.fem.FunctionSpace) -> None:
        """Build ``W`` and ``faces`` again for ``V`` on the current ``body.mesh`` (after a
        topology change); :meth:`update` then gives the new positions."""
        self.V = V
        gdim = V.mesh.geometry.dim
        self.X = V.tabulate_dof_coordinates()[:, :gdim].copy()
        self.W, self.faces = embedded_node_map(self.body, V)

    def update(self, u: npt.ArrayLike, v: npt.ArrayLike) -> None:
        """Surface positions and velocities of the state ``u``, ``v`` ``(num_local_blocks,
        gdim)``."""
        self.x = self.W @ (self.X + np.asarray(u))
        self.v = self.W @ np.asarray(v)
