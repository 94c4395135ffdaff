"""Lumped mass and stiffness weights on a cut body: the paper's rule and the fraction rule.

Two rules (DESIGN.md section 3, docs/dynamics.md has the measured trade-off):

``"paper"`` (default, Molino et al. 2004 section 3)
    Every replica is simulated as a full element (stiffness weight 1). Every real node
    keeps the lumped mass of its parent vertex in the uncut mesh,
    ``m_v = sum_{parent cells c at v} rho |c| / k``, and every virtual node gets the
    same mass as its real parent. Not mass conserving (a cut adds mass), but every
    element keeps its original mass distribution, so slivers never shrink the stable
    explicit step.

``"fraction"``
    Mass and stiffness of each replica are weighted by its material volume fraction
    ``phi``, clamped below by ``floor``: ``w = max(phi, floor)``, lumped mass
    ``m_i = sum_{replicas e at i} w_e rho |e| / k`` (exact row-sum lumping of the
    weighted P1 mass matrix, assembled by dolfinx). Mass conserving up to the floor;
    because mass and stiffness of a replica scale together, each replica keeps its
    parent's element frequencies, and the floor keeps the implicit solvers' matrices
    well conditioned.

Arrays are per local dof block of the P1 vector space ``V`` (owned then ghosts),
consistent across ranks.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

import dolfinx
import dolfinx.fem
import ufl

from vnode_dolfinx import _compat
from vnode_dolfinx.core.mesh import simplex_measures

__all__ = ["MASS_RULES", "check_rule", "lumped_mass", "nominal_mass", "stiffness_weight"]

MASS_RULES = ("paper", "fraction")


def check_rule(rule: str, floor: float) -> None:
    """Raise ValueError for an unknown rule or a floor outside (0, 1]."""
    if rule not in MASS_RULES:
        raise ValueError(f"mass rule must be one of {MASS_RULES}, got {rule!r}")
    if not (np.isfinite(floor) and 0 < floor <= 1):
        raise ValueError(f"mass floor must lie in (0, 1], got {floor!r}")


def stiffness_weight(body, rule: str = "paper", floor: float = 1e-3) -> dolfinx.fem.Function:
    """DG0 weight of each simulation cell: 1 (paper) or ``max(phi, floor)`` (fraction).

    Args:
        body: the :class:`~vnode_dolfinx.bridge.cutbody.CutBody`.
        rule: ``"paper"`` or ``"fraction"``.
        floor: lower bound of the fraction weight.

    Returns:
        A DG0 Function on ``body.mesh`` (collective).
    """
    check_rule(rule, floor)
    w = body.volume_fraction()
    w.name = "stiffness_weight"
    if rule == "paper":
        w.x.array[:] = 1.0
    else:
        w.x.array[:] = np.maximum(w.x.array, floor)
    return w


def nominal_mass(V, weight: dolfinx.fem.Function, density: float) -> npt.NDArray[np.float64]:
    """Row-sum lumped mass of the weighted P1 mass matrix, ``sum_e w_e rho |e| / k``.

    Args:
        V: P1 vector space.
        weight: DG0 weight.
        density: mass density [kg/m^3].

    Returns:
        ``(num_local_blocks,)`` (collective: assembled, ghosts updated).
    """
    d = V.mesh.geometry.dim
    f = dolfinx.fem.Function(V)
    v = ufl.TestFunction(V)
    ones = ufl.as_vector([1.0] * d)
    form = _compat.form(weight * float(density) * ufl.inner(ones, v) * ufl.dx)
    dolfinx.fem.assemble_vector(f.x.array, form)
    _compat.scatter_reverse_add(f)
    f.x.scatter_forward()
    return f.x.array.reshape(-1, d)[:, 0].copy()


def parent_vertex_mass(body, density: float) -> npt.NDArray[np.float64]:
    """Uncut lumped mass of every local parent vertex, ``sum_c rho |c| / k``.

    Exact for every vertex of an owned parent cell: the local parent holds its whole
    one ring (:class:`~vnode_dolfinx.bridge.cutbody.LocalParent`).

    Returns:
        ``(num_local_parent_vertices,)``.
    """
    parent = body.local.parent
    cells = parent.cells
    k = cells.shape[1]
    vol = np.abs(simplex_measures(parent.x[cells]))
    return np.bincount(
        cells.ravel(), weights=np.repeat(density * vol / k, k), minlength=parent.num_vertices
    )


def lumped_mass(
    body,
    V,
    density: float,
    rule: str = "paper",
    floor: float = 1e-3,
    weight: dolfinx.fem.Function | None = None,
) -> npt.NDArray[np.float64]:
    """Nodal lumped mass under a mass rule.

    Args:
        body: the cut body.
        V: P1 vector space on ``body.mesh``.
        density: mass density [kg/m^3] (a scalar).
        rule: ``"paper"`` or ``"fraction"``.
        floor: lower bound of the fraction weight.
        weight: the DG0 weight (made with :func:`stiffness_weight` if None).

    Returns:
        ``(num_local_blocks,)`` mass of each node [kg] (collective).
    """
    check_rule(rule, floor)
    if rule == "fraction":
        w = stiffness_weight(body, rule, floor) if weight is None else weight
        return nominal_mass(V, w, density)
    m_v = parent_vertex_mass(body, density)
    node = body.numbering.dof_to_sim(V)
    return m_v[body.topology.node_parent[node]]
