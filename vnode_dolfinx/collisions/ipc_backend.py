"""Optional backend on the ipctk package (IPC Toolkit): barrier contact of the material
surface, with the surface map as ipctk's displacement map.

The embedded material surface has vertices ``x_surf = W @ x_sim``: every surface
vertex is a fixed linear combination of simulation nodes (DESIGN.md section 4).
:class:`IPCBackend` builds ``ipctk.CollisionMesh(W @ rest_sim, edges, faces,
displacement_map=W)``, so that everything ipctk computes on the surface maps back to
the simulation nodes by the chain rule (``W^T g`` for gradients, ``W3^T H W3`` for
Hessians, ``W3 = W (x) I_3``):

- :meth:`IPCBackend.collision_free_step`: the largest ``alpha`` in ``[0, 1]`` such that
  the linear motion from ``x0`` to ``x0 + alpha (x1 - x0)`` has no contact (ipctk's
  conservative CCD line search, its intersection-free guarantee);
- :meth:`IPCBackend.barrier_potential`, :meth:`~IPCBackend.barrier_gradient`,
  :meth:`~IPCBackend.barrier_hessian`: the IPC log barrier with activation distance
  ``dhat`` on the simulation dofs;
- :meth:`IPCBackend.min_distance` and :meth:`IPCBackend.has_intersections`.

:func:`ipc_vertex_face` and :func:`ipc_edge_edge` run ipctk's Tight-Inclusion CCD
over query arrays of the shape :mod:`.ccd` takes (one query per call: ipctk's API),
for side-by-side comparisons with our narrow phase.

ipctk is optional (``pip install ipctk``, the ``ipc`` extra; ``scripts/setup*.sh``
install it): this module imports without it, and everything that needs it raises
``ImportError`` with the install command. The backend works on the arrays it is given
(one process): under MPI give it the gathered global surface (the same on every rank)
or a rank's own surface.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from vnode_dolfinx._lazy import optional

from .broadphase import check_faces, surface_edges
from .ccd import CCDResult, check_queries

__all__ = [
    "IPCBackend",
    "ipc_edge_edge",
    "ipc_vertex_face",
    "ipctk_available",
    "ipctk_python",
    "ipctk_version",
]

_INSTALL = "pip install ipctk (or: pip install 'vnode_dolfinx[ipc]')"


def _ipctk():
    """The ipctk module, or ``ImportError`` telling how to install it."""
    return optional("ipctk", needed_for="the ipctk backend", install=_INSTALL)


def ipctk_available() -> bool:
    """Whether ipctk imports in this interpreter."""
    try:
        _ipctk()
    except ImportError:
        return False
    return True


def ipctk_version() -> str | None:
    """ipctk's version string, or ``None`` when it is not importable."""
    if not ipctk_available():
        return None
    return str(getattr(_ipctk(), "__version__", "?"))


def ipctk_python(candidate: str | None = None) -> str | None:
    """An interpreter that can import ipctk (for benchmarks run elsewhere), or ``None``.

    Tries this interpreter, then ``candidate``, then ``$VNODE_IPCTK_PYTHON``.
    """
    if ipctk_available():
        return sys.executable
    for cand in (candidate, os.environ.get("VNODE_IPCTK_PYTHON")):
        if cand and Path(cand).exists():
            ok = subprocess.run([cand, "-c", "import ipctk"], capture_output=True)
            if ok.returncode == 0:
                return cand
    return None


def _f64(a) -> npt.NDArray[np.float64]:
    return np.asfortranarray(a, dtype=np.float64)


