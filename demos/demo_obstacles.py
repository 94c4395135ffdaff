# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A cut block falling onto rigid obstacles (paper section 6.1)
#
# This demo emphasizes: collisions of the *embedded* material surface with rigid
# obstacles, in a dynamics `Scene` on a distributed `CutBody`:
#
# - a block of tetrahedra is cut in two by a slanted plane (virtual nodes, no
#   remeshing); the cut surface is made of embedded nodes, whose positions are
#   interpolated from their parents (a real and a virtual node);
# - both halves are thrown apart and fall under gravity (Neo-Hookean, the paper's
#   Newmark scheme) onto a
#   ball between them (the overhanging cut face of the right piece, made of embedded
#   nodes, lands on it), a step (a box) and the ground plane; a kinematic tool (a
#   pusher blade moving along $y$) sweeps the ground and shoves the right piece;
# - `RigidCollider` collides the surface between the position and the velocity
#   update: real surface nodes first, then the embedded nodes, whose corrections go to
#   their parents with the least-norm map, leaving real boundary parents alone unless
#   they collided themselves, then re-interpolation;
# - every saved frame checks that no surface vertex is inside an obstacle, and, with
#   the exact test of `collisions.intersect`, that no two surface triangles intersect
#   (except at $t = 0$, where the two cut faces coincide).
#
# Outputs in `out_obstacles/`: `frame_*.png` (surface and obstacles), `surface.pvd`
# (ParaView), `summary.json` (min signed distance over all frames, collision counts,
# the cost of gathering the surface).
#
# ```
# python demos/demo_obstacles.py
# mpirun -n 2 python demos/demo_obstacles.py
# python demos/demo_obstacles.py --quick     # what the tests run
# ```
#
# ## The contact response
#
# For a surface vertex with signed distance $\phi < h$ ($h$ the thickness) to an
# obstacle with normal $n$ and surface velocity $v_o$: $x \leftarrow x + (h - \phi) n$;
# with $v_r = v - v_o$ and $v_n = v_r \cdot n < 0$ (approaching), the normal part
# becomes $-e\, v_n$ (restitution $e$, a change $\Delta v_n = -(1 + e) v_n$) and the
# tangential part $v_t$ shrinks by $\mu \Delta v_n$, clamped at zero (Coulomb). An
# embedded vertex $x_e = (1 - \lambda) x_1 + \lambda x_2$ passes its correction
# $\Delta x_e$ to the parents by the least-norm solution
# $\Delta x_1 = \frac{1 - \lambda}{\lambda^2 + (1 - \lambda)^2} \Delta x_e$,
# $\Delta x_2 = \frac{\lambda}{\lambda^2 + (1 - \lambda)^2} \Delta x_e$.

# +
from __future__ import annotations

import json
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np
import scipy.sparse as sp
from _cli import DemoParser, report_results
from scipy.sparse.csgraph import connected_components

from vnode_dolfinx.bridge import spaces
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import FrameWriter
from vnode_dolfinx.bridge.meshes import box_simplices
from vnode_dolfinx.collisions import (
    Box,
    Moving,
    Plane,
    RigidCollider,
    Sphere,
    linear_motion,
)
from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.dynamics import Gravity, PaperNewmark, Scene
from vnode_dolfinx.physics import NeoHookean

# -

# ## Parameters (SI units)

# +
SIZE = np.array([0.4, 0.3, 0.2])  # m, the block
LIFT = 0.06  # m, height of the block's bottom above the ground at t = 0
MATERIAL = NeoHookean(E=2.0e5, nu=0.3, density=1000.0)  # Pa, -, kg/m^3: rubber-like
GRAVITY = 9.81  # m/s^2
FRICTION = 0.4
CFL = 0.5  # time step: this fraction of the critical step of the parent elements
GROUND = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
CUT_POINT, CUT_NORMAL = (0.205, 0.0, 0.16), (1.0, 0.1, -0.45)  # slanted: an overhang
THROW = 0.5  # m/s, the pieces are thrown apart along x at t = 0
BALL = Sphere((0.205, 0.15, -0.03), 0.08)  # under the gap, its top 5 cm above the ground
STEP = Box((0.42, -0.15, 0.0), (0.6, 0.45, 0.025))  # a step under the right piece
TOOL_SPEED = 0.6  # m/s, the tool (a pusher blade) moves along +y
TOOL_HALF = np.array([0.2, 0.012, 0.04])  # m, half sizes of the blade
TOOL_START = -0.12  # m, y of the blade's centre at t = 0
TOOL = Moving(
    Box.from_centre((0.55, 0.0, TOOL_HALF[2]), TOOL_HALF),
    linear_motion((0.0, TOOL_SPEED, 0.0), offset=(0.0, TOOL_START, 0.0)),
)
# -

