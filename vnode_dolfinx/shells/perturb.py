"""The in-plane perturbation of a shell after fracture (paper, section 6.2).

A cut breaks the material in place: the two rims of a crack coincide, so the material
surface starts in contact (and may intersect by round-off). For shells the paper moves
the material in its plane "by an amount just larger than round-off error".
:func:`perturb_cracks` does that: every sim node (real or virtual) of a replica of a
cut triangle moves in the plane of its triangles, away from the crack, by ``amount``;
each side of the crack moves into its own material, so the rims part by about twice
``amount``. :class:`CrackPerturbation` is the same as a ``Scene`` hook
(``Scene(..., after_topology_change=[CrackPerturbation()])``) that moves only the
replicas of cells cut since its last call.

Direction of a cut replica ``r`` (its triangle at the current positions): ``m_r``, the
unit vector in the triangle's plane, normal to its rim segment (the embedded nodes on
its edges whose ends differ in material), pointing into ``r``'s material. A node moves
by ``amount * normalize(sum of m_r over the cut replicas it belongs to)``. The sum is
taken over the gathered rows sorted by rank-independent keys (``Mechanics.block_keys``
and the parent cell's global id), so the result does not depend on the number of ranks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.bridge.frames import gather_surface

__all__ = ["CrackPerturbation", "PerturbInfo", "perturb_cracks"]

#: Default amount, relative to the body's size (bounding-box diagonal): far above the
#: round-off of the coordinates (~1e-16 L), far below any physical length.
DEFAULT_RELATIVE_AMOUNT = 1e-9


@dataclass(frozen=True)
class PerturbInfo:
    """What :func:`perturb_cracks` did (the same on every rank).

    Attributes:
        amount: the displacement of every moved node [length].
        cut_replicas: number of replicas of cut cells that set directions (global).
        moved_nodes: number of sim nodes moved (global).
        cancelled_nodes: nodes of cut replicas whose directions cancel (crack tips,
            nodes shared by both sides): not moved (global).
        intersections: intersecting face pairs of the gathered material surface after
            the move (exact test), or None when not checked.
    """

    amount: float
    cut_replicas: int
    moved_nodes: int
    cancelled_nodes: int
    intersections: int | None


def _check(sys, amount) -> float:
    body = sys.body
    parent = body.topology.parent
    if not parent.is_shell:
        raise ValueError(
            "perturb_cracks needs a shell body (triangles in 3D); this body has cells of "
            f"{parent.k} vertices in {parent.gdim}D"
        )
    if amount is None:
        return -1.0
    try:
        a = float(amount)
    except (TypeError, ValueError):
        raise ValueError(f"amount must be a number, got {amount!r}") from None
    if not np.isfinite(a) or a < 0.0:
        raise ValueError(f"amount must be finite and >= 0, got {amount!r}")
    return a


def _body_size(sys) -> float:
    """Bounding-box diagonal of the rest shape (collective)."""
    X = sys.kin.X
    boxes = sys.comm.allgather((X.min(axis=0), X.max(axis=0)) if len(X) else None)
    boxes = [b for b in boxes if b is not None]
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    return float(np.linalg.norm(hi - lo))


def cut_cells(body) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Global ids and cut masks of this rank's owned cut cells, ``(n,)`` each."""
    lp = body.local
    mask = np.asarray(body.topology.state.mask)
    sel = np.flatnonzero(lp.owned & (mask != 0))
    return lp.cell_gid[sel].astype(np.int64), mask[sel].astype(np.int64)