class IPCBackend:
    """IPC barrier contact and collision-free steps of a surface ``x_surf = W @ x_sim``.

    Args:
        rest_positions_sim: Rest positions of the simulation nodes, ``(num_sim, 3)``.
        faces: Surface triangles in surface-vertex numbering, ``(num_faces, 3)``.
        W: Surface map, sparse ``(num_surface_vertices, num_sim)``.
        dhat: Barrier activation distance (> 0).
        stiffness: Barrier stiffness ``kappa`` (> 0): the potential is
            ``kappa * sum b(d)`` over the active pairs.
        tolerance: Tight-Inclusion tolerance of the CCD of :meth:`collision_free_step`.
        max_iterations: Its iteration budget per query; an exhausted query gives a
            smaller (still collision-free) step. Parallel edges passing each other
            need many iterations: 10^6 took 20 s on two 4 x 4 sheets, 10^4 0.16 s.

    Raises:
        ValueError: On a surface map of the wrong shape, bad faces, NaN or infinite
            positions, or non-positive ``dhat`` / ``stiffness``, before anything is
            built.
        ImportError: If ipctk is not installed.
    """

    def __init__(
        self,
        rest_positions_sim: npt.ArrayLike,
        faces: npt.ArrayLike,
        W: sp.spmatrix,
        dhat: float = 1e-3,
        *,
        stiffness: float = 1.0,
        tolerance: float = 1e-6,
        max_iterations: int = 10_000,
    ):
        rest = np.asarray(rest_positions_sim, dtype=np.float64)
        if rest.ndim != 2 or rest.shape[1] != 3:
            raise ValueError(
                f"IPCBackend: rest_positions_sim must have shape (num_sim, 3), got {rest.shape}"
            )
        if not sp.issparse(W) or W.ndim != 2:
            raise ValueError(
                "IPCBackend: W must be a scipy sparse matrix (num_surface_vertices, num_sim),"
                f" got {type(W).__name__}"
            )
        if W.shape[1] != rest.shape[0]:
            raise ValueError(
                f"IPCBackend: W has {W.shape[1]} columns but there are {rest.shape[0]} "
                "simulation nodes (rest_positions_sim rows)"
            )
        for name, val in (("dhat", dhat), ("stiffness", stiffness), ("tolerance", tolerance)):
            if not (np.isfinite(val) and val > 0.0):
                raise ValueError(f"IPCBackend: {name} must be finite and > 0, got {val}")
        W = sp.csr_matrix(W, dtype=np.float64)
        if not np.isfinite(W.data).all():
            raise ValueError("IPCBackend: W has NaN or infinite weights")
        f = check_faces(faces, W.shape[0], "IPCBackend")
        self._check_x(rest, "rest_positions_sim")
        ipctk = _ipctk()
        self.W = W
        self.faces = f
        self.edges = surface_edges(f)
        self.dhat = float(dhat)
        self.num_sim = rest.shape[0]
        self.mesh = ipctk.CollisionMesh(
            _f64(W @ rest),
            np.asfortranarray(self.edges, dtype=np.int32),
            np.asfortranarray(f, dtype=np.int32),
            displacement_map=sp.csc_matrix(W),
        )
        self.potential = ipctk.BarrierPotential(self.dhat, float(stiffness))
        self._ccd = ipctk.TightInclusionCCD(
            tolerance=float(tolerance), max_iterations=int(max_iterations)
        )

    @classmethod
    def from_surface_map(cls, smap, rest_blocks: npt.ArrayLike, **kwargs) -> IPCBackend:
        """A backend on a :class:`.SurfaceMap` (its local faces and ``W``).

        Args:
            smap: The surface map.
            rest_blocks: Rest positions of its dof blocks, ``(num_blocks, 3)``.
            kwargs: As for :class:`IPCBackend`.
        """
        return cls(rest_blocks, smap.faces, smap.W, **kwargs)

    # ------------------------------------------------------------------ helpers
    def _check_x(self, x, name: str) -> npt.NDArray[np.float64]:
        a = np.asarray(x, dtype=np.float64)
        n = getattr(self, "num_sim", a.shape[0] if a.ndim else 0)
        if a.shape != (n, 3):
            raise ValueError(f"IPCBackend: {name} must have shape ({n}, 3), got {a.shape}")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise ValueError(
                f"IPCBackend: {name} has NaN or infinite coordinates at {int(bad.sum())} "
                f"nodes (first: node {int(np.flatnonzero(bad)[0])})"
            )
        return a

    def surface_positions(self, x_sim: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Surface vertex positions ``W @ x_sim``, shape ``(num_surface_vertices, 3)``."""
        return np.asarray(self.W @ self._check_x(x_sim, "x_sim"))

    def _collisions(self, xs: npt.NDArray[np.float64]):
        ipctk = _ipctk()
        col = ipctk.NormalCollisions()
        col.build(self.mesh, _f64(xs), self.dhat)
        return col

    # ------------------------------------------------------------------ contact
    def collision_free_step(self, x0_sim: npt.ArrayLike, x1_sim: npt.ArrayLike) -> float:
        """Largest collision-free fraction of the linear step from ``x0`` to ``x1``.

        Args:
            x0_sim: Simulation node positions at the start, ``(num_sim, 3)``; the
                surface must be intersection free there.
            x1_sim: Positions at the end of the full step.

        Returns:
            ``alpha`` in ``[0, 1]``: the surface moving from ``W x0`` to ``W (x0 +
            alpha (x1 - x0))`` has no contact (ipctk's conservative step).
        """
        a = self.surface_positions(x0_sim)
        b = np.asarray(self.W @ self._check_x(x1_sim, "x1_sim"))
        ipctk = _ipctk()
        return float(
            ipctk.compute_collision_free_stepsize(
                self.mesh, _f64(a), _f64(b), narrow_phase_ccd=self._ccd
            )
        )

    def barrier_potential(self, x_sim: npt.ArrayLike) -> float:
        """The IPC barrier energy of the surface at ``W @ x_sim`` (0 beyond ``dhat``)."""
        xs = self.surface_positions(x_sim)
        return float(self.potential(self._collisions(xs), self.mesh, _f64(xs)))

    def barrier_gradient(self, x_sim: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Gradient of :meth:`barrier_potential` on the sim nodes, ``(num_sim, 3)``.

        ipctk's surface gradient ``g`` mapped by the displacement map: ``W^T g``.
        """
        xs = self.surface_positions(x_sim)
        g = self.potential.gradient(self._collisions(xs), self.mesh, _f64(xs))
        return np.asarray(self.mesh.to_full_dof(g)).reshape(self.num_sim, 3)

    def barrier_hessian(self, x_sim: npt.ArrayLike, project_psd: bool = False) -> sp.csr_matrix:
        """Hessian of :meth:`barrier_potential` on the sim dofs, ``(3 num_sim, 3 num_sim)``.

        Dofs are interleaved per node (``x0, y0, z0, x1, ...``).

        Args:
            x_sim: Simulation node positions, ``(num_sim, 3)``.
            project_psd: Project each pair's Hessian to positive semi-definite first
                (ipctk's ``PSDProjectionMethod.CLAMP``), as Newton solvers want.
        """
        ipctk = _ipctk()
        xs = self.surface_positions(x_sim)
        method = ipctk.PSDProjectionMethod.CLAMP if project_psd else ipctk.PSDProjectionMethod.NONE
        h = self.potential.hessian(self._collisions(xs), self.mesh, _f64(xs), method)
        return sp.csr_matrix(self.mesh.to_full_dof(h))

    def min_distance(self, x_sim: npt.ArrayLike) -> float:
        """Smallest distance between non-adjacent surface primitives within ``dhat``.

        Returns:
            The distance, or ``inf`` if no two primitives are closer than ``dhat``.
        """
        xs = self.surface_positions(x_sim)
        col = self._collisions(xs)
        if len(col) == 0:
            return float("inf")
        # ipctk works with squared distances
        return float(np.sqrt(col.compute_minimum_distance(self.mesh, _f64(xs))))

    def has_intersections(self, x_sim: npt.ArrayLike) -> bool:
        """Whether the surface at ``W @ x_sim`` intersects itself (ipctk's exact test)."""
        xs = self.surface_positions(x_sim)
        return bool(_ipctk().has_intersections(self.mesh, _f64(xs)))


def _run_ipc_ccd(x0, x1, tolerance, max_iterations, vertex_face):
    name = "ipc_vertex_face" if vertex_face else "ipc_edge_edge"
    a, b = check_queries(x0, x1, tolerance, 0.0, name)
    ipctk = _ipctk()
    c = ipctk.TightInclusionCCD(
        tolerance=float(tolerance), max_iterations=int(max_iterations), conservative_rescaling=1.0
    )
    fn = c.point_triangle_ccd if vertex_face else c.edge_edge_ccd
    hit = np.zeros(a.shape[0], dtype=bool)
    toi = np.full(a.shape[0], np.inf)
    for i in range(a.shape[0]):  # ipctk's API: one query per call
        p, q = a[i], b[i]
        h, t = fn(p[0], p[1], p[2], p[3], q[0], q[1], q[2], q[3])
        hit[i] = h
        if h:
            toi[i] = t
    return CCDResult(hit, toi)


def _ipc_batch(is_vertex_face: bool, name: str, what: str, order: str, ours: str):
    """The batch wrapper of one kind of ipctk CCD query (one body, one docstring)."""

    def batch(
        x0: npt.ArrayLike,
        x1: npt.ArrayLike,
        tolerance: float = 1e-6,
        max_iterations: int = 1_000_000,
    ):
        return _run_ipc_ccd(x0, x1, tolerance, max_iterations, is_vertex_face)

    batch.__name__ = batch.__qualname__ = name
    batch.__doc__ = f"""ipctk's Tight-Inclusion {what} CCD over a batch (as :func:`.ccd.{ours}`).

    Args:
        x0: Positions at ``t = 0``, shape ``(n, 4, 3)``, points ``{order}``.
        x1: Positions at ``t = 1``, same shape.
        tolerance: Tight-Inclusion tolerance.
        max_iterations: Its iteration budget per query.

    Returns:
        ``CCDResult(hit, toi)``, each ``(n,)`` (``toi`` is ipctk's time of impact
        without its conservative rescaling, ``inf`` where there is no hit).
    """
    return batch


ipc_vertex_face = _ipc_batch(
    True, "ipc_vertex_face", "point-triangle", "v, f0, f1, f2", "vertex_face"
)
ipc_edge_edge = _ipc_batch(False, "ipc_edge_edge", "edge-edge", "ea0, ea1, eb0, eb1", "edge_edge")
