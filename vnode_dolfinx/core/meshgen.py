"""Small structured parent meshes (for tests, demos and benchmarks)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["box_tetrahedra", "rectangle_triangles", "sheet_triangles"]

# Kuhn (Freudenthal) split of the unit cube into 6 positively oriented tetrahedra,
# by cube corner index i + 2 j + 4 k.
_KUHN = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7],
                  [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]])


def box_tetrahedra(n: tuple[int, int, int] | int, lengths=(1.0, 1.0, 1.0),
                   origin=(0.0, 0.0, 0.0)) -> tuple[npt.NDArray[np.float64],
                                                    npt.NDArray[np.int64]]:
    """A box split into ``6 * nx * ny * nz`` tetrahedra (conforming Kuhn split).

    Returns:
        ``x (num_vertices, 3)`` and ``cells (num_cells, 4)``, positively oriented.
    """
    nx, ny, nz = (n, n, n) if np.isscalar(n) else n
    gx = np.linspace(0, lengths[0], nx + 1) + origin[0]
    gy = np.linspace(0, lengths[1], ny + 1) + origin[1]
    gz = np.linspace(0, lengths[2], nz + 1) + origin[2]
    X, Y, Z = np.meshgrid(gx, gy, gz, indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])

    def vid(i, j, k):
        return (i * (ny + 1) + j) * (nz + 1) + k

    I, J, K = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    I, J, K = I.ravel(), J.ravel(), K.ravel()
    corners = np.stack([vid(I + (c & 1), J + ((c >> 1) & 1), K + ((c >> 2) & 1))
                        for c in range(8)], axis=1)
    cells = corners[:, _KUHN].reshape(-1, 4)
    d = x[cells[:, 1:]] - x[cells[:, :1]]
    vol = np.einsum("ij,ij->i", d[:, 0], np.cross(d[:, 1], d[:, 2]))
    neg = vol < 0
    cells[neg, 0], cells[neg, 1] = cells[neg, 1].copy(), cells[neg, 0].copy()
    return x, cells.astype(np.int64)


def rectangle_triangles(n: tuple[int, int] | int, lengths=(1.0, 1.0), origin=(0.0, 0.0),
                        diagonal: str = "right"):
    """A rectangle split into ``2 * nx * ny`` counter-clockwise triangles.

    Args:
        diagonal: ``"right"`` or ``"crossed"`` (alternating diagonals).

    Returns:
        ``x (num_vertices, 2)`` and ``cells (num_cells, 3)``.
    """
    nx, ny = (n, n) if np.isscalar(n) else n
    gx = np.linspace(0, lengths[0], nx + 1) + origin[0]
    gy = np.linspace(0, lengths[1], ny + 1) + origin[1]
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel()])
    I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    I, J = I.ravel(), J.ravel()
    v00 = I * (ny + 1) + J
    v10, v01, v11 = v00 + ny + 1, v00 + 1, v00 + ny + 2
    if diagonal == "crossed":
        alt = (I + J) % 2 == 1
    else:
        alt = np.zeros(len(I), dtype=bool)
    t1 = np.where(alt[:, None], np.column_stack([v00, v10, v01]),
                  np.column_stack([v00, v10, v11]))
    t2 = np.where(alt[:, None], np.column_stack([v10, v11, v01]),
                  np.column_stack([v00, v11, v01]))
    return x, np.concatenate([t1, t2]).astype(np.int64)


def sheet_triangles(n: tuple[int, int] | int, lengths=(1.0, 1.0), z: float = 0.0):
    """A flat sheet of triangles in 3D at height ``z`` (a shell parent mesh)."""
    x2, cells = rectangle_triangles(n, lengths)
    return np.column_stack([x2, np.full(len(x2), z)]), cells


def gmsh_box(h: float, lengths=(1.0, 1.0, 1.0), seed: int = 0):
    """An unstructured tetrahedral mesh of a box made with gmsh.

    Args:
        h: target element size.
        seed: ``Mesh.RandomSeed`` of gmsh, for reproducible meshes.

    Returns:
        ``x (num_vertices, 3)`` and ``cells (num_cells, 4)`` (orientation as gmsh
        gives it; build the parent with ``reorient=True``).
    """
    return _gmsh_mesh(3, h, lengths, seed)


def gmsh_rectangle(h: float, lengths=(1.0, 1.0), seed: int = 0):
    """An unstructured triangle mesh of a rectangle made with gmsh (2D coordinates)."""
    x, cells = _gmsh_mesh(2, h, lengths, seed)
    return x[:, :2], cells


def _gmsh_mesh(dim: int, h: float, lengths, seed: int):
    import gmsh

    started = gmsh.isInitialized() if hasattr(gmsh, "isInitialized") else False
    if not started:
        gmsh.initialize(["-noenv"] if _gmsh_takes_noenv() else [])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("vnode_box")
        if dim == 3:
            gmsh.model.occ.addBox(0, 0, 0, *lengths)
        else:
            gmsh.model.occ.addRectangle(0, 0, 0, *lengths)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.CharacteristicLengthMin", h)
        gmsh.option.setNumber("Mesh.CharacteristicLengthMax", h)
        gmsh.option.setNumber("Mesh.RandomSeed", seed)
        gmsh.model.mesh.generate(dim)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        x = coords.reshape(-1, 3)
        etype = 4 if dim == 3 else 2
        _, enodes = gmsh.model.mesh.getElementsByType(etype)
        k = dim + 1
        order = np.argsort(tags)
        idx = np.searchsorted(tags[order], enodes)
        cells = order[idx].reshape(-1, k)
        used = np.unique(cells)
        remap = np.full(len(x), -1)
        remap[used] = np.arange(len(used))
        gmsh.model.remove()
        return x[used], remap[cells].astype(np.int64)
    finally:
        if not started:
            gmsh.finalize()


def _gmsh_takes_noenv() -> bool:
    return False
