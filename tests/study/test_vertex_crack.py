"""Embedded cracks whose line meets grid vertices, or sits at a tie of the mesh's
choices: the exact input and one moved by round-off must give the same discrete crack.
"""

from __future__ import annotations

from dataclasses import replace

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.study.plate_cases import auto_radius
from vnode_dolfinx.study.plate_meshes import main_axis
from vnode_dolfinx.study.plates import (
    SifCase,
    crack_cuts,
    edge_crack,
    interior_crack,
    plate_mesh,
    run_sif,
    solve_plate,
)
from vnode_dolfinx.study.sif import interaction_integral

# 45-degree cracks whose direction has |d_x| < |d_y| by one ulp (and the mirror, and
# the reversed crack); moved by 2e-9 along (1, 1) the round-off goes the other way
DIAGONALS = [
    ((0.43, 0.93), (0.57, 1.07)),
    ((0.43, 1.07), (0.57, 0.93)),
    ((0.57, 1.07), (0.43, 0.93)),
]
SHIFT = 2e-9


def _shifted(p0, p1):
    return np.add(p0, SHIFT), np.add(p1, SHIFT)


@pytest.mark.parametrize("p0, p1", DIAGONALS)
def test_45_degree_crack_gets_one_mesh(p0, p1):
    """The crack's main axis at 45 degrees does not depend on round-off: the exact and
    the moved crack get the same background mesh (moved by at most the shift)."""
    meshes = []
    for q0, q1 in [(p0, p1), _shifted(p0, p1)]:
        plate = interior_crack(1.0, 2.0, q0, q1)
        assert main_axis(plate.direction) == 0
        meshes.append(plate_mesh(SifCase(plate, h=0.05)))
    (x0, c0), (x1, c1) = meshes
    assert x0.shape == x1.shape
    np.testing.assert_array_equal(c0, c1)
    assert np.abs(x1 - x0).max() <= SHIFT * (1 + 1e-6)


@pytest.mark.mpi(1, 2, 3)
def test_45_degree_crack_K_does_not_depend_on_round_off():
    """Exact vs moved by 2e-9: K_I, K_II at both tips agree to 1e-6 (they differed by
    3.6 % at this h, and 0.4 % at h = W/160, when the axis followed the round-off)."""
    for p0, p1 in DIAGONALS[:2]:
        k = []
        for q0, q1 in [(p0, p1), _shifted(p0, p1)]:
            res = run_sif(SifCase(interior_crack(1.0, 2.0, q0, q1), h=0.05))
            k.append([[t["K_I"], t["K_II"]] for t in res.tips])
            assert res.tips[0]["tip_offset"] < 1e-8 and res.tips[1]["tip_offset"] < 1e-8
        np.testing.assert_allclose(k[1], k[0], rtol=1e-6)


def _k_on_mesh(case, x, cells, plate):
    """K of ``plate`` cut into the given background mesh (collective)."""
    sel, pts, nrm, tips = crack_cuts(x, cells, plate, case.tip_placement)
    body = CutBody.from_arrays(MPI.COMM_WORLD, x, cells, cuts=(sel, pts, nrm))
    c = replace(case, plate=plate)
    want = plate.tips()
    disc = [(q, d) for q, (_, d) in zip(tips, want)]
    res, _ = solve_plate(body, c, disc)
    radii = [auto_radius(plate, q) for q, _ in want]
    kt = interaction_integral(body, res.u, disc, c.E, c.nu, radius=radii, inner=c.inner)
    return len(sel), [[t.K_I, t.K_II] for t in kt]


VERTEX_CASES = {
    # slope 2: the line runs through every second row's grid vertex along the faces
    "faces": SifCase(interior_crack(1.0, 2.0, (0.45, 0.9), (0.55, 1.1)), h=0.025),
    # slope 1/2 from a mouth on a boundary vertex, then through face vertices
    "mouth": SifCase(
        edge_crack(1.0, 2.0, np.hypot(0.25, 0.125), np.degrees(np.arctan(0.5))), h=0.05
    ),
}


@pytest.mark.mpi(1, 2)
@pytest.mark.parametrize("name", sorted(VERTEX_CASES))
def test_crack_through_grid_vertices(name):
    """A crack line through grid vertices (at the mouth, along the faces; their
    distances to the line are round-off of either sign) cuts the same cells and gives
    the same K (to 1e-6) as the line moved by 2e-9 either way along the tip edges (the
    tips stay on their edges): vertices that close are on the line, on its negative
    side."""
    case = VERTEX_CASES[name]
    plate = case.plate
    x, cells = plate_mesh(case)
    phi = (x - plate.p0) @ plate.normal
    s = (x - plate.p0) @ plate.direction
    on = (np.abs(phi) < 1e-12) & (s > -1e-12) & (s < plate.length - 1e-12)
    assert on.sum() >= 3  # the case is what it claims to be
    across = 1 - main_axis(plate.direction)  # the tip edges run along this axis
    n0, k0 = _k_on_mesh(case, x, cells, plate)
    for sign in (1, -1):
        shift = np.zeros(2)
        shift[across] = sign * SHIFT
        moved = replace(plate, p0=tuple(np.add(plate.p0, shift)), p1=tuple(np.add(plate.p1, shift)))
        n1, k1 = _k_on_mesh(case, x, cells, moved)
        assert n1 == n0
        np.testing.assert_allclose(k1, k0, rtol=1e-6)
