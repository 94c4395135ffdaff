"""Forces from NumPy materials (DG0 coefficients) and from UFL agree, and are the
gradient of the strain energy."""

from __future__ import annotations

import numpy as np
import pytest

import ufl

from vnode_dolfinx.dynamics import Mechanics, UFLMaterial
from vnode_dolfinx.dynamics.integrators import start_vector
from vnode_dolfinx.physics import Corotated, NeoHookean, lame_parameters

E, NU, RHO = 1e6, 0.3, 1000.0


def _ufl_neo_hookean(F):
    mu, lam = (float(p) for p in lame_parameters(E, NU))
    d = F.ufl_shape[0]
    J = ufl.det(F)
    return mu / 2 * (ufl.tr(F.T * F) - d) - mu * ufl.ln(J) + lam / 2 * ufl.ln(J) ** 2


def _perturbed(sys, amp=0.02):
    u = sys.arr(sys.u)
    u[:] = amp * start_vector(sys)
    return u


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("dim", [2, 3])
def test_numpy_and_ufl_paths_agree(body2d, body3d, dim, assert_all):
    body = body2d if dim == 2 else body3d
    # the exact tangent (UFL differentiates twice; no definiteness projection)
    a = Mechanics(body, NeoHookean(E=E, nu=NU, density=RHO), definite=False)
    b = Mechanics(body, UFLMaterial(_ufl_neo_hookean, E=E, nu=NU, density=RHO))
    u = _perturbed(a)
    fa = a.internal_force(u, tangent=True)
    fb = b.internal_force(u, tangent=True)
    err = a.norm(fa - fb) / a.norm(fa)
    Ka, Kb = a.K.copy(), b.K
    Ka.axpy(-1.0, Kb)
    kerr = Ka.norm() / Kb.norm()
    ea = a.forms.strain_energy(a.kin.F(u))
    b.arr(b.u)[:] = u
    eb = b.energy().strain
    assert_all(err < 1e-10 and kerr < 1e-10, f"force {err:.2e} tangent {kerr:.2e}")
    assert_all(abs(a.gsum(ea) - eb) <= 1e-10 * abs(eb), f"{a.gsum(ea)} vs {eb}")


@pytest.mark.mpi(2, 3)
def test_internal_force_is_the_energy_gradient(body2d, assert_all):
    sys = Mechanics(body2d, Corotated(E=E, nu=NU, density=RHO))
    u = _perturbed(sys, 0.05)
    f = sys.internal_force(u)
    du = 1e-3 * start_vector(sys)[:, ::-1]  # consistent on ghosts (keyed by global id)
    h = 1e-6

    def energy(w):
        return sys.gsum(sys.forms.strain_energy(sys.kin.F(w)))

    fd = (energy(u + h * du) - energy(u - h * du)) / (2 * h)
    n = sys.n_owned
    exact = sys.gsum(np.sum(f[:n] * du[:n]))
    assert_all(abs(fd - exact) <= 1e-6 * abs(exact), f"{fd} vs {exact}")


def test_ufl_material_checks():
    with pytest.raises(ValueError):
        UFLMaterial(_ufl_neo_hookean, E=-1.0, nu=0.3)
    with pytest.raises(ValueError):
        UFLMaterial(_ufl_neo_hookean, E=1.0, nu=0.5)
    with pytest.raises(ValueError):
        UFLMaterial(_ufl_neo_hookean, E=1.0, nu=0.3, density=0.0)
