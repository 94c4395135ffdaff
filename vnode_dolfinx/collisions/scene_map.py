"""The material surface of a mechanical system as collisions see it (composition tier).

The array modules of :mod:`vnode_dolfinx.collisions` (broad phase, CCD, the exact
intersection test, self-collision's ``resolve``, :class:`~.surface_map.SurfaceMap`)
take positions, the embedding map ``W``, faces and keys only. This module is the one
place that reads a dynamics system (a :class:`~vnode_dolfinx.dynamics.Mechanics` or
:class:`~vnode_dolfinx.shells.ShellMechanics`, duck typed): its embedded surface
(``sys.embedded_nodes()``, a :class:`~vnode_dolfinx.bridge.embedding.EmbeddedNodes`),
its dof blocks' rank-independent keys (``sys.block_keys()``) and its owned block count.
The scene adapters (:class:`~.rigid.RigidCollider`, :class:`~.self_scene.SelfCollider`)
build their maps through it.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from vnode_dolfinx._mpi import collective_errors

from .surface_map import SurfaceMap

__all__ = ["system_surface_map"]


def system_surface_map(sys) -> SurfaceMap:
    """This rank's :class:`SurfaceMap` of a dynamics system (collective).

    Uses ``sys.embedded_nodes()`` (created on first use and kept up to date by the
    system), keeps the vertices of the faces of owned replicas, and keys blocks with
    ``sys.block_keys()``.

    Raises:
        ValueError: on every rank, if ``W`` does not have one column per dof block
            (a stale surface after a topology change) or is not an interpolation.
    """
    emb = sys.embedded_nodes()
    comm = sys.body.comm
    nb = len(sys.kin.X)
    W = emb.W
    with collective_errors(comm, (ValueError,)):
        if W.shape[1] != nb:
            raise ValueError(
                f"the surface map W has shape {W.shape} but the system has {nb} "
                "dof blocks (rebuild sys.embedded after a topology change)"
            )
    faces = np.asarray(emb.faces, dtype=np.int64)
    used, inv = np.unique(faces, return_inverse=True)
    smap = SurfaceMap(sp.csr_matrix(W)[used], inv.reshape(faces.shape), sys.block_keys(), comm)
    smap.num_owned_blocks = int(sys.n_owned)
    return smap
