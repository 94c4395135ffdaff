"""Shell scenes (issue 9): straight blade cuts through a 40K-triangle shell are clean and
straight, on any number of ranks; the spherical shell demos give the same fragments on
1 and 2 ranks. Runs serially and under mpirun (2, 3 ranks)."""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.core import (
    CutState,
    ParentMesh,
    Scalpel,
    build_topology,
    cut_blade,
    material_surface,
)
from vnode_dolfinx.core.meshgen import curved_sheet_triangles, sheet_triangles, sphere_triangles

DEMOS = Path(__file__).resolve().parents[2] / "demos"
sys.path.insert(0, str(DEMOS))

N_40K = 141  # 2 * 141^2 = 39762 triangles
ANGLE = np.deg2rad(17.0)  # path direction against the mesh lines
D = np.array([np.cos(ANGLE), np.sin(ANGLE), 0.0])
NRM = np.array([-np.sin(ANGLE), np.cos(ANGLE), 0.0])  # blade plane normal
P0 = np.array([-0.05, 0.30, 0.0])


def _edge(s):
    p = P0 + s * D
    return np.array([p - [0, 0, 0.5], p + [0, 0, 0.5]])


def _scalpel_cut(state, travels):
    sc = Scalpel(_edge(0.0))
    for s in travels:
        state = cut_blade(state, sc.move_to(_edge(s)))
    return state


def _core_crack(topo):
    """Crack segments ``(m, 2, 3)`` (rest positions) of a serial shell topology."""
    surf = material_surface(topo)
    f = surf.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, cnt = np.unique(e, axis=0, return_counts=True)
    once = uniq[cnt == 1]
    ends = once[(surf.vertex_kind[once] == 1).all(axis=1)]
    return np.asarray(surf.W @ topo.x)[ends]


_parents: dict = {}


def _parent(kind):
    if kind not in _parents:
        gen = {
            "flat": lambda: sheet_triangles(N_40K),
            "curved": lambda: curved_sheet_triangles(N_40K, radius=1.2),
        }[kind]
        _parents[kind] = ParentMesh.from_arrays(*gen())
    return _parents[kind]


# ------------------------------------------------------------- the 40K shell, core
@pytest.mark.parametrize("kind", ["flat", "curved"])
def test_meshes_have_40k_triangles(kind):
    parent = _parent(kind)
    assert 39_000 <= parent.num_cells <= 41_000
    assert parent.is_shell


@pytest.mark.parametrize("kind", ["flat", "curved"])
def test_straight_cut_through_40k_shell_is_clean_and_straight(kind):
    """A scalpel moved in 5 steps along a straight path oblique to the mesh lines cuts
    the sheet in two; every crack vertex lies on the blade plane to round-off (<< h),
    and each side of the crack is as long as the exact cut (a cut along element edges
    would be ~30 % longer here and stray up to h / 2)."""
    parent = _parent(kind)
    h = 1.0 / N_40K
    state = _scalpel_cut(CutState.empty(parent), np.linspace(0.25, 1.25, 5))
    topo = build_topology(state)
    assert topo.num_fragments == 2
    crack = _core_crack(topo)
    assert len(crack) >= 2 * 0.9 * N_40K  # both sides, about one segment per column
    dist = np.abs((crack - P0) @ NRM)
    assert dist.max() < 1e-9 * h, dist.max() / h
    seg = np.linalg.norm(crack[:, 1] - crack[:, 0], axis=1)
    assert seg.max() < 2.0 * h  # segments inside single triangles
    side_length = seg.sum() / 2.0
    # the exact cut: the sheet's intersection with the blade plane
    s = np.linspace(0, 1.25, 200_001)
    px, py = P0[0] + s * D[0], P0[1] + s * D[1]
    if kind == "flat":
        inside = (px >= 0) & (px <= 1) & (py >= 0) & (py <= 1)
        pz = np.zeros_like(px)
    else:
        inside = (px >= 0) & (px <= 1.2 * np.sin(1 / 1.2)) & (py >= 0) & (py <= 1)
        pz = 1.2 - np.sqrt(np.maximum(1.2**2 - px**2, 0))
    pts = np.column_stack([px, py, pz])[inside]
    exact = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    assert abs(side_length / exact - 1.0) < 1e-3, side_length / exact
    if kind == "flat":  # the pieces' areas are the exact split of the unit square
        below = P0[1] + np.tan(ANGLE) * (0 - P0[0])
        exact_area = below + 0.5 * np.tan(ANGLE)
        areas = np.sort(topo.fragment_volumes())
        np.testing.assert_allclose(areas, np.sort([exact_area, 1 - exact_area]), rtol=1e-9)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial core test (gmsh)")
