"""Thin shells: membrane elasticity and hinge bending on cut triangle surfaces in 3D.

See docs/shells.md. :class:`ShellModel` holds the shell parameters;
:class:`ShellMechanics` is the mechanical system the dynamics integrators run, and
:func:`shell_scene` the :class:`~vnode_dolfinx.dynamics.Scene` of a shell
(``Scene(body, integrator=..., system=ShellMechanics(...))``).
"""

from __future__ import annotations

from .bending import (
    bending_energy,
    bending_force_and_hessian,
    dihedral_angle,
    dihedral_angle_derivatives,
    hinge_stiffness,
    plastic_rest_angle,
)
from .mechanics import ShellMechanics, ShellModel, check_shell_orientation
from .membrane import (
    MembraneFrame,
    membrane_material,
    membrane_stress,
    membrane_stress_and_tangent,
)
from .perturb import CrackPerturbation, PerturbInfo, perturb_cracks
from .scene import default_shell_pc, shell_scene

__all__ = [
    "CrackPerturbation",
    "PerturbInfo",
    "perturb_cracks",
    "MembraneFrame",
    "ShellMechanics",
    "ShellModel",
    "bending_energy",
    "bending_force_and_hessian",
    "check_shell_orientation",
    "default_shell_pc",
    "dihedral_angle",
    "dihedral_angle_derivatives",
    "hinge_stiffness",
    "membrane_material",
    "membrane_stress",
    "membrane_stress_and_tangent",
    "plastic_rest_angle",
    "shell_scene",
]
