"""Meshes into dolfinx: arrays, files, gmsh; validation raised on every rank."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge import meshes


def _global_volume(msh) -> float:
    import dolfinx.fem
    import ufl

    one = _compat.form(dolfinx.fem.Constant(msh, _compat.ScalarType(1.0)) * ufl.dx(domain=msh))
    return msh.comm.allreduce(dolfinx.fem.assemble_scalar(one), op=MPI.SUM)


@pytest.mark.parametrize("n", [(3, 2), (2, 3, 2)])
def test_box_simplices_conforming(n):
    x, cells = meshes.box_simplices(n, upper=[2.0] * len(n))
    dim = len(n)
    assert x.shape == (np.prod(np.add(n, 1)), dim)
    assert cells.shape == (np.prod(n) * (2 if dim == 2 else 6), dim + 1)
    assert meshes.validate_simplices(x, cells) is None
    # Volumes add up to the box and every cell is positively sized.
    e = x[cells[:, 1:]] - x[cells[:, :1]]
    vol = np.abs(np.linalg.det(e)) / (2 if dim == 2 else 6)
    np.testing.assert_allclose(vol.sum(), 2.0**dim)
    # Conforming: every interior facet is shared by exactly two cells.
    facets = np.sort(np.concatenate([np.delete(cells, i, axis=1) for i in range(dim + 1)]), axis=1)
    _, counts = np.unique(facets, axis=0, return_counts=True)
    assert set(counts.tolist()) <= {1, 2}


@pytest.mark.parametrize("n", [(3, 2), (2, 3, 2)])
def test_box_simplices_is_the_core_mesh_renumbered(n):
    """The one structured mesher: the same simplices (as sets of corner positions) as
    ``core.meshgen.structured_simplices``, in the documented numbering."""
    from vnode_dolfinx.core.meshgen import structured_simplices

    upper = [2.0, 0.5, 0.7][: len(n)]
    x, cells = meshes.box_simplices(n, upper=upper)
    xc, cc = structured_simplices([np.linspace(0.0, u, m + 1) for u, m in zip(upper, n)])

    def keys(x, cells):
        corners = np.sort(np.round(x[cells] * 1e6).astype(np.int64).view(f"V{8 * len(n)}"), 1)
        return np.sort(corners.ravel().view(f"V{8 * len(n) * (len(n) + 1)}"))

    assert np.array_equal(keys(x, cells), keys(xc, cc))
    i, j = 1, 1
    assert np.allclose(x[i + (n[0] + 1) * j][:2], [upper[0] / n[0], upper[1] / n[1]])


def _interior_facet(cells):
    facets = np.sort(np.concatenate([np.delete(cells, i, axis=1) for i in range(4)]), axis=1)
    uniq, counts = np.unique(facets, axis=0, return_counts=True)
    return uniq[np.flatnonzero(counts == 2)[0]].tolist()


_BAD = {
    "nan": (lambda x, c: (np.where(np.arange(len(x))[:, None] == 3, np.nan, x), c), "node 3"),
    "out_of_range": (
        lambda x, c: (x, np.where(np.arange(len(c))[:, None] == 1, len(x), c)),
        "cell 1",
    ),
    "negative": (lambda x, c: (x, np.where(np.arange(len(c))[:, None] == 2, -1, c)), "cell 2"),
    "repeated": (lambda x, c: (x, np.vstack([c[:4], [[0, 0, 1, 2]], c[4:]])), "cell 4"),
    "degenerate": (
        lambda x, c: (
            np.vstack([x, x[0] + [0.5, 0, 0], x[0] + [1.0, 0, 0], x[0] + [1.5, 0, 0]]),
            np.vstack([c, [[0, len(x), len(x) + 1, len(x) + 2]]]),
        ),
        "degenerate",
    ),
    "duplicate": (lambda x, c: (x, np.vstack([c, c[5:6]])), "more than once"),
    "three_cells_on_facet": (
        lambda x, c: (
            np.vstack([x, [[5.0, 3.0, 1.0]]]),
            np.vstack([c, [[*_interior_facet(c), len(x)]]]),
        ),
        "shared by 3 cells",
    ),
    "shape": (lambda x, c: (x, c[:, :2]), "cells must have shape"),
}


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("case", sorted(_BAD))
def test_invalid_mesh_raises_on_all_ranks(comm, assert_all, case):
    make, expected = _BAD[case]
    x, cells = meshes.box_simplices((2, 2, 2))
    x, cells = make(x, cells)
    if comm.rank != 0:
        x = cells = None  # only the root's arrays matter
    try:
        meshes.mesh_from_arrays(comm, x, cells)
        message = "no error"
    except ValueError as err:
        message = str(err)
    assert_all(expected in message, f"expected {expected!r} in {message!r}")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("n", [(6, 3), (4, 2, 2)])
def test_mesh_from_arrays_keeps_numbering(comm, assert_all, n):
    """Every input cell exists once globally, with the input nodes it was given."""
    x, cells = meshes.box_simplices(n, upper=[3.0, 1.0, 1.0][: len(n)])
    msh = meshes.mesh_from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    tdim = msh.topology.dim
    n_owned = msh.topology.index_map(tdim).size_local
    assert_all(msh.topology.index_map(tdim).size_global == len(cells), "global cell count")
    oci = _compat.original_cell_index(msh)[:n_owned]
    igi = _compat.input_global_indices(msh)
    gdm = _compat.geometry_dofmap(msh)[:n_owned]
    # Each owned cell's nodes, in input numbering, are the input cell's nodes.
    ok_nodes = np.array_equal(np.sort(igi[gdm], axis=1), np.sort(cells[oci], axis=1))
    ok_x = np.allclose(msh.geometry.x[:, : len(n)], x[igi])
    all_oci = np.sort(np.concatenate(comm.allgather(oci)))
    assert_all(ok_nodes and ok_x, "input numbering lost")
    assert_all(np.array_equal(all_oci, np.arange(len(cells))), "cells lost or duplicated")
    np.testing.assert_allclose(_global_volume(msh), 3.0)


@pytest.mark.mpi(2, 3)
def test_mesh_from_shipped_file(comm, assert_all):
    path = meshes.MESH_DIR / "box.msh"
    msh = meshes.mesh_from_file(comm, path)
    assert_all(msh.topology.dim == 3 and msh.geometry.dim == 3, "a 3D tetrahedral mesh")
    np.testing.assert_allclose(_global_volume(msh), 2.0 * 0.5 * 0.5, rtol=1e-12)


def test_read_mesh_arrays_2d(tmp_path):
    meshio = pytest.importorskip("meshio")
    x, cells = meshes.box_simplices((3, 2))
    pts = np.hstack([x, np.zeros((len(x), 1))])
    meshio.write_points_cells(str(tmp_path / "square.vtu"), pts, [("triangle", cells)])
    x2, cells2 = meshes.read_mesh_arrays(tmp_path / "square.vtu")
    assert x2.shape == x.shape
    np.testing.assert_allclose(x2[cells2], x[cells])


def test_missing_file_raises(comm):
    with pytest.raises(ValueError, match="cannot read mesh file"):
        meshes.mesh_from_file(comm, "/nonexistent/mesh.msh")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("lengths", [(1.0, 0.5), (1.0, 0.5, 0.25)])
def test_mesh_from_gmsh(comm, assert_all, lengths):
    gmsh = pytest.importorskip("gmsh")
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        if comm.rank == 0:
            meshes.gmsh_box(gmsh, lengths, h=0.25)
        data = meshes.mesh_from_gmsh(comm, gmsh.model, rank=0, gdim=len(lengths))
    finally:
        gmsh.finalize()
    msh = data.mesh
    assert_all(msh.topology.dim == len(lengths), "dimension")
    np.testing.assert_allclose(_global_volume(msh), np.prod(lengths), rtol=1e-12)
