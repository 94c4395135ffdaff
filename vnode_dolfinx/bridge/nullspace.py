"""Rigid body modes of P1 elasticity, of a whole space or of single fragments.

Two uses, one construction: the rigid modes of the whole body are the near-nullspace
that GAMG needs to coarsen elasticity well; the rigid modes of each fragment that no
grip holds are the exact null space of a quasi-static stiffness (a free fragment can
translate and rotate at no cost). The modes live on the owned dofs of a blocked P1
vector space (dolfinx local numbering, block size ``gdim``): translations, then
rotations about the coordinate axes, orthonormal in the Euclidean inner product
(collective modified Gram-Schmidt).

The linear solver set-up shared by the quasi-static solve and the implicit dynamics
(:func:`elasticity_ksp`) lives here too, so that both build the same CG + GAMG (or
MUMPS) with the same options.
"""

from __future__ import annotations

import itertools

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt

import dolfinx.fem

from vnode_dolfinx import _compat

__all__ = [
    "dof_fragments",
    "elasticity_ksp",
    "fragment_rigid_modes",
    "free_fragments",
    "rigid_body_modes",
]

_count = itertools.count()


def _rotations(bs: int) -> list[tuple[int, int]]:
    return [(0, 1)] if bs == 2 else [(0, 1), (1, 2), (2, 0)]


def _owned_vector(V: dolfinx.fem.FunctionSpace, values: npt.NDArray[np.float64]) -> PETSc.Vec:
    im, bs = V.dofmap.index_map, V.dofmap.index_map_bs
    n = im.size_local
    vec = PETSc.Vec().createMPI((n * bs, im.size_global * bs), bsize=bs, comm=V.mesh.comm)
    vec.array[:] = values.ravel()
    return vec


def rigid_body_modes(V: dolfinx.fem.FunctionSpace) -> list[PETSc.Vec]:
    """Orthonormal rigid body modes of a P1 vector space (owned dofs; collective).

    Args:
        V: Blocked P1 space with block size ``gdim`` (2 or 3).

    Returns:
        3 (2D) or 6 (3D) PETSc vectors, orthonormal in the Euclidean inner product:
        translations, then rotations about the coordinate axes through the origin.
        The caller destroys them.
    """
    bs = V.dofmap.index_map_bs
    n_owned = V.dofmap.index_map.size_local
    x = V.tabulate_dof_coordinates()[:n_owned]
    modes = []
    for d in range(bs):
        m = np.zeros((n_owned, bs))
        m[:, d] = 1.0
        modes.append(m)
    for i, j in _rotations(bs):
        m = np.zeros((n_owned, bs))
        m[:, i] = -x[:, j]
        m[:, j] = x[:, i]
        modes.append(m)
    vecs = [_owned_vector(V, m) for m in modes]
    for i, v in enumerate(vecs):  # modified Gram-Schmidt (collective dots)
        for w in vecs[:i]:
            v.axpy(-v.dot(w), w)
        v.scale(1.0 / v.norm())
    return vecs