def _replica_directions(sys, cells_gid, block_keys):
    """Rows of this rank's owned cut replicas: node keys ``(n, 3)``, the parent cell's
    global id ``(n,)`` and the unit directions ``m_r`` ``(n, 3)``."""
    body = sys.body
    topo = body.topology
    parent = topo.parent
    lp = body.local
    state = topo.state
    cp_all = topo.cell_parent
    sel = lp.owned[cp_all] & (np.asarray(state.mask)[cp_all] != 0)
    if cells_gid is not None:
        sel &= np.isin(lp.cell_gid[cp_all], cells_gid)
    rep = np.flatnonzero(sel)
    cp = cp_all[rep]
    blocks = body.numbering.sim_to_dof(sys.V)[topo.cells[rep]]  # (n, 3), owned replicas: all >= 0
    keys = block_keys[blocks]
    x = (sys.kin.X + sys.arr(sys.u))[blocks]  # (n, 3, 3) current corners
    mat = ((topo.cell_material[rep, None] >> np.arange(3)) & 1) == 1  # (n, 3)
    gv = parent.cells[cp]  # (n, 3) local parent vertex ids
    lam = np.asarray(state.lam)
    rim_sum = np.zeros((len(rep), 3))
    rim_n = np.zeros(len(rep))
    rim_pts = np.zeros((len(rep), 3, 3))
    ends = []
    ce = parent.cell_edges[cp]  # (n, 3) parent edge of each local edge
    for s, (i, j) in enumerate(np.asarray(parent.tables.local_edges)):
        a, b = gv[:, i], gv[:, j]
        le = lam[ce[:, s]]
        cut = (mat[:, i] != mat[:, j]) & ~np.isnan(le)
        lo_is_i = a < b
        x_lo = np.where(lo_is_i[:, None], x[:, i], x[:, j])
        x_hi = np.where(lo_is_i[:, None], x[:, j], x[:, i])
        p = (1.0 - le[:, None]) * x_lo + le[:, None] * x_hi
        p = np.where(cut[:, None], p, 0.0)
        ends.append((cut, p))
        rim_sum += p
        rim_n += cut
    # the rim segment of replicas with exactly two rim points
    k = np.zeros(len(rep), dtype=np.int64)
    for cut, p in ends:
        idx = np.flatnonzero(cut & (k < 2))
        rim_pts[idx, k[idx]] = p[idx]
        k[idx] += 1
    normal = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    c_mat = (x * mat[:, :, None]).sum(axis=1) / np.maximum(mat.sum(axis=1), 1)[:, None]
    c_rim = rim_sum / np.maximum(rim_n, 1)[:, None]
    m = c_mat - c_rim
    m -= (m * normal).sum(axis=1, keepdims=True) * normal
    two = rim_n == 2
    t = rim_pts[:, 1] - rim_pts[:, 0]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    m[two] -= (m[two] * t[two]).sum(axis=1, keepdims=True) * t[two]
    norm = np.linalg.norm(m, axis=1)
    ok = (rim_n > 0) & (mat.any(axis=1)) & (norm > 0)
    m = m[ok] / norm[ok, None]
    return keys[ok], lp.cell_gid[cp[ok]].astype(np.int64), m


IntersectionCheck = Callable[[npt.NDArray[np.int64], npt.NDArray[np.float64]], npt.ArrayLike]


