"""Parent meshes as NumPy arrays (for tests, demos, studies and benchmarks).

One structured mesher, :func:`structured_simplices` (triangles or Kuhn tetrahedra on
the tensor grid of per-axis coordinates, uniform or graded: :func:`uniform_axes`,
:func:`graded_axis`, :func:`sized_axis`), and one gmsh box, :func:`add_gmsh_box`
(:func:`gmsh_box`, :func:`gmsh_rectangle` return its arrays). The uniform boxes,
sheets and the bridge's ``box_simplices`` and the studies' graded plates and cubes are
built on them.
"""

from __future__ import annotations

import itertools
import typing

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._lazy import optional

__all__ = [
    "add_gmsh_box",
    "box_tetrahedra",
    "curved_sheet_triangles",
    "gmsh_box",
    "gmsh_rectangle",
    "graded_axis",
    "rectangle_triangles",
    "sheet_triangles",
    "sized_axis",
    "torus_triangles",
    "sphere_triangles",
    "structured_simplices",
    "uniform_axes",
]

# Kuhn (Freudenthal) split of the unit cube into 6 positively oriented tetrahedra,
# by cube corner index i + 2 j + 4 k.
_KUHN = np.array(
    [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]]
)


def structured_simplices(
    axes: typing.Sequence[npt.ArrayLike], diagonal: str = "right"
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Simplices on the tensor grid of per-axis coordinates: the one structured mesher.

    Uniform or graded: the grid lines are the given coordinates (see
    :func:`graded_axis`, :func:`sized_axis` for graded ones). In 2D each rectangle is
    split into two counter-clockwise triangles; in 3D each box into the six Kuhn
    (Freudenthal) tetrahedra around its main diagonal (conforming between neighbours),
    positively oriented.

    Args:
        axes: 2 or 3 strictly increasing coordinate arrays, ``(n_d + 1,)`` each.
        diagonal: 2D only: ``"right"`` (every rectangle split along its
            ``(0, 0)-(1, 1)`` diagonal) or ``"crossed"`` (alternating diagonals).

    Returns:
        ``x (num_vertices, gdim)`` with vertex ``(i, j[, k])`` at index
        ``(i (n_1 + 1) + j)[ (n_2 + 1) + k]`` (the last index runs fastest), and
        ``cells``: in 2D ``(2 n_0 n_1, 3)``, all first triangles of the rectangles
        (rectangle order ``i n_1 + j``) then all second ones; in 3D
        ``(6 n_0 n_1 n_2, 4)``, the six tetrahedra of each box in turn.

    Raises:
        ValueError: for other than 2 or 3 axes, an axis with fewer than 2 or
            non-increasing coordinates, or an unknown ``diagonal``.
    """
    axes = [np.asarray(g, dtype=np.float64) for g in axes]
    if len(axes) not in (2, 3):
        raise ValueError(f"structured_simplices needs 2 or 3 axes, got {len(axes)}")
    for d, g in enumerate(axes):
        if g.ndim != 1 or len(g) < 2 or not np.all(np.diff(g) > 0):
            raise ValueError(f"axis {d} must hold at least 2 increasing coordinates")
    if diagonal not in ("right", "crossed"):
        raise ValueError(f"diagonal must be 'right' or 'crossed', got {diagonal!r}")
    if len(axes) == 2:
        return _grid_triangles(*axes, diagonal)
    if diagonal != "right":
        raise ValueError("diagonal applies to triangles (2 axes) only")
    return _grid_tetrahedra(*axes)


def _grid_tetrahedra(gx, gy, gz):
    nx, ny, nz = len(gx) - 1, len(gy) - 1, len(gz) - 1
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


def _grid_triangles(gx, gy, diagonal):
    nx, ny = len(gx) - 1, len(gy) - 1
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


def uniform_axes(
    n: typing.Sequence[int] | int, lengths: typing.Sequence[float], origin: typing.Sequence[float]
) -> list[npt.NDArray[np.float64]]:
    """``len(lengths)`` uniform axes: ``n_d + 1`` coordinates from ``origin_d`` to
    ``origin_d + lengths_d`` (``n`` an int: the same count on every axis)."""
    dim = len(lengths)
    n = (n,) * dim if np.isscalar(n) else tuple(n)
    if len(n) != dim or any(int(m) != m or m < 1 for m in n):
        raise ValueError(f"n must be {dim} positive integers, got {n!r}")
    return [np.linspace(0, lengths[d], int(n[d]) + 1) + origin[d] for d in range(dim)]


def box_tetrahedra(
    n: tuple[int, int, int] | int, lengths=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """A uniform box split into ``6 * nx * ny * nz`` tetrahedra
    (:func:`structured_simplices` on uniform axes).

    Returns:
        ``x (num_vertices, 3)`` and ``cells (num_cells, 4)``, positively oriented.
    """
    return structured_simplices(uniform_axes(n, lengths, origin))


def rectangle_triangles(
    n: tuple[int, int] | int, lengths=(1.0, 1.0), origin=(0.0, 0.0), diagonal: str = "right"
):
    """A uniform rectangle split into ``2 * nx * ny`` counter-clockwise triangles
    (:func:`structured_simplices` on uniform axes).

    Args:
        diagonal: ``"right"`` or ``"crossed"`` (alternating diagonals).

    Returns:
        ``x (num_vertices, 2)`` and ``cells (num_cells, 3)``.
    """
    return structured_simplices(uniform_axes(n, lengths, origin), diagonal)


def graded_axis(
    L: float, lo: float, hi: float, h: float, grading: float
) -> npt.NDArray[np.float64]:
    """Grid coordinates on ``[0, L]``: spacing ``h`` on ``[lo, hi]`` (adjusted to fit a
    whole number of cells), growing by ``grading`` per cell outside.

    Returns:
        ``(n + 1,)`` increasing coordinates with ``lo`` and ``hi`` among them.
    """
    n = max(1, int(round((hi - lo) / h)))
    mid = np.linspace(lo, hi, n + 1)
    hh = (hi - lo) / n

    def side(length):
        out, s, pos = [], hh, 0.0
        while length - pos > 1e-12:
            s = s * grading
            if pos + s >= length or length - (pos + s) < 0.5 * s * grading:
                out.append(length)
                break
            pos += s
            out.append(pos)
        return np.asarray(out)

    left = lo - side(lo)[::-1] if lo > 0 else np.zeros(0)
    right = hi + side(L - hi) if hi < L else np.zeros(0)
    return np.concatenate([left, mid, right])


def sized_axis(
    L: float, fixed, h: float, focus=(), h_tip: float | None = None, growth: float = 1.2
) -> npt.NDArray[np.float64]:
    """Grid coordinates on ``[0, L]`` through the ``fixed`` points.

    The spacing is ``h``, or, with ``focus`` points and ``h_tip < h``, the graded size
    ``s(x) = min(h, h_tip + (growth - 1) dist(x, focus))`` (cells grow by about
    ``growth`` per cell away from the focus). Returns ``(num_lines,)`` increasing.
    """
    f = np.unique(np.r_[0.0, L, [v for v in fixed if 0 < v < L]])
    keep = np.r_[True, np.diff(f) > 1e-12 * L]
    f = f[keep]
    graded = len(focus) > 0 and h_tip is not None and h_tip < h
    foc = np.asarray(list(focus), dtype=np.float64)
    parts = [f[:1]]
    for a, b in itertools.pairwise(f):
        if not graded:
            n = max(1, int(round((b - a) / h)))
            parts.append(np.linspace(a, b, n + 1)[1:])
            continue
        m = max(64, int(8 * (b - a) / h_tip))
        xs = np.linspace(a, b, m + 1)
        dist = np.abs(xs[:, None] - foc[None, :]).min(axis=1)
        inv = 1.0 / np.minimum(h, h_tip + (growth - 1.0) * dist)
        cum = np.r_[0.0, np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(xs))]
        n = max(1, int(round(cum[-1])))
        parts.append(np.interp(np.linspace(0.0, cum[-1], n + 1)[1:], cum, xs))
        parts[-1][-1] = b
    return np.concatenate(parts)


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


def add_gmsh_box(
    gmsh: typing.Any,
    lengths: typing.Sequence[float] = (2.0, 0.5, 0.5),
    h: float = 0.125,
    name: str = "box",
    seed: int | None = None,
) -> None:
    """Build and mesh a box ``[0, L0] x [0, L1] (x [0, L2])`` in the current gmsh
    model: the one gmsh box.

    Physical groups: the volume (surface in 2D) is group 1, named ``"solid"``; its
    boundary surfaces are groups 1..6 (curves 1..4 in 2D) in gmsh's order.

    Args:
        gmsh: The initialized ``gmsh`` module.
        lengths: Box edge lengths (2 or 3 of them: a rectangle or a box).
        h: Target mesh size.
        name: Model name.
        seed: ``Mesh.RandomSeed`` of gmsh, or None to keep gmsh's.
    """
    gmsh.model.add(name)
    dim = len(lengths)
    if dim == 3:
        tag = gmsh.model.occ.addBox(0.0, 0.0, 0.0, *lengths)
    else:
        tag = gmsh.model.occ.addRectangle(0.0, 0.0, 0.0, *lengths)
    gmsh.model.occ.synchronize()
    gmsh.model.addPhysicalGroup(dim, [tag], 1)
    gmsh.model.setPhysicalName(dim, 1, "solid")
    for i, (_, btag) in enumerate(gmsh.model.getBoundary([(dim, tag)], oriented=False)):
        gmsh.model.addPhysicalGroup(dim - 1, [abs(btag)], i + 1)
    gmsh.option.setNumber("General.NumThreads", 1)
    gmsh.option.setNumber("Mesh.CharacteristicLengthMin", h)
    gmsh.option.setNumber("Mesh.CharacteristicLengthMax", h)
    if seed is not None:
        gmsh.option.setNumber("Mesh.RandomSeed", seed)
    gmsh.model.mesh.generate(dim)


def gmsh_box(h: float, lengths=(1.0, 1.0, 1.0), seed: int = 0):
    """An unstructured tetrahedral mesh of a box (:func:`add_gmsh_box`) as arrays.

    Args:
        h: target element size.
        seed: ``Mesh.RandomSeed`` of gmsh, for reproducible meshes.

    Returns:
        ``x (num_vertices, 3)`` and ``cells (num_cells, 4)`` (orientation as gmsh
        gives it; build the parent with ``reorient=True``).
    """
    return _gmsh_mesh(3, h, lengths, seed)


def gmsh_rectangle(h: float, lengths=(1.0, 1.0), seed: int = 0):
    """An unstructured triangle mesh of a rectangle (:func:`add_gmsh_box`) as arrays
    (2D coordinates)."""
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
        add_gmsh_box(gmsh, tuple(lengths), h, name="vnode_box", seed=seed)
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


def torus_triangles(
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
