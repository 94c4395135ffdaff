"""Fracture and its control (paper section 7): Rankine criterion on smoothed stress,
crack extension and initiation rules, propagation and grain bias, level-set
prescoring and no-crack regions. :class:`Fracture` is pure NumPy;
:func:`fracture_body_step` applies it collectively to a
:class:`~vnode_dolfinx.bridge.cutbody.CutBody`."""

from __future__ import annotations

from .criterion import cut_normals, propagation_direction, rankine, smooth_stress
from .fracture import Decisions, Fracture

__all__ = ["Fracture", "Decisions", "smooth_stress", "rankine", "cut_normals",
           "propagation_direction", "fracture_body_step"]


def __getattr__(name):
    if name == "fracture_body_step":
        from .body import fracture_body_step

        return fracture_body_step
    raise AttributeError(name)
