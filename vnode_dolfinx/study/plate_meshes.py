"""The meshes of a cracked plate before the crack goes in: structured (graded, on
:func:`~vnode_dolfinx.core.meshgen.structured_simplices`) or unstructured (gmsh, with
the crack or the tip edges embedded). Rank-local, NumPy arrays ``x (num_nodes, 2)``,
``cells (num_cells, 3)``.
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._lazy import optional
from vnode_dolfinx.core.meshgen import sized_axis, structured_simplices

from .plate_cases import SifCase

__all__ = [
    "gmsh_plate",
    "main_axis",
    "plate_mesh",
    "structured_plate_mesh",
]

Array = npt.NDArray[np.float64]


# A crack within this (relative) of 45 degrees runs along x: the main axis must not be
# decided by round-off (the two choices are different meshes, K differs by ~0.4 %).
_TIE = 1e-7


def main_axis(d: Array) -> int:
    """The axis (0: x, 1: y) a crack of direction ``d (2,)`` mostly runs along; x at
    45 degrees (to within ``_TIE``)."""
    return 0 if abs(d[0]) >= abs(d[1]) * (1.0 - _TIE) else 1


def structured_plate_mesh(case: SifCase) -> tuple[Array, npt.NDArray[np.int64]]:
    """The structured (graded) background mesh of a case: grid lines through the tips
    (``tip_placement="mesh"``) or the conforming crack line, the crack crossing the
    middle of a row of cells at each tip, graded towards the tips (rank-local).

    Returns:
        ``x (num_nodes, 2)`` and ``cells (num_cells, 3)`` of
        :func:`~vnode_dolfinx.core.meshgen.structured_simplices`.
    """
    p, h = case.plate, case.h
    ht = case.tip_h
    d = p.direction
    ax = main_axis(d)  # axis the crack mostly runs along
    L = (p.width, p.height)
    tips = [np.asarray(t[0]) for t in p.tips()]
    extra = [np.asarray(p.p0) + s * d for s in case.extra_tips]
    fixed_ax: list[float] = []
    fixed_o: list[float] = []
    if case.method == "conforming":
        fixed_ax = [q[ax] for q in tips + extra]
        fixed_o = [p.p0[1 - ax]]
    else:
        if case.tip_placement == "mesh":
            fixed_ax = [q[ax] for q in tips + extra]
        # the crack crosses the middle of a row (column) of cells at each tip
        fixed_o = [q[1 - ax] + s * 0.5 * ht for q in tips for s in (-1, 1)]
    # grading: towards the tips along the crack, towards the crack line across it
    focus_ax = [q[ax] for q in tips]
    focus_o = [q[1 - ax] for q in tips]
    g = [None, None]
    g[ax] = sized_axis(L[ax], fixed_ax, h, focus_ax, ht, case.growth)
    g[1 - ax] = sized_axis(L[1 - ax], fixed_o, h, focus_o, ht, case.growth)
    return structured_simplices(g)


def gmsh_plate(
    width: float,
    height: float,
    h: float,
    *,
    across=(),
    crack=None,
    seed: int = 0,
    focus=(),
    h_tip: float | None = None,
    growth: float = 1.2,
) -> tuple[Array, npt.NDArray[np.int64]]:
    """An unstructured triangle mesh of the plate made with gmsh (on the calling rank).

    Args:
        width, height: plate size.
        h: element size.
        across: ``[(tip (2,), normal (2,)), ...]``: at each, one mesh edge through
            ``tip`` along ``normal`` (length about ``h``, the tip at its middle), so that
            an embedded crack can end inside an edge that crosses it.
        crack: ``(p0, p1, edge, stations)`` to embed the crack as a line of the mesh
            (``p0`` on the left side when ``edge``; ``stations``, distances from
            ``p0``, become vertices of that line, which runs to the farthest of them).
        seed: ``Mesh.RandomSeed``.
        focus: ``[(2,), ...]`` points (the tips) towards which the mesh is graded when
            ``h_tip < h``: element size ``min(h, h_tip + (growth - 1) r)`` at distance
            ``r`` from the nearest focus (a gmsh threshold field).

    Returns:
        ``x (num_nodes, 2)`` and ``cells (num_cells, 3)``.
    """
    gmsh = optional(
        "gmsh",
        needed_for="conforming crack meshes",
        install="pip install gmsh (Debian: python3-gmsh)",
    )

    started = gmsh.isInitialized() if hasattr(gmsh, "isInitialized") else False
    if not started:
        gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("vnode_plate")
        geo = gmsh.model.geo
        W, H = width, height
        corners = [
            geo.addPoint(0, 0, 0, h),
            geo.addPoint(W, 0, 0, h),
            geo.addPoint(W, H, 0, h),
            geo.addPoint(0, H, 0, h),
        ]
        crack_pts = []
        mouth = None
        if crack is not None:
            p0, p1, edge, stations = crack
            p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
            d = (p1 - p0) / np.linalg.norm(p1 - p0)
            ss = sorted({0.0, float(np.linalg.norm(p1 - p0)), *map(float, stations)})
            crack_pts = [geo.addPoint(*(p0 + s * d), 0, h) for s in ss]
            if edge:
                mouth = crack_pts[0]
        left = [corners[3], corners[0]] if mouth is None else [corners[3], mouth, corners[0]]
        loop_pts = corners[:4] + left[1:-1]
        lines = [
            geo.addLine(loop_pts[i], loop_pts[(i + 1) % len(loop_pts)])
            for i in range(len(loop_pts))
        ]
        surf = geo.addPlaneSurface([geo.addCurveLoop(lines)])
        crack_lines = [geo.addLine(a, b) for a, b in itertools.pairwise(crack_pts)]
        cross_lines = []
        for tip, nrm in across:
            tip, nrm = np.asarray(tip, float), np.asarray(nrm, float)
            room = min(tip[0], W - tip[0], tip[1], H - tip[1])
            half = min(0.5 * (h if h_tip is None else min(h, h_tip)), 0.8 * room)
            a = geo.addPoint(*(tip - half * nrm), 0, h)
            b = geo.addPoint(*(tip + half * nrm), 0, h)
            cross_lines.append(geo.addLine(a, b))
        geo.synchronize()
        for ln in cross_lines:
            gmsh.model.mesh.setTransfiniteCurve(ln, 2)
        if crack_lines or cross_lines:
            gmsh.model.mesh.embed(1, crack_lines + cross_lines, 2, surf)
        if len(focus) and h_tip is not None and h_tip < h:
            fld = gmsh.model.mesh.field
            ramps = []
            for q in focus:
                dist = fld.add("MathEval")
                qx, qy = float(q[0]), float(q[1])
                fld.setString(dist, "F", f"Sqrt((x - ({qx:.17g}))^2 + (y - ({qy:.17g}))^2)")
                ramp = fld.add("Threshold")
                fld.setNumber(ramp, "InField", dist)
                fld.setNumber(ramp, "SizeMin", h_tip)
                fld.setNumber(ramp, "SizeMax", h)
                fld.setNumber(ramp, "DistMin", 0.0)
                fld.setNumber(ramp, "DistMax", (h - h_tip) / (growth - 1.0))
                ramps.append(ramp)
            smallest = fld.add("Min")
            fld.setNumbers(smallest, "FieldsList", ramps)
            fld.setAsBackgroundMesh(smallest)
            for opt in (
                "MeshSizeFromPoints",
                "MeshSizeFromCurvature",
                "MeshSizeExtendFromBoundary",
            ):
                gmsh.option.setNumber(f"Mesh.{opt}", 0)
            gmsh.option.setNumber("Mesh.CharacteristicLengthMin", h_tip)
        else:
            gmsh.option.setNumber("Mesh.CharacteristicLengthMin", h)
        gmsh.option.setNumber("Mesh.CharacteristicLengthMax", h)
        gmsh.option.setNumber("Mesh.RandomSeed", seed)
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        x = coords.reshape(-1, 3)[:, :2]
        _, enodes = gmsh.model.mesh.getElementsByType(2)
        order = np.argsort(tags)
        cells = order[np.searchsorted(tags[order], enodes)].reshape(-1, 3)
        used = np.unique(cells)
        remap = np.full(len(x), -1)
        remap[used] = np.arange(len(used))
        gmsh.model.remove()
        return np.ascontiguousarray(x[used]), remap[cells].astype(np.int64)
    finally:
        if not started:
            gmsh.finalize()


def plate_mesh(case: SifCase) -> tuple[Array, npt.NDArray[np.int64]]:
    """The mesh of a case before any crack is put in (rank-local).

    Returns:
        ``x (num_nodes, 2)``, ``cells (num_cells, 3)``: the background mesh
        (embedded) or the mesh with the crack as a line of edges (conforming, nodes not
        yet split).
    """
    p = case.plate
    if case.mesh == "structured":
        return structured_plate_mesh(case)
    grading = {
        "focus": [t[0] for t in p.tips()],
        "h_tip": case.tip_h,
        "growth": case.growth,
        "seed": case.seed,
    }
    if case.method == "conforming":
        return gmsh_plate(
            p.width, p.height, case.h, crack=(p.p0, p.p1, p.edge, case.extra_tips), **grading
        )
    across = []
    if case.tip_placement == "mesh":
        pts = [t[0] for t in p.tips()] + [
            np.asarray(p.p0) + s * p.direction for s in case.extra_tips
        ]
        across = [(q, p.normal) for q in pts]
    return gmsh_plate(p.width, p.height, case.h, across=across, **grading)
