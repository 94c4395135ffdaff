"""A notched bar pulled apart by a quasi-static solve cracks straight through (mode I,
propagation bias), re-solving after every fracture step. Runs serially and on 2 and 3
ranks."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import Grip, solve_quasistatic
from vnode_dolfinx.core import cut_cells_with_planes
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.fracture import Fracture, fracture_body_step
from vnode_dolfinx.fracture.stress import small_strain_parent_stress

NX, L = 12, 3.0
H = L / NX
X0 = 1.5 + 0.5 * H
E, NU = 1.0e6, 0.3  # [Pa], [-]
PULL = 0.01  # end displacement [m]: far-field stress about 3.3e3 Pa


def _notch(state):
    xv = state.parent.x[state.parent.cells]
    lay = (xv[:, :, 0].min(axis=1) < X0) & (xv[:, :, 0].max(axis=1) > X0)
    cells = np.flatnonzero(lay & (xv[:, :, 1].mean(axis=1) < 0.3))
    n = np.tile([1.0, 0.0, 0.0], (len(cells), 1))
    return cut_cells_with_planes(state, cells, X0 * n, n)


@pytest.mark.mpi(2, 3)
def test_quasistatic_notched_bar_cracks_straight_through(comm, assert_all):
    x, c = box_tetrahedra((NX, 4, 4), (L, 1.0, 1.0))
    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)
    body.apply_cut(_notch)
    grips = [
        Grip(lambda p: p[:, 0] < 1e-9, [0.0, 0.0, 0.0]),
        Grip(lambda p: p[:, 0] > L - 1e-9, [PULL, 0.0, 0.0]),
    ]
    fr = Fracture(body.local.parent, (4.0e3, 1.0e6, 1.0e6), beta1=4.0e3, initiation_budget=0)
    lp = body.local.parent
    for _ in range(30):
        res = solve_quasistatic(body, E, NU, grips)
        sigma = small_strain_parent_stress(body, res.u, E, NU)
        if fracture_body_step(body, fr, sigma) is None:
            break
    own_cut = np.flatnonzero((body.state.mask != 0) & body.local.owned)
    cen = lp.x[lp.cells[own_cut]].mean(axis=1)
    far = np.abs(cen[:, 0] - X0).max(initial=0.0)
    assert_all(far <= 1.5 * H, f"cut cell {far / H:.2f} elements from the notch plane")
    s = body.summary()
    assert_all(s["fragments"] == 2, str(s))
    assert_all(s["cut_cells"] == 96, str(s))  # exactly the notch layer
