"""Output of cut bodies a user opens: the material surface per frame, the simulation
mesh per topology epoch, and PNG pictures.

- :func:`gather_surface`: the deformed material surface of a :class:`CutBody`,
  assembled on one rank (vertices shared between ranks merged by their global
  identity). The surface is much smaller than the mesh.
- :class:`FrameWriter`: ``surface_NNNN.vtu`` per frame indexed by ``surface.pvd`` (a
  series whose mesh may change every frame), ``volume_epochE.xdmf`` per topology
  epoch with the Functions given, and PNGs.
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

from vnode_dolfinx._lazy import optional

from .cutbody import CutBody
from .output import colormap

__all__ = [
    "SurfaceFrame",
    "gather_surface",
    "sim_displacement",
    "write_surface_vtu",
    "render_surface_png",
    "FrameWriter",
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
        rows = "\n".join(
            f'    <DataSet timestep="{t:.12g}" part="0" file="{n}"/>' for t, n in self.frames
        )
        (self.outdir / "surface.pvd").write_text(
            '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
            f"  <Collection>\n{rows}\n  </Collection>\n</VTKFile>\n"
        )
