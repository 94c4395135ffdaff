# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A blade cutting a high-resolution shell along a straight path (paper figure 18)
#
# This demo emphasizes: cuts through a thin shell that do not follow its mesh. A
# curved sheet of about 40K triangles (a cylindrical panel) is cut by a scalpel whose
# cutting edge moves along a straight line, oblique to the mesh lines, in `--frames`
# steps:
#
# - the scalpel's swept surface is a blade (`core.Scalpel`); after every move the
#   body is cut with the whole surface swept so far, and only the triangles the blade
#   crosses completely are cut, so until the blade leaves the sheet a crack front
#   ends inside it;
# - every step rebuilds the topology with the virtual node algorithm (replicas of the
#   cut triangles, virtual nodes) and a new dolfinx mesh, distributed over the ranks;
# - the cut boundary is the set of crack segments between embedded nodes. It is as
#   straight as the blade (the paper: "would not be possible by only breaking at
#   element boundaries (the cut would be jagged)"): the demo measures the largest
#   distance of its vertices from the blade plane, in element sizes, and the length
#   of each side of the crack against the length of the path;
# - pictures: a frame per step (crack in red), a close-up of the crack across the
#   elements, and an exploded view of the two pieces once the blade is through.
#
# Outputs in `--out` (default `out_shell_blade/`): `frame_NNNN.png`, `closeup.png`,
# `exploded.png`, `summary.json` (the summary, also printed as one JSON line).
#
# ```
# python demos/demo_shell_blade.py                 # 39762 triangles, 12 frames
# mpirun -n 2 python demos/demo_shell_blade.py
# python demos/demo_shell_blade.py --quick         # 1152 triangles (what tests run)
# ```

# +
from __future__ import annotations

import time
from pathlib import Path

from mpi4py import MPI

import numpy as np
from _cli import DemoParser
from _fracture import distribute
from _shells import (
    cut_cell_gids,
    fragment_areas,
    output_dir,
    render_shell,
    render_state,
    write_summary,
)

from vnode_dolfinx.core import Scalpel
from vnode_dolfinx.core.meshgen import curved_sheet_triangles

# -

# ## Geometry (SI units)
#
# The panel is the unit square $[0, 1]^2$ (arc length along $x$) wrapped onto a
# cylinder of radius `RADIUS` about an axis parallel to $y$. The scalpel's edge is
# vertical (along $z$), long enough to pierce the panel, and moves from outside the
# panel along the plan direction $d = (\cos a, \sin a, 0)$ with $a$ = `ANGLE_DEG`,
# across and out of the panel: the swept blade is the vertical plane through the
# path, so the exact cut is the panel's intersection with that plane.

# +
RADIUS = 1.2  # m, cylinder radius (the panel spans 1 / RADIUS rad)
ANGLE_DEG = 17.0  # path direction against the x mesh lines
START = np.array([-0.05, 0.30, 0.0])  # m, first pose of the edge (plan position)
PATH_LENGTH = 1.25  # m, the scalpel's travel (it leaves the panel at x = 1)
EDGE_HALF = 0.5  # m, half length of the vertical cutting edge


def edge_at(s: float) -> np.ndarray:
    """The cutting edge ``(2, 3)`` after a travel ``s`` [m] along the path."""
    a = np.deg2rad(ANGLE_DEG)
    p = START + s * np.array([np.cos(a), np.sin(a), 0.0])
    return np.array([p - [0, 0, EDGE_HALF], p + [0, 0, EDGE_HALF]])


def blade_normal() -> np.ndarray:
    """Unit normal ``(3,)`` of the vertical blade plane."""
    a = np.deg2rad(ANGLE_DEG)
    return np.array([-np.sin(a), np.cos(a), 0.0])


def parse_args(argv=None):
    parser = DemoParser(
        "A scalpel cutting a 40K-triangle shell.",
        out="out_shell_blade",
        quick_help="1152 triangles, 4 frames",
    )
    parser.add_argument(
        "--n", type=int, default=141, quick=24, help="cells per side (2 n^2 triangles; 141: 39762)"
    )
    parser.add_argument("--frames", type=int, default=12, quick=4, help="scalpel moves (frames)")
    return parser.parse(argv)


# -

# ## Straightness of the cut
#
# Each crack segment joins two embedded nodes, the points where the blade crosses
# two edges of a cut triangle, so both ends lie on the blade plane up to round-off:
# the distance, in element sizes $h$, is a few $10^{-16}$. A cut that broke along
# element edges instead would stray by up to $h/2$ and be longer by the zig-zag
# factor (about 1.3 here). The crack has two sides of equal length, each the length
# of the path's part inside the panel, up to the one triangle at the front where the
# blade has not crossed completely.


# +
def crack_metrics(crack: np.ndarray, h: float, travel: float) -> dict:
    """Distance from the blade plane and length of the crack (``crack (m, 2, 3)``)."""
    nrm = blade_normal()
    dist = np.abs((crack - START) @ nrm)
    a = np.deg2rad(ANGLE_DEG)
    along = (crack - START) @ np.array([np.cos(a), np.sin(a), 0.0])
    length = float(np.linalg.norm(crack[:, 1] - crack[:, 0], axis=1).sum()) / 2.0
    return dict(
        max_distance_over_h=float(dist.max() / h) if len(crack) else 0.0,
        crack_side_length=length,
        front_behind_edge_over_h=float((travel - along.max()) / h) if len(crack) else None,
    )


