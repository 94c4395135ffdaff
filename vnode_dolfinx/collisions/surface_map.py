"""The material surface as collisions see it, and the map between it and the sim nodes.

Surface vertices are real nodes and embedded nodes (and quad centres), never virtual
nodes: every one is a fixed linear combination of sim node values, one row of the
sparse matrix ``W (num_surface_vertices, num_local_blocks)`` (DESIGN.md section 4), so
positions and velocities come from the dof blocks as ``W @ x`` and corrections go back
through :meth:`SurfaceMap.to_parents` (paper, sections 6.1 and 6.2).

Numbering:

- *local*: this rank's surface vertices, those of the faces of its owned replicas
  (``faces`` and the rows of ``W``), and this rank's dof blocks (owned, then ghosts);
- *global* (:meth:`SurfaceMap.gather`): vertices sorted by their key, the parents'
  rank-independent block keys (``Mechanics.block_keys``, given as ``block_key``) in
  ascending order, so the
  global surface does not depend on the number of ranks.

Collective methods exchange only surface rows (never the mesh) through the duck-typed
communicator of the body (``allgather``, ``allreduce``); this module imports neither
dolfinx nor mpi4py.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.linalg import lsmr

from vnode_dolfinx._mpi import collective_errors, raise_gathered

__all__ = ["GlobalSurface", "SurfaceMap"]

_MODES = ("least_norm", "average", "joint")


class _SerialComm:
    """The communicator of a single process (for surfaces built from arrays)."""

    rank = 0
    size = 1

    def allgather(self, obj):
        return [obj]

    def allreduce(self, obj, op=None):
        return obj

    def barrier(self):
        return None


def _global_max(comm, value: int) -> int:
    return int(max(comm.allgather(int(value))))


def _global_any(comm, flag: bool) -> bool:
    return bool(any(comm.allgather(bool(flag))))


_DENSE_ROWS = 400


def _min_norm_lstsq(A: sp.csr_matrix, b: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The minimum-norm least-squares solution of ``A x = b`` (``b`` of shape ``(r, m)``).

    Rank-deficient systems (more corrected vertices than free parents, dependent rows)
    are common, so the solver must not amplify round-off: an SVD (singular values
    below ``1e-8`` of the largest dropped) for up to 400 rows, LSMR beyond.
    """
    if A.shape[0] <= _DENSE_ROWS:
        return np.linalg.lstsq(A.toarray(), b, rcond=1e-8)[0]
    cols = [
        lsmr(A, b[:, j], atol=1e-14, btol=1e-14, maxiter=20 * max(A.shape))[0]
        for j in range(b.shape[1])
    ]
    return np.column_stack(cols)


@dataclass(frozen=True, eq=False)
class GlobalSurface:
    """The whole material surface, the same arrays on every rank (:meth:`SurfaceMap.gather`).

    Attributes:
        faces: ``(num_faces, 3|2)`` global vertex ids, each face rotated so its smallest
            id comes first (orientation kept), faces in lexicographic order.
        vertex_key: ``(num_vertices, k)`` parent block keys of each vertex, ascending,
            padded with -1 (vertices are sorted by this key).
        weights: ``(num_vertices, k)`` the matching weights (rows of ``W``), padded with 0.
        is_real: ``(num_vertices,)`` the vertex is a real sim node.
        x, v: ``(num_vertices, gdim)`` positions and velocities, if asked for.
        nbytes: bytes this rank received in the gather (all payloads).
        seconds: wall seconds of the gather on this rank.
    """

    faces: npt.NDArray[np.int64]
    vertex_key: npt.NDArray[np.int64]
    weights: npt.NDArray[np.float64]
    is_real: npt.NDArray[np.bool_]
    x: npt.NDArray[np.float64] | None
    v: npt.NDArray[np.float64] | None
    nbytes: int
    seconds: float

    @property
    def num_vertices(self) -> int:
        return len(self.vertex_key)


