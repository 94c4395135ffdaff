"""Small structured parent meshes (for tests, demos and benchmarks)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._lazy import optional

__all__ = [
    "box_tetrahedra",
    "curved_sheet_triangles",
    "rectangle_triangles",
    "sheet_triangles",
    "sphere_triangles",
]

# Kuhn (Freudenthal) split of the unit cube into 6 positively oriented tetrahedra,
# by cube corner index i + 2 j + 4 k.
_KUHN = np.array(
    [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]]
)


def box_tetrahedra(
    n: tuple[int, int, int] | int, lengths=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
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
    corners = np.stack(
        [vid(I + (c & 1), J + ((c >> 1) & 1), K + ((c >> 2) & 1)) for c in range(8)], axis=1
    )
    cells = corners[:, _KUHN].reshape(-1, 4)
    d = x[cells[:, 1:]] - x[cells[:, :1]]
    vol = np.einsum("ij,ij->i", d[:, 0], np.cross(d[:, 1], d[:, 2]))
    neg = vol < 0
    cells[neg, 0], cells[neg, 1] = cells[neg, 1].copy(), cells[neg, 0].copy()
    return x, cells.astype(np.int64)


def rectangle_triangles(
    n: tuple[int, int] | int, lengths=(1.0, 1.0), origin=(0.0, 0.0), diagonal: str = "right"
):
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
    t1 = np.where(alt[:, None], np.column_stack([v00, v10, v01]), np.column_stack([v00, v10, v11]))
    t2 = np.where(alt[:, None], np.column_stack([v10, v11, v01]), np.column_stack([v00, v11, v01]))
    return x, np.concatenate([t1, t2]).astype(np.int64)


def sheet_triangles(n: tuple[int, int] | int, lengths=(1.0, 1.0), z: float = 0.0):
    """A flat sheet of triangles in 3D at height ``z`` (a shell parent mesh)."""
    x2, cells = rectangle_triangles(n, lengths)
    return np.column_stack([x2, np.full(len(x2), z)]), cells


def curved_sheet_triangles(n: tuple[int, int] | int, lengths=(1.0, 1.0), radius: float = 1.0):
    """A sheet bent onto a cylinder of axis parallel to y (a curved shell parent mesh).

    The flat sheet of :func:`sheet_triangles` is wrapped without stretching: the rest
    point ``(s, y)`` goes to ``(R sin(s / R), y, R (1 - cos(s / R)))``, so arc lengths
    along x and the triangle areas are (to second order) those of the flat sheet.

    Args:
        n: cells along x and y (``2 * nx * ny`` triangles).
        lengths: ``(Lx, Ly)`` arc length along x and length along y.
        radius: cylinder radius ``R > 0``; ``Lx / R`` is the bent angle [rad].

    Returns:
        ``x (num_vertices, 3)`` and ``cells (num_cells, 3)``, normals facing the axis
        side (``+z`` at ``s = 0``).
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be positive and finite, got {radius!r}")
    x2, cells = rectangle_triangles(n, lengths)
    s = x2[:, 0] / radius
    x = np.column_stack([radius * np.sin(s), x2[:, 1], radius * (1.0 - np.cos(s))])
    return x, cells


# Icosahedron (circumradius 1): 12 vertices, 20 faces counter-clockwise seen from outside.
_PHI = (1.0 + 5.0**0.5) / 2.0
_ICO_X = np.array(
    [
        [-1, _PHI, 0],
        [1, _PHI, 0],
        [-1, -_PHI, 0],
        [1, -_PHI, 0],
        [0, -1, _PHI],
        [0, 1, _PHI],
        [0, -1, -_PHI],
        [0, 1, -_PHI],
        [_PHI, 0, -1],
        [_PHI, 0, 1],
        [-_PHI, 0, -1],
        [-_PHI, 0, 1],
    ]
)
_ICO_X = _ICO_X / np.linalg.norm(_ICO_X, axis=1, keepdims=True)
_ICO_F = np.array(
    [
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ]
)
#: Edge length of the unit-circumradius icosahedron.
_ICO_EDGE = float(np.linalg.norm(_ICO_X[0] - _ICO_X[11]))


