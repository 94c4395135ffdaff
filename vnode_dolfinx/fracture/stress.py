"""Cauchy stress per parent cell from a displacement on a cut body's simulation mesh.

What a quasi-static (or any small-strain) driver feeds to
:func:`~vnode_dolfinx.fracture.body.fracture_body_step`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from .. import _compat
from ..physics import lame_parameters

__all__ = ["small_strain_parent_stress", "replicas_to_parent"]


def replicas_to_parent(body, values: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Per owned simulation cell values combined per local parent cell, weighted by
    the replicas' material volume fractions (not collective).

    Args:
        body: the :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        values: ``(num_owned_sim_cells, ...)`` (rows in ``body.mesh`` local cell order;
            extra rows beyond the owned cells are ignored).

    Returns:
        ``(num_local_parent_cells, ...)`` in ``body.local`` numbering; rows of parent
        cells without an owned replica here (ghosts) are zero.
    """
    msh = body.mesh
    nloc = msh.topology.index_map(msh.topology.dim).size_local
    v = np.asarray(values, dtype=np.float64)
    if v.shape[0] < nloc:
        raise ValueError(f"values: need a row per owned simulation cell ({nloc}), got {v.shape[0]}")
    tail = v.shape[1:]
    flat = v[:nloc].reshape(nloc, -1)
    rep = body.cell_replica[:nloc]
    par = body.topology.cell_parent[rep]
    w = body.topology.volume_fraction[rep]
    npc = body.local.parent.num_cells
    R = sp.csr_matrix((w, (par, np.arange(nloc))), shape=(npc, nloc))
    acc = R @ flat
    ws = np.bincount(par, weights=w, minlength=npc)
    return (acc / np.where(ws > 0, ws, 1.0)[:, None]).reshape((npc, *tail))


def small_strain_parent_stress(
    body, u, E: float, nu: float, plane_stress: bool = False
) -> npt.NDArray[np.float64]:
    """Linear elastic stress per local parent cell (not collective).

    The stress ``2 mu eps(u) + lambda tr(eps(u)) I`` of each owned simulation cell (P1
    ``u``: constant per cell) is averaged over the replicas of its parent cell,
    weighted by their material volume fractions.

    Args:
        body: the :class:`~vnode_dolfinx.bridge.cutbody.CutBody` (volume cells:
            triangles in 2D or tetrahedra).
        u: P1 vector displacement on ``body.mesh`` (e.g. ``solve_quasistatic(...).u``).
        E, nu: Young's modulus [Pa] and Poisson's ratio (2D: plane strain unless
            ``plane_stress``).

    Returns:
        ``(num_local_parent_cells, gdim, gdim)`` in ``body.local`` numbering; rows of
        cells without an owned replica on this rank (ghosts) are zero.
    """
    mu, lam = (float(p) for p in lame_parameters(E, nu, plane_stress))
    msh = body.mesh
    gdim, tdim = msh.geometry.dim, msh.topology.dim
    if tdim != gdim:
        raise ValueError("body: small_strain_parent_stress needs volume cells (tdim == gdim)")
    nloc = msh.topology.index_map(tdim).size_local
    X = msh.geometry.x[_compat.geometry_dofmap(msh)[:nloc]][:, :, :gdim]
    dm = _compat.dofmap_array(u.function_space)[:nloc]
    U = u.x.array.reshape(-1, gdim)[dm]  # (nc, k, gdim)
    J = np.swapaxes(X[:, 1:] - X[:, :1], 1, 2)
    dU = np.swapaxes(U[:, 1:] - U[:, :1], 1, 2)
    G = dU @ np.linalg.inv(J)
    eps = 0.5 * (G + np.swapaxes(G, 1, 2))
    sig = 2 * mu * eps + lam * np.trace(eps, axis1=1, axis2=2)[:, None, None] * np.eye(gdim)
    return replicas_to_parent(body, sig)