# ## Pictures
#
# The surface is gathered with `SurfaceMap.gather` (the same global surface on every
# rank, numbered independently of the number of ranks; its cost goes into the summary)
# and drawn with the obstacles at the frame's time.


def _components(faces: np.ndarray, n: int) -> np.ndarray:
    """Connected component of each face (one colour per piece)."""

    rows = np.repeat(np.arange(len(faces)), 3)
    g = sp.coo_matrix((np.ones(rows.size), (rows, faces.ravel())), shape=(len(faces), n))
    return connected_components((g @ g.T).tocsr(), directed=False)[1]


def render(path: Path, surf, t: float, title: str, tool: bool) -> None:
    """PNG of the gathered surface ``surf`` with the obstacles at time ``t``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = Figure(figsize=(8, 5.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 0.92), projection="3d")
    lo, hi = np.array([-0.2, -0.15, 0.0]), np.array([0.75, 0.45, 0.3])
    polys, colors = [], []  # one collection, so matplotlib sorts every polygon by depth

    def add(p, rgba):
        polys.extend(p)
        colors.extend([rgba] * len(p))

    # ground tiles (checkered), the step, the ball, the tool
    b0, b1 = STEP.centre - STEP.half, STEP.centre + STEP.half
    gx, gy = np.linspace(lo[0], hi[0], 19), np.linspace(lo[1], hi[1], 13)
    for i in range(len(gx) - 1):
        for j in range(len(gy) - 1):
            mid = 0.5 * (gx[i] + gx[i + 1])
            if b0[0] < mid < b1[0]:
                continue  # under the step
            g = 0.78 if (i + j) % 2 else 0.86
            add(
                [
                    [
                        (gx[i], gy[j], 0),
                        (gx[i + 1], gy[j], 0),
                        (gx[i + 1], gy[j + 1], 0),
                        (gx[i], gy[j + 1], 0),
                    ]
                ],
                (g, g, g, 1.0),
            )
    corners = np.array([[(b0, b1)[(i >> k) & 1][k] for k in range(3)] for i in range(8)])
    quads = [[4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]  # no bottom
    add(list(corners[quads]), (0.55, 0.55, 0.62, 1.0))
    th, ph = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, 0.45 * np.pi, 7))
    bx = BALL.centre + BALL.radius * np.stack(
        [np.cos(th) * np.sin(ph), np.sin(th) * np.sin(ph), np.cos(ph)], axis=-1
    )
    add(
        [
            [bx[i, j], bx[i, j + 1], bx[i + 1, j + 1], bx[i + 1, j]]
            for i in range(6)
            for j in range(24)
        ],
        (0.80, 0.40, 0.30, 1.0),
    )
    if tool:  # the blade at time t
        c = np.array([0.55, TOOL_START + TOOL_SPEED * t, TOOL_HALF[2]])
        t0, t1 = c - TOOL_HALF, c + TOOL_HALF
        corners = np.array([[(t0, t1)[(i >> k) & 1][k] for k in range(3)] for i in range(8)])
        add(list(corners[quads]), (0.15, 0.15, 0.15, 1.0))
    # the material surface, one colour per piece, shaded by orientation
    x, f = surf.x, surf.faces
    tri = x[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    light = np.array([0.4, -0.5, 0.75]) / np.linalg.norm([0.4, -0.5, 0.75])
    shade = 0.45 + 0.55 * np.clip(nrm @ light, 0, 1)
    palette = np.array(
        [[0.20, 0.45, 0.75], [0.90, 0.55, 0.15], [0.30, 0.65, 0.35], [0.60, 0.35, 0.70]]
    )
    base = palette[_components(f, len(x)) % len(palette)] * shade[:, None]
    polys.extend(list(tri))
    colors.extend([(*c, 1.0) for c in base])
    ax.add_collection3d(
        Poly3DCollection(polys, facecolors=colors, edgecolors=(0, 0, 0, 0.15), linewidths=0.1)
    )
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    try:
        ax.set_box_aspect(tuple(hi - lo), zoom=1.1)
    except TypeError:  # matplotlib < 3.6
        ax.set_box_aspect(tuple(hi - lo))
    ax.view_init(elev=18.0, azim=-65.0)
    ax.set_axis_off()
    fig.suptitle(title)
    fig.savefig(path)


# ## The run


def main(argv=None) -> dict:
    parser = DemoParser(
        "A cut block falling onto obstacles.", out="out_obstacles", quick_help="coarse and short"
    )
    parser.add_argument(
        "--cells",
        type=int,
        nargs=3,
        default=(8, 6, 4),
        quick=(4, 3, 2),
        help="cubes along x, y, z (6 tetrahedra each)",
    )
    parser.add_argument("--t-end", type=float, default=0.45, quick=0.09, help="simulated time [s]")
    parser.add_argument("--frames", type=int, default=10, quick=2, help="saved frames")
    parser.add_argument("--no-tool", action="store_true", help="without the moving tool")
    args = parser.parse(argv)
    cells, t_end, frames = args.cells, args.t_end, args.frames
    comm = MPI.COMM_WORLD
    tool = not args.no_tool

    x, c = box_simplices(tuple(cells), upper=tuple(SIZE))
    x = x + np.array([0.0, 0.0, LIFT])
    body = CutBody.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None)
    # one slanted cut through the whole block: two pieces
    body.cut_plane(CUT_POINT, CUT_NORMAL)
    obstacles = [GROUND, BALL, STEP] + ([TOOL] if tool else [])
    # throw the two pieces apart: -THROW along x for fragment 0, +THROW for fragment 1
    collider = RigidCollider(obstacles, friction=FRICTION, restitution=0.0, report_min_phi=True)
    scene = Scene(
        body,
        MATERIAL,
        PaperNewmark(cfl=CFL),
        loads=[Gravity((0.0, 0.0, -GRAVITY))],
        obstacles=[collider],
    )
    sysm = scene.system
    labels, _ = body.fragment_labels()  # (num_local_cells,) global fragment of each cell
    dofs = spaces.cell_dofs(sysm.V)[: len(labels)]
    frag = np.zeros(len(sysm.kin.X), dtype=np.int64)
    frag[dofs.ravel()] = np.repeat(labels, dofs.shape[1])
    sysm.arr(sysm.v)[:, 0] = np.where(frag == 0, -THROW, THROW)
    writer = FrameWriter(args.out, comm, png=False)
    frame_times = np.linspace(0.0, t_end, max(frames, 2))[1:]
    record = {
        "min_phi_frames": np.inf,
        "min_phi_steps": np.inf,
        "hits": 0,
        "final_passes": 0,
        "gather_bytes": 0,
        "gather_seconds": 0.0,
        "frames": 0,
        "intersecting_pairs": [],
    }

    def save(k: int) -> None:  # k: steps so far
        smap = collider.surface_map(sysm)
        t = sysm.t
        surf = smap.gather(sysm.positions)
        record["gather_bytes"] = max(record["gather_bytes"], surf.nbytes)
        record["gather_seconds"] += surf.seconds
        phi = min(float(o.phi(_pad(surf.x), t).min()) for o in obstacles)
        record["min_phi_frames"] = min(record["min_phi_frames"], phi)
        record["frames"] += 1
        record["surface_vertices"] = surf.num_vertices
        record["surface_faces"] = len(surf.faces)
        # exact test: pairs of surface triangles that intersect (the two pieces are apart)
        pairs = surface_self_intersections(surf.faces, _pad(surf.x))
        record["intersecting_pairs"].append(int(len(pairs)))
        writer.write(body, t, sysm.u)
        if comm.rank == 0:
            render(
                args.out / f"frame_{record['frames'] - 1:04d}.png",
                surf,
                t,
                f"t = {t:.3f} s, min phi = {phi * 1e3:+.4f} mm",
                tool,
            )

    t0 = time.perf_counter()
    save(0)
    steps = 0
    for t_frame in frame_times:
        while sysm.t < t_frame * (1 - 1e-12):
            dt = min(scene.integrator.suggested_dt(sysm), t_frame - sysm.t)
            scene.step(dt)
            steps += 1
            st = collider.stats
            record["min_phi_steps"] = min(record["min_phi_steps"], st.min_phi)
            record["hits"] += st.real_hits + st.embedded_hits
            record["final_passes"] += int(st.final_pass)
        save(steps)
    writer.close()
    wall = time.perf_counter() - t0
    summary = {
        "ranks": comm.size,
        "steps": steps,
        "t": sysm.t,
        "cells": int(comm.allreduce(sysm.kin.num_owned_cells, op=MPI.SUM)),
        "fragments": body.summary()["fragments"],
        **record,
        "collision_seconds": scene.timings.get("collisions", 0.0),
        "wall_seconds": wall,
        "centre_z": float(
            sysm.gsum((sysm.mass[: sysm.n_owned] * sysm.positions[: sysm.n_owned, 2]).sum())
            / sysm.gsum(sysm.mass[: sysm.n_owned].sum())
        ),
    }
    if comm.rank == 0:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
        print(json.dumps(summary))
    report_results(comm, args.out)
    # at t = 0 the two cut faces coincide (touching pairs); after the throw none intersect
    ok = (
        summary["min_phi_frames"] >= -1e-8
        and summary["hits"] > 0
        and not any(summary["intersecting_pairs"][1:])
    )
    if not ok:
        raise SystemExit(
            f"a surface vertex is inside an obstacle, surface triangles "
            f"intersect, or nothing collided: {summary}"
        )
    return summary


def _pad(x: np.ndarray) -> np.ndarray:
    return x if x.shape[1] == 3 else np.column_stack([x, np.zeros(len(x))])


if __name__ == "__main__":
    main()
