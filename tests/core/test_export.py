"""Export of the material surface and replica mesh through meshio round-trips."""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from vnode_dolfinx.core import CutState, ParentMesh, build_topology, cut_plane, material_surface
from vnode_dolfinx.core.export import write_replicas, write_surface
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles


@pytest.mark.parametrize("make", [lambda: box_tetrahedra(3), lambda: rectangle_triangles(4)])
def test_surface_and_replicas_round_trip(tmp_path, make):
    parent = ParentMesh.from_arrays(*make())
    g = parent.gdim
    topo = build_topology(cut_plane(CutState.empty(parent), np.full(g, 0.51), np.eye(g)[0]))
    surf = material_surface(topo)
    # open the crack: move one fragment
    frag_of_node = np.zeros(topo.num_nodes, dtype=int)
    frag_of_node[topo.cells.ravel()] = np.repeat(topo.fragment, parent.k)
    x = topo.x + 0.1 * frag_of_node[:, None] * np.eye(g)[0]
    u = x - topo.x
    p = write_surface(tmp_path / "surface.vtu", surf, x, {"u": u})
    m = meshio.read(p)
    np.testing.assert_allclose(m.points[:, :g], surf.positions(x))
    np.testing.assert_allclose(m.point_data["u"][:, :g], surf.positions(u))
    np.testing.assert_array_equal(m.cells[0].data, surf.faces)
    np.testing.assert_array_equal(m.cell_data["fragment"][0], surf.face_fragment)
    p = write_replicas(tmp_path / "replicas.vtu", topo, x)
    m = meshio.read(p)
    np.testing.assert_array_equal(m.cells[0].data, topo.cells)
    np.testing.assert_allclose(m.cell_data["volume_fraction"][0], topo.volume_fraction)
    np.testing.assert_allclose(m.points[:, :g], x)