def test_straight_cut_through_unstructured_40k_shell():
    """The same on an unstructured gmsh sheet of about 40K triangles: no mesh lines to
    follow, and still every crack vertex on the blade plane and the exact length."""
    pytest.importorskip("gmsh")
    from vnode_dolfinx.core.meshgen import gmsh_rectangle

    x2, cells = gmsh_rectangle(0.0076, seed=3)
    parent = ParentMesh.from_arrays(np.column_stack([x2, np.zeros(len(x2))]), cells)
    assert 39_000 <= parent.num_cells <= 42_000
    h = np.linalg.norm(np.diff(parent.x[parent.edges], axis=1)[:, 0], axis=1).max()
    topo = build_topology(_scalpel_cut(CutState.empty(parent), np.linspace(0.25, 1.25, 5)))
    assert topo.num_fragments == 2
    crack = _core_crack(topo)
    assert np.abs((crack - P0) @ NRM).max() < 1e-9 * h
    side = np.linalg.norm(crack[:, 1] - crack[:, 0], axis=1).sum() / 2.0
    assert abs(side * np.cos(ANGLE) - 1.0) < 1e-9
    below = P0[1] + np.tan(ANGLE) * (0 - P0[0]) + 0.5 * np.tan(ANGLE)
    np.testing.assert_allclose(
        np.sort(topo.fragment_volumes()), np.sort([below, 1 - below]), rtol=1e-9
    )


def test_partial_cut_front_stays_within_one_element_of_the_blade():
    """Before the blade is through, the crack runs from the sheet's edge to within one
    element size of the cutting edge, on the blade plane."""
    parent = _parent("flat")
    h = 1.0 / N_40K
    for travel in (0.3, 0.55, 0.8):
        state = _scalpel_cut(CutState.empty(parent), [travel])
        topo = build_topology(state)
        assert topo.num_fragments == 1 and topo.num_virtual > 0
        crack = _core_crack(topo)
        along = (crack - P0) @ D
        assert np.abs((crack - P0) @ NRM).max() < 1e-9 * h
        assert travel - 1.5 * h <= along.max() <= travel + 1e-12
        assert along.min() <= 0.05 / np.cos(ANGLE) + 1e-9  # starts at the sheet's edge


# -------------------------------------------------------- the 40K shell on ranks
@pytest.mark.mpi(2, 3)
def test_40k_cut_on_a_distributed_body_matches_the_serial_core(comm, assert_all):
    """The same cut cells (by global id), fragments and fragment areas as the serial
    core on the whole mesh; the distributed crack is as straight."""
    from _shells import crack_segments, cut_cell_gids, fragment_areas

    from vnode_dolfinx.bridge.cutbody import CutBody

    x, cells = sheet_triangles(N_40K)
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    sc = Scalpel(_edge(0.0))
    for s in (0.6, 1.25):
        body.cut_blade(sc.move_to(_edge(s)))
    serial = build_topology(_scalpel_cut(CutState.empty(_parent("flat")), (0.6, 1.25)))
    gids = cut_cell_gids(body)
    assert_all(np.array_equal(gids, serial.state.cut_cells), "cut cells differ from serial")
    areas = fragment_areas(body)
    assert_all(len(areas) == serial.num_fragments == 2, f"fragments {len(areas)}")
    assert_all(
        np.allclose(np.sort(areas), np.sort(serial.fragment_volumes()), rtol=1e-12),
        f"areas {areas}",
    )
    rest, _ = crack_segments(body)
    n_seg = comm.allreduce(len(rest), op=MPI.SUM)
    assert_all(n_seg == len(_core_crack(serial)), f"{n_seg} crack segments")
    far = float(np.abs((rest - P0) @ NRM).max()) if len(rest) else 0.0
    assert_all(far < 1e-9 / N_40K, f"crack off the blade plane by {far}")


