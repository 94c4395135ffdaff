"""Export of the replica mesh and the material surface through meshio (ParaView)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._lazy import optional

from .algorithm import SimTopology
from .surface import MaterialSurface

__all__ = ["write_surface", "write_replicas", "surface_mesh", "replica_mesh"]

_INSTALL = "pip install meshio (Debian: apt-get install python3-meshio)"


def _pad3(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return x if x.shape[1] == 3 else np.column_stack([x, np.zeros(len(x))])


def surface_mesh(
    surface: MaterialSurface, x_sim: npt.ArrayLike | None = None, point_data: dict | None = None
):
    """The material surface as a ``meshio.Mesh`` (triangles, or lines in 2D).

    Args:
        surface: the material surface.
        x_sim: ``(num_nodes, gdim)`` current sim node positions (default: rest).
        point_data: extra sim-node fields ``{name: (num_nodes, ...)}``, mapped to the
            surface through ``W``.

    Cell data: ``fragment`` and ``replica`` of each face.
    """
    meshio = optional("meshio", needed_for="surface_mesh", install=_INSTALL)

    x = surface.rest_positions if x_sim is None else surface.positions(x_sim)
    pdata = {}
    for name, v in (point_data or {}).items():
        v = np.asarray(v, dtype=np.float64)
        pdata[name] = np.asarray(surface.W @ v.reshape(v.shape[0], -1)).reshape(
            (surface.num_vertices,) + v.shape[1:]
        )
    kind = "triangle" if surface.faces.shape[1] == 3 else "line"
    return meshio.Mesh(
        _pad3(x),
        [(kind, surface.faces)],
        point_data=pdata,
        cell_data={"fragment": [surface.face_fragment], "replica": [surface.face_replica]},
    )


def replica_mesh(topo: SimTopology, x_sim: npt.ArrayLike | None = None):
    """The replica (simulation) mesh as a ``meshio.Mesh`` with cell data
    ``parent_cell``, ``volume_fraction`` and ``fragment``, and point data
    ``parent_vertex`` and ``is_real``."""
    meshio = optional("meshio", needed_for="replica_mesh", install=_INSTALL)

    x = topo.x if x_sim is None else np.asarray(x_sim, dtype=np.float64)
    kind = "tetra" if topo.parent.k == 4 else "triangle"
    return meshio.Mesh(
        _pad3(x),
        [(kind, topo.cells)],
        point_data={
            "parent_vertex": topo.node_parent.astype(np.float64),
            "is_real": topo.node_is_real.astype(np.float64),
        },
        cell_data={
            "parent_cell": [topo.cell_parent],
            "volume_fraction": [topo.volume_fraction],
            "fragment": [topo.fragment],
        },
    )


def write_surface(
    path: str | Path,
    surface: MaterialSurface,
    x_sim: npt.ArrayLike | None = None,
    point_data: dict | None = None,
) -> Path:
    """Write the material surface (``.vtu``, ``.vtk``, ``.xdmf``, ``.obj``... by suffix)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    surface_mesh(surface, x_sim, point_data).write(path)
    return path


def write_replicas(path: str | Path, topo: SimTopology, x_sim: npt.ArrayLike | None = None) -> Path:
    """Write the replica mesh (``.vtu`` recommended)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    replica_mesh(topo, x_sim).write(path)
    return path
