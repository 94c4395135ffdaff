"""Fracture and its control (paper section 7): Rankine criterion on smoothed stress,
crack extension and initiation rules (global, per-region and per-seed budgets),
propagation and grain bias (seeded grain regions, heterogeneous anisotropy), level-set
prescoring and no-crack regions.

:class:`Fracture` is pure NumPy; :func:`fracture_body_step` applies it collectively to
a :class:`~vnode_dolfinx.bridge.cutbody.CutBody`; :class:`SceneFracture` plugs it into
the dynamics ``Scene``. The last three and the stress helpers need dolfinx: they load
on first use.
"""

from __future__ import annotations

from vnode_dolfinx._lazy import lazy_attributes

from .criterion import cut_normals, propagation_direction, rankine, smooth_stress
from .fracture import Decisions, Fracture
from .grain import GrainField, grain_regions, seed_cells, world_grain

__all__ = [
    "Fracture",
    "Decisions",
    "smooth_stress",
    "rankine",
    "cut_normals",
    "propagation_direction",
    "GrainField",
    "grain_regions",
    "seed_cells",
    "world_grain",
    "fracture_body_step",
    "SceneFracture",
    "FractureEvent",
    "replicas_to_parent",
    "small_strain_parent_stress",
]

__getattr__, __dir__ = lazy_attributes(
    __name__,
    {
        "fracture_body_step": f"{__name__}.body",
        "SceneFracture": f"{__name__}.scene",
        "FractureEvent": f"{__name__}.scene",
        "replicas_to_parent": f"{__name__}.stress",
        "small_strain_parent_stress": f"{__name__}.stress",
    },
)