def plan_length_inside(travel: float, samples: int = 20001) -> float:
    """Arc length of the exact cut inside the panel after a travel ``travel``."""
    s = np.linspace(0.0, travel, samples)
    a = np.deg2rad(ANGLE_DEG)
    px = START[0] + s * np.cos(a)
    py = START[1] + s * np.sin(a)
    inside = (px >= 0) & (px <= RADIUS * np.sin(1.0 / RADIUS)) & (py >= 0) & (py <= 1)
    # on the panel z = R - sqrt(R^2 - x^2): the 3D curve above the plan line
    z = RADIUS - np.sqrt(np.maximum(RADIUS**2 - px**2, 0.0))
    pts = np.column_stack([px, py, z])[inside]
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0


def closeup(path: Path, frame, crack: np.ndarray, centre: np.ndarray, half: float) -> None:
    """Top view of a window around ``centre``: element edges and the crack."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    tri = frame.x[frame.faces][:, :, :2]
    near = (np.abs(tri.mean(axis=1) - centre[:2]) < 1.3 * half).all(axis=1)
    ax.add_collection(
        PolyCollection(
            tri[near], facecolors=(0.85, 0.88, 0.95), edgecolors=(0.2, 0.2, 0.3), linewidths=0.5
        )
    )
    ax.add_collection(LineCollection(crack[:, :, :2], colors="r", linewidths=2.0))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal")
    ax.set_title("close-up (top view): the cut crosses the triangles, not their edges")
    fig.savefig(path)


# -

# ## The run


# +
def main(argv=None, comm=MPI.COMM_WORLD):
    args = parse_args(argv)
    out = output_dir(comm, args.out)
    x, cells = curved_sheet_triangles(args.n, (1.0, 1.0), radius=RADIUS)
    h = 1.0 / args.n
    t0 = time.perf_counter()
    body = distribute(comm, x, cells)
    t_setup = time.perf_counter() - t0
    scalpel = Scalpel(edge_at(0.0))
    bounds = np.array([x.min(axis=0), x.max(axis=0)])
    rows, t_cut, t_out = [], 0.0, 0.0
    for k in range(1, args.frames + 1):
        travel = PATH_LENGTH * k / args.frames
        comm.barrier()
        t0 = time.perf_counter()
        body.cut_blade(scalpel.move_to(edge_at(travel)))
        comm.barrier()
        t1 = time.perf_counter()
        summary = body.summary()
        frame, crack = render_state(
            out / f"frame_{k:04d}.png",
            body,
            bounds=bounds,
            edges=args.n <= 48,
            view=(35.0, -70.0),
            title=f"scalpel travel {travel:.2f} m: {summary['cut_cells']} cut "
            f"triangles, {summary['fragments']} fragment(s)",
        )
        if comm.rank == 0:
            rows.append(dict(frame=k, travel=travel, **summary, **crack_metrics(crack, h, travel)))
        t_out += time.perf_counter() - t1
        t_cut += t1 - t0

    areas = fragment_areas(body)
    gids = cut_cell_gids(body)
    result = dict(
        demo="shell_blade",
        ranks=comm.size,
        triangles=int(len(cells)),
        frames=args.frames,
        steps=args.frames,
        fragments=int(len(areas)),
        fragment_areas=sorted(float(a) for a in areas),
        cut_cells=int(len(gids)),
        setup_s=t_setup,
        seconds_per_frame=(t_cut + t_out) / args.frames,
        cut_seconds_per_frame=t_cut / args.frames,
    )
    if comm.rank == 0:
        last = rows[-1]
        exact = plan_length_inside(PATH_LENGTH)
        result.update(
            max_distance_over_h=max(r["max_distance_over_h"] for r in rows),
            crack_side_length=last["crack_side_length"],
            exact_cut_length=exact,
            length_ratio=last["crack_side_length"] / exact,
        )
        # close-up in the middle of the path, and an exploded view of the pieces
        mid = edge_at(0.5 * PATH_LENGTH)[0]
        closeup(out / "closeup.png", frame, crack, mid, 6 * h)
        lab = frame.fragment
        shift = np.zeros_like(frame.x)
        for f in np.unique(lab):
            v = np.unique(frame.faces[lab == f])
            side = np.sign(np.mean((frame.x[v] - START) @ blade_normal()))
            shift[v] = 0.06 * side * blade_normal()
        frame.x = frame.x + shift
        render_shell(
            out / "exploded.png",
            frame,
            None,
            edges=args.n <= 48,
            view=(35.0, -70.0),
            title=f"exploded view: {len(areas)} pieces, areas "
            + ", ".join(f"{a:.4f}" for a in sorted(areas))
            + " m^2",
        )
        result["frames_table"] = rows
    write_summary(out, "shell_blade", result, comm)
    if comm.rank == 0:
        assert result["fragments"] == 2, result
        assert result["max_distance_over_h"] < 1e-9, result
        assert abs(result["length_ratio"] - 1.0) < 2.0 * h / exact, result
    return result


if __name__ == "__main__":
    main()
# -
