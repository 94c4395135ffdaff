"""Small closed and open triangle surfaces for tests and benchmarks."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from vnode_dolfinx.core.meshgen import sheet_triangles

__all__ = ["sheet", "torus"]


def torus(
    nu: int,
    nv: int,
    major: float = 1.0,
    minor: float = 0.3,
    center: npt.ArrayLike = (0.0, 0.0, 0.0),
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """A closed torus surface around the z axis.

    Args:
        nu: Segments around the z axis.
        nv: Segments around the tube.
        major: Radius of the tube's centre line.
        minor: Radius of the tube.
        center: Centre, shape ``(3,)``.

    Returns:
        ``(x, faces)``: vertices ``(nu * nv, 3)`` and triangles ``(2 nu nv, 3)``.
    """
    u = np.arange(nu) * (2.0 * np.pi / nu)
    v = np.arange(nv) * (2.0 * np.pi / nv)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    ring = major + minor * np.cos(vv)
    x = np.stack((ring * np.cos(uu), ring * np.sin(uu), minor * np.sin(vv)), axis=-1)
    x = x.reshape(-1, 3) + np.asarray(center, dtype=np.float64)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    faces = np.concatenate(
        (np.stack((a, b, c), axis=-1).reshape(-1, 3), np.stack((a, c, d), axis=-1).reshape(-1, 3))
    )
    return x, faces.astype(np.int64)


def sheet(
    n: int, size: float = 1.0, z: float = 0.0
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """A flat square sheet ``[0, size]^2`` at height ``z``, ``n`` by ``n`` quads (the
    core's :func:`~vnode_dolfinx.core.meshgen.sheet_triangles`).

    Returns:
        ``(x, faces)``: vertices ``((n + 1)^2, 3)`` and triangles ``(2 n^2, 3)``.
    """
    x, faces = sheet_triangles((n, n), (size, size), z)
    return x, faces
