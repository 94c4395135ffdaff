"""Results out of dolfinx: files ParaView opens, and PNG pictures.

- :func:`write_xdmf`: mesh plus a time series of P1 functions (``.xdmf`` + ``.h5``).
- :func:`boundary_triangles`: the deformed boundary surface (3D) or the deformed
  triangles (2D), gathered on one rank as plain arrays.
- :func:`plot_deformed`: a PNG of that surface coloured by displacement magnitude,
  with matplotlib's Agg canvas (headless; no pyplot state is touched).
"""

from __future__ import annotations

import typing
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI  # noqa: F401  (before dolfinx on the PyPI stack)

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.fem
import dolfinx.io
import dolfinx.mesh

from vnode_dolfinx import _compat
from vnode_dolfinx._lazy import optional

__all__ = [
    "SurfaceArrays",
    "boundary_triangles",
    "colormap",
    "geometry_to_dof",
    "plot_deformed",
    "write_xdmf",
]

_MPL = "pip install matplotlib (Debian: apt-get install python3-matplotlib)"


def write_xdmf(
    path: str | Path,
    msh: dolfinx.mesh.Mesh,
    series: Sequence[tuple[float, Sequence[dolfinx.fem.Function]]],
) -> Path:
    """Write a mesh and P1 functions at several times to one XDMF file (collective).

    Args:
        path: Output file; the suffix is forced to ``.xdmf`` (an ``.h5`` is written
            beside it).
        msh: The mesh of all functions.
        series: ``(t, functions)`` pairs; each function is written at time ``t``.

    Returns:
        The ``.xdmf`` path.
    """
    path = Path(path).with_suffix(".xdmf")
    if msh.comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
    msh.comm.barrier()
    with dolfinx.io.XDMFFile(msh.comm, str(path), "w") as xdmf:
        xdmf.write_mesh(msh)
        for t, functions in series:
            for f in functions:
                xdmf.write_function(f, t)
    return path


def geometry_to_dof(V: dolfinx.fem.FunctionSpace) -> npt.NDArray[np.int32]:
    """For a P1 space on an affine mesh, the dof block of each geometry node.

    Args:
        V: P1 (scalar or blocked) space.

    Returns:
        Shape ``(num_local_geometry_nodes,)``: ``u.x.array.reshape(-1, bs)[g2d[i]]`` is
        the value of ``u`` at ``msh.geometry.x[i]``.
    """
    msh = V.mesh
    gdm = _compat.geometry_dofmap(msh)
    dofs = _compat.dofmap_array(V)
    if gdm.shape != dofs.shape:
        raise ValueError(f"not a P1 space on an affine mesh: {gdm.shape} vs {dofs.shape}")
    g2d = np.full(len(msh.geometry.x), -1, dtype=np.int32)
    g2d[gdm.ravel()] = dofs.ravel()
    return g2d


@dataclass
class SurfaceArrays:
    """A triangulated surface as plain arrays (on the gathering rank).

    Attributes:
        x: Shape ``(num_points, gdim)``, deformed positions.
        triangles: Shape ``(num_triangles, 3)``, indices into ``x``.
        values: Shape ``(num_points,)``, displacement magnitude at each point.
    """

    x: npt.NDArray[np.float64]
    triangles: npt.NDArray[np.int64]
    values: npt.NDArray[np.float64]


def boundary_triangles(
    uh: dolfinx.fem.Function, scale: float = 1.0, root: int = 0
) -> SurfaceArrays | None:
    """Deformed boundary triangles (3D) or all deformed triangles (2D), gathered.

    Collective. Points are not merged across ranks (each triangle has its own
    three points), which is enough for pictures.

    Args:
        uh: P1 vector displacement on a triangle (2D) or tetrahedron (3D) mesh.
        scale: Displacement magnification.
        root: Rank that receives the arrays.

    Returns:
        :class:`SurfaceArrays` on ``root``, ``None`` elsewhere.
    """
    V = uh.function_space
    msh = V.mesh
    tdim = msh.topology.dim
    gdim = msh.geometry.dim
    bs = V.dofmap.index_map_bs
    g2d = geometry_to_dof(V)
    u = uh.x.array.reshape(-1, bs)[g2d]
    x = msh.geometry.x[:, :gdim] + scale * u[:, :gdim]
    if tdim == 3:
        msh.topology.create_connectivity(tdim - 1, tdim)
        facets = dolfinx.mesh.exterior_facet_indices(msh.topology)
        nodes = _compat.entities_to_geometry(msh, tdim - 1, facets)
    else:
        n_owned = msh.topology.index_map(tdim).size_local
        nodes = _compat.geometry_dofmap(msh)[:n_owned]
    local = (x[nodes], np.linalg.norm(u[nodes], axis=-1))
    gathered = msh.comm.gather(local, root=root)
    if msh.comm.rank != root:
        return None
    pts = np.concatenate([g[0] for g in gathered]).reshape(-1, 3, gdim)
    vals = np.concatenate([g[1] for g in gathered]).reshape(-1, 3)
    tris = np.arange(3 * len(pts), dtype=np.int64).reshape(-1, 3)
    return SurfaceArrays(pts.reshape(-1, gdim), tris, vals.ravel())


