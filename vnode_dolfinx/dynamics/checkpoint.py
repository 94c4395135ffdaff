"""Checkpoints of a running :class:`~vnode_dolfinx.dynamics.Scene`, restarts, and faults.

A checkpoint holds everything a scene needs to go on, in a form that does not depend
on the number of ranks (docs/reliability.md):

- the parent mesh (vertex coordinates by global vertex id, cells by global cell id)
  and the cut state: the embedded node of every cut edge (named by its two global
  vertex ids), the cut mask, void corners and octahedron centre of every cell.
  The simulation topology is a function of the cut state alone, so a restart builds
  the same mesh again (:meth:`~vnode_dolfinx.bridge.cutbody.CutBody.reset_state`);
- every field on the simulation mesh: displacement and velocity per sim node, named
  ``(parent vertex, index among the vertex's nodes)``; the plastic state per replica,
  named ``(parent cell, corner mask of its material)``; a subclass's extra state
  (:meth:`~vnode_dolfinx.dynamics.Mechanics.extra_state`: a shell's hinge rest angles);
- the time, the step count, the body's epoch, which scheduled cuts are done, the
  integrator's history (:meth:`~vnode_dolfinx.dynamics.Integrator.checkpoint_state`);
- the state of every scene component that has one, by a stable name (``fracture``,
  ``collider0``, ... in the order of ``Scene(obstacles=..., self_collision=...)``,
  ``hook0``, ... for ``after_topology_change``). A component takes part through two
  methods (duck typed, so fracture and collisions, which sit above this module, need
  no import of it)::

      component.checkpoint_state(scene) -> dict[str, array]   # collective; rank 0's
      component.restore_state(scene, state: dict) -> None      # collective; same dict
                                                               # on every rank

  Values must be NumPy arrays (or numbers) of plain dtypes, independent of the rank
  count; only rank 0's dict is written.

The file is a NumPy ``.npz`` archive (uncompressed zip, one ``.npy`` member per array,
each with its zip CRC-32) written by rank 0 from arrays gathered there, plus a member
``meta`` (UTF-8 JSON): the format name and version, a description of the scene (to
refuse a checkpoint of another scene), the rank count it was written on and a SHA-256
of every array. Rank 0 writes to a temporary name in the same directory, flushes and
syncs it, then renames it over the target (``os.replace``, atomic on POSIX), so a
checkpoint is complete or absent and a killed write leaves the previous one intact
(the file layer is :mod:`vnode_dolfinx.core.checkpoint_file`).

Faults: :class:`FaultPolicy` says what the scene checks after every step and whether a
failed step is retried with a smaller one; :class:`SimulationFault` is what it raises
(on every rank alike), naming the step, the time and the cell.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.core import CutError, CutState
from vnode_dolfinx.core.checkpoint_file import (
    FORMAT,
    VERSION,
    CheckpointError,
    array_digest,
    read_checkpoint_file,
    write_checkpoint_file,
)
from vnode_dolfinx.physics.plasticity import PlasticState

from .system import match_rows

__all__ = [
    "FaultPolicy",
    "cell_of_blocks",
    "min_jacobian_cell",
    "PeriodicCheckpoints",
    "SimulationFault",
    "read_checkpoint",
    "read_checkpoint_file",
    "restore_checkpoint",
    "write_checkpoint",
]


class SimulationFault(RuntimeError):
    """A step that went wrong (raised on every rank alike).

    Attributes:
        kind: ``"nan"`` (NaN or inf in the state), ``"solver"`` (a Newton or linear
            solve failed) or ``"inversion"`` (a cell's ``det F`` below the policy's
            ``min_jacobian``).
        step: the step that failed (the scene's step count after it would have been).
        t: the time at the start of the step [s]; dt: the step tried last [s].
        cell: global parent cell id of the offending cell (-1 if none is known).
        checkpoint: the last checkpoint written by the scene's periodic checkpoints
            (kept), or None.
    """

    def __init__(
        self,
        message: str,
        kind: str = "",
        step: int = -1,
        t: float = np.nan,
        dt: float = np.nan,
        cell: int = -1,
        checkpoint: str | None = None,
    ):
        super().__init__(message)
        self.kind, self.step, self.t, self.dt = kind, step, t, dt
        self.cell, self.checkpoint = cell, checkpoint


@dataclass
class FaultPolicy:
    """What a scene checks after every step, and whether it retries a failed step.

    After the integrator (and the collisions) of every step the scene checks the state
    for NaN or inf, catches a failed Newton or linear solve, and checks that no cell's
    ``J = det F`` fell below ``min_jacobian``. A failed step raises
    :class:`SimulationFault` naming the step, time and cell, unless retries are left:
    then the state goes back to the start of the step (exactly) and the step is tried
    again with ``dt * factor``.

    Attributes:
        retries: tries with a smaller step before giving up (0: stop at once).
        factor: the step is multiplied by this at every retry, in (0, 1).
        min_jacobian: a cell with ``det F`` below this is a fault. ``None`` (default):
            the material's tolerance: 0 for a UFL material (its ``log J`` has no value
            there), none for the invertible diagonalized materials (they extrapolate
            through inversion), -inf for shells (no volume ratio).
    """

    retries: int = 0
    factor: float = 0.5
    min_jacobian: float | None = None

    def __post_init__(self):
        if int(self.retries) != self.retries or self.retries < 0:
            raise ValueError(f"FaultPolicy: retries must be an integer >= 0, got {self.retries!r}")
        if not (0 < self.factor < 1):
            raise ValueError(f"FaultPolicy: factor must lie in (0, 1), got {self.factor!r}")
        if self.min_jacobian is not None and np.isnan(self.min_jacobian):
            raise ValueError("FaultPolicy: min_jacobian must be a number or None")

    def jacobian_limit(self, sys) -> float:
        """The ``min_jacobian`` in force for ``sys`` (see the attribute)."""
        if self.min_jacobian is not None:
            return float(self.min_jacobian)
        if getattr(sys.forms, "kind", "") == "ufl":
            return 0.0
        return -np.inf


def read_checkpoint(path, comm: MPI.Comm = MPI.COMM_SELF) -> tuple[dict, dict[str, np.ndarray]]:
    """Read and verify a checkpoint (collective on ``comm``: rank 0 reads, every rank
    gets the result).

    Returns:
        ``(meta, arrays)``: the JSON header and the arrays by name.

    Raises:
        CheckpointError: on every rank, for a missing, truncated or corrupted file
            (zip CRC-32 and SHA-256 of every array) or another format version.
    """
    path = Path(path)
    got = None
    with collective_errors(comm, (CheckpointError,)):
        if comm.rank == 0:
            got = read_checkpoint_file(path)
    return comm.bcast(got, root=0)


# ---------------------------------------------------------------------- collecting
def _cat(parts, width=None, dtype=None):
    """Concatenate the gathered parts (rows); ``width``: the shape of a row."""
    arrs = [np.asarray(p) for p in parts]
    if width is not None:
        arrs = [a.reshape(len(a), *width) for a in arrs]
    out = np.concatenate(arrs)
    return out if dtype is None else out.astype(dtype)


def _body_arrays(body) -> dict | None:
    """The parent mesh and the cut state in global numbering, on rank 0."""
    lp, st, comm = body.local, body.state, body.comm
    own = lp.owned
    par = lp.parent
    e = np.flatnonzero(st.has_node)
    local = (
        lp.cell_gid[own],
        lp.vertex_gid[par.cells[own]],
        st.mask[own],
        st.void[own],
        st.centre[own],
        lp.vertex_gid,
        par.x,
        lp.vertex_gid[par.edges[e]],
        st.lam[e],
    )
    parts = comm.gather(local, root=0)
    if comm.rank != 0:
        return None
    k, gdim, w = par.cells.shape[1], par.x.shape[1], st.centre.shape[1]
    cg = _cat([p[0] for p in parts], dtype=np.int64)
    o = np.argsort(cg)
    vg = _cat([p[5] for p in parts], dtype=np.int64)
    vx = _cat([p[6] for p in parts], (gdim,))
    vg, first = np.unique(vg, return_index=True)
    eg = _cat([p[7] for p in parts], (2,), np.int64)
    el = _cat([p[8] for p in parts], dtype=np.float64)
    eg, efirst = np.unique(eg, axis=0, return_index=True)
    return {
        "parent/x": vx[first],
        "parent/vertex_gid": vg,
        "parent/cell_gid": cg[o],
        "parent/cells": _cat([p[1] for p in parts], (k,), np.int64)[o],
        "cut/mask": _cat([p[2] for p in parts], dtype=np.int64)[o],
        "cut/void": _cat([p[3] for p in parts], dtype=np.int64)[o],
        "cut/centre": _cat([p[4] for p in parts], (w,), np.float64)[o],
        "cut/edges": eg.reshape(-1, 2),
        "cut/lam": el[efirst],
        "cut/eps": np.array(float(st.eps)),
        "body/epoch": np.array(int(body.epoch)),
    }


def _value(v) -> str:
    """A short, stable text of a parameter value (0-d arrays as numbers)."""
    if isinstance(v, (bool, np.bool_)):
        return repr(bool(v))
    if np.ndim(v) == 0 and isinstance(v, (int, float, np.number, np.ndarray)):
        return repr(float(v)) if np.asarray(v).dtype.kind == "f" else repr(int(v))
    if isinstance(v, np.ndarray):
        return f"array{v.shape} sha256 {array_digest('', v)[:12]}"
    if dataclasses.is_dataclass(v):
        fields = ", ".join(f"{f.name}={_value(getattr(v, f.name))}" for f in dataclasses.fields(v))
        return f"{type(v).__name__}({fields})"
    return type(v).__name__ if callable(v) else repr(v)


def _describe(scene) -> dict:
    """What must agree between the scene that wrote a checkpoint and the one that
    restores it (JSON-able)."""
    sys = scene.system
    mat = sys.material
    return {
        "system": type(sys).__name__,
        "material": _value(mat) if dataclasses.is_dataclass(mat) else type(mat).__name__,
        "mass_rule": sys.mass_rule,
        "floor": float(sys.floor),
        "plasticity": _value(sys.plasticity),
        "integrator": type(scene.integrator).__name__,
        "gdim": int(sys.gdim),
        "cuts": len(scene.cuts),
        "components": sorted(scene.checkpoint_components()),
    }


def _as_array(name: str, value) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype.kind not in "biuf":
        raise CheckpointError(
            f"checkpoint: component state {name} has dtype {a.dtype}; only booleans, "
            "integers and floats can be stored"
        )
    return a


def _scene_arrays(scene) -> tuple[dict, dict]:
    """All arrays of a checkpoint (on rank 0; collective) and the meta header."""
    sys = scene.system
    arrays = _body_arrays(scene.body) or {}
    rows = {
        "system/u": sys.gather_blocks(sys.arr(sys.u)),
        "system/v": sys.gather_blocks(sys.arr(sys.v)),
    }
    if sys.plastic is not None:
        n = len(sys.kin.dofs)
        rows["system/Fp"] = sys.gather_cells(sys.plastic.Fp[:n])
        rows["system/plastic_strain"] = sys.gather_cells(sys.plastic.plastic_strain[:n])
    for name, (ids, values) in sys.extra_state().items():
        rows[f"extra/{name}"] = sys.gather_rows(ids, values, len(ids))
    for name, got in rows.items():
        if got is not None:
            arrays[f"{name}.ids"], arrays[name] = got
    istate = scene.integrator.checkpoint_state(sys)
    comps = {}
    for name, comp in scene.checkpoint_components().items():
        comps[name] = comp.checkpoint_state(scene)
    with collective_errors(sys.comm, (CheckpointError,)):
        if sys.comm.rank == 0:
            for k, v in istate.items():
                arrays[f"integrator/{k}"] = _as_array(f"integrator/{k}", v)
            for name, st in comps.items():
                for k, v in st.items():
                    arrays[f"component/{name}/{k}"] = _as_array(f"{name}/{k}", v)
    arrays["scene/t"] = np.array(float(sys.t))
    arrays["scene/step_count"] = np.array(int(sys.step_count))
    arrays["scene/cuts_done"] = np.array([bool(c.done) for c in scene.cuts], dtype=bool)
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "ranks": int(sys.comm.size),
        "step": int(sys.step_count),
        "t": float(sys.t),
        "scene": _describe(scene),
    }
    return arrays, meta


def write_checkpoint(scene, path) -> Path:
    """Write a checkpoint of ``scene`` to ``path`` (collective; see the module
    docstring for what it holds and how it is written).

    Returns:
        The path written.

    Raises:
        CheckpointError: on every rank, when the file cannot be written (the previous
            file at ``path``, if any, is left as it was) or a component's state is not
            storable.
    """
    path = Path(path)
    arrays, meta = _scene_arrays(scene)
    with collective_errors(scene.body.comm, (CheckpointError,)):
        if scene.body.comm.rank == 0:
            try:
                write_checkpoint_file(path, arrays, meta)
            except OSError as e:
                raise CheckpointError(f"checkpoint {path}: cannot be written ({e})") from e
    return path


# ---------------------------------------------------------------------- restoring
def _check_scene(path, meta: dict, scene) -> None:
    mine, theirs = _describe(scene), meta.get("scene", {})
    diff = [k for k in sorted(set(mine) | set(theirs)) if mine.get(k) != theirs.get(k)]
    if diff:
        k = diff[0]
        raise CheckpointError(
            f"checkpoint {path} was written by another scene: {k} is {theirs.get(k)!r} "
            f"there and {mine.get(k)!r} here"
        )


def _check_mesh(path, arrays: dict, body) -> None:
    lp = body.local
    vg, cg = arrays["parent/vertex_gid"], arrays["parent/cell_gid"]
    if len(vg) != lp.num_global_vertices or len(cg) != lp.num_global_cells:
        raise CheckpointError(
            f"checkpoint {path} is of another mesh: {len(vg)} vertices and {len(cg)} cells "
            f"there, {lp.num_global_vertices} and {lp.num_global_cells} here"
        )
    if not (np.array_equal(vg, np.arange(len(vg))) and np.array_equal(cg, np.arange(len(cg)))):
        raise CheckpointError(f"checkpoint {path} is corrupted: vertex or cell ids are not 0..n-1")
    x = arrays["parent/x"]
    if x.shape[1] != lp.parent.x.shape[1]:
        raise CheckpointError(
            f"checkpoint {path} is of another mesh: gdim {x.shape[1]} there, "
            f"{lp.parent.x.shape[1]} here"
        )
    scale = max(float(np.abs(x).max()) if x.size else 1.0, 1e-300)
    dx = np.abs(x[lp.vertex_gid] - lp.parent.x).max(axis=1)
    bad = np.flatnonzero(dx > 1e-12 * scale)
    first = _first_everywhere(body.comm, lp.vertex_gid[bad], lp.parent.x[bad])
    if first is not None:
        g, here_x = first
        raise CheckpointError(
            f"checkpoint {path} is of another mesh: vertex {g} is at {x[g].tolist()} "
            f"there and {here_x.tolist()} here"
        )
    cells = arrays["parent/cells"][lp.cell_gid]
    here = lp.vertex_gid[lp.parent.cells]
    bad = np.flatnonzero((cells != here).any(axis=1))
    first = _first_everywhere(body.comm, lp.cell_gid[bad], here[bad])
    if first is not None:
        g, corners = first
        raise CheckpointError(
            f"checkpoint {path} is of another mesh: cell {g} has vertices "
            f"{arrays['parent/cells'][g].tolist()} there and {corners.tolist()} here"
        )


def _first_everywhere(comm: MPI.Comm, gids, rows):
    """The smallest global id in ``gids (m,)`` over all ranks with its row of ``rows``,
    or None (collective), so a message does not depend on the rank count."""
    mine = (int(gids.min()), rows[int(np.argmin(gids))]) if len(gids) else None
    found = [f for f in comm.allgather(mine) if f is not None]
    return min(found, key=lambda f: f[0]) if found else None


def _local_cut_state(path, arrays: dict, body) -> CutState:
    lp, par = body.local, body.local.parent
    eps = float(arrays["cut/eps"])
    if eps != body.state.eps:
        raise CheckpointError(
            f"checkpoint {path} was written by another scene: the body's eps is {eps!r} "
            f"there and {body.state.eps!r} here"
        )
    lam = np.full(par.num_edges, np.nan)
    pos = match_rows(arrays["cut/edges"], lp.vertex_gid[par.edges])
    have = pos >= 0
    lam[have] = arrays["cut/lam"][pos[have]]
    try:
        return CutState(
            parent=par,
            lam=lam,
            mask=np.ascontiguousarray(arrays["cut/mask"][lp.cell_gid], dtype=np.int64),
            void=np.ascontiguousarray(arrays["cut/void"][lp.cell_gid], dtype=np.int64),
            eps=eps,
            centre=np.ascontiguousarray(arrays["cut/centre"][lp.cell_gid], dtype=np.float64),
        )
    except CutError as e:
        raise CheckpointError(f"checkpoint {path}: bad cut state ({e})") from e


def restore_checkpoint(scene, path) -> dict:
    """Put ``scene`` back into the state of the checkpoint at ``path`` (collective).

    ``scene`` must be built by the same script (same mesh, material, integrator and
    components); the rank count may differ from the one the checkpoint was written on.
    The file, the scene description and the mesh are all checked before anything
    changes, so nothing of the scene changes when the checkpoint is refused for them;
    state that does not fit the rebuilt mesh (a sim node or replica the file lacks:
    only possible for a file of another script with the same description) is refused
    after the body was rebuilt.

    Returns:
        The checkpoint's meta header.

    Raises:
        CheckpointError: on every rank, with what is wrong: truncated, corrupted,
            another format version, another mesh, another scene (naming the item that
            differs) or state that does not fit the rebuilt mesh.
    """
    body, sys, comm = scene.body, scene.system, scene.body.comm
    meta, arrays = read_checkpoint(path, comm)
    with collective_errors(comm, (CheckpointError,)):
        _check_scene(path, meta, scene)
        _check_mesh(path, arrays, body)
        state = _local_cut_state(path, arrays, body)
        if len(arrays["scene/cuts_done"]) != len(scene.cuts):
            raise CheckpointError(f"checkpoint {path}: another number of scheduled cuts")
    body.reset_state(state, epoch=int(arrays["body/epoch"]))
    sys.reset()
    with collective_errors(comm, (CheckpointError, ValueError)):
        blocks, cells = sys.block_ids(), sys.cell_ids()
        u = sys.scatter_rows(arrays["system/u.ids"], arrays["system/u"], blocks, "sim node")
        v = sys.scatter_rows(arrays["system/v.ids"], arrays["system/v"], blocks, "sim node")
        plastic = None
        if sys.plastic is not None:
            if "system/Fp" not in arrays:
                raise CheckpointError(f"checkpoint {path}: no plastic state")
            ids = arrays["system/Fp.ids"]
            plastic = PlasticState(
                sys.scatter_rows(ids, arrays["system/Fp"], cells, "replica"),
                sys.scatter_rows(ids, arrays["system/plastic_strain"], cells, "replica"),
            )
        extra = {}
        for key in arrays:
            if key.startswith("extra/") and not key.endswith(".ids"):
                extra[key[len("extra/") :]] = (arrays[f"{key}.ids"], arrays[key])
    sys.arr(sys.u)[:] = u
    sys.arr(sys.v)[:] = v
    if plastic is not None:
        sys.plastic = plastic
    if extra:
        sys.load_extra_state(extra)
    sys.t = float(arrays["scene/t"])
    sys.step_count = int(arrays["scene/step_count"])
    if sys.embedded is not None:
        sys.embedded.update(sys.arr(sys.u), sys.arr(sys.v))
    for c, done in zip(scene.cuts, arrays["scene/cuts_done"]):
        c.done = bool(done)
    scene.integrator.prepare(sys)
    scene.integrator.restore_state(sys, _sub(arrays, "integrator/"))
    for name, comp in scene.checkpoint_components().items():
        comp.restore_state(scene, _sub(arrays, f"component/{name}/"))
    return meta


def _sub(arrays: dict, prefix: str) -> dict:
    return {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}


# ---------------------------------------------------------------------- periodic
class PeriodicCheckpoints:
    """Checkpoints written by a scene every ``steps`` steps and/or every ``seconds``
    of wall time (rank 0's clock), keeping the last ``keep`` files
    (``Scene(checkpoints=PeriodicCheckpoints(...))``).

    Files are ``directory / f"{prefix}_{step:09d}.npz"``.

    Args:
        directory: where the files go (created on first write).
        steps: write after every step whose step count is a multiple of this.
        seconds: write after the first step at least this long after the last write
            (or the start).
        keep: how many of the newest files to keep (older ones are removed after each
            successful write).
        prefix: file name prefix.

    Attributes:
        written: paths written, oldest first (also those removed since).
    """

    def __init__(
        self,
        directory,
        steps: int | None = None,
        seconds: float | None = None,
        keep: int = 3,
        prefix: str = "checkpoint",
    ):
        if steps is None and seconds is None:
            raise ValueError("PeriodicCheckpoints: give steps, seconds or both")
        if steps is not None and (int(steps) != steps or steps < 1):
            raise ValueError(f"PeriodicCheckpoints: steps must be an integer >= 1, got {steps!r}")
        if seconds is not None and not (np.isfinite(seconds) and seconds > 0):
            raise ValueError(f"PeriodicCheckpoints: seconds must be > 0, got {seconds!r}")
        if int(keep) != keep or keep < 1:
            raise ValueError(f"PeriodicCheckpoints: keep must be an integer >= 1, got {keep!r}")
        if not prefix or "/" in prefix:
            raise ValueError(f"PeriodicCheckpoints: bad prefix {prefix!r}")
        self.directory = Path(directory)
        self.steps = None if steps is None else int(steps)
        self.seconds = None if seconds is None else float(seconds)
        self.keep = int(keep)
        self.prefix = prefix
        self.written: list[Path] = []
        self._last = time.monotonic()

    @property
    def latest(self) -> Path | None:
        """The newest checkpoint this object wrote (None before the first)."""
        return self.written[-1] if self.written else None

    def files(self) -> list[Path]:
        """The checkpoint files of this prefix in the directory, oldest first."""
        return sorted(self.directory.glob(f"{self.prefix}_[0-9]*.npz"))

    def due(self, scene) -> bool:
        """Whether a checkpoint is due after the step just taken (collective)."""
        n = scene.system.step_count
        by_steps = self.steps is not None and n % self.steps == 0
        by_time = False
        if self.seconds is not None:
            by_time = bool(scene.body.comm.bcast(time.monotonic() - self._last >= self.seconds))
        return by_steps or by_time

    def __call__(self, scene) -> Path | None:
        """Write a checkpoint if one is due (collective); returns its path or None."""
        if not self.due(scene):
            return None
        path = self.directory / f"{self.prefix}_{scene.system.step_count:09d}.npz"
        write_checkpoint(scene, path)
        self._last = time.monotonic()
        self.written.append(path)
        if scene.body.comm.rank == 0:
            for old in self.files()[: -self.keep]:
                old.unlink(missing_ok=True)
        scene.body.comm.barrier()
        return path


def cell_of_blocks(sys, bad: npt.NDArray[np.bool_]) -> int:
    """The smallest global parent cell id of the local cells that hold a dof block
    flagged in ``bad (num_local_blocks,)`` (collective); -1 if none anywhere."""
    dofs = sys.kin.dofs
    n = sys.kin.num_owned_cells
    hit = bad[dofs[:n]].any(axis=1)
    pg = sys.body.cell_parent_gid[:n]
    mine = int(pg[hit].min()) if hit.any() else np.iinfo(np.int64).max
    got = sys.comm.allreduce(mine, op=MPI.MIN)
    return -1 if got == np.iinfo(np.int64).max else int(got)


def min_jacobian_cell(sys) -> tuple[float, int]:
    """``(J, cell)``: the smallest ``det F`` over the owned cells of all ranks and the
    global parent cell id of that cell (ties: the smallest id); ``(inf, -1)`` for a
    system whose ``F`` is not square (shells) or without cells (collective)."""
    F = sys.deformation_gradient()
    n = sys.kin.num_owned_cells
    best = (np.inf, -1)
    if F.ndim == 3 and F.shape[1] == F.shape[2] and n:
        J = np.linalg.det(F[:n])
        pg = sys.body.cell_parent_gid[:n]
        j = float(J.min())
        best = (j, int(pg[J == j].min()))
    got = [b for b in sys.comm.allgather(best) if b[1] >= 0]
    return min(got) if got else (np.inf, -1)
