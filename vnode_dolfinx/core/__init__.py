"""The virtual node algorithm core: pure NumPy/SciPy, no dolfinx, no MPI.

Data flows one way: :class:`ParentMesh` (never mutated) and cut sources make a
:class:`CutState`; :func:`build_topology` turns it into a :class:`SimTopology`
(replica cells, real and virtual nodes, material fractions, fragments, exact maps
to the previous topology); :func:`material_surface` gives the embedded material
surface and the map ``W`` from sim nodes to its vertices.
"""

from __future__ import annotations

from .algorithm import SimTopology, build_topology
from .cutstate import DEFAULT_EPS, CutError, CutState
from .mesh import MeshError, ParentMesh
from .sources import (
    Blade,
    Scalpel,
    cut_blade,
    cut_cells_with_planes,
    cut_elements,
    cut_level_set,
    cut_plane,
    sculpt,
    swept_blade,
)
from .surface import MaterialSurface, material_surface, split_pinches

__all__ = [
    "ParentMesh",
    "MeshError",
    "CutState",
    "CutError",
    "DEFAULT_EPS",
    "SimTopology",
    "build_topology",
    "MaterialSurface",
    "material_surface",
    "split_pinches",
    "Blade",
    "Scalpel",
    "swept_blade",
    "cut_plane",
    "cut_level_set",
    "cut_blade",
    "cut_cells_with_planes",
    "cut_elements",
    "sculpt",
]
