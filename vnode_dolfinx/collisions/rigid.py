"""Rigid obstacle collisions of the embedded material surface: the Scene adapter.

Paper section 6.1, per call (between the position and the velocity update of the
paper's Newmark scheme, or after the step of other integrators):

1. the real nodes on the material surface collide with the obstacles (projection to
   ``phi = thickness``, restitution, Coulomb friction; :func:`.contact_response`) and
   take their own corrections;
2. the embedded nodes (and quad centres) are interpolated again and collide; their
   corrections go to their parents with the least-norm map
   (:meth:`.SurfaceMap.to_parents`), and with ``keep_boundary_parents`` a parent that is
   a real surface node is not moved unless it collided itself;
3. the embedded nodes are interpolated again (``W @ x``); steps 1-2 repeat (at most
   ``iterations`` passes) while a surface vertex is inside an obstacle;
4. final passes (at most ``final_passes``) remove what the kept parents left, with
   every parent free, and a last one, if a vertex is still inside, maps the small
   remainders with the joint least-norm solve (``mode="joint"``: exact where several
   embedded nodes share parents), so the surface ends outside every obstacle up to
   the dead band, ``phi >= thickness - tolerance * L`` (:attr:`RigidStats.min_phi`).

The least-norm map moves no parent by more than 1.21 times the largest correction
of its children, so a sliver of material near a real node never throws its virtual
parent far (which would pump energy into the virtual node's mass).

Interior and virtual nodes do not collide; they only move as parents of embedded
nodes. Results do not depend on the number of ranks (see :class:`.SurfaceMap`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._mpi import raise_gathered

from .obstacles import Obstacle, contact_response_unchecked
from .scene_map import system_surface_map
from .surface_map import SurfaceMap

__all__ = ["RigidCollider", "RigidStats"]


@dataclass
class RigidStats:
    """What the last call did (global counts, equal on all ranks).

    Attributes:
        passes: collision passes run (stage 1 + 2 each).
        real_hits, embedded_hits: corrected surface vertices in the two stages, summed
            over passes (global; a vertex held by several ranks counts once).
        final_pass: the pass without keep-boundary-parents was needed.
        min_phi: smallest ``phi - thickness`` over the surface and obstacles after the call
            (with ``report_min_phi``; NaN otherwise).
    """

    passes: int = 0
    real_hits: int = 0
    embedded_hits: int = 0
    final_pass: bool = False
    min_phi: float = np.inf


class RigidCollider:
    """Collides the material surface of a ``Mechanics`` with rigid obstacles.

    Usable as ``Scene(..., obstacles=[RigidCollider([...])])``: it is called as
    ``collider(sys, x, v) -> (x, v)`` with ``(num_local_blocks, gdim)`` arrays. Moving
    obstacles are evaluated at the end of the step (``sys.t_next``, set by the Scene; else
    ``sys.t``). In 2D, obstacles are evaluated in the plane ``z = 0`` (their normals'
    ``z`` component is dropped).

    Args:
        obstacles: :mod:`.obstacles` instances.
        friction: Coulomb coefficient ``mu >= 0``.
        restitution: normal restitution in ``[0, 1]``.
        thickness: collision thickness ``>= 0`` [m] (the surface is kept at
            ``phi >= thickness``).
        keep_boundary_parents: the paper's refinement (default True).
        iterations: passes of stage 1 + 2 (with the refinement).
        final_passes: passes without the refinement, until nothing is inside (0: none,
            the paper's method alone, which may leave embedded nodes partly inside).
        tolerance: relative dead band of the contacts: penetrations below
            ``tolerance * L`` (``L`` the diagonal of the surface's bounding box) and
            approach speeds below ``tolerance * v_max`` (the largest surface speed) are
            not corrected, so round-off never decides a contact (:func:`.contact_response`).
        report_min_phi: compute :attr:`RigidStats.min_phi` after every call (one more
            collective reduction).
    """

    def __init__(
        self,
        obstacles: Sequence[Obstacle] | Obstacle,
        friction: float = 0.3,
        restitution: float = 0.0,
        thickness: float = 0.0,
        keep_boundary_parents: bool = True,
        iterations: int = 3,
        final_passes: int = 4,
        tolerance: float = 1e-9,
        report_min_phi: bool = False,
    ):
        obs = [obstacles] if isinstance(obstacles, Obstacle) else list(obstacles)
        for i, o in enumerate(obs):
            if not isinstance(o, Obstacle):
                raise ValueError(f"obstacle {i} is not an Obstacle ({type(o).__name__})")
        for name, val in (("friction", friction), ("thickness", thickness)):
            if not (np.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")
        if not (np.isfinite(restitution) and 0 <= restitution <= 1):
            raise ValueError(f"restitution must lie in [0, 1], got {restitution!r}")
        if not (np.isfinite(tolerance) and 0 <= tolerance < 1e-3):
            raise ValueError(f"tolerance must lie in [0, 1e-3), got {tolerance!r}")
        if int(iterations) < 1:
            raise ValueError(f"iterations must be at least 1, got {iterations!r}")
        if int(final_passes) < 0:
            raise ValueError(f"final_passes must be >= 0, got {final_passes!r}")
        self.obstacles = obs
        self.friction = float(friction)
        self.restitution = float(restitution)
        self.thickness = float(thickness)
        self.keep_boundary_parents = bool(keep_boundary_parents)
        self.iterations = int(iterations)
        self.final_passes = int(final_passes)
        self.report_min_phi = bool(report_min_phi)
        self.tolerance = float(tolerance)
        self._tol = (0.0, 0.0)
        self.stats = RigidStats()
        self._map: SurfaceMap | None = None
        self._map_key = None

    # ------------------------------------------------------------ scene hook
    def surface_map(self, sys) -> SurfaceMap:
        """The :class:`SurfaceMap` of ``sys`` (rebuilt after a topology change)."""
        emb = sys.embedded
        key = (
            id(getattr(sys, "V", None)),
            id(getattr(emb, "W", None)),
            getattr(sys.body, "epoch", None),
        )
        if self._map is None or self._map_key != key:
            self._map = system_surface_map(sys)
            self._map_key = (
                id(getattr(sys, "V", None)),
                id(getattr(sys.embedded, "W", None)),
                getattr(sys.body, "epoch", None),
            )
        return self._map

    def __call__(self, sys, x: npt.ArrayLike, v: npt.ArrayLike):
        t = float(getattr(sys, "t_next", sys.t))
        return self.apply(self.surface_map(sys), x, v, t)

    # ------------------------------------------------------------ the algorithm
    def _contact(self, xs, vs, t, rows):
        """Sequential over obstacles: corrections ``(n, 2 gdim)`` and hits of ``rows``."""
        d = xs.shape[1]
        x3 = np.zeros((len(rows), 3))
        v3 = np.zeros((len(rows), 3))
        x3[:, :d] = xs[rows]
        v3[:, :d] = vs[rows]
        x0, v0 = x3.copy(), v3.copy()
        hit = np.zeros(len(rows), dtype=bool)
        for o in self.obstacles:
            res = contact_response_unchecked(
                o,
                x3,
                v3,
                t,
                self.thickness,
                self.friction,
                self.restitution,
                8,
                self._tol[0],
                self._tol[1],
            )
            x3 = x3 + res.dx
            v3 = v3 + res.dv
            hit |= res.hit
        out = np.zeros((len(xs), 2 * d))
        out[rows, :d] = (x3 - x0)[:, :d]
        out[rows, d:] = (v3 - v0)[:, :d]
        h = np.zeros(len(xs), dtype=bool)
        h[rows] = hit
        return out, h

    def min_phi(self, smap: SurfaceMap, x_blocks, t: float) -> float:
        """Global ``min(phi) - thickness`` of the surface over all obstacles (collective)."""
        xs = smap.positions(x_blocks)
        x3 = np.zeros((len(xs), 3))
        x3[:, : xs.shape[1]] = xs
        m = np.inf
        for o in self.obstacles:
            if len(x3):
                m = min(m, float(o.phi(x3, t).min()))
        return float(min(smap.comm.allgather(m))) - self.thickness

    def apply(
        self, smap: SurfaceMap, x: npt.ArrayLike, v: npt.ArrayLike, t: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Collide the surface of ``smap`` at time ``t`` (collective).

        Args:
            x, v: ``(num_blocks, gdim)`` positions and velocities of the dof blocks.

        Returns:
            New ``(x, v)`` (copies); :attr:`stats` describes the call.

        Raises:
            ValueError: on every rank, before anything moves, for NaN/inf or wrong shapes.
        """
        err, box = None, None
        try:
            x = smap.check(x, "positions").copy()
            v = smap.check(v, "velocities").copy()
            d = x.shape[1]
            if d not in (2, 3) or v.shape != x.shape:
                raise ValueError(
                    f"positions and velocities must be (num_blocks, 2|3) alike, "
                    f"got {x.shape} and {v.shape}"
                )
            xs, vs = smap.positions(x), smap.velocities(v)
            if len(xs):
                box = (xs.min(axis=0), xs.max(axis=0), float(np.linalg.norm(vs, axis=1).max()))
        except ValueError as e:
            err = e
        parts = smap.comm.allgather((None if err is None else (type(err), str(err)), box))
        raise_gathered(smap.comm, err, [p[0] for p in parts])
        boxes = [p[1] for p in parts if p[1] is not None]
        if boxes:  # dead bands from the size of the whole surface and its largest speed
            size = float(
                np.linalg.norm(
                    np.max([b[1] for b in boxes], axis=0) - np.min([b[0] for b in boxes], axis=0)
                )
            )
            self._tol = (self.tolerance * size, self.tolerance * max(b[2] for b in boxes))
        else:
            self._tol = (0.0, 0.0)
        rblocks = smap.real_surface_blocks  # collided here by every rank that has them
        owned = rblocks < smap.num_owned_blocks
        real_rows = np.flatnonzero(smap.is_real)
        real_row_block = smap.parents[real_rows, 0]
        emb = np.flatnonzero(~smap.is_real)
        collided = np.zeros(smap.num_vertices, dtype=bool)
        block_hit = np.zeros(smap.num_blocks, dtype=bool)
        st = RigidStats()

        def one_pass(keep: bool, mode: str) -> tuple[int, int]:
            # stage 1: real surface nodes, each with its own correction (no exchange)
            dxv, hit = self._contact(x, v, t, rblocks)
            x[:] += dxv[:, :d]
            v[:] += dxv[:, d:]
            block_hit[:] |= hit
            collided[real_rows] |= block_hit[real_row_block]
            n_real_owned = int(hit[rblocks][owned].sum())
            # stage 2: embedded nodes, interpolated again, corrections to their parents
            xs, vs = smap.positions(x), smap.velocities(v)
            dxv, hit = self._contact(xs, vs, t, emb)
            collided[:] |= hit
            dp, n_emb, extras = smap.map_corrections(
                dxv, mode, collided=collided, keep_boundary_parents=keep, extra=n_real_owned
            )
            if n_emb:
                x[:] += dp[:, :d]
                v[:] += dp[:, d:]
            return int(sum(extras)), n_emb

        for _ in range(self.iterations):
            st.passes += 1
            n_real, n_emb = one_pass(self.keep_boundary_parents, "least_norm")
            st.real_hits += n_real
            st.embedded_hits += n_emb
            if not (n_real or n_emb):
                break
        # final passes: what the kept parents left, with every parent free
        if st.real_hits + st.embedded_hits and not (n_real == 0 and n_emb == 0):
            modes = ["least_norm"] * self.final_passes + ["joint"] * (self.final_passes > 0)
            for mode in modes:
                n_real, n_emb = one_pass(False, mode)
                if not (n_real or n_emb):
                    break
                st.final_pass = True
        st.min_phi = self.min_phi(smap, x, t) if self.report_min_phi else np.nan
        self.stats = st
        return x, v
