"""The compatibility layer: version parsing, partitioners, numbering maps."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge import meshes


@pytest.mark.parametrize(
    "text, expected",
    [
        ("0.5.2", (0, 5, 2)),
        ("0.11.0.post0", (0, 11, 0)),
        ("0.10", (0, 10, 0)),
        ("0.9.0.dev0", (0, 9, 0)),
    ],
)
def test_version_tuple(text, expected):
    assert _compat.version_tuple(text) == expected


def _local_block(comm, n):
    """Split a box mesh into contiguous blocks of cells and nodes, one per rank."""
    x, cells = meshes.box_simplices(n)
    cell_ranges = np.linspace(0, len(cells), comm.size + 1).astype(int)
    node_ranges = np.linspace(0, len(x), comm.size + 1).astype(int)
    r = comm.rank
    return (
        x,
        cells,
        cells[cell_ranges[r] : cell_ranges[r + 1]],
        x[node_ranges[r] : node_ranges[r + 1]],
        cell_ranges,
    )


@pytest.mark.mpi(2, 3)
def test_keep_in_place_partitioner(comm, assert_all):
    x, cells, my_cells, my_x, cell_ranges = _local_block(comm, (4, 2, 2))
    msh = _compat.create_mesh(comm, my_cells, my_x, partitioner=_compat.keep_in_place_partitioner())
    tdim = msh.topology.dim
    n_owned = msh.topology.index_map(tdim).size_local
    oci = _compat.original_cell_index(msh)
    r = comm.rank
    kept = np.all((oci[:n_owned] >= cell_ranges[r]) & (oci[:n_owned] < cell_ranges[r + 1]))
    assert_all(kept and n_owned == len(my_cells), "cells moved")
    assert_all(len(oci) == n_owned, "no ghost cells without ghost ranks")
    # One connected mesh (0.5.2 needs the sharing ranks, which the partitioner adds).
    assert_all(
        msh.topology.index_map(0).size_global == len(x),
        f"{msh.topology.index_map(0).size_global} vertices, expected {len(x)}",
    )


@pytest.mark.mpi(min_size=2)
def test_keep_in_place_partitioner_with_ghosts(comm, assert_all):
    """Every cell is also sent as a ghost to the next rank."""
    x, cells, my_cells, my_x, cell_ranges = _local_block(comm, (4, 2, 2))
    nxt = (comm.rank + 1) % comm.size
    offsets = np.arange(len(my_cells) + 1, dtype=np.int32)
    ranks = np.full(len(my_cells), nxt, dtype=np.int32)
    msh = _compat.create_mesh(
        comm,
        my_cells,
        my_x,
        partitioner=_compat.keep_in_place_partitioner(offsets, ranks),
        ghost="shared_facet",
    )
    tdim = msh.topology.dim
    n_owned = msh.topology.index_map(tdim).size_local
    oci = _compat.original_cell_index(msh)
    prv = (comm.rank - 1) % comm.size
    ghosts = np.sort(oci[n_owned:])
    expected = np.arange(cell_ranges[prv], cell_ranges[prv + 1])
    assert_all(n_owned == len(my_cells), "owned cells stay")
    # Exactly the previous rank's cells; on dolfinx 0.5.2 also the cells that share a
    # vertex with another rank (see keep_in_place_partitioner).
    extra = np.setdiff1d(ghosts, expected)
    assert_all(
        np.all(np.isin(expected, ghosts)),
        f"ghosts {ghosts.tolist()[:6]}... lack the previous rank's cells",
    )
    assert_all(len(extra) == 0 or _compat.DOLFINX_VERSION < (0, 6, 0), f"extra ghosts {extra}")
    assert_all(msh.topology.index_map(0).size_global == len(x), "one connected mesh")


def test_destinations_validates_offsets():
    with pytest.raises(ValueError, match="expected shape"):
        _compat._destinations(0, 3, np.array([0, 1]), np.array([1]))


def test_spaces():
    from mpi4py import MPI

    x, cells = meshes.box_simplices((2, 2))
    msh = meshes.mesh_from_arrays(MPI.COMM_SELF, x, cells)
    assert _compat.function_space(msh).dofmap.index_map.size_global == len(x)
    assert _compat.function_space(msh, "DG", 0).dofmap.index_map.size_global == len(cells)
    V = _compat.vector_function_space(msh)
    assert V.dofmap.index_map_bs == 2
    T = _compat.tensor_function_space(msh)
    assert T.dofmap.index_map_bs == 4
    assert _compat.dofmap_array(V).shape == (len(cells), 3)
    assert _compat.geometry_dofmap(msh).shape == (len(cells), 3)
    P1, DG0 = _compat.function_space(msh), _compat.function_space(msh, "DG", 0)
    assert _compat.num_entity_dofs(P1.dofmap.dof_layout, 0) == 1
    assert _compat.num_entity_dofs(DG0.dofmap.dof_layout, 0) == 0
    assert _compat.num_entity_dofs(DG0.dofmap.dof_layout, 2) == 1
    import dolfinx.fem

    u = dolfinx.fem.Function(V)
    vec = _compat.petsc_vec(u)
    assert vec.getSize() == 2 * len(x)
    u.x.array[:] = 1.0
    _compat.scatter_reverse_add(u)  # serial: no ghosts, values unchanged
    assert np.all(u.x.array == 1.0)


def test_linear_problem_p1_poisson():
    from mpi4py import MPI

    import dolfinx.fem
    import ufl

    x, cells = meshes.box_simplices((4, 4))
    msh = meshes.mesh_from_arrays(MPI.COMM_SELF, x, cells)
    V = _compat.function_space(msh)
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    msh.topology.create_connectivity(1, 2)
    facets = dolfinx.mesh.exterior_facet_indices(msh.topology)
    dofs = dolfinx.fem.locate_dofs_topological(V, 1, facets)
    g = dolfinx.fem.Function(V)
    g.interpolate(lambda p: 1.0 + p[0] + 2.0 * p[1])  # harmonic: P1 solves it exactly
    bc = dolfinx.fem.dirichletbc(g, dofs)
    zero = dolfinx.fem.Constant(msh, _compat.ScalarType(0.0))
    problem = _compat.linear_problem(
        ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx,
        zero * v * ufl.dx,
        [bc],
        petsc_options={"ksp_type": "preonly", "pc_type": "lu"},
    )
    uh = problem.solve()
    uh = uh[0] if isinstance(uh, tuple) else uh
    np.testing.assert_allclose(uh.x.array, g.x.array, atol=1e-12)


@pytest.mark.mpi(2, 3)
def test_keep_in_place_with_an_empty_rank(comm, assert_all):
    """The last rank passes no cells; the others' parts still form one mesh."""
    x, cells = meshes.box_simplices((3, 2, 2))
    nparts = max(comm.size - 1, 1)
    cr = np.linspace(0, len(cells), nparts + 1).astype(int)
    nr = np.linspace(0, len(x), comm.size + 1).astype(int)
    r = comm.rank
    my_cells = cells[cr[r] : cr[r + 1]] if r < nparts else np.empty((0, 4), dtype=np.int64)
    msh = _compat.create_mesh(
        comm, my_cells, x[nr[r] : nr[r + 1]], partitioner=_compat.keep_in_place_partitioner()
    )
    assert_all(msh.topology.index_map(3).size_local == len(my_cells), "cells moved")
    assert_all(msh.topology.index_map(0).size_global == len(x), "one connected mesh")
