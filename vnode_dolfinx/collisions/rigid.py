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
4. final passes remove what the kept parents left: the least-norm correction solved on
   the parents that may move (``exact=True``: the kept real parents stay put), and, for
   a vertex whose parents are all kept, with every parent free. The surface is then
   outside every obstacle up to the dead band, ``phi >= thickness - tolerance * L``.

Interior and virtual nodes do not collide; they only move as parents of embedded
nodes. Results do not depend on the number of ranks (see :class:`.SurfaceMap`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .obstacles import Obstacle, contact_response
from .surface_map import SurfaceMap, _raise_on_all

__all__ = ["RigidCollider", "RigidStats"]


@dataclass
class RigidStats:
    """What the last call did (global counts, equal on all ranks).

    Attributes:
        passes: collision passes run (stage 1 + 2 each).
        real_hits, embedded_hits: vertex contacts found, summed over passes (a vertex
            held by several ranks counts on each).
        final_pass: the pass without keep-boundary-parents was needed.
        min_phi: smallest ``phi - thickness`` over the surface and obstacles after the call.
    """

    passes: int = 0
    real_hits: int = 0
    embedded_hits: int = 0
    final_pass: bool = False
    min_phi: float = np.inf
    history: list = field(default_factory=list)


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
        iterations: passes of stage 1 + 2 before the final pass.
        tolerance: relative dead band of the contacts: penetrations below
            ``tolerance * L`` (``L`` the diagonal of the surface's bounding box) and
            approach speeds below ``tolerance * v_max`` (the largest surface speed) are
            not corrected, so round-off never decides a contact (:func:`.contact_response`).
    """

    def __init__(
        self,
        obstacles: Sequence[Obstacle] | Obstacle,
        friction: float = 0.3,
        restitution: float = 0.0,
        thickness: float = 0.0,
        keep_boundary_parents: bool = True,
        iterations: int = 3,
        tolerance: float = 1e-9,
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
        self.obstacles = obs
        self.friction = float(friction)
        self.restitution = float(restitution)
        self.thickness = float(thickness)
        self.keep_boundary_parents = bool(keep_boundary_parents)
        self.iterations = int(iterations)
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
            self._map = SurfaceMap.from_system(sys)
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
            res = contact_response(
                o,
                x3,
                v3,
                t,
                thickness=self.thickness,
                friction=self.friction,
                restitution=self.restitution,
                tol_x=self._tol[0],
                tol_v=self._tol[1],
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

    def _dead_bands(self, smap: SurfaceMap, x, v) -> tuple[float, float]:
        xs, vs = smap.positions(x), smap.velocities(v)
        d = xs.shape[1]
        lo = xs.min(axis=0) if len(xs) else np.full(d, np.inf)
        hi = xs.max(axis=0) if len(xs) else np.full(d, -np.inf)
        vmax = float(np.linalg.norm(vs, axis=1).max()) if len(vs) else 0.0
        parts = smap.comm.allgather((lo, hi, vmax))
        lo = np.min([p[0] for p in parts], axis=0)
        hi = np.max([p[1] for p in parts], axis=0)
        size = float(np.linalg.norm(hi - lo)) if np.isfinite(lo).all() else 0.0
        vmax = max(p[2] for p in parts)
        return self.tolerance * size, self.tolerance * vmax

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
        x, v = smap.check_all((x, "positions"), (v, "velocities"))
        x, v = x.copy(), v.copy()
        d = x.shape[1]
        err = None
        if d not in (2, 3) or v.shape != x.shape:
            err = ValueError(
                f"positions and velocities must be (num_blocks, 2|3) alike, got "
                f"{x.shape} and {v.shape}"
            )
        _raise_on_all(smap.comm, err)
        real = np.flatnonzero(smap.is_real)
        emb = np.flatnonzero(~smap.is_real)
        self._tol = self._dead_bands(smap, x, v)
        collided = np.zeros(smap.num_vertices, dtype=bool)
        st = RigidStats()
        for _ in range(self.iterations):
            st.passes += 1
            moved = False
            for rows, keep, name in (
                (real, False, "real"),
                (emb, self.keep_boundary_parents, "embedded"),
            ):
                xs, vs = smap.positions(x), smap.velocities(v)
                dxv, hit = self._contact(xs, vs, t, rows)
                collided |= hit
                n_hit = int(sum(smap.comm.allgather(int(hit.sum()))))
                if name == "real":
                    st.real_hits += n_hit
                else:
                    st.embedded_hits += n_hit
                if n_hit == 0:
                    continue
                moved = True
                dp = smap.to_parents(
                    dxv, "least_norm", collided=collided, keep_boundary_parents=keep
                )
                x += dp[:, :d]
                v += dp[:, d:]
            if not moved:
                break
        # final passes: what the kept parents left, solved on the other parents (exact),
        # then, if a vertex has no other parent to move, with every parent free
        everything = np.arange(smap.num_vertices)
        for keep in ((True, True) if self.keep_boundary_parents else ()) + (False, False):
            xs, vs = smap.positions(x), smap.velocities(v)
            dxv, hit = self._contact(xs, vs, t, everything)
            if not _any(smap, hit):
                break
            st.final_pass = True
            collided |= hit
            dp = smap.to_parents(
                dxv, "least_norm", collided=collided, keep_boundary_parents=keep, exact=True
            )
            x += dp[:, :d]
            v += dp[:, d:]
        st.min_phi = self.min_phi(smap, x, t)
        self.stats = st
        return x, v


def _any(smap: SurfaceMap, flag: npt.NDArray[np.bool_]) -> bool:
    return bool(any(smap.comm.allgather(bool(np.any(flag)))))