# ------------------------------------------------------------------ sphere mesh
@pytest.mark.parametrize("n", [1, 3, 7])
def test_sphere_triangles_closed_outward_and_on_the_sphere(n):
    x, cells = sphere_triangles(n, radius=2.0, center=(1.0, 0.0, -1.0))
    assert cells.shape == (20 * n * n, 3) and x.shape == (10 * n * n + 2, 3)
    parent = ParentMesh.from_arrays(x, cells)
    assert len(x) - parent.num_edges + len(cells) == 2  # Euler characteristic, genus 0
    assert (parent.facet_cells[:, 1] >= 0).all()  # closed: every edge has two triangles
    np.testing.assert_allclose(np.linalg.norm(x - [1, 0, -1], axis=1), 2.0, rtol=1e-14)
    # outward, and consistently oriented: each edge is used once in each direction
    t = x[cells] - [1.0, 0.0, -1.0]
    nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    assert (np.einsum("ij,ij->i", nrm, t.sum(axis=1)) > 0).all()
    directed = np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)
    area = parent.volume.sum()
    assert 0.75 * 16 * np.pi < area < 16 * np.pi


def test_sphere_triangles_by_edge_length_and_bad_input():
    x, cells = sphere_triangles(0.25, radius=1.0)
    parent = ParentMesh.from_arrays(x, cells)
    e = np.linalg.norm(x[parent.edges[:, 0]] - x[parent.edges[:, 1]], axis=1)
    assert e.max() <= 0.25 * 1.3 and len(cells) >= 20 * 4**2
    for bad, match in [(0, "frequency"), (-1.0, "edge length"), (True, "n_or_h")]:
        with pytest.raises(ValueError, match=match):
            sphere_triangles(bad)
    with pytest.raises(ValueError, match="radius"):
        sphere_triangles(3, radius=0.0)
    with pytest.raises(ValueError, match="radius"):
        curved_sheet_triangles(4, radius=-1.0)


# ------------------------------------------------- sphere demos: 1 rank vs N ranks
def _fingerprint(result):
    return (
        result["fragments"],
        result["cut_cells"],
        result["cut_cell_gid_digest"],
        result["steps"],
    )


@pytest.mark.mpi(2)  # the acceptance is 1 vs 2 ranks; dynamic runs are slow on 3
@pytest.mark.parametrize(
    "name, options",
    [
        ("demo_shell_crack", []),
        ("demo_shell_crack", ["--quasistatic"]),
        ("demo_shell_prescored", []),
        ("demo_shell_ductile", []),
    ],
)
def test_sphere_demo_same_fragments_on_any_number_of_ranks(
    name, options, comm, assert_all, mpi_tmp_path
):
    """The short version of each spherical shell demo on all ranks and, on every rank
    alone, serially: the same steps, cut triangles (by global id), fragments and
    fragment areas."""
    import importlib

    demo = importlib.import_module(name)
    dist = demo.main(["--quick", *options, "--out", str(mpi_tmp_path / "world")], comm=comm)
    serial = dist  # serially the run is its own reference
    if comm.size > 1:
        out_self = str(mpi_tmp_path / f"self{comm.rank}")
        serial = demo.main(["--quick", *options, "--out", out_self], comm=MPI.COMM_SELF)
    assert_all(dist["cut_cells"] > 0, "nothing broke")
    assert_all(
        _fingerprint(dist) == _fingerprint(serial),
        f"{_fingerprint(dist)} != serial {_fingerprint(serial)}",
    )
    assert_all(
        np.allclose(dist["fragment_areas"], serial["fragment_areas"], rtol=1e-12),
        f"areas {dist['fragment_areas']} != {serial['fragment_areas']}",
    )
    if comm.rank == 0:
        pngs = sorted((mpi_tmp_path / "world").glob("*.png"))
        assert pngs and all(p.stat().st_size > 10_000 for p in pngs)


# --------------------------------------------------------------------- the docs
def test_shell_demos_doc_example_runs():
    """Every python block of docs/shells_demos.md runs (in order, one namespace)."""
    import re

    doc = DEMOS.parent / "docs" / "shells_demos.md"
    blocks = re.findall(r"^```python\n(.*?)^```$", doc.read_text(), flags=re.S | re.M)
    assert blocks, "docs/shells_demos.md lost its example"
    namespace = {"__name__": "__doc_example__"}
    for code in blocks:
        exec(compile(code, str(doc), "exec"), namespace)
    assert namespace["topology"].num_fragments == 2
