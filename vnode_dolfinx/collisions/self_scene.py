"""Self-collision of the embedded material surface of a simulation: the Scene adapter.

Paper, section 6.2. :class:`SelfCollider` is called as ``collider(sys, x, v) -> (x, v)``
(``Scene(..., self_collision=SelfCollider(...))``; after the obstacles, between the
position and the velocity update of the paper's Newmark scheme) and per call:

1. gathers the whole material surface on every rank (:meth:`.SurfaceMap.gather`,
   numbered independently of the number of ranks), with the target positions
   ``x1 = W x`` of the step and the vertex masses ``W m``;
2. runs :func:`.selfcollision.resolve` from the *saved* collision-free surface ``x0``
   to ``x1`` (repulsions, CCD impulses, impact zones), identically on every rank;
3. maps the corrections ``x1_new - x1`` to the dof blocks with the ``"average"`` map
   (a real surface node takes its own correction, any other node the average of its
   embedded children's) and changes the velocities by the same amount over ``dt``;
   ``sync_passes`` further passes map what the re-interpolated surface still misses;
4. saves ``x1_new`` as the collision-free state, *not* the re-interpolated surface:
   re-interpolating can introduce self-interference, so the saved mesh stays unsynced
   and returns to the synced one in the following steps when nothing collides.

After a topology change (a cut or fracture: a new surface) the state is saved again
from the surface at the start of the step. Fracture cracks material in place, so that
surface interferes: the two faces of a fresh crack coincide. The faces that intersect or
come within ``margin`` of another primitive are moved inwards, in the *saved* surface
only, by ``crack_offset`` along their vertex normals (:func:`.untangle.perturb`: each
side retreats into its own material, coincident crack faces separate by about twice the
offset); the exact test then checks the saved state. Faces it still finds intersecting
(or within a tenth of the offset of a primitive) are *ignored* by the collision loop,
the target is pushed apart by penalty untangling
(:func:`.untangle.untangle_displacements`) until they no longer interfere, and they
then rejoin the loop (a version of Bridson et al. that ignores interfering triangles,
with untangling in the manner of Baraff et al. 2003 and O'Brien-Hodgins 1999). All
other faces, the separated crack faces included, are ordinary faces from the first step:
CCD keeps them apart, so the saved surface stays free of intersections whenever no face
is ignored and :func:`.selfcollision.resolve` reports the step collision free.
``check=True`` counts the intersecting face pairs of the saved surface after every call
(exact test; ``stats.intersections`` and the history).

Only 3D triangle surfaces are handled (volumes and shells).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from vnode_dolfinx._mpi import collective_errors

from .intersect import surface_self_intersections
from .scene_map import system_surface_map
from .selfcollision import SelfCollisionInfo, resolve
from .surface_map import SurfaceMap
from .untangle import facing_pairs, interfering_faces, separate, untangle_displacements

__all__ = ["CCD_TOLERANCE", "SelfCollider", "SelfStats", "carry_drift"]

#: CCD tolerance of :func:`.selfcollision.resolve` relative to the surface's size.
CCD_TOLERANCE = 1e-6


@dataclass
class SelfStats:
    """What the last call did (equal on all ranks).

    Attributes:
        info: the :class:`.SelfCollisionInfo` of :func:`.selfcollision.resolve`.
        ignored: faces ignored by the collision loop after the call (interfering after
            fracture); ``ignored_start``: ignored at the start of the call.
        untangle_pairs: intersecting face pairs pushed apart by untangling.
        offset_faces: faces of a new surface moved by ``crack_offset`` (this call).
        intersections: intersecting face pairs of the saved surface after the call
            (exact test; -1 unless ``check``).
        rebuilt: the saved state was created in this call (first call or new surface).
        num_faces, num_vertices: size of the gathered surface.
        gather_bytes, gather_seconds: cost of gathering the surface on this rank.
        drift: largest coordinate difference between the saved surface and the
            re-interpolated one after the call [m].
        seconds: wall seconds of the whole call on this rank.
    """

    info: SelfCollisionInfo | None = None
    ignored: int = 0
    ignored_start: int = 0
    untangle_pairs: int = 0
    offset_faces: int = 0
    intersections: int = -1
    rebuilt: bool = False
    num_faces: int = 0
    num_vertices: int = 0
    gather_bytes: int = 0
    gather_seconds: float = 0.0
    drift: float = 0.0
    seconds: float = 0.0
    history: list = field(default_factory=list)


def carry_drift(
    x_sync: npt.NDArray[np.float64],
    prev: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]] | None,
) -> npt.NDArray[np.float64]:
    """Start positions of a new surface: the synced ones, plus the drift of the old saved
    surface at the vertices the new surface keeps.

    The saved surface is collision free, the synced one ``W x`` is not (the drift the
    paper accepts). A fracture event keeps positions, so a vertex of the new surface
    whose synced position equals (to ``1e-10`` of the surface's size) that of a vertex
    of the old one *is* that vertex: it takes the old saved position; a vertex of a new
    crack face (inside the old material) keeps ``W x``. Without this the new surface
    starts from ``W x`` and brings back every intersection the collision loop had
    resolved (measured: the block drop's event at step 45 started with 12 crossing
    pairs, up to ``1e-3`` m deep, away from its new faces).

    Args:
        x_sync: ``(num_vertices, 3)`` synced positions of the new surface.
        prev: ``(saved, synced)``, each ``(num_old_vertices, 3)``, of the old surface
            after its last call; None: none.

    Returns:
        ``(num_vertices, 3)`` start positions.
    """
    if prev is None or not len(prev[0]) or not len(x_sync):
        return x_sync
    saved, synced = prev
    size = float(np.linalg.norm(np.ptp(synced, axis=0)))
    dist, near = cKDTree(synced).query(x_sync)
    same = dist <= 1e-10 * max(size, 1e-300)
    out = x_sync.copy()
    out[same] += saved[near[same]] - synced[near[same]]
    return out


class SelfCollider:
    """Collides the material surface of a ``Mechanics`` with itself (section 6.2).

    Args:
        thickness: proximity distance of the repulsions [m] (0: none).
        friction: Coulomb coefficient of repulsions and impulses.
        repulsion: separation rate of close pairs (fraction of the overlap per step).
        margin: faces closer than this to another primitive at a new surface are
            ignored until they separate; default ``1e-5 L`` (``L`` the diagonal of the
            surface's bounding box; the CCD tolerance is ``1e-6 L``).
        crack_offset: distance the interfering faces of a new surface move inwards in
            the saved state; default ``1e-5 L`` (ten CCD tolerances: closer pairs make
            CCD conservative and slow); 0: no offset, every interfering face is ignored.
        untangle_thickness: separation the untangling pushes aim for; default
            ``max(2 thickness, 10 margin)`` (beyond the proximity distance).
        max_impulse_passes, max_zone_passes: limits of :func:`.selfcollision.resolve`.
        untangle_iterations: untangling pushes per call while faces are ignored (each
            mapped to the sim nodes and the surface interpolated again).
        sync_passes: extra passes of the ``"average"`` map applied to what the
            re-interpolated surface still misses of the collision result (0: the paper's
            single pass); the rest is the drift of the saved, unsynced surface.
        dt: step length used when the system has no ``t_next`` (set by ``Scene``).
        check: count the intersecting face pairs of the saved surface after every call
            (exact test, :func:`.intersect.surface_self_intersections`).
    """

    def __init__(
        self,
        thickness: float = 0.0,
        friction: float = 0.0,
        repulsion: float = 0.1,
        margin: float | None = None,
        untangle_thickness: float | None = None,
        max_impulse_passes: int = 20,
        max_zone_passes: int = 200,
        untangle_iterations: int = 20,
        sync_passes: int = 3,
        dt: float | None = None,
        crack_offset: float | None = None,
        check: bool = False,
        max_offset_fraction: float = 0.02,
        separate_rounds: int = 20,
    ):
        for name, val in (
            ("thickness", thickness),
            ("friction", friction),
            ("repulsion", repulsion),
        ):
            if not (np.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")
        for name, val in (
            ("margin", margin),
            ("untangle_thickness", untangle_thickness),
            ("dt", dt),
        ):
            if val is not None and not (np.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {val!r}")
        if crack_offset is not None and not (np.isfinite(crack_offset) and crack_offset >= 0):
            raise ValueError(f"crack_offset must be a finite number >= 0, got {crack_offset!r}")
        if int(max_impulse_passes) < 0 or int(max_zone_passes) < 1:
            raise ValueError("max_impulse_passes must be >= 0 and max_zone_passes >= 1")
        self.thickness = float(thickness)
        self.friction = float(friction)
        self.repulsion = float(repulsion)
        self.margin = margin
        self.untangle_thickness = untangle_thickness
        self.max_impulse_passes = int(max_impulse_passes)
        self.max_zone_passes = int(max_zone_passes)
        self.untangle_iterations = int(untangle_iterations)
        self.sync_passes = int(sync_passes)
        self.dt = dt
        self.crack_offset = crack_offset
        self.check = bool(check)
        if not (np.isfinite(max_offset_fraction) and max_offset_fraction > 0):
            raise ValueError(
                f"max_offset_fraction must be a finite number > 0, got {max_offset_fraction!r}"
            )
        if int(separate_rounds) < 1:
            raise ValueError(f"separate_rounds must be >= 1, got {separate_rounds!r}")
        self.max_offset_fraction = float(max_offset_fraction)
        self.separate_rounds = int(separate_rounds)
        self.separate_info = None
        self.stats = SelfStats()
        self._map: SurfaceMap | None = None
        self._key = None
        self._faces: npt.NDArray[np.int64] | None = None
        self._saved: npt.NDArray[np.float64] | None = None
        self._ignore: npt.NDArray[np.bool_] | None = None
        self._margin = 0.0
        # the last call's saved surface and synced surface W x (global numbering): a new
        # surface takes over the drift between them where its vertices are the old ones
        self._prev: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]] | None = None

    # ------------------------------------------------------------ state
    def surface_map(self, sys) -> SurfaceMap:
        """The :class:`SurfaceMap` of ``sys``; a new surface resets the saved state."""
        key = (
            id(getattr(sys, "V", None)),
            id(getattr(sys.embedded, "W", None)) if sys.embedded is not None else None,
            getattr(sys.body, "epoch", None),
        )
        if self._map is None or self._key != key:
            self._map = system_surface_map(sys)
            self._key = (
                id(getattr(sys, "V", None)),
                id(getattr(sys.embedded, "W", None)),
                getattr(sys.body, "epoch", None),
            )
            self._saved = None
        return self._map

    @property
    def saved_surface(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]] | None:
        """``(faces (num_faces, 3), x (num_vertices, 3))`` of the saved collision-free
        surface in the global numbering (the same on every rank), or None before the
        first call."""
        if self._saved is None:
            return None
        return self._faces, self._saved

    @property
    def ignored_faces(self) -> npt.NDArray[np.bool_] | None:
        """``(num_faces,)`` faces currently ignored by the collision loop."""
        return self._ignore

    def checkpoint_state(self, scene) -> dict:
        """For checkpoints: the saved collision-free surface (global numbering, the
        same on every rank), its ignored faces and margin, and the last call's saved and
        synced surfaces (:func:`carry_drift`); empty before the first call on the
        current surface."""
        if self._saved is None:
            return {}
        out = {
            "faces": self._faces,
            "saved": self._saved,
            "ignore": self._ignore,
            "margin": np.array(self._margin),
        }
        if self._prev is not None:
            out["prev_saved"], out["prev_synced"] = self._prev
        return out

    def restore_state(self, scene, state: dict) -> None:
        """Put back :meth:`checkpoint_state` on the restored system (collective)."""
        self._map = None
        self.surface_map(scene.system)  # the map of the restored surface
        if "saved" not in state:
            return
        with collective_errors(scene.body.comm, (ValueError,)):
            if not np.array_equal(state["faces"], self._map.gather().faces):
                raise ValueError("SelfCollider: the saved surface is not the restored one")
        self._faces = np.asarray(state["faces"], dtype=np.int64)
        self._saved = np.asarray(state["saved"], dtype=np.float64)
        self._ignore = np.asarray(state["ignore"], dtype=bool)
        self._margin = float(state["margin"])
        if "prev_saved" in state:
            self._prev = (
                np.asarray(state["prev_saved"], dtype=np.float64),
                np.asarray(state["prev_synced"], dtype=np.float64),
            )

    def _start(self, faces, x_start) -> int:
        """Save the state of a new surface: the faces in intersecting pairs (the
        coincident sides of fresh cracks) and those within the margin of a primitive
        retreat into their own material until the exact test finds none
        (:func:`.untangle.separate`); faces it leaves intersecting or within a tenth of
        the offset of a primitive are ignored. Returns the number of faces moved."""
        diag = float(np.linalg.norm(np.ptp(x_start, axis=0))) if len(x_start) else 1.0
        e = x_start[faces[:, [1, 2, 0]]] - x_start[faces]
        edge = float(np.median(np.linalg.norm(e, axis=2))) if len(faces) else diag
        offset = self.crack_offset
        if offset is None:  # ten CCD tolerances
            offset = 10.0 * CCD_TOLERANCE * diag
        offset = float(offset)
        self._margin = float(self.margin) if self.margin is not None else max(offset, 1e-300)
        self._faces = faces
        if offset > 0.0:
            cap = max(offset, self.max_offset_fraction * edge)
            saved, moved, sep = separate(
                faces, x_start, offset, cap, self.separate_rounds, self._margin
            )
            self.separate_info = sep
            # what is still intersecting is ignored until it separates; near pairs
            # stay in the loop (CCD is conservative: at worst it reports a near miss,
            # which an impulse or an impact zone resolves; ignoring them let them cross)
            self._ignore = interfering_faces(faces, saved)
            self._saved = saved
            return int(moved.sum())
        self._ignore = interfering_faces(faces, x_start, self._margin)
        self._saved = x_start.copy()
        return 0

    # ------------------------------------------------------------ gathering
    @staticmethod
    def _global_values(smap: SurfaceMap, a_blocks, num_global: int):
        """``(num_global, m)`` surface values ``W a`` of the whole surface, the same bits on
        every rank and for any number of ranks: each vertex sums its parents in ascending
        block-key order (``smap.parents``), and the lowest rank holding it sends it."""
        a = np.asarray(a_blocks, dtype=np.float64)
        a = a.reshape(len(a), -1)
        p = smap.parents
        w = smap.weights
        vals = np.zeros((len(p), a.shape[1]))
        for j in range(p.shape[1]):
            vals += w[:, j : j + 1] * a[np.maximum(p[:, j], 0)]
        parts = smap.comm.allgather((smap.global_index, vals))
        full = np.zeros((num_global, a.shape[1]))
        for i, b in reversed(parts):
            full[i] = b
        return full

    # ------------------------------------------------------------ scene hook
    def __call__(self, sys, x: npt.ArrayLike, v: npt.ArrayLike):
        t0 = time.perf_counter()
        smap = self.surface_map(sys)
        x, v = smap.check_all((x, "positions"), (v, "velocities"))
        dt = float(getattr(sys, "t_next", np.nan)) - float(sys.t)
        if not (np.isfinite(dt) and dt > 0):
            dt = self.dt
        with collective_errors(smap.comm, (ValueError,)):
            if x.shape[1] != 3 or smap.faces.shape[1] != 3:
                raise ValueError(
                    f"SelfCollider handles 3D triangle surfaces; got positions {x.shape} and "
                    f"faces {smap.faces.shape}"
                )
            if dt is None:
                raise ValueError("SelfCollider: no step length (sys.t_next unset; pass dt=...)")
        t1 = time.perf_counter()
        g = smap.gather()
        ng = g.num_vertices
        xm = self._global_values(smap, np.column_stack((x, sys.mass)), ng)
        st = SelfStats(history=self.stats.history)
        st.gather_bytes = g.nbytes + (smap.comm.size - 1) * xm.nbytes
        st.gather_seconds = time.perf_counter() - t1
        faces, x1, m = g.faces, xm[:, :3], xm[:, 3]
        st.num_faces, st.num_vertices = len(faces), ng
        shift = 0.0  # the crack offset of a new surface, on the target too
        if self._saved is None:
            st.rebuilt = True
            x_start = carry_drift(self._global_values(smap, sys.positions, ng), self._prev)
            st.offset_faces = self._start(faces, x_start)
            shift = self._saved - x_start
            x1 = x1 + shift
        ignore = self._ignore
        st.ignored_start = int(ignore.sum())
        if ignore.any():  # push interfering faces apart, through the sim nodes
            ut = self.untangle_thickness or max(2.0 * self.thickness, 10.0 * self._margin)
            scale = 1.0  # halved whenever a push makes more pairs intersect (then undone)

            def tangled(xg):
                return surface_self_intersections(faces, xg), facing_pairs(
                    faces, xg, self._margin, ignore
                )

            crossing, facing = tangled(x1)
            for _ in range(self.untangle_iterations):
                pairs = np.concatenate((crossing, facing))
                st.untangle_pairs += len(pairs)
                if not len(pairs):
                    break
                dxs = scale * untangle_displacements(faces, x1, pairs, ut)
                dp = smap.to_parents(smap.scatter(dxs), "average")
                x_try = self._global_values(smap, x + dp, ng) + shift
                c_try, f_try = tangled(x_try)
                if len(c_try) > len(crossing):
                    scale *= 0.5
                    continue
                x, v, x1, crossing, facing = x + dp, v + dp / dt, x_try, c_try, f_try
        x_target = x1
        x_new, _, info = resolve(
            faces,
            self._saved,
            x_target,
            m,
            dt,
            thickness=self.thickness,
            friction=self.friction,
            repulsion=self.repulsion,
            ignore=ignore,
            max_impulse_passes=self.max_impulse_passes,
            max_zone_passes=self.max_zone_passes,
        )
        if ignore.any():  # ignored faces rejoin once they no longer interfere
            self._ignore = ignore & interfering_faces(faces, x_new, self._margin)
        self._saved = x_new
        st.info = info
        st.ignored = int(self._ignore.sum())
        # corrections to the sim nodes; further passes map what the re-interpolated
        # surface still misses (the drift between the synced and the saved surface)
        dp = np.zeros_like(x)
        resid = x_new - (x_target - shift)  # the sim's surface is W x = x_target - shift
        for _ in range(1 + self.sync_passes):
            if not np.any(resid):
                break
            dp += smap.to_parents(smap.scatter(resid), "average")
            resid = x_new - self._global_values(smap, x + dp, ng)
        st.drift = float(np.abs(resid).max()) if len(resid) else 0.0
        self._prev = (x_new, x_new - resid)
        if self.check:
            st.intersections = len(surface_self_intersections(faces, x_new))
        x_out = x + dp
        if st.rebuilt and np.any(shift):  # the crack offset moves positions, not velocities
            dp = dp - smap.to_parents(smap.scatter(shift), "average")
        v_out = v + dp / dt
        st.seconds = time.perf_counter() - t0
        st.history.append(
            {
                "t": float(sys.t),
                "proximity": info.proximity,
                "ccd_pairs": info.ccd_pairs,
                "zones": info.zones,
                "collision_free": info.collision_free,
                "frozen": info.frozen,
                "ignored": st.ignored,
                "ignored_start": st.ignored_start,
                "rebuilt": st.rebuilt,
                "offset_faces": st.offset_faces,
                "intersections": st.intersections,
                "drift": st.drift,
                "seconds": st.seconds,
            }
        )
        self.stats = st
        return x_out, v_out
