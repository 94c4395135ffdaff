"""The meshio-friendly volume writer: one VTU per frame with every field, gathered on
rank 0, owned replicas only (no ghost copies), the same file on any number of ranks."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

import dolfinx.fem

from vnode_dolfinx import _compat
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import VolumeWriter, gather_volume
from vnode_dolfinx.core.meshgen import box_tetrahedra, rectangle_triangles
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene, fixed_grip
from vnode_dolfinx.physics import NeoHookean

meshio = pytest.importorskip("meshio")

MESHES = {"2d": rectangle_triangles((6, 3)), "3d": box_tetrahedra(3)}
CUTS = {
    "2d": lambda b: (b.cut_plane([0.41, 0.5], [1.0, 0.3]), b.cut_plane([0.7, 0.52], [0.1, 1.0])),
    "3d": lambda b: (
        b.cut_plane([0.41, 0.5, 0.5], [1.0, 0.3, 0.1]),
        b.cut_plane([0.5, 0.52, 0.5], [0.1, 1.0, 0.2]),
    ),
}


def _body(comm, case):
    x, cells = MESHES[case]
    root = comm.rank == 0
    body = CutBody.from_arrays(comm, x if root else None, cells if root else None)
    CUTS[case](body)
    return body


def _fields(body):
    """u: (parent vertex, node index[, 0]) at every node (so real and virtual copies
    differ); v = -u; a scalar P1 and a DG0 Function of the parent cell id."""
    num = body.numbering
    V = _compat.vector_function_space(body.mesh)
    d = body.mesh.geometry.dim
    d2s = num.dof_to_sim(V)
    u = dolfinx.fem.Function(V, name="displacement")
    vals = np.zeros((len(d2s), d))
    vals[:, 0] = num.node_parent_gid[d2s]
    vals[:, 1] = num.node_index[d2s]
    u.x.array[:] = vals.ravel()
    v = dolfinx.fem.Function(V, name="velocity")
    v.x.array[:] = -u.x.array
    S = _compat.function_space(body.mesh, "Lagrange", 1)
    p = dolfinx.fem.Function(S, name="pressure")
    p.x.array[:] = num.node_parent_gid[num.dof_to_sim(S)] * 0.5
    Q = _compat.function_space(body.mesh, "DG", 0)
    q = dolfinx.fem.Function(Q, name="cell_value")
    q.x.array[_compat.dofmap_array(Q)[:, 0]] = body.cell_parent_gid * 2.0
    return u, v, [p, q]


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("case", sorted(MESHES))
def test_meshio_reads_back_every_field_the_same_on_any_number_of_ranks(
    comm, assert_all, mpi_tmp_path, case
):
    body = _body(comm, case)
    u, v, fs = _fields(body)
    writer = VolumeWriter(mpi_tmp_path, comm)
    path = writer.write(body, 0.5, u, v, fs)
    # the serial body, on every rank alone
    serial = _body(MPI.COMM_SELF, case)
    ref = gather_volume(serial, *_fields(serial)[:2], _fields(serial)[2])
    bad = []
    if comm.rank == 0:
        m = meshio.read(path)
        kind = "tetra" if case == "3d" else "triangle"
        cells = m.cells_dict[kind]
        s = body.summary()
        if len(m.points) != s["nodes"] or len(cells) != s["replicas"]:
            bad.append(f"{len(m.points)} points, {len(cells)} cells for {s}")
        want_p = {"node_id", "parent_vertex", "real", "displacement", "velocity", "pressure"}
        want_c = {"volume_fraction", "fragment", "parent_cell", "cell_value"}
        if set(m.point_data) != want_p or set(m.cell_data) != want_c:
            bad.append(f"fields {set(m.point_data)}, {set(m.cell_data)}")
    if comm.rank == 0 and not bad:
        pd = {k: np.asarray(a) for k, a in m.point_data.items()}
        cd = {k: np.asarray(a[0]) for k, a in m.cell_data.items()}
        if not (np.array_equal(m.points, ref.x) and np.array_equal(cells, ref.cells)):
            bad.append("points or cells differ from the serial body's")
        for k, a in ref.point_data.items():
            # (global sim node ids depend on the number of ranks, their order does not)
            if k != "node_id" and not np.array_equal(pd[k].reshape(a.shape), a):
                bad.append(f"point data {k} differs from the serial body's")
        for k, a in ref.cell_data.items():
            if not np.array_equal(cd[k].reshape(a.shape), a):
                bad.append(f"cell data {k} differs from the serial body's")
        # the fields are where they belong
        checks = {
            "displacement at its node": np.array_equal(
                pd["displacement"][:, 0], pd["parent_vertex"]
            ),
            "velocity": np.array_equal(pd["velocity"], -pd["displacement"]),
            "DG0 values": np.array_equal(cd["cell_value"], 2.0 * cd["parent_cell"]),
            "virtual nodes": (pd["real"] == 0).sum() == s["virtual_nodes"],
            "fragments": len(np.unique(cd["fragment"])) == s["fragments"],
            "pvd": 'timestep="0.5"' in (mpi_tmp_path / "volume.pvd").read_text(),
        }
        # material only: volume fraction x replica volume sums to the material
        xv = m.points[cells][:, :, : 3 if case == "3d" else 2]
        e = xv[:, 1:] - xv[:, :1]
        vol = np.abs(np.linalg.det(e)) / (6.0 if case == "3d" else 2.0)
        total = float((vol * cd["volume_fraction"]).sum())
        checks["material volume"] = abs(total - body.material_volume()) < 1e-12
        bad += [k for k, good in checks.items() if not good]
    assert_all(not bad, "; ".join(bad))


@pytest.mark.mpi(2, 3)
def test_cell_tags_are_written_when_the_body_has_them(comm, assert_all, mpi_tmp_path):
    x, cells = MESHES["2d"]
    root = comm.rank == 0
    plain = CutBody.from_arrays(comm, x if root else None, cells if root else None)
    msh = plain.parent_mesh
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local
    mid = _compat.geometry_dofmap(msh)[:n]
    left = np.flatnonzero(msh.geometry.x[mid][:, :, 0].mean(axis=1) < 0.5).astype(np.int32)
    ct = dolfinx.mesh.meshtags(msh, tdim, left, np.full(len(left), 7, dtype=np.int32))
    body = CutBody.from_mesh(msh, cell_tags=ct)
    CUTS["2d"](body)
    frame = gather_volume(body)
    ok = True
    if comm.rank == 0:
        tags = frame.cell_data["cell_tag"]
        cen = frame.x[frame.cells][:, :, 0].mean(axis=1)
        ok = np.array_equal(tags == 7, cen < 0.5) and set(np.unique(tags)) == {-1, 7}
    assert_all(ok, "cell tags wrong")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("every", [1, 2])
def test_the_volume_writer_is_a_scene_output(comm, assert_all, mpi_tmp_path, every):
    body = _body(comm, "2d")
    writer = VolumeWriter(mpi_tmp_path / "vol", comm, every=every)
    scene = Scene(
        body,
        NeoHookean(E=1e5, nu=0.3, density=1000.0),
        PaperNewmark(),
        dt=1e-3,
        loads=[Gravity((0.0, -9.81))],
        grips=[fixed_grip(lambda X: X[:, 0] < 1e-9)],
        outputs=[writer],
    )
    scene.run(steps=4)
    ok = len(writer.frames) == 4 // every
    if comm.rank == 0:
        files = sorted((mpi_tmp_path / "vol").glob("volume_*.vtu"))
        ok &= len(files) == 4 // every
        m = meshio.read(files[-1])
        ok &= {"displacement", "velocity"} <= set(m.point_data)
        ok &= np.abs(m.point_data["velocity"]).max() > 0
    assert_all(ok, f"{len(writer.frames)} frames")


@pytest.mark.mpi(2, 3)
def test_taken_names_and_other_spaces_are_refused_on_every_rank(comm):
    body = _body(comm, "2d")
    with pytest.raises(ValueError, match="the field name 'volume_fraction' is taken"):
        gather_volume(body, functions=[body.volume_fraction()])
    P2 = _compat.function_space(body.mesh, "Lagrange", 2)
    with pytest.raises(ValueError, match="only P1 and DG0 spaces"):
        gather_volume(body, functions=[dolfinx.fem.Function(P2, name="q")])