class SurfaceMap:
    """This rank's material surface and its map to and from the dof blocks.

    Build it with :meth:`from_arrays` (or, for a dynamics system,
    :func:`~vnode_dolfinx.collisions.scene_map.system_surface_map`).

    Attributes:
        faces: ``(num_faces, 3|2)`` faces of this rank's owned replicas, local surface
            numbering, outward oriented.
        W: ``(num_surface_vertices, num_blocks)`` CSR, ``x_surf = W @ x_blocks``.
        is_real: ``(num_surface_vertices,)`` the vertex is a real sim node (one weight 1).
        parents: ``(num_surface_vertices, k)`` local blocks of each vertex's parents
            (embedded nodes: 2, the lower block key first; real nodes: 1; quad centres: up
            to 12), padded with -1; ``k`` is the global maximum.
        weights: ``(num_surface_vertices, k)`` their weights (embedded: ``1 - lam``,
            ``lam``), padded with 0.
        block_key: ``(num_blocks,)`` rank-independent keys of the blocks.
        comm: the communicator (duck typed).
    """

    def __init__(
        self,
        W: sp.spmatrix,
        faces: npt.ArrayLike,
        block_key: npt.ArrayLike | None = None,
        comm=None,
    ):
        comm = _SerialComm() if comm is None else comm
        with collective_errors(comm, (ValueError,)):
            built = self._check(W, faces, block_key)
        W, faces, block_key = built
        self.comm = comm
        self.W = W
        self.faces = faces
        self.block_key = block_key
        nnz = np.diff(W.indptr)
        self._nnz = nnz
        k = _global_max(comm, int(nnz.max()) if len(nnz) else 1)
        n = W.shape[0]
        # parents in ascending block-key order (canonical across ranks)
        rows = np.repeat(np.arange(n), nnz)
        order = np.lexsort((block_key[W.indices], rows))
        slot = np.arange(len(rows)) - np.repeat(W.indptr[:-1], nnz)
        self.parents = np.full((n, k), -1, dtype=np.int64)
        self.weights = np.zeros((n, k))
        self.parents[rows, slot] = W.indices[order]
        self.weights[rows, slot] = W.data[order]
        self.vertex_key = np.where(self.parents >= 0, block_key[np.maximum(self.parents, 0)], -1)
        self.is_real = (nnz == 1) & (self.weights[:, 0] == 1.0)
        self.num_owned_blocks = W.shape[1]  # owned blocks come first (all, by default)
        self._glob = None

    # ------------------------------------------------------------ construction
    @staticmethod
    def _check(W, faces, block_key):
        if not sp.issparse(W) or W.ndim != 2:
            raise ValueError(
                f"W must be a scipy sparse matrix (num_surface_vertices, "
                f"num_blocks), got {type(W).__name__}"
            )
        W = sp.csr_matrix(W, dtype=np.float64, copy=True)
        W.sum_duplicates()
        W.eliminate_zeros()
        W.sort_indices()
        n, nb = W.shape
        faces = np.asarray(faces)
        if (
            faces.ndim != 2
            or faces.shape[1] not in (2, 3)
            or not (np.issubdtype(faces.dtype, np.integer) or faces.size == 0)
        ):
            raise ValueError(
                f"faces must be an integer array (num_faces, 3) or (num_faces, 2),"
                f" got shape {faces.shape} and dtype {faces.dtype}"
            )
        faces = faces.astype(np.int64)
        if faces.size and (faces.min() < 0 or faces.max() >= n):
            i = int(np.flatnonzero(((faces < 0) | (faces >= n)).any(axis=1))[0])
            raise ValueError(
                f"face {i} has a vertex outside [0, {n}) (W has {n} rows): {faces[i].tolist()}"
            )
        if not np.isfinite(W.data).all():
            r = int(np.searchsorted(W.indptr, np.flatnonzero(~np.isfinite(W.data))[0], "right"))
            raise ValueError(f"W has a NaN or inf weight in row {r - 1}")
        nnz = np.diff(W.indptr)
        if (nnz == 0).any():
            raise ValueError(
                f"surface vertex {int(np.flatnonzero(nnz == 0)[0])} has no parent "
                "(an empty row of W)"
            )
        sums = np.asarray(W.sum(axis=1)).ravel()
        bad = np.abs(sums - 1.0) > 1e-9
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"the weights of surface vertex {i} sum to {sums[i]!r}, not 1 "
                "(W does not interpolate)"
            )
        key = (
            np.arange(nb, dtype=np.int64)
            if block_key is None
            else np.asarray(block_key, dtype=np.int64).ravel()
        )
        if key.shape != (nb,):
            raise ValueError(f"block_key must have one key per block ({nb}), got {key.shape}")
        return W, faces, key

    @classmethod
    def from_arrays(
        cls, W: sp.spmatrix, faces: npt.ArrayLike, block_key: npt.ArrayLike | None = None, comm=None
    ) -> SurfaceMap:
        """A map from its arrays (``block_key`` default ``arange``: serial use)."""
        return cls(W, faces, block_key, comm)

    # ------------------------------------------------------------ sizes
    @property
    def num_vertices(self) -> int:
        return self.W.shape[0]

    @property
    def num_blocks(self) -> int:
        return self.W.shape[1]

    # ------------------------------------------------------------ values
    def check(self, x_blocks: npt.ArrayLike, name: str = "positions") -> npt.NDArray[np.float64]:
        """``x_blocks`` as a float array, or ValueError (this rank) naming the first block
        with a NaN or inf, or the wrong shape."""
        a = np.asarray(x_blocks, dtype=np.float64)
        if a.ndim != 2 or a.shape[0] != self.num_blocks:
            raise ValueError(f"{name} must have shape ({self.num_blocks}, gdim), got {a.shape}")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name} has a NaN or inf at block {i} (key {int(self.block_key[i])})")
        return a

    def check_all(self, *arrays_and_names) -> list[npt.NDArray[np.float64]]:
        """:meth:`check` on every rank (collective): ``check_all((x, "x"), (v, "v"))``."""
        with collective_errors(self.comm, (ValueError,)):
            out = [self.check(a, n) for a, n in arrays_and_names]
        return out

    def positions(self, x_blocks: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """``(num_surface_vertices, gdim)`` ``W @ x_blocks`` (local; ValueError on bad input)."""
        return np.asarray(self.W @ self.check(x_blocks))

    def velocities(self, v_blocks: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """``(num_surface_vertices, gdim)`` ``W @ v_blocks``."""
        return np.asarray(self.W @ self.check(v_blocks, "velocities"))

    # ------------------------------------------------------------ global structure
    def _global(self) -> dict:
        """Global vertex and parent numbering (collective, once per map)."""
        if self._glob is not None:
            return self._glob
        t0 = time.perf_counter()
        parts = self.comm.allgather((self.vertex_key, self.weights))
        nbytes = sum(a.nbytes + b.nbytes for a, b in parts)
        keys = np.concatenate([a for a, _ in parts])
        wts = np.concatenate([b for _, b in parts])
        offs = np.r_[0, np.cumsum([len(a) for a, _ in parts])]
        if len(keys):
            ukey, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        else:
            ukey, first, inv = keys, np.zeros(0, np.int64), np.zeros(0, np.int64)
        inv = np.ravel(inv)
        uw = wts[first]
        g_local = inv[offs[self.comm.rank] : offs[self.comm.rank + 1]]
        # parents: every key used by a vertex, ascending
        pkeys = np.unique(ukey[ukey >= 0])
        rows, slots = np.nonzero(ukey >= 0)
        cols = np.searchsorted(pkeys, ukey[rows, slots])
        ng, npar = len(ukey), len(pkeys)
        Wg = sp.csr_matrix((uw[rows, slots], (rows, cols)), shape=(ng, npar))
        nnz = np.diff(Wg.indptr)
        real = (nnz == 1) & (uw[:, 0] == 1.0) if ng else np.zeros(0, bool)
        real_parent = np.zeros(npar, dtype=bool)
        real_parent[cols[real[rows]]] = True
        # embedded children per parent (every non-real vertex with weight on it)
        child = ~real[rows]
        n_children = np.bincount(cols[child], minlength=npar)
        if npar:
            pos = np.minimum(np.searchsorted(pkeys, self.block_key), npar - 1)
            block_parent = np.where(pkeys[pos] == self.block_key, pos, -1)
        else:
            block_parent = np.full(len(self.block_key), -1, dtype=np.int64)
        self._glob = {
            "keys": ukey,
            "weights": uw,
            "g_local": g_local,
            "W": Wg,
            "is_real": real,
            "real_parent": real_parent,
            "n_children": n_children,
            "block_parent": block_parent,
            "nbytes": nbytes,
            "seconds": time.perf_counter() - t0,
        }
        return self._glob

    @property
    def global_index(self) -> npt.NDArray[np.int64]:
        """``(num_surface_vertices,)`` global vertex id of each local vertex (collective on
        first use)."""
        return self._global()["g_local"]

    @property
    def real_surface_blocks(self) -> npt.NDArray[np.int64]:
        """Local blocks (owned and ghost) whose sim node is a real vertex of the global
        surface, ascending (collective on first use). A rank can collide these by
        themselves: a real vertex's correction depends on its own state only."""
        g = self._global()
        if "real_blocks" not in g:
            bp = g["block_parent"]
            ok = bp >= 0
            g["real_blocks"] = np.flatnonzero(ok & g["real_parent"][np.maximum(bp, 0)])
        return g["real_blocks"]

    def gather(
        self, x_blocks: npt.ArrayLike | None = None, v_blocks: npt.ArrayLike | None = None
    ) -> GlobalSurface:
        """The whole surface on every rank, numbered independently of the number of ranks
        (collective). Positions and velocities are gathered if given."""
        t0 = time.perf_counter()
        arrays = [
            (a, n) for a, n in ((x_blocks, "positions"), (v_blocks, "velocities")) if a is not None
        ]
        vals = self.check_all(*arrays)
        built_now = self._glob is None
        g = self._global()
        nbytes = g["nbytes"] if built_now else 0
        if "faces" not in g:
            gl = g["g_local"]
            parts = self.comm.allgather(gl[self.faces])
            nbytes += sum(p.nbytes for p in parts)
            f = np.concatenate(parts) if parts else self.faces
            if f.shape[1] == 3 and len(f):
                r = np.argmin(f, axis=1)
                idx = (r[:, None] + np.arange(3)[None, :]) % 3
                f = np.take_along_axis(f, idx, axis=1)
            f = f[np.lexsort(f.T[::-1])] if len(f) else f
            g["faces"] = f
        ng = len(g["keys"])
        out = []
        for a in vals:
            xs = np.asarray(self.W @ a)
            parts = self.comm.allgather((self.global_index, xs))
            nbytes += sum(i.nbytes + b.nbytes for i, b in parts)
            full = np.zeros((ng, a.shape[1]))
            # the lowest rank's value wins (they agree to round-off)
            for i, b in reversed(parts):
                full[i] = b
            out.append(full)
        x = out[0] if x_blocks is not None else None
        v = out[-1] if v_blocks is not None else None
        return GlobalSurface(
            faces=g["faces"],
            vertex_key=g["keys"],
            weights=g["weights"],
            is_real=g["is_real"],
            x=x,
            v=v,
            nbytes=int(nbytes),
            seconds=time.perf_counter() - t0,
        )

    def scatter(self, dx_global: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """``(num_surface_vertices, m)`` this rank's rows of a global surface array
        ``(num_global_vertices, m)`` (local once :meth:`gather` has been called)."""
        g = self._global()
        a = np.asarray(dx_global, dtype=np.float64)
        if a.ndim != 2 or a.shape[0] != len(g["keys"]):
            raise ValueError(f"dx_global must have shape ({len(g['keys'])}, m), got {a.shape}")
        return a[g["g_local"]]

    # ------------------------------------------------------------ corrections
    def to_parents(
        self,
        dx_surf: npt.ArrayLike,
        mode: str = "least_norm",
        collided: npt.ArrayLike | None = None,
        keep_boundary_parents: bool = True,
        exact: bool = False,
    ) -> npt.NDArray[np.float64]:
        """Map corrections of surface vertices to the dof blocks (collective).

        Args:
            dx_surf: ``(num_surface_vertices, m)`` corrections (positions, velocities or
                both side by side); rows of exact zeros are not corrections.
            mode: ``"least_norm"`` (section 6.1), ``"average"`` (section 6.2) or
                ``"joint"`` (see below).
            collided: ``(num_surface_vertices,)`` bool, vertices that collided directly
                (used by ``keep_boundary_parents``); vertices with a nonzero row count too.
            keep_boundary_parents: ``least_norm`` and ``joint``: the paper's refinement, a
                parent that is a real surface vertex is not moved unless it collided itself
                (its share is dropped; the caller re-interpolates, ``W @ x``, and the
                embedded node is then only partly corrected).
            exact: ``joint`` with ``keep_boundary_parents`` only: solve on the other
                parents (the kept ones held at zero) instead of dropping their share.

        ``least_norm``: a real vertex takes exactly its own correction. An embedded vertex
        ``e`` with weights ``w_e`` (``1 - lam``, ``lam``) asks each parent ``p`` for the
        least-norm share ``c_ep = w_ep dx_e / |w_e|^2``, the paper's
        ``x1 += (1-lam)/(lam^2+(1-lam)^2) dx``, ``x2 += lam/(lam^2+(1-lam)^2) dx``, which
        reproduces ``dx_e`` exactly. A parent asked by several embedded vertices takes the
        average of their shares weighted by ``w_ep |dx_e|`` (adding them would overshoot:
        three children at ``lam = 1/2`` would move it by ``3 dx``). So
        ``|dp| <= 1.21 max |dx_e|`` whatever the geometry, the map is continuous in
        ``dx`` (a tiny correction has a tiny say), and isolated embedded vertices are
        reproduced exactly; where children share parents, re-interpolate and repeat.

        ``average``: a real surface vertex gets its own correction only; any other parent
        the average of the corrections of all its embedded children (uncorrected ones
        count as zero).

        ``joint``: the minimum-norm ``dp`` with ``W_c dp = dx_c`` on all corrected vertices
        at once (least squares where inconsistent; real rows fixed first). It reproduces
        shared-parent corrections exactly when they are consistent, but it is not
        continuous in the set of corrected vertices, and nearly dependent rows amplify
        the corrections (by ``1 / sigma_min``), so the collider does not use it.

        The rows are gathered (a vertex held by several ranks counts once) and every rank
        computes the same parent corrections, so the result does not depend on the number
        of ranks; ghost blocks get the same values as their owners.

        Returns:
            ``(num_blocks, m)``.
        """
        return self.map_corrections(dx_surf, mode, collided, keep_boundary_parents, exact)[0]

    def map_corrections(
        self,
        dx_surf,
        mode="least_norm",
        collided=None,
        keep_boundary_parents=True,
        exact=False,
        extra=None,
    ):
        """:meth:`to_parents` plus the global number of corrected vertices (nonzero rows;
        a vertex on several ranks counts once), in one collective exchange, which also
        carries any picklable ``extra`` of every rank.

        Returns:
            ``(dx_blocks (num_blocks, m), count, extras)``, ``extras`` a list by rank.
        """
        err, dx, hit = None, None, None
        try:
            if mode not in _MODES:
                raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
            dx = np.asarray(dx_surf, dtype=np.float64)
            if dx.ndim == 1:
                dx = dx[:, None]
            if dx.ndim != 2 or dx.shape[0] != self.num_vertices:
                raise ValueError(
                    f"dx_surf must have shape ({self.num_vertices}, m), got {np.shape(dx_surf)}"
                )
            bad = ~np.isfinite(dx).all(axis=1)
            if bad.any():
                raise ValueError(
                    f"dx_surf has a NaN or inf at surface vertex {int(np.flatnonzero(bad)[0])}"
                )
            hit = (
                np.zeros(self.num_vertices, bool)
                if collided is None
                else np.asarray(collided, dtype=bool).ravel()
            )
            if hit.shape != (self.num_vertices,):
                raise ValueError(
                    f"collided must have shape ({self.num_vertices},), got {np.shape(collided)}"
                )
        except ValueError as e:
            err = e
        g = self._global()
        payload = None
        if err is None:
            send = np.flatnonzero((dx != 0).any(axis=1) | hit)
            payload = (dx.shape[1], g["g_local"][send], dx[send], hit[send])
        # one exchange: errors, widths and rows together
        parts = self.comm.allgather(
            (None if err is None else (type(err), str(err)), payload, extra)
        )
        raise_gathered(self.comm, err, [p[0] for p in parts])
        widths = {p[1][0] for p in parts}
        if len(widths) > 1:
            raise ValueError(f"dx_surf has {sorted(widths)} columns on different ranks")
        m = dx.shape[1]
        gi = np.concatenate([p[1][1] for p in parts])
        out_p = np.zeros((len(g["real_parent"]), m))
        count = 0
        if len(gi):
            gdx = np.concatenate([p[1][2] for p in parts])
            ghit = np.zeros(len(g["keys"]), bool)
            ghit[gi[np.concatenate([p[1][3] for p in parts])]] = True
            # one row per global vertex: the lowest rank's (values agree to round-off)
            u, first = np.unique(gi, return_index=True)
            gdx = gdx[first]
            count = int((gdx != 0).any(axis=1).sum())
            out_p = self._solve(g, u, gdx, ghit, mode, keep_boundary_parents, exact)
        bp = g["block_parent"]
        res = np.zeros((self.num_blocks, m))
        ok = bp >= 0
        res[ok] = out_p[bp[ok]]
        return res, count, [p[2] for p in parts]

    @staticmethod
    def _solve(g, rows, dx, hit_global, mode, keep, exact):
        """Parent corrections ``(num_parents, m)`` from unique global rows ``dx``."""
        Wg, real = g["W"], g["is_real"]
        npar = Wg.shape[1]
        m = dx.shape[1]
        active = (dx != 0).any(axis=1)
        rows, dx = rows[active], dx[active]
        is_r = real[rows]
        out = np.zeros((npar, m))
        fixed = np.zeros(npar, dtype=bool)
        rr = rows[is_r]
        if len(rr):
            pr = Wg.indices[Wg.indptr[rr]]
            out[pr] = dx[is_r]
            fixed[pr] = True
        er, edx = rows[~is_r], dx[~is_r]
        if not len(er):
            return out
        We = sp.csr_matrix(Wg[er])
        if mode == "average":
            free = ~g["real_parent"]
            ones = sp.csr_matrix((np.ones(We.nnz), We.indices, We.indptr), shape=We.shape)
            total = np.asarray(ones.T @ edx)
            cnt = np.maximum(g["n_children"], 1)[:, None]
            out[free] = total[free] / cnt[free]
            return out
        kept = np.zeros(npar, dtype=bool)
        if keep:
            hit_parent = np.zeros(npar, dtype=bool)
            hr = np.flatnonzero(hit_global & real)
            if len(hr):
                hit_parent[Wg.indices[Wg.indptr[hr]]] = True
            kept = g["real_parent"] & ~fixed & ~hit_parent
        dp = np.zeros((npar, m))
        if mode == "least_norm":
            w = We.data
            row = np.repeat(np.arange(len(er)), np.diff(We.indptr))
            norm2 = np.bincount(row, weights=w * w, minlength=len(er))
            say = w * np.linalg.norm(edx, axis=1)[row]  # w_ep |dx_e|
            share = (w / norm2[row])[:, None] * edx[row]  # c_ep, one per entry of W_e
            num = np.zeros((npar, m))
            np.add.at(num, We.indices, say[:, None] * share)
            den = np.bincount(We.indices, weights=say, minlength=npar)
            has = den > 0
            dp[has] = num[has] / den[has, None]
        else:
            resid = edx - np.asarray(We @ out)
            solve_on = ~fixed & ~kept if exact else ~fixed
            Wf = sp.csr_matrix(We @ sp.diags(solve_on.astype(np.float64)))
            Wf.eliminate_zeros()
            cols = np.unique(Wf.indices)
            if len(cols):
                dp[cols] = _min_norm_lstsq(Wf[:, cols], resid)
        dp[kept] = 0.0
        out[~fixed] = dp[~fixed]
        return out