def dof_fragments(
    V: dolfinx.fem.FunctionSpace, cell_labels: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    """Fragment of every local dof block, from the fragment of every local cell.

    Args:
        V: Blocked P1 space.
        cell_labels: ``(num_local_cells,)`` fragment label per local dolfinx cell
            (owned and ghost), e.g. ``CutBody.fragment_labels()[0]``.

    Returns:
        ``(num_local_dof_blocks,)`` label of each dof block (owned and ghost); -1 for
        a block in no local cell.
    """
    dofs = _compat.dofmap_array(V)
    im = V.dofmap.index_map
    out = np.full(im.size_local + im.num_ghosts, -1, dtype=np.int64)
    out[dofs.ravel()] = np.repeat(np.asarray(cell_labels, dtype=np.int64), dofs.shape[1])
    return out


def free_fragments(
    dof_fragment: npt.NDArray[np.int64],
    held: npt.NDArray[np.bool_],
    num_fragments: int,
    comm: MPI.Comm,
) -> npt.NDArray[np.int64]:
    """The fragments with no held dof on any rank (collective).

    Args:
        dof_fragment: ``(num_local_dof_blocks,)`` from :func:`dof_fragments`.
        held: ``(num_local_dof_blocks,)`` True where a grip holds some component.
        num_fragments: global number of fragments.
        comm: the body's communicator.

    Returns:
        ``(num_free,)`` sorted global fragment labels, equal on all ranks.
    """
    held_frag = np.zeros(num_fragments, dtype=np.int64)
    held_frag[dof_fragment[np.asarray(held, dtype=bool)]] = 1
    held_frag = comm.allreduce(held_frag, op=MPI.SUM) > 0
    return np.flatnonzero(~held_frag)


def fragment_rigid_modes(
    V: dolfinx.fem.FunctionSpace,
    dof_fragment: npt.NDArray[np.int64],
    fragments: npt.ArrayLike,
    comm: MPI.Comm,
) -> list[PETSc.Vec]:
    """Orthonormal rigid modes of the given fragments (owned dofs; collective).

    Rotations are taken about each fragment's dof centroid (better conditioned than
    about the origin); modes are orthonormalised within each fragment (fragments are
    disjoint, so the whole set is orthonormal). A mode with no extent (a fragment of
    one node has no rotations) is dropped.

    Args:
        V: Blocked P1 space.
        dof_fragment: ``(num_local_dof_blocks,)`` from :func:`dof_fragments`.
        fragments: ``(num_free,)`` global fragment labels (the same on all ranks).
        comm: the body's communicator.

    Returns:
        Up to 3 (2D) or 6 (3D) vectors per fragment; the caller destroys them.
    """
    fragments = np.asarray(fragments, dtype=np.int64)
    if len(fragments) == 0:
        return []
    bs = V.dofmap.index_map_bs
    n = V.dofmap.index_map.size_local
    x = V.tabulate_dof_coordinates()[:n]
    fr = dof_fragment[:n]
    vecs = []
    for f in fragments:
        m = fr == f
        cols = []
        for d in range(bs):
            c = np.zeros((n, bs))
            c[m, d] = 1.0
            cols.append(c)
        cnt = comm.allreduce(int(m.sum()), op=MPI.SUM)
        cen = comm.allreduce(x[m].sum(axis=0), op=MPI.SUM) / max(cnt, 1)
        xc = x - cen
        for i, j in _rotations(bs):
            c = np.zeros((n, bs))
            c[m, i] = -xc[m, j]
            c[m, j] = xc[m, i]
            cols.append(c)
        group = []
        for c in cols:
            vec = _owned_vector(V, c)
            for u in group:
                vec.axpy(-vec.dot(u), u)
            nv = vec.norm()
            if nv > 1e-12:
                vec.scale(1.0 / nv)
                group.append(vec)
            else:
                vec.destroy()
        vecs.extend(group)
    return vecs


def elasticity_ksp(
    comm: MPI.Comm,
    pc: str = "gamg",
    *,
    rtol: float = 1e-10,
    atol: float = 0.0,
    max_it: int = 1000,
    singular: bool = False,
    name: str = "elasticity",
) -> PETSc.KSP:
    """The Krylov solver of an elasticity system (collective).

    Args:
        comm: communicator of the matrix.
        pc: ``"gamg"`` (CG + smoothed-aggregation AMG, Chebyshev/Jacobi smoothing;
            give the matrix :func:`rigid_body_modes` as near-nullspace), ``"hypre"``
            (CG + BoomerAMG), ``"jacobi"`` (CG + Jacobi) or ``"lu"`` (MUMPS).
        rtol, atol, max_it: CG tolerances and iteration limit (ignored by ``"lu"``).
        singular: the matrix has a null space (free fragments): GAMG's coarse solve
            becomes an SVD, MUMPS detects null pivots.
        name: stem of the options prefix (``vnode_<name>_<k>_``, ``k`` unique), so
            that users can tune the solver from the PETSc options database.

    Returns:
        The KSP, set from options; the caller sets its operators and destroys it.

    Raises:
        ValueError: for an unknown ``pc``.
    """
    if pc == "lu":
        settings = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        if singular:
            settings.update({"mat_mumps_icntl_24": 1, "mat_mumps_icntl_25": 0})
    elif pc in ("gamg", "hypre", "jacobi"):
        settings = {"ksp_type": "cg", "ksp_rtol": rtol, "ksp_atol": atol, "ksp_max_it": max_it}
        if pc == "gamg":
            settings.update(
                {
                    "pc_type": "gamg",
                    "pc_gamg_type": "agg",
                    "mg_levels_ksp_type": "chebyshev",
                    "mg_levels_pc_type": "jacobi",
                }
            )
            if singular:
                settings.update({"mg_coarse_pc_type": "svd", "mg_coarse_sub_pc_type": "svd"})
        elif pc == "hypre":
            settings.update({"pc_type": "hypre", "pc_hypre_type": "boomeramg"})
        else:
            settings["pc_type"] = "jacobi"
    else:
        raise ValueError(f"pc must be 'gamg', 'hypre', 'jacobi' or 'lu', got {pc!r}")
    ksp = PETSc.KSP().create(comm)
    prefix = f"vnode_{name}_{next(_count)}_"
    ksp.setOptionsPrefix(prefix)
    opts = PETSc.Options()
    for key, val in settings.items():
        opts[prefix + key] = val
    ksp.setFromOptions()
    for key in settings:
        del opts[prefix + key]
    return ksp
