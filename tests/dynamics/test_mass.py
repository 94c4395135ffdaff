"""Mass rules: the paper's (virtual nodes get their real parent's mass) and the
fraction rule (mass and stiffness weighted by the material fraction, with a floor)."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.dynamics import Mechanics, stiffness_weight
from vnode_dolfinx.physics import LinearElastic

MAT = LinearElastic(E=1e6, nu=0.3, density=1000.0)


def _total(sys):
    return sys.gsum(sys.mass[: sys.n_owned].sum())


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("rule", ["paper", "fraction"])
def test_uncut_mass_is_the_body_mass(body2d, rule, assert_all):
    sys = Mechanics(body2d, MAT, mass_rule=rule)
    assert_all(abs(_total(sys) - 2000.0) < 1e-9, f"{_total(sys)}")


@pytest.mark.mpi(2, 3)
def test_paper_rule_virtual_nodes_get_the_real_parent_mass(body2d, assert_all):
    sys0 = Mechanics(body2d, MAT)
    # x = 1 + 0.25 lambda cuts the 8 cells of one column at lambda = 1e-6
    body2d.cut_plane((1.0 + 0.25e-6, 0.0), (1.0, 0.0))
    sys = Mechanics(body2d, MAT)
    num = body2d.numbering
    pv = num.node_parent_gid[num.dof_to_sim(sys.V)]  # parent vertex of each dof block
    m = sys.mass
    # every node of a parent vertex has the same mass, the uncut vertex mass
    ok = True
    for v in np.unique(pv):
        vals = m[pv == v]
        ok &= bool(np.allclose(vals, vals[0]))
    # 5 virtual nodes (x = 1.25 column on the left piece) each carrying a full vertex
    # mass: the paper rule adds mass
    total = _total(sys)
    assert_all(ok and total > _total(sys0) + 1.0, f"total {total}")
    assert_all(body2d.summary()["virtual_nodes"] == 10, str(body2d.summary()))


@pytest.mark.mpi(2, 3)
def test_fraction_rule_conserves_mass_up_to_the_floor(body2d, assert_all):
    body2d.cut_plane((1.0 + 0.25 * 0.3, 0.0), (1.0, 0.0))
    sys = Mechanics(body2d, MAT, mass_rule="fraction", floor=1e-3)
    assert_all(abs(_total(sys) - 2000.0) < 1e-9, f"{_total(sys)}")
    w = stiffness_weight(body2d, "fraction", 1e-3).x.array
    assert_all(w.min() >= 1e-3 and w.max() <= 1.0 + 1e-12, f"{w.min()} {w.max()}")


def test_bad_rule_and_floor(body2d):
    with pytest.raises(ValueError, match="mass rule"):
        Mechanics(body2d, MAT, mass_rule="exact")
    with pytest.raises(ValueError, match="floor"):
        Mechanics(body2d, MAT, mass_rule="fraction", floor=0.0)
