"""Dynamics on cut bodies: mass rules, forces from NumPy or UFL materials, loads and
grips, the paper's Newmark variant, implicit Newmark, backward Euler, quasi-static
equilibrium, critical time steps, and a scene driver. See docs/dynamics.md.
"""

from __future__ import annotations

from .checkpoint import (
    CheckpointError,
    FaultPolicy,
    PeriodicCheckpoints,
    SimulationFault,
    read_checkpoint,
)
from .forms import CellForms, Kinematics, UFLForms, UFLMaterial, make_forms
from .integrators import (
    BackwardEuler,
    ImplicitNewmark,
    Integrator,
    PaperNewmark,
    QuasiStatic,
    StepInfo,
    element_critical_step,
    element_eigenvalue,
    lanczos_critical_step,
    start_vector,
)
from .loads import BodyForce, Gravity, Grip, Traction, fixed_grip, moving_grip
from .mass import MASS_RULES, lumped_mass, nominal_mass, stiffness_weight
from .scene import EnergyLog, RunReport, Scene, ScheduledCut
from .system import Energy, Mechanics, check_dt

__all__ = [
    "MASS_RULES",
    "BackwardEuler",
    "BodyForce",
    "CheckpointError",
    "CellForms",
    "EnergyLog",
    "Energy",
    "FaultPolicy",
    "Gravity",
    "Grip",
    "ImplicitNewmark",
    "Integrator",
    "Kinematics",
    "Mechanics",
    "PaperNewmark",
    "PeriodicCheckpoints",
    "QuasiStatic",
    "RunReport",
    "Scene",
    "ScheduledCut",
    "SimulationFault",
    "StepInfo",
    "Traction",
    "UFLForms",
    "UFLMaterial",
    "check_dt",
    "element_critical_step",
    "element_eigenvalue",
    "fixed_grip",
    "lanczos_critical_step",
    "lumped_mass",
    "make_forms",
    "moving_grip",
    "nominal_mass",
    "read_checkpoint",
    "start_vector",
    "stiffness_weight",
]