def perturb_cracks(
    sys, amount: float | None = None, cells=None, check: IntersectionCheck | None = None
) -> PerturbInfo:
    """Move the nodes of cut shell replicas in plane, away from the crack (collective).

    Args:
        sys: a :class:`~vnode_dolfinx.shells.ShellMechanics` (``sys.u`` is changed;
            ``sys.v`` is not).
        amount: the displacement of each moved node; default ``1e-9`` times the body's
            bounding-box diagonal ("just larger than round-off"). 0 moves nothing.
        cells: global ids of the parent cells whose replicas move (the same on every
            rank); default every cut cell.
        check: a function ``check(faces (m, 3), x (n, 3)) -> pairs (p, 2)`` of the
            intersecting face pairs of a surface, run (on rank 0) on the gathered
            material surface after the move, e.g. the exact
            :func:`vnode_dolfinx.collisions.surface_self_intersections` (costs a gather
            of the whole surface); None: not checked.

    Returns:
        A :class:`PerturbInfo`.

    Raises:
        ValueError: on every rank, before anything moves, for a negative, NaN or
            infinite ``amount`` or a body that is not a shell.
    """
    comm = sys.comm
    sel = None
    with collective_errors(comm, (ValueError,)):
        a = _check(sys, amount)
        if check is not None and not callable(check):
            raise ValueError(
                f"check must be a function (faces, x) -> intersecting pairs, such as "
                f"collisions.surface_self_intersections, or None; got {check!r}"
            )
        if cells is not None:
            try:
                sel = np.asarray(cells, dtype=np.int64).ravel()
            except (TypeError, ValueError):
                msg = f"cells must be global cell ids (integers), got {cells!r}"
                raise ValueError(msg) from None
    if a < 0.0:
        a = DEFAULT_RELATIVE_AMOUNT * _body_size(sys)
    bk = sys.block_keys()  # collective
    keys, cgid, m = _replica_directions(sys, sel, bk)
    parts = comm.allgather((keys, cgid, m))
    keys = np.concatenate([p[0] for p in parts])
    cgid = np.concatenate([p[1] for p in parts])
    m = np.concatenate([p[2] for p in parts])
    n_rep = len(keys)
    # one row per (node, replica), in a rank-independent order
    node = keys.ravel()
    rid = np.repeat(cgid, 3)
    dirs = np.repeat(m, 3, axis=0)
    order = np.lexsort((dirs[:, 2], dirs[:, 1], dirs[:, 0], rid, node))
    node, dirs = node[order], dirs[order]
    unode, start = np.unique(node, return_index=True)
    total = np.add.reduceat(dirs, start, axis=0) if len(unode) else np.zeros((0, 3))
    count = np.diff(np.r_[start, len(node)])
    size = np.linalg.norm(total, axis=1)
    moving = size > 1e-3 * count  # directions that do not cancel
    disp = np.zeros((len(unode), 3))
    disp[moving] = a * total[moving] / size[moving, None]
    if a > 0.0 and len(unode):
        pos = np.minimum(np.searchsorted(unode, bk), len(unode) - 1)
        hit = unode[pos] == bk
        u = sys.arr(sys.u)
        u[hit] += disp[pos[hit]]
        if sys.embedded is not None:
            sys.embedded.update(u, sys.arr(sys.v))
    inter = None
    if check is not None:
        inter = _count_intersections(sys, check)
    return PerturbInfo(
        amount=a,
        cut_replicas=int(n_rep),
        moved_nodes=int(moving.sum()) if a > 0.0 else 0,
        cancelled_nodes=int((~moving).sum()),
        intersections=inter,
    )


def _count_intersections(sys, check: IntersectionCheck) -> int:
    """Intersecting face pairs of the gathered material surface (collective)."""
    frame = gather_surface(sys.body, sys.u)
    n = len(check(frame.faces, frame.x)) if sys.comm.rank == 0 else 0
    return int(sys.comm.bcast(n, root=0))


class CrackPerturbation:
    """A ``Scene`` hook: after every topology change, :func:`perturb_cracks` on the cells
    whose cut changed since the last call (new cut cells, or a changed cut mask).

    Use as ``Scene(..., after_topology_change=[CrackPerturbation()])`` or call it with the
    scene (or a system, ``hook.apply(sys)``) after cutting by hand.

    Attributes:
        amount, check: passed to :func:`perturb_cracks`.
        history: the :class:`PerturbInfo` of every call.
    """

    def __init__(self, amount: float | None = None, check: IntersectionCheck | None = None):
        self.amount = amount
        self.check = check
        self.history: list[PerturbInfo] = []
        self._seen = np.zeros((0, 2), dtype=np.int64)  # (gid, mask) last seen

    def __call__(self, scene) -> None:
        self.apply(scene.system)

    def checkpoint_state(self, scene) -> dict:
        """For checkpoints: the ``(cell, mask)`` pairs seen last (global)."""
        return {"seen": self._seen}

    def restore_state(self, scene, state: dict) -> None:
        self._seen = np.asarray(state["seen"], dtype=np.int64).reshape(-1, 2)

    def apply(self, sys) -> PerturbInfo:
        """Perturb the replicas of newly cut cells of ``sys`` (collective)."""
        gid, mask = cut_cells(sys.body)
        parts = sys.comm.allgather((gid, mask))
        gid = np.concatenate([p[0] for p in parts])
        mask = np.concatenate([p[1] for p in parts])
        pairs = np.stack([gid, mask], axis=1)
        old = self._seen
        if len(old):
            code = np.unique(np.concatenate([old, pairs]), axis=0, return_inverse=True)[1]
            code = np.ravel(code)
            new = gid[~np.isin(code[len(old) :], code[: len(old)])]
        else:
            new = gid
        info = perturb_cracks(sys, self.amount, cells=new, check=self.check)
        self._seen = pairs
        self.history.append(info)
        return info