def sphere_triangles(
    n_or_h: int | float, radius: float = 1.0, center=(0.0, 0.0, 0.0)
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """A geodesic sphere: each icosahedron face split into ``n**2`` triangles, projected
    onto the sphere (a closed shell parent mesh).

    Vertices on icosahedron edges and corners are shared exactly (identified by their
    integer barycentric weights, not by rounding coordinates).

    Args:
        n_or_h: an ``int`` frequency ``n >= 1`` (``20 n**2`` triangles: 7 gives 980,
            the "1K triangles" of the paper's spherical shells), or a ``float`` target
            edge length ``h`` (the smallest ``n`` whose flat edge is at most ``h``).
        radius: sphere radius ``> 0``.
        center: ``(3,)`` sphere centre.

    Returns:
        ``x (10 n**2 + 2, 3)`` and ``cells (20 n**2, 3)``, every triangle
        counter-clockwise seen from outside (normals point outward).
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be positive and finite, got {radius!r}")
    if isinstance(n_or_h, (bool, np.bool_)):
        raise ValueError("n_or_h must be an int frequency or a float edge length")
    if isinstance(n_or_h, (int, np.integer)):
        n = int(n_or_h)
        if n < 1:
            raise ValueError(f"the sphere frequency n must be >= 1, got {n}")
    else:
        h = float(n_or_h)
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"the sphere edge length h must be positive, got {n_or_h!r}")
        n = max(1, int(np.ceil(_ICO_EDGE * radius / h - 1e-9)))
    # lattice points (i, j) of one face, i + j <= n: weight n-i-j on A, i on B, j on C
    I, J = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    ok = I + J <= n
    I, J = I[ok], J[ok]
    local = np.full((n + 1, n + 1), -1, dtype=np.int64)
    local[I, J] = np.arange(len(I))
    # small triangles of one face, in lattice-local numbering, oriented as (A, B, C)
    ui, uj = np.nonzero(np.add.outer(np.arange(n), np.arange(n)) <= n - 1)
    up = np.column_stack([local[ui, uj], local[ui + 1, uj], local[ui, uj + 1]])
    di, dj = np.nonzero(np.add.outer(np.arange(n), np.arange(n)) <= n - 2)
    down = np.column_stack([local[di + 1, dj], local[di + 1, dj + 1], local[di, dj + 1]])
    tri = np.concatenate([up, down])
    # integer weights over the 12 icosahedron vertices: exact identity of shared points
    nf, npts = len(_ICO_F), len(I)
    w = np.zeros((nf, npts, 12), dtype=np.int64)
    f_idx = np.repeat(np.arange(nf), npts)
    p_idx = np.tile(np.arange(npts), nf)
    np.add.at(w, (f_idx, p_idx, _ICO_F[f_idx, 0]), np.tile(n - I - J, nf))
    np.add.at(w, (f_idx, p_idx, _ICO_F[f_idx, 1]), np.tile(I, nf))
    np.add.at(w, (f_idx, p_idx, _ICO_F[f_idx, 2]), np.tile(J, nf))
    uniq, inv = np.unique(w.reshape(-1, 12), axis=0, return_inverse=True)
    inv = np.ravel(inv).reshape(nf, npts)
    p = uniq.astype(np.float64) @ _ICO_X
    x = radius * p / np.linalg.norm(p, axis=1, keepdims=True) + np.asarray(center, float)
    cells = inv[:, tri].reshape(-1, 3)
    # outward orientation (the icosahedron faces are; make it certain)
    c = x[cells] - np.asarray(center, float)
    nrm = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    inward = np.einsum("ij,ij->i", nrm, c.sum(axis=1)) < 0
    cells[inward] = cells[inward][:, [0, 2, 1]]
    return x, cells.astype(np.int64)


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
    gmsh = optional(
        "gmsh", needed_for="gmsh meshes", install="pip install gmsh (Debian: python3-gmsh)"
    )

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
