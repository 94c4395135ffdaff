"""XDMF files and PNG pictures of the elasticity slice."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge import elasticity, meshes, output


def _mesh(comm, n):
    x, cells = meshes.box_simplices(n, upper=[2.0, 0.5, 0.5][: len(n)])
    return meshes.mesh_from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("n", [(6, 2), (4, 2, 2)])
def test_geometry_to_dof(comm, assert_all, n):
    msh = _mesh(comm, n)
    V = _compat.vector_function_space(msh)
    g2d = output.geometry_to_dof(V)
    coords = V.tabulate_dof_coordinates()
    assert_all(np.all(g2d >= 0), "every geometry node has a dof")
    assert_all(np.allclose(coords[g2d], msh.geometry.x), "dof and node coordinates differ")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("n", [(6, 2), (4, 2, 2)])
def test_xdmf_and_png(comm, assert_all, mpi_tmp_path, n):
    msh = _mesh(comm, n)
    sol = elasticity.solve_elasticity(msh)
    xdmf = output.write_xdmf(mpi_tmp_path / "u", msh, [(0.0, [sol.uh]), (1.0, [sol.uh])])
    png = output.plot_deformed(mpi_tmp_path / "u.png", sol.uh, scale=3.0, title="test")
    comm.barrier()
    assert_all(xdmf.exists() and xdmf.with_suffix(".h5").exists(), "xdmf/h5 missing")
    assert_all(xdmf.read_text().count('Name="displacement"') >= 2, "two time steps")
    if comm.rank == 0:
        data = png.read_bytes()
        ok = data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    else:
        ok = png is None
    assert_all(ok, "PNG written on rank 0 only")
    # The mesh read back has the same number of cells.
    import dolfinx.io

    with dolfinx.io.XDMFFile(comm, str(xdmf), "r") as f:
        back = f.read_mesh(name="mesh")
    tdim = msh.topology.dim
    assert_all(
        back.topology.index_map(tdim).size_global == msh.topology.index_map(tdim).size_global,
        "cells read back",
    )


@pytest.mark.mpi(2, 3)
def test_boundary_triangles_cover_box_surface(comm, assert_all):
    msh = _mesh(comm, (4, 2, 2))
    V = _compat.vector_function_space(msh)
    import dolfinx.fem

    uh = dolfinx.fem.Function(V)  # zero displacement: the surface is the box's
    surf = output.boundary_triangles(uh)
    if comm.rank == 0:
        p = surf.x[surf.triangles]
        area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        expected = 2 * (2.0 * 0.5 + 2.0 * 0.5 + 0.5 * 0.5)
        ok = np.isclose(area.sum(), expected) and len(surf.triangles) == 2 * (
            2 * 4 * 2 + 2 * 4 * 2 + 2 * 2 * 2
        )
    else:
        ok = surf is None
    assert_all(ok, "boundary surface area / triangle count")


_ = MPI
