"""Output of cut bodies a user opens: the material surface per frame, the simulation
mesh per topology epoch, and PNG pictures.

- :func:`gather_surface`: the deformed material surface of a :class:`CutBody`,
  assembled on one rank (vertices shared between ranks merged by their global
  identity). The surface is much smaller than the mesh.
- :class:`FrameWriter`: ``surface_NNNN.vtu`` per frame indexed by ``surface.pvd`` (a
  series whose mesh may change every frame), ``volume_epochE.xdmf`` per topology
  epoch with the Functions given, and PNGs.
- :func:`gather_volume`, :func:`write_volume_vtu`, :class:`VolumeWriter`: the
  simulation mesh with every field in one VTU file per frame (``meshio.read`` reads
  all of it back), gathered on one rank: the owned replicas of every rank (no ghost
  copies), each with its volume fraction; the same file on any number of ranks.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

import dolfinx.fem
import dolfinx.io

from vnode_dolfinx import _compat
from vnode_dolfinx._lazy import optional
from vnode_dolfinx._mpi import collective_errors

from .cutbody import CutBody
from .numbering import space_kind
from .output import colormap

__all__ = [
    "SurfaceFrame",
    "gather_surface",
    "sim_displacement",
    "write_surface_vtu",
    "render_surface_png",
    "FrameWriter",
    "VolumeFrame",
    "VolumeWriter",
    "gather_volume",
    "write_volume_vtu",
]


@dataclass
class SurfaceFrame:
    """The material surface, gathered (on the root rank).

    Attributes:
        x: ``(n, gdim)`` deformed positions.
        faces: ``(m, 3)`` triangles (volumes, shells) or ``(m, 2)`` segments (2D).
        u: ``(n, gdim)`` displacement.
        fragment: ``(m,)`` fragment label of each face.
    """

    x: npt.NDArray[np.float64]
    faces: npt.NDArray[np.int64]
    u: npt.NDArray[np.float64]
    fragment: npt.NDArray[np.int64]


def sim_displacement(body: CutBody, u: dolfinx.fem.Function | None) -> npt.NDArray[np.float64]:
    """``(num_sim_nodes, gdim)`` a P1 vector Function's value at every local sim node of
    ``body.topology`` (zero where no local cell has the node, and everywhere for
    ``u=None``): ``surf.W @ (body.topology.x + sim_displacement(body, u))`` is the
    deformed material surface of ``body.surface()``."""
    topo = body.topology
    gdim = topo.parent.gdim
    disp = np.zeros((topo.num_nodes, gdim))
    if u is not None:
        V = u.function_space
        bs = V.dofmap.index_map_bs
        s2d = body.numbering.sim_to_dof(V)
        has = s2d >= 0
        disp[has] = u.x.array.reshape(-1, bs)[s2d[has]][:, :gdim]
    return disp


def gather_surface(
    body: CutBody, u: dolfinx.fem.Function | None = None, root: int = 0, scale: float = 1.0
) -> SurfaceFrame | None:
    """The deformed material surface on ``root`` (collective).

    Args:
        body: the cut body.
        u: P1 vector displacement on ``body.mesh`` (None: rest shape).
        root: receiving rank.
        scale: displacement magnification of the positions.

    Returns:
        The frame on ``root``, None on the other ranks.
    """
    comm = body.comm
    surf, keep = body.surface()
    faces = surf.faces[keep]
    used, inv = np.unique(faces, return_inverse=True)
    inv = inv.reshape(faces.shape)
    W = surf.W[used]
    disp = sim_displacement(body, u)
    x = np.asarray(W @ (body.topology.x + scale * disp))
    us = np.asarray(W @ disp)
    # global identity of each vertex: (kind, a, b)
    gid = body.numbering.node_gid
    kind = surf.vertex_kind[used]
    key = np.zeros((len(used), 3), dtype=np.int64)
    key[:, 0] = kind
    Wc = W.tocsr()
    Wc.sort_indices()
    nnz = np.diff(Wc.indptr)
    first = Wc.indices[Wc.indptr[:-1]] if len(used) else np.zeros(0, np.int64)
    node = kind == 0
    key[node, 1] = gid[first[node]]
    emb = np.flatnonzero(kind == 1)
    if len(emb):
        a = gid[Wc.indices[Wc.indptr[emb]]]
        b = gid[Wc.indices[Wc.indptr[emb] + np.minimum(nnz[emb] - 1, 1)]]
        key[emb, 1], key[emb, 2] = np.minimum(a, b), np.maximum(a, b)
    ctr = np.flatnonzero(kind == 2)
    key[ctr, 1], key[ctr, 2] = comm.rank, ctr
    labels, _ = body.fragment_labels()
    rep_cell = body.numbering.replica_cell
    frag = labels[rep_cell[surf.face_replica[keep]]] if len(faces) else np.zeros(0, np.int64)
    parts = comm.gather((key, x, us, inv, frag), root=root)
    if comm.rank != root:
        return None
    keys = np.concatenate([p[0] for p in parts])
    xs = np.concatenate([p[1] for p in parts])
    uu = np.concatenate([p[2] for p in parts])
    offs = np.r_[0, np.cumsum([len(p[0]) for p in parts])]
    fcs = np.concatenate([p[3] + offs[r] for r, p in enumerate(parts)])
    frs = np.concatenate([p[4] for p in parts])
    uk, first_i, ginv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    ginv = np.ravel(ginv)
    return SurfaceFrame(
        x=xs[first_i],
        faces=ginv[fcs].reshape(fcs.shape),
        u=uu[first_i],
        fragment=frs.astype(np.int64),
    )


def write_surface_vtu(path: str | Path, frame: SurfaceFrame) -> Path:
    """Write a gathered surface with point data ``u`` and cell data ``fragment``."""
    meshio = optional("meshio", needed_for="write_surface_vtu", install="pip install meshio")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    x = frame.x if frame.x.shape[1] == 3 else np.column_stack([frame.x, np.zeros(len(frame.x))])
    u = frame.u if frame.u.shape[1] == 3 else np.column_stack([frame.u, np.zeros(len(frame.u))])
    kind = "triangle" if frame.faces.shape[1] == 3 else "line"
    meshio.Mesh(
        x, [(kind, frame.faces)], point_data={"u": u}, cell_data={"fragment": [frame.fragment]}
    ).write(path)
    return path


def render_surface_png(
    path: str | Path,
    frame: SurfaceFrame,
    *,
    title: str | None = None,
    view: tuple[float, float] = (22.0, -58.0),
    dpi: int = 120,
    bounds: npt.ArrayLike | None = None,
) -> Path:
    """A headless PNG of the surface: faces coloured by fragment and shaded by their
    orientation (3D), or segments coloured by fragment (2D).

    Args:
        bounds: ``(2, gdim)`` fixed axis limits (so frames of a film line up).
    """
    Figure = optional("matplotlib.figure", needed_for="render_surface_png").Figure
    FigureCanvasAgg = optional("matplotlib.backends.backend_agg").FigureCanvasAgg
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(8, 5), dpi=dpi)
    FigureCanvasAgg(fig)
    cmap = colormap("tab10")
    x, f = frame.x, frame.faces
    lo, hi = (x.min(axis=0), x.max(axis=0)) if bounds is None else np.asarray(bounds)
    if f.shape[1] == 3:
        Poly3DCollection = optional("mpl_toolkits.mplot3d.art3d").Poly3DCollection
        ax = fig.add_axes((0.0, 0.0, 1.0, 0.9), projection="3d")
        tri = x[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        light = np.array([0.4, -0.5, 0.75])
        shade = 0.45 + 0.55 * np.clip(n @ (light / np.linalg.norm(light)), 0, 1)
        base = cmap(frame.fragment % 10)[:, :3]
        colors = np.column_stack([base * shade[:, None], np.ones(len(f))])
        ax.add_collection3d(
            Poly3DCollection(tri, facecolors=colors, edgecolors=(0, 0, 0, 0.25), linewidths=0.1)
        )
        span = np.maximum(hi - lo, 1e-3 * float(np.max(hi - lo)))
        for setter, a, s in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, span):
            setter(a, a + s)
        try:
            ax.set_box_aspect(tuple(span), zoom=0.95)
        except TypeError:  # matplotlib < 3.6
            ax.set_box_aspect(tuple(span))
        ax.view_init(elev=view[0], azim=view[1])
        ax.set_axis_off()
    else:
        LineCollection = optional("matplotlib.collections").LineCollection
        ax = fig.add_axes((0.05, 0.05, 0.9, 0.85))
        ax.add_collection(LineCollection(x[f], colors=cmap(frame.fragment % 10), linewidths=1.2))
        pad = 0.05 * float(np.max(hi - lo))
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
    if title:
        fig.suptitle(title)
    fig.savefig(path)
    return path


class FrameWriter:
    """Writes the frames of a run into ``outdir`` (collective calls, rank 0 writes).

    Files: ``surface_NNNN.vtu`` and ``surface.pvd`` (open the .pvd in ParaView),
    ``volume_epochE.xdmf`` (the simulation mesh of topology epoch E with the Functions
    passed to :meth:`write`), and ``frame_NNNN.png`` when ``png=True``.

    It is also a :class:`~vnode_dolfinx.dynamics.Scene` output:
    ``Scene(..., outputs=[FrameWriter(outdir, comm, every=10)])`` writes a frame of the
    scene's body and displacement every ``every`` steps (:meth:`__call__`) and closes
    the XDMF file at the end of :meth:`Scene.run`.

    Args:
        outdir: Output directory (created on rank 0).
        comm: The body's communicator.
        png: Also render ``frame_NNNN.png``.
        bounds: Fixed picture bounds ``(2, gdim)`` (default: each frame's own).
        every: As a scene output, write every ``every`` steps.
    """

    def __init__(
        self,
        outdir: str | Path,
        comm: MPI.Comm,
        png: bool = True,
        bounds: npt.ArrayLike | None = None,
        every: int = 1,
    ):
        self.every = every
        self.outdir = Path(outdir)
        self.comm = comm
        self.png = png
        self.bounds = bounds
        self.frames: list[tuple[float, str]] = []
        self._xdmf = None
        self._xdmf_epoch = -1
        if comm.rank == 0:
            self.outdir.mkdir(parents=True, exist_ok=True)
        comm.barrier()

    def write(
        self,
        body: CutBody,
        t: float,
        u: dolfinx.fem.Function | None = None,
        functions: typing.Sequence[dolfinx.fem.Function] = (),
        title: str | None = None,
        scale: float = 1.0,
    ) -> None:
        """Write one frame at time ``t``."""
        frame = gather_surface(body, u, scale=scale)
        i = len(self.frames)
        name = f"surface_{i:04d}.vtu"
        self.frames.append((t, name))
        if self.comm.rank == 0:
            write_surface_vtu(self.outdir / name, frame)
            self._write_pvd()
            if self.png:
                render_surface_png(
                    self.outdir / f"frame_{i:04d}.png", frame, title=title, bounds=self.bounds
                )
        fs = [f for f in ([u] if u is not None else []) + list(functions)]
        if fs:
            if self._xdmf_epoch != body.epoch:
                self.close()
                self._xdmf = dolfinx.io.XDMFFile(
                    self.comm, str(self.outdir / f"volume_epoch{body.epoch}.xdmf"), "w"
                )
                self._xdmf.write_mesh(body.mesh)
                self._xdmf_epoch = body.epoch
            for f in fs:
                self._xdmf.write_function(f, t)

    def __call__(self, scene: typing.Any) -> None:
        """Write a frame of ``scene`` (a :class:`~vnode_dolfinx.dynamics.Scene`): its
        body's material surface and its displacement ``scene.system.u`` at
        ``scene.system.t`` (collective)."""
        self.write(scene.body, scene.system.t, scene.system.u)

    def close(self) -> None:
        """Close the open XDMF file (also done at the next epoch)."""
        if self._xdmf is not None:
            self._xdmf.close()
            self._xdmf = None
            self._xdmf_epoch = -1

    def _write_pvd(self) -> None:
        _write_pvd(self.outdir / "surface.pvd", self.frames)


# --------------------------------------------------------------------------------------
# The simulation mesh with all its fields, one meshio-readable file per frame
# --------------------------------------------------------------------------------------


@dataclass
class VolumeFrame:
    """The simulation mesh with its fields, gathered on the root rank.

    Points are the sim nodes (real and virtual; a virtual node sits at the rest
    position of its parent vertex, like the real one), ordered by ``(parent vertex
    global id, index of the node at that vertex)``; cells are the replicas (every
    rank's owned ones, once each), ordered by ``(parent cell global id, corner
    points)``. Both orders are those of any number of ranks. Void is not a cell of
    its own: a replica of a cut cell is a whole simplex, and ``volume_fraction`` says
    how much of it is material.

    Attributes:
        x: ``(num_points, 3)`` rest positions (padded with zeros in 2D).
        cells: ``(num_cells, k)`` point indices of each replica (triangles or
            tetrahedra).
        point_data: name -> ``(num_points,)`` or ``(num_points, c)``: ``node_id``
            (global sim node id; its value depends on the number of ranks, the point
            order does not), ``parent_vertex`` (global parent vertex id), ``real`` (1
            for real nodes, 0 for virtual ones), ``displacement`` and ``velocity``
            (3 components) when given, and every P1 Function given by its name.
        cell_data: name -> ``(num_cells,)`` or ``(num_cells, c)``:
            ``volume_fraction``, ``fragment`` (global fragment id), ``parent_cell``
            (global parent cell id), ``cell_tag`` (the parent's cell tag, -1 where
            untagged; only when the body has cell tags) and every DG0 Function given.
    """

    x: npt.NDArray[np.float64]
    cells: npt.NDArray[np.int64]
    point_data: dict[str, npt.NDArray]
    cell_data: dict[str, npt.NDArray]


def _pad3(a: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Vectors of 2 components padded to 3 (ParaView's vectors)."""
    if a.ndim == 2 and a.shape[1] == 2:
        return np.column_stack([a, np.zeros(len(a))])
    return a


def gather_volume(
    body: CutBody,
    u: dolfinx.fem.Function | None = None,
    v: dolfinx.fem.Function | None = None,
    functions: typing.Sequence[dolfinx.fem.Function] = (),
    root: int = 0,
) -> VolumeFrame | None:
    """The simulation mesh of ``body`` with its fields on ``root`` (collective).

    Args:
        body: the cut body.
        u: P1 vector displacement on ``body.mesh`` (point data ``displacement``), or
            None.
        v: P1 vector velocity (point data ``velocity``), or None.
        functions: further P1 (point data) or DG0 (cell data) Functions on
            ``body.mesh``, stored under their names.
        root: receiving rank.

    Returns:
        The :class:`VolumeFrame` on ``root``, None on the other ranks.

    Raises:
        ValueError: on every rank, for a Function that is not P1 or DG0, is not on
            ``body.mesh``, or whose name is taken (by a field above or another
            Function).
    """
    comm, num, topo = body.comm, body.numbering, body.topology
    named = [("displacement", u), ("velocity", v)] + [(f.name, f) for f in functions]
    named = [(n, f) for n, f in named if f is not None]
    kinds = []
    reserved = {"node_id", "parent_vertex", "real", "volume_fraction", "fragment"}
    reserved |= {"parent_cell", "cell_tag"}
    with collective_errors(comm, (ValueError,)):
        seen = set()
        for n, f in named:
            if f.function_space.mesh is not body.mesh:
                raise ValueError(f"gather_volume: Function {n!r} is not on body.mesh")
            kinds.append(space_kind(f.function_space))
            if n in seen or n in reserved:
                raise ValueError(f"gather_volume: the field name {n!r} is taken; rename it")
            seen.add(n)
    n_cells = num.num_cells
    rep = num.cell_replica
    nodes = topo.cells[rep]  # (n_cells, k) local sim nodes of the owned cells
    used, inv = np.unique(nodes, return_inverse=True)
    inv = inv.reshape(nodes.shape)
    point = {
        "key": np.column_stack([num.node_parent_gid[used], num.node_index[used]]),
        "x": topo.x[used],
        "node_id": num.node_gid[used],
        "parent_vertex": num.node_parent_gid[used],
        "real": num.node_is_real[used].astype(np.int64),
    }
    labels, _ = body.fragment_labels()
    cell = {
        "volume_fraction": topo.volume_fraction[rep],
        "fragment": labels,
        "parent_cell": body.cell_parent_gid,
    }
    if body.parent_tags is not None and body.parent_tags.has_cells:
        tags = np.full(n_cells, -1, dtype=np.int64)
        ct = body.cell_tags
        tags[ct.indices] = ct.values
        cell["cell_tag"] = tags
    for (n, f), kind in zip(named, kinds):
        V = f.function_space
        bs = V.dofmap.index_map_bs
        vals = f.x.array.reshape(-1, bs) if bs > 1 else f.x.array
        if kind == "P1":
            s2d = num.sim_to_dof(V)[used]
            point[n] = vals[s2d]
        else:
            cell[n] = vals[_compat.dofmap_array(V)[:n_cells, 0]]
    parts = comm.gather((inv, point, cell), root=root)
    if comm.rank != root:
        return None
    offs = np.r_[0, np.cumsum([len(p[1]["key"]) for p in parts])]
    allp = {k: np.concatenate([p[1][k] for p in parts]) for k in parts[0][1]}
    conn = np.concatenate([p[0] + offs[r] for r, p in enumerate(parts)])
    allc = {k: np.concatenate([p[2][k] for p in parts]) for k in parts[0][2]}
    _, first, ginv = np.unique(allp.pop("key"), axis=0, return_index=True, return_inverse=True)
    conn = np.ravel(ginv)[conn]
    pdata = {k: a[first] for k, a in allp.items()}
    x = _pad3(pdata.pop("x"))
    corners = np.sort(conn, axis=1)
    order = np.lexsort(tuple(corners.T[::-1]) + (allc["parent_cell"],))
    for k in ("displacement", "velocity"):
        if k in pdata:
            pdata[k] = _pad3(pdata[k])
    return VolumeFrame(
        x=x,
        cells=conn[order],
        point_data=pdata,
        cell_data={k: a[order] for k, a in allc.items()},
    )


def write_volume_vtu(path: str | Path, frame: VolumeFrame) -> Path:
    """Write a gathered :class:`VolumeFrame` as one VTU file with meshio (every point
    and cell field; ``meshio.read(path)`` gives them back).

    Returns:
        The path written.
    """
    meshio = optional("meshio", needed_for="write_volume_vtu", install="pip install meshio")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    kind = "tetra" if frame.cells.shape[1] == 4 else "triangle"
    meshio.Mesh(
        frame.x,
        [(kind, frame.cells)],
        point_data=dict(frame.point_data),
        cell_data={k: [a] for k, a in frame.cell_data.items()},
    ).write(path)
    return path


class VolumeWriter:
    """One VTU file per frame of the whole simulation mesh with every field
    (collective calls, rank 0 writes): ``volume_NNNN.vtu`` indexed by ``volume.pvd``
    (a series whose mesh may change from frame to frame; open it in ParaView, or read
    each file with ``meshio.read``). The contents are those of :func:`gather_volume`:
    the owned replicas of every rank (no ghost copies) with their volume fraction,
    fragment and parent cell, and the displacement, velocity and Functions given.

    It is also a :class:`~vnode_dolfinx.dynamics.Scene` output:
    ``Scene(..., outputs=[VolumeWriter(outdir, comm, every=10)])`` writes the scene's
    body with ``scene.system.u`` and ``scene.system.v`` at ``scene.system.t`` every
    ``every`` steps (:meth:`__call__`).

    Args:
        outdir: Output directory (created on rank 0).
        comm: The body's communicator.
        every: As a scene output, write every ``every`` steps.
        prefix: File names ``{prefix}_NNNN.vtu`` and ``{prefix}.pvd``.

    Attributes:
        frames: ``(t, file name)`` of every frame written (on every rank).
    """

    def __init__(self, outdir: str | Path, comm: MPI.Comm, every: int = 1, prefix: str = "volume"):
        self.every = every
        self.outdir = Path(outdir)
        self.comm = comm
        self.prefix = prefix
        self.frames: list[tuple[float, str]] = []
        if comm.rank == 0:
            self.outdir.mkdir(parents=True, exist_ok=True)
        comm.barrier()

    def write(
        self,
        body: CutBody,
        t: float,
        u: dolfinx.fem.Function | None = None,
        v: dolfinx.fem.Function | None = None,
        functions: typing.Sequence[dolfinx.fem.Function] = (),
    ) -> Path:
        """Write one frame at time ``t`` (collective).

        Returns:
            The path of the frame's file (written on rank 0).
        """
        frame = gather_volume(body, u, v, functions)
        name = f"{self.prefix}_{len(self.frames):04d}.vtu"
        self.frames.append((float(t), name))
        if self.comm.rank == 0:
            write_volume_vtu(self.outdir / name, frame)
            _write_pvd(self.outdir / f"{self.prefix}.pvd", self.frames)
        self.comm.barrier()
        return self.outdir / name

    def __call__(self, scene: typing.Any) -> None:
        """Write a frame of ``scene`` (a :class:`~vnode_dolfinx.dynamics.Scene`): its
        body with ``scene.system.u`` and ``scene.system.v`` at ``scene.system.t``."""
        sys = scene.system
        self.write(scene.body, sys.t, getattr(sys, "u", None), getattr(sys, "v", None))

    def close(self) -> None:
        """Nothing to close (every frame is a complete file); for the Scene."""


def _write_pvd(path: Path, frames: list[tuple[float, str]]) -> None:
    """A ParaView collection file of ``(t, file name)`` frames."""
    rows = "\n".join(f'    <DataSet timestep="{t:.12g}" part="0" file="{n}"/>' for t, n in frames)
    path.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
        f"  <Collection>\n{rows}\n  </Collection>\n</VTKFile>\n"
    )