def plot_deformed(
    path: str | Path,
    uh: dolfinx.fem.Function,
    *,
    scale: float = 1.0,
    title: str | None = None,
    root: int = 0,
    dpi: int = 120,
) -> Path | None:
    """PNG of the deformed body coloured by displacement magnitude (collective).

    Args:
        path: Output ``.png``.
        uh: P1 vector displacement.
        scale: Displacement magnification (stated in the picture).
        title: Title line.
        root: Rank that draws.
        dpi: Resolution.

    Returns:
        The path on ``root``, ``None`` elsewhere.
    """
    surf = boundary_triangles(uh, scale=scale, root=root)
    if surf is None:
        return None
    Figure = optional("matplotlib.figure", needed_for="plot_deformed", install=_MPL).Figure
    FigureCanvasAgg = optional("matplotlib.backends.backend_agg").FigureCanvasAgg
    cm, colors = optional("matplotlib.cm"), optional("matplotlib.colors")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(8, 5), dpi=dpi)
    FigureCanvasAgg(fig)
    vmax = float(surf.values.max()) if surf.values.size else 1.0
    norm = colors.Normalize(vmin=0.0, vmax=vmax if vmax > 0 else 1.0)
    cmap = colormap("viridis")
    gdim = surf.x.shape[1]
    if gdim == 3:
        Poly3DCollection = optional("mpl_toolkits.mplot3d.art3d").Poly3DCollection
        ax = fig.add_axes((0.0, 0.0, 0.86, 0.9), projection="3d")
        polys = surf.x[surf.triangles]
        face_values = surf.values[surf.triangles].mean(axis=1)
        coll = Poly3DCollection(
            polys, facecolors=cmap(norm(face_values)), edgecolors="k", linewidths=0.15
        )
        ax.add_collection3d(coll)
        lo, hi = surf.x.min(axis=0), surf.x.max(axis=0)
        span = np.maximum(hi - lo, 1e-3 * (hi - lo).max())
        for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, lo + span):
            setter(a, b)
        try:
            ax.set_box_aspect(tuple(span), zoom=1.25)
        except TypeError:  # matplotlib < 3.6
            ax.set_box_aspect(tuple(span))
        ax.view_init(elev=20.0, azim=-60.0)
        ax.locator_params(nbins=4)
        for axis_label, setter in zip("xyz", (ax.set_xlabel, ax.set_ylabel, ax.set_zlabel)):
            setter(f"{axis_label} [m]")
    else:
        Triangulation = optional("matplotlib.tri").Triangulation
        ax = fig.add_axes((0.08, 0.1, 0.76, 0.78))
        tri = Triangulation(surf.x[:, 0], surf.x[:, 1], surf.triangles)
        ax.tripcolor(tri, surf.values, shading="gouraud", cmap=cmap, norm=norm)
        ax.triplot(tri, color="k", linewidth=0.15)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    cax = fig.add_axes((0.88, 0.2, 0.025, 0.6))
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), cax=cax, label="|u| [m]")
    fig.suptitle((title + "\n" if title else "") + f"displacement magnified x {scale:g}")
    fig.savefig(path)
    return path


def colormap(name: str) -> typing.Any:
    """The matplotlib colormap ``name`` (e.g. ``"viridis"``, ``"tab10"``) on every
    matplotlib version.

    Returns:
        A callable ``values (n,) -> RGBA (n, 4)``.
    """
    matplotlib = optional("matplotlib", needed_for="pictures", install=_MPL)
    if hasattr(matplotlib, "colormaps"):
        return matplotlib.colormaps[name]
    return optional("matplotlib.cm").get_cmap(name)  # pragma: no cover - matplotlib < 3.5
