"""Checkpoints and restarts of running scenes (docs/reliability.md).

- a volume (2D slab) and a shell scene, with fracture: interrupted at step k and
  restored, each continues bit-identically (displacements, velocities, cut cells,
  events) through fracture events after the restart; under MPI the same cuts and
  events, fields to 1e-12 (docs/reliability.md: the parallel linear algebra is not
  reproducible to the bit run to run);
- the integrators' histories (the explicit scheme's critical step, Newmark's
  acceleration) restart bit-identically;
- truncated, bit-flipped, wrong-version, wrong-mesh and other-material files are each
  refused with their own message; a write killed half-way leaves the previous
  checkpoint loadable;
- periodic checkpoints keep the last K;
- restored on another rank count (1 -> 2, 1 -> 3, 2 -> 1, 3 -> 1) the cuts and fields
  agree to 1e-12 (collective, 2 and 3 ranks).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import cut_cells_with_planes
from vnode_dolfinx.core.checkpoint_file import write_checkpoint_file
from vnode_dolfinx.core.meshgen import rectangle_triangles, sheet_triangles
from vnode_dolfinx.dynamics import (
    BackwardEuler,
    CheckpointError,
    Gravity,
    Grip,
    ImplicitNewmark,
    PaperNewmark,
    PeriodicCheckpoints,
    Scene,
    read_checkpoint,
)
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import HenckyPlasticity, NeoHookean
from vnode_dolfinx.shells import ShellModel, shell_scene

W, H = 2.0, 1.0  # m
SPEED = 0.05  # m/s per grip
MATERIAL = NeoHookean(E=2.0e6, nu=0.3, density=1000.0)
# (checkpoint step, last step): fracture events come at every step from 5-6 on
STEPS = {"volume": (6, 8), "shell": (4, 6)}


def _notched_body(comm, kind: str):
    """A 2 x 1 slab (triangles; in the plane z = 0 for the shell) notched from the left."""
    if kind == "volume":
        x, c = rectangle_triangles((12, 6), (W, H))
        y0 = 0.5 * H + 0.5 * H / 6
    else:
        x, c = sheet_triangles((8, 4), (W, H))
        y0 = 0.5 * H + 0.5 * H / 4
    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)
    d = x.shape[1]

    def notch(st):
        xv = st.parent.x[st.parent.cells]
        lay = (xv[:, :, 1].min(axis=1) < y0) & (xv[:, :, 1].max(axis=1) > y0)
        cells = np.flatnonzero(lay & (xv[:, :, 0].mean(axis=1) < 0.5))
        n = np.zeros((len(cells), d))
        n[:, 1] = 1.0
        return cut_cells_with_planes(st, cells, y0 * n, n)

    body.apply_cut(notch)
    return body


def make_scene(comm, kind: str, material=MATERIAL, **options):
    """The fracturing scene of ``kind`` (``"volume"``: plastic 2D slab, backward Euler;
    ``"shell"``: the sheet as a thin shell with bending plasticity)."""
    body = _notched_body(comm, kind)
    fr = SceneFracture(Fracture(body.local.parent, (1.2e5, 1e9), beta1=4.0e4))
    v = (0.0, SPEED) if kind == "volume" else (0.0, SPEED, 0.0)
    top = Grip(lambda X: X[:, 1] > H - 1e-9, 0.0, velocity=v)
    bottom = Grip(lambda X: X[:, 1] < 1e-9, 0.0, velocity=tuple(-a for a in v))
    if kind == "volume":
        return Scene(
            body,
            material,
            BackwardEuler(rtol=1e-8),
            dt=0.1,
            plasticity=HenckyPlasticity(yield_strain=0.01, hardening=0.2),
            grips=[top, bottom],
            fracture=fr,
            **options,
        )
    shell = ShellModel(thickness=0.05, bending_yield=0.05)
    return shell_scene(
        body,
        material,
        shell,
        BackwardEuler(),
        dt=0.1,
        grips=[top, bottom],
        fracture=fr,
        pc="gamg",
        **options,
    )


def fingerprint(scene) -> dict:
    """Everything compared between runs, the same on every rank: state by sim node,
    counts, events."""
    sys_ = scene.system
    u = sys_.gather_blocks(np.column_stack([sys_.arr(sys_.u), sys_.arr(sys_.v)]))
    u = sys_.comm.bcast(u, root=0)
    events = [
        (e.t, e.step, e.cut_cells, e.fragments, e.max_plastic_strain)
        for e in (scene.fracture.events if scene.fracture is not None else [])
    ]
    return {
        "ids": u[0],
        "uv": u[1],
        "summary": scene.body.summary(),
        "events": events,
        "t": sys_.t,
        "step": sys_.step_count,
    }


@pytest.fixture(scope="module")
def shared_dir():
    """A temporary directory shared by all ranks for the whole module."""
    comm = MPI.COMM_WORLD
    d = Path(comm.bcast(tempfile.mkdtemp(prefix="vnode_ckpt_") if comm.rank == 0 else None))
    yield d
    comm.barrier()
    if comm.rank == 0:
        shutil.rmtree(d, ignore_errors=True)


def _uninterrupted(comm, kind, path):
    """Run to the last step, writing a checkpoint at the checkpoint step."""
    k, n = STEPS[kind]
    scene = make_scene(comm, kind)
    for _ in range(n):
        scene.step()
        if scene.system.step_count == k:
            scene.checkpoint(path)
            at_k = fingerprint(scene)
    return at_k, fingerprint(scene)


@pytest.fixture(scope="module")
def runs(shared_dir):
    """Per kind: the checkpoint file, the state at the checkpoint and at the end."""
    out = {}
    for kind in STEPS:
        path = shared_dir / f"{kind}.npz"
        at_k, end = _uninterrupted(MPI.COMM_WORLD, kind, path)
        out[kind] = (path, at_k, end)
    return out


def _same(a: dict, b: dict) -> list[str]:
    """Names of the fingerprint items that differ (bit for bit)."""
    bad = [k for k in ("summary", "events", "t", "step") if a[k] != b[k]]
    for k in ("ids", "uv"):
        if a[k].shape != b[k].shape or not np.array_equal(a[k], b[k]):
            bad.append(k)
    return bad


def _agree(a: dict, b: dict) -> list[str]:
    """``_same`` serially. Under MPI two runs of the same scene may differ in the last
    bits (MUMPS on 2 ranks; PETSc's assembly order of off-process entries on 3; an
    intermittent difference on 2 ranks with CG + GAMG, docs/reliability.md), so there:
    the same cuts and events, fields to 1e-12."""
    if MPI.COMM_WORLD.size == 1:
        return _same(a, b)
    bad = [k for k in ("summary", "t", "step") if a[k] != b[k]]
    if [e[1:4] for e in a["events"]] != [e[1:4] for e in b["events"]]:
        bad.append("events")
    if not np.array_equal(a["ids"], b["ids"]) or a["uv"].shape != b["uv"].shape:
        bad.append("ids")
    elif np.abs(a["uv"] - b["uv"]).max() > 1e-12 * np.abs(a["uv"]).max():
        bad.append("uv")
    return bad


@pytest.mark.parametrize("kind", sorted(STEPS))
def test_restart_continues_bit_identically_through_fracture(runs, kind, assert_all):
    path, at_k, end = runs[kind]
    k, n = STEPS[kind]
    scene = make_scene(MPI.COMM_WORLD, kind)
    meta = scene.restore(path)
    assert_all(meta["step"] == k and scene.system.step_count == k, str(meta))
    diff = _same(fingerprint(scene), at_k)
    assert_all(not diff, f"the restored state differs: {diff}")
    while scene.system.step_count < n:
        scene.step()
    got = fingerprint(scene)
    after = [e for e in got["events"] if e[1] > k]
    assert_all(len(after) >= 1, f"no fracture event after the restart: {got['events']}")
    diff = _agree(got, end)
    assert_all(not diff, f"{kind}: {diff} differ from the uninterrupted run")


def _tiny_scene(comm, integrator, **options):
    x, c = rectangle_triangles((4, 2), (W, H))
    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)
    body.cut_plane((1.1, 0.0), (1.0, 0.2))
    clamp = Grip(lambda X: X[:, 0] < 1e-9, 0.0)
    return Scene(
        body,
        NeoHookean(E=1e5, nu=0.3, density=100.0),
        integrator,
        dt=None if isinstance(integrator, PaperNewmark) else 0.02,
        loads=[Gravity((0.0, -9.81))],
        grips=[clamp],
        **options,
    )


@pytest.mark.parametrize(
    "make", [lambda: PaperNewmark(adapt_every=3), ImplicitNewmark], ids=["explicit", "newmark"]
)
def test_integrator_history_restarts_bit_identically(make, shared_dir, assert_all):
    comm = MPI.COMM_WORLD
    path = shared_dir / "tiny.npz"
    a = _tiny_scene(comm, make())
    a.run(steps=4)
    a.checkpoint(path)
    a.run(steps=4)
    b = _tiny_scene(comm, make())
    b.restore(path)
    b.run(steps=4)
    diff = _agree(fingerprint(a), fingerprint(b))
    assert_all(not diff, f"{diff} differ after the restart")


def _corrupt(src: Path, dst: Path, how: str) -> None:
    data = bytearray(src.read_bytes())
    if how == "truncated":
        dst.write_bytes(bytes(data[: len(data) // 2]))
    elif how == "bit-flipped":
        with zipfile.ZipFile(src) as zf:  # a bit in the middle of the displacements
            info = zf.getinfo("system/u.npy")
        pos = info.header_offset + 30 + len(info.filename) + info.file_size // 2
        data[pos] ^= 0x10
        dst.write_bytes(bytes(data))
    else:  # "version": a well-formed file of another format version
        meta, arrays = read_checkpoint(src)
        meta["version"] = 99
        write_checkpoint_file(dst, arrays, meta)


@pytest.mark.parametrize(
    "how, message",
    [
        ("truncated", "is truncated or incomplete"),
        ("bit-flipped", "is corrupted: member system/u.npy fails its checksum"),
        ("version", "has format version 99; this vnode_dolfinx reads version 1"),
    ],
)
def test_damaged_files_are_refused_with_their_own_message(runs, how, message, assert_all):
    comm = MPI.COMM_WORLD
    path = runs["volume"][0]
    bad = path.with_name(f"bad-{how}.npz")
    if comm.rank == 0:
        _corrupt(path, bad, how)
    comm.barrier()
    scene = make_scene(comm, "volume")
    before = fingerprint(scene)
    try:
        scene.restore(bad)
        raised = "nothing raised"
    except CheckpointError as e:
        raised = str(e)
    assert_all(message in raised, raised)
    assert_all(not _same(fingerprint(scene), before), "a refused restore changed the scene")


def test_other_mesh_and_other_material_are_refused(runs, assert_all):
    comm = MPI.COMM_WORLD
    path = runs["volume"][0]
    other = make_scene(comm, "volume", material=NeoHookean(E=3.0e6, nu=0.3, density=1000.0))
    before = fingerprint(other)
    try:
        other.restore(path)
        raised = ""
    except CheckpointError as e:
        raised = str(e)
    assert_all(
        "written by another scene: material is 'NeoHookean(E=2000000.0, nu=0.3" in raised, raised
    )
    # the mesh moved (in a file of this scene): refused naming the first vertex
    meta, arrays = read_checkpoint(path)
    meta["scene"]["material"] = meta["scene"]["material"].replace("E=2000000.0", "E=3000000.0")
    arrays["parent/x"] = arrays["parent/x"] + np.array([0.0, 1e-3])
    moved = path.with_name("moved.npz")
    if comm.rank == 0:
        write_checkpoint_file(moved, arrays, meta)
    comm.barrier()
    try:
        other.restore(moved)
        raised = ""
    except CheckpointError as e:
        raised = str(e)
    assert_all(not _same(fingerprint(other), before), "a refused restore changed the scene")
    assert_all(
        "is of another mesh: vertex 0 is at [0.0, 0.001] there and [0.0, 0.0]" in raised, raised
    )


_KILLED_WRITER = """
import sys, time
from vnode_dolfinx.core import checkpoint_file as ck
meta, arrays = ck.read_checkpoint_file(sys.argv[1])
real = ck.save_arrays
def slow(f, arrays):  # half the archive, then hang until killed
    import io
    buf = io.BytesIO()
    real(buf, arrays)
    f.write(buf.getvalue()[: buf.tell() // 2])
    f.flush()
    print("writing", flush=True)
    time.sleep(120)
ck.save_arrays = slow
meta["step"] = -1
ck.write_checkpoint_file(sys.argv[2], arrays, meta)
"""


def _child_env() -> dict[str, str]:
    prefixes = ("OMPI_", "PMIX_", "PMI_", "HYDRA_", "MPIR_", "OPAL_", "ORTE_", "MPICH_")
    env = {k: v for k, v in os.environ.items() if not k.startswith(prefixes)}
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def test_a_killed_write_leaves_the_previous_checkpoint(runs, assert_all):
    comm = MPI.COMM_WORLD
    src = runs["volume"][0]
    verdict = ""
    if comm.rank == 0:  # one child process, killed while it writes
        target = src.with_name("killed.npz")
        shutil.copy(src, target)
        child = subprocess.Popen(
            [sys.executable, "-c", _KILLED_WRITER, str(src), str(target)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=_child_env(),
            text=True,
        )
        line = child.stdout.readline()
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
        partial = list(target.parent.glob(".killed.npz.tmp-*"))
        meta, _ = read_checkpoint(target)
        try:
            read_checkpoint(partial[0]) if partial else None
            refused = ""
        except CheckpointError as e:
            refused = str(e)
        verdict = "; ".join(
            msg
            for ok, msg in [
                (line.strip() == "writing", f"the child did not start writing: {line!r}"),
                (meta["step"] == STEPS["volume"][0], f"the previous checkpoint changed: {meta}"),
                (len(partial) == 1, f"expected one partial temporary file, got {partial}"),
                ("truncated" in refused, f"the partial file was not refused: {refused!r}"),
            ]
            if not ok
        )
    verdict = comm.bcast(verdict)
    assert_all(not verdict, verdict)


def test_periodic_checkpoints_keep_the_last_ones(shared_dir, assert_all):
    comm = MPI.COMM_WORLD
    d = shared_dir / "periodic"
    every = PeriodicCheckpoints(d, steps=2, keep=2)
    scene = _tiny_scene(comm, PaperNewmark(), checkpoints=every)
    scene.run(steps=7)
    names = [p.name for p in every.files()]
    want = ["checkpoint_000000004.npz", "checkpoint_000000006.npz"]
    assert_all(names == want, f"{names} != {want}")
    assert_all(every.latest == d / want[-1], str(every.latest))
    meta, _ = read_checkpoint(every.latest, comm)
    assert_all(meta["step"] == 6 and meta["ranks"] == comm.size, json.dumps(meta)[:200])
    with pytest.raises(ValueError, match="give steps, seconds or both"):
        PeriodicCheckpoints(d)


@pytest.mark.mpi(min_size=2)
def test_restore_on_another_rank_count(shared_dir, assert_all):
    """1 -> N and N -> 1 (N = 2, 3): the same cuts and fields to 1e-12."""
    comm = MPI.COMM_WORLD
    k, n = STEPS["volume"]
    path = shared_dir / f"serial-{comm.size}.npz"
    ref = None
    if comm.rank == 0:
        ref = _uninterrupted(MPI.COMM_SELF, "volume", path)
    at_k, end = comm.bcast(ref)
    scene = make_scene(comm, "volume")
    scene.restore(path)  # 1 -> N
    got_k = fingerprint(scene)
    assert_all(not _same(got_k, at_k), f"1 -> {comm.size}: {_same(got_k, at_k)} differ")
    while scene.system.step_count < n:
        scene.step()
    got = fingerprint(scene)
    scale = float(np.abs(end["uv"]).max())
    err = float(np.abs(got["uv"] - end["uv"]).max()) if got["uv"].shape == end["uv"].shape else 1.0
    same_cuts = got["summary"] == end["summary"] and [e[1:4] for e in got["events"]] == [
        e[1:4] for e in end["events"]
    ]
    assert_all(same_cuts, f"1 -> {comm.size}: {got['summary']} {got['events']} vs {end}")
    assert_all(
        np.array_equal(got["ids"], end["ids"]) and err <= 1e-12 * scale, f"max difference {err}"
    )
    back = shared_dir / f"from-{comm.size}.npz"
    scene.checkpoint(back)  # N -> 1
    verdict = ""
    if comm.rank == 0:
        serial = make_scene(MPI.COMM_SELF, "volume")
        serial.restore(back)
        bad = _same(fingerprint(serial), got)
        verdict = f"{comm.size} -> 1: {bad} differ" if bad else ""
    verdict = comm.bcast(verdict)
    assert_all(not verdict, verdict)


def _falling_cut_block(comm):
    """A cut 3 x 2 x 2 block falling onto the ground, with self-collision."""
    from vnode_dolfinx.bridge.meshes import box_simplices
    from vnode_dolfinx.collisions import Plane, RigidCollider, SelfCollider

    x, cells = box_simplices((3, 2, 2), upper=(0.3, 0.2, 0.2))
    x = x + np.array([0.0, 0.0, 0.002])
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    body.cut_plane((0.16, 0.1, 0.1), (1.0, 0.2, 0.1))
    return Scene(
        body,
        NeoHookean(E=1e5, nu=0.3, density=1000.0),
        PaperNewmark(),
        dt=2e-3,
        loads=[Gravity((0.0, 0.0, -9.81))],
        obstacles=[RigidCollider(Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)))],
        self_collision=SelfCollider(thickness=1e-3),
    )


def test_collision_state_restarts_bit_identically(shared_dir, assert_all):
    comm = MPI.COMM_WORLD
    path = shared_dir / "collisions.npz"
    a = _falling_cut_block(comm)
    a.run(steps=3)
    a.checkpoint(path)
    a.run(steps=3)
    _, arrays = read_checkpoint(path, comm)
    saved = arrays.get("component/collider1/saved")
    assert_all(saved is not None and saved.shape[1] == 3, sorted(arrays)[:8])
    b = _falling_cut_block(comm)
    b.restore(path)
    b.run(steps=3)
    diff = _agree(fingerprint(a), fingerprint(b))  # explicit: no solver, bit for bit
    assert_all(not diff, f"{diff} differ after the restart")
    sa, sb = a.colliders[1].saved_surface[1], b.colliders[1].saved_surface[1]
    assert_all(np.array_equal(sa, sb), "the saved collision-free surfaces differ")
