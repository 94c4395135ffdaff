"""Collisions of the embedded material surface (pure NumPy; no dolfinx import).

- :mod:`.ccd`: continuous collision detection for batches of vertex-face and
  edge-edge queries (conservative inclusion-based root finding: no false negatives).
- :mod:`.broadphase`: swept bounding boxes and candidate pairs of a moving triangle
  surface (columns plus sweep, checked against brute force).
- :mod:`.continuous`: both together, :func:`surface_ccd`.
- :mod:`.ipc_backend`: optional ipctk backend, :class:`IPCBackend` (barrier contact
  and collision-free steps with the surface map as ipctk's displacement map).
- :mod:`.surface_map`: the material surface as arrays (``W``, faces, block keys) and
  the map of corrections back to the sim nodes (:class:`SurfaceMap`, paper sections
  6.1, 6.2).
- :mod:`.scene_map`: :func:`system_surface_map`, the :class:`SurfaceMap` of a dynamics
  system (the one module besides the scene adapters that reads a system).
- :mod:`.obstacles`: rigid obstacles as signed distances (plane, sphere, box, cylinder,
  capsule, sampled grid, moving ones) and the contact response (projection,
  restitution, Coulomb friction).
- :mod:`.rigid`: :class:`RigidCollider`, the Scene adapter colliding the material
  surface with obstacles in the order of section 6.1.
- :mod:`.selfcollision`, :mod:`.intersect`, :mod:`.untangle`, :mod:`.self_scene`:
  self-collision of the surface (Bridson et al. 2002: repulsions, CCD impulses, rigid
  impact zones), the exact intersection test, untangling after fracture, and the
  :class:`SelfCollider` scene adapter (paper section 6.2).

See ``docs/collisions.md`` for the method, its guarantees and measured figures.

The array modules load with the package, except the MPI-collective
:class:`SurfaceMap` (it loads mpi4py); it and the scene adapters (:mod:`.scene_map`,
:mod:`.rigid`, :mod:`.self_scene`: they read a dynamics system, duck typed) load on
first use of their names.
"""

from __future__ import annotations

from vnode_dolfinx._lazy import lazy_attributes

from . import (
    broadphase,
    ccd,
    continuous,
    intersect,
    ipc_backend,
    obstacles,
    selfcollision,
    untangle,
)
from .broadphase import (
    Candidates,
    aabb_overlaps,
    brute_force_candidates,
    brute_force_overlaps,
    candidates,
    surface_edges,
    swept_aabbs,
)
from .ccd import CCDResult, edge_edge, vertex_face
from .continuous import SurfaceCCDResult, build_queries, surface_ccd
from .intersect import surface_self_intersections, triangle_pairs_intersect
from .ipc_backend import IPCBackend, ipctk_available
from .obstacles import (
    Box,
    Capsule,
    ContactResult,
    Cylinder,
    Moving,
    Obstacle,
    Plane,
    SDFGrid,
    Sphere,
    contact_response,
    linear_motion,
    spin_motion,
)
from .selfcollision import SelfCollisionInfo, resolve, rigid_zone_velocities
from .untangle import interfering_faces, perturb, untangle_displacements

__all__ = [
    "SelfCollider",
    "SelfCollisionInfo",
    "SelfStats",
    "interfering_faces",
    "intersect",
    "perturb",
    "resolve",
    "rigid_zone_velocities",
    "selfcollision",
    "surface_self_intersections",
    "system_surface_map",
    "triangle_pairs_intersect",
    "untangle",
    "untangle_displacements",
    "Box",
    "CCDResult",
    "Candidates",
    "Capsule",
    "ContactResult",
    "Cylinder",
    "GlobalSurface",
    "IPCBackend",
    "Moving",
    "Obstacle",
    "Plane",
    "RigidCollider",
    "RigidStats",
    "SDFGrid",
    "Sphere",
    "SurfaceCCDResult",
    "SurfaceMap",
    "aabb_overlaps",
    "broadphase",
    "brute_force_candidates",
    "brute_force_overlaps",
    "build_queries",
    "candidates",
    "ccd",
    "contact_response",
    "continuous",
    "edge_edge",
    "ipc_backend",
    "ipctk_available",
    "linear_motion",
    "obstacles",
    "rigid",
    "spin_motion",
    "surface_ccd",
    "surface_edges",
    "scene_map",
    "surface_map",
    "swept_aabbs",
    "vertex_face",
]

__getattr__, __dir__ = lazy_attributes(
    __name__,
    {
        "GlobalSurface": f"{__name__}.surface_map",
        "SurfaceMap": f"{__name__}.surface_map",
        "system_surface_map": f"{__name__}.scene_map",
        "RigidCollider": f"{__name__}.rigid",
        "RigidStats": f"{__name__}.rigid",
        "SelfCollider": f"{__name__}.self_scene",
        "SelfStats": f"{__name__}.self_scene",
    },
    submodules=("rigid", "scene_map", "self_scene", "surface_map"),
)
