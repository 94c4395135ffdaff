"""Helpers shared by the shell demos (``demo_shell_*.py``) and their tests.

Not a demo itself (the demo tests glob ``demo_*.py``). Everything here is collective
where it says so, and its results do not depend on the number of ranks.

- :func:`sphere_body`: a distributed sphere shell body; :func:`output_dir` (from
  ``_fracture``): the output directory.
- :func:`crack_segments`: the cut boundary of a shell body, as segments between
  embedded nodes (this rank's owned replicas).
- :func:`cut_cell_gids`, :func:`fragment_areas`: rank-independent fingerprints of a
  cut body (which parent cells are cut; the material area of each fragment).
- :func:`fracture_fingerprint`: the summary fields those two give (counts, areas, digest).
- :func:`render_shell`: a PNG of a gathered shell surface with its crack drawn on top;
  :func:`render_state` gathers the body's surface and crack and draws them.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

from mpi4py import MPI

import numpy as np
import numpy.typing as npt
from _cli import report_results
from _fracture import distribute, output_dir

from vnode_dolfinx.bridge.frames import gather_surface, sim_displacement
from vnode_dolfinx.bridge.output import colormap
from vnode_dolfinx.core.meshgen import sphere_triangles

__all__ = [
    "crack_segments",
    "cut_cell_gids",
    "explode",
    "fragment_areas",
    "fracture_fingerprint",
    "gather_crack",
    "render_shell",
    "render_state",
    "output_dir",
    "sphere_body",
    "sphere_membrane_stress",
    "write_summary",
]


def sphere_body(comm, n: int, radius: float):
    """``(body, cells)``: a :class:`CutBody` on ``comm`` of the sphere of frequency ``n``
    (``cells (20 n^2, 3)``, the same on every rank) and ``radius`` [m] (collective)."""

    x, cells = sphere_triangles(n, radius)
    return distribute(comm, x, cells), cells


def crack_segments(body) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The cut boundary of a shell body: this rank's crack segments.

    A shell's material surface is its material sub-triangles. A crack segment is a
    boundary edge of that surface (an edge of exactly one face) whose two ends are
    embedded nodes: such an edge runs inside a parent triangle, from one cut edge to
    another, so it is never part of the sheet's own boundary (which runs along parent
    edges). A crack that has not opened (both sides sharing their nodes) has its two
    sides' edges cancel and is not reported.

    Args:
        body: a shell :class:`~vnode_dolfinx.bridge.cutbody.CutBody` (triangles in 3D).

    Returns:
        ``(rest, ends)``: ``rest (m, 2, 3)`` rest positions of the segment ends, and
        ``ends (m, 2)`` their vertex ids in this rank's surface (``body.surface()``),
        to look up deformed positions.
    """
    surf, keep = body.surface()
    faces = surf.faces[keep]
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    uniq, counts = np.unique(key, axis=0, return_counts=True)
    once = uniq[counts == 1]
    embedded = (surf.vertex_kind[once] == 1).all(axis=1) if len(once) else np.zeros(0, bool)
    ends = once[embedded]
    x_rest = np.asarray(surf.W @ body.topology.x)
    return x_rest[ends], ends


def gather_crack(body, u=None, root: int = 0) -> npt.NDArray[np.float64] | None:
    """Crack segments of all ranks on ``root`` (collective).

    Args:
        body: the shell body.
        u: P1 displacement on ``body.mesh`` (None: rest positions).

    Returns:
        ``(m, 2, 3)`` segment end positions on ``root``, None elsewhere.
    """

    rest, ends = crack_segments(body)
    if u is not None:
        surf, _ = body.surface()
        x = np.asarray(surf.W @ (body.topology.x + sim_displacement(body, u)))
        rest = x[ends]
    parts = body.comm.gather(rest.reshape(-1, 2, 3), root=root)
    return None if parts is None else np.concatenate(parts)


def cut_cell_gids(body) -> npt.NDArray[np.int64]:
    """Sorted global ids of all cut parent cells (collective, same on every rank)."""
    lp = body.local
    mine = lp.cell_gid[((body.state.mask != 0) | (body.state.void != 0)) & lp.owned]
    return np.sort(np.concatenate(body.comm.allgather(mine))).astype(np.int64)


def fragment_areas(body) -> npt.NDArray[np.float64]:
    """Material area (rest) of each fragment, by global fragment label (collective)."""
    labels, n = body.fragment_labels()
    area = body.topology.material_volume[body.cell_replica]
    local = np.bincount(labels, weights=area, minlength=n) if len(labels) else np.zeros(n)
    return body.comm.allreduce(local, op=MPI.SUM)


def sphere_membrane_stress(
    x: npt.NDArray[np.float64],
    cells: npt.NDArray[np.int64],
    centre: npt.ArrayLike,
    pressure: float,
    pole_force: float,
    thickness: float,
) -> npt.NDArray[np.float64]:
    """Equilibrium membrane stress of an intact spherical shell under internal pressure
    and two opposite forces pulling its poles apart (along ``z``).

    Membrane theory of a sphere of radius ``R`` (stress resultants, N/m), colatitude
    ``phi``: equilibrium of the cap above ``phi`` gives the meridional resultant
    ``N_phi = p R / 2 + F / (2 pi R sin^2 phi)`` and the normal equilibrium
    ``N_phi + N_theta = p R`` the hoop resultant. The Cauchy stress is ``N / t`` in the
    tangent plane: ``sigma = (N_theta P + (N_phi - N_theta) m m^T) / t`` with ``P``
    the tangent projector and ``m`` the meridian direction. ``sin phi`` is limited to
    0.25 near the poles (where the point forces act).

    Args:
        x: ``(num_vertices, 3)`` rest positions; cells: ``(num_cells, 3)`` triangles.
        centre: ``(3,)`` sphere centre; pressure ``p`` [Pa]; pole_force ``F`` [N];
        thickness ``t`` [m].

    Returns:
        ``(num_cells, 3, 3)`` Cauchy stress [Pa] at each triangle's centroid.
    """
    c = x[cells].mean(axis=1) - np.asarray(centre, float)
    radius = np.linalg.norm(c, axis=1)
    n = c / radius[:, None]
    ez = np.array([0.0, 0.0, 1.0])
    m = ez - (n @ ez)[:, None] * n
    sin_phi = np.linalg.norm(m, axis=1)
    m = m / np.maximum(sin_phi, 1e-12)[:, None]
    n_phi = pressure * radius / 2 + pole_force / (
        2 * np.pi * radius * np.maximum(sin_phi, 0.25) ** 2
    )
    n_theta = pressure * radius - n_phi
    P = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    mm = m[:, :, None] * m[:, None, :]
    return (n_theta[:, None, None] * P + (n_phi - n_theta)[:, None, None] * mm) / thickness


def explode(frame, centre: npt.ArrayLike, distance: float):
    """A copy of a gathered frame with each fragment moved ``distance`` away from
    ``centre`` along the direction to its centroid (the largest one stays)."""

    out = copy.copy(frame)
    x = frame.x.copy()
    labels, counts = np.unique(frame.fragment, return_counts=True)
    biggest = labels[np.argmax(counts)]
    for f in labels:
        if f == biggest:
            continue
        v = np.unique(frame.faces[frame.fragment == f])
        d = x[v].mean(axis=0) - np.asarray(centre, float)
        x[v] += distance * d / max(np.linalg.norm(d), 1e-300)
    out.x = x
    return out


def render_shell(
    path: str | Path,
    frame,
    crack: npt.NDArray[np.float64] | None = None,
    *,
    title: str | None = None,
    view=(22.0, -58.0),
    bounds=None,
    crack_color=(0.85, 0.05, 0.05),
    edges: bool = True,
    front_of: npt.ArrayLike | None = None,
    dpi: int = 120,
) -> Path:
    """A PNG of a gathered shell surface (faces coloured by fragment, shaded), with the
    crack segments drawn over it (call on the root rank only).

    Args:
        frame: a :class:`~vnode_dolfinx.bridge.frames.SurfaceFrame`.
        crack: ``(m, 2, 3)`` crack segments (deformed positions) or None.
        bounds: ``(2, 3)`` fixed axis limits (frames of one film line up).
        edges: draw the element edges (off for very fine meshes).
        front_of: ``(3,)`` centre of a convex shell: crack segments on its far side
            (seen from the camera) are not drawn.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(8, 6), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 0.92), projection="3d")
    x, f = frame.x, frame.faces
    tri = x[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    light = np.array([0.4, -0.5, 0.75]) / np.linalg.norm([0.4, -0.5, 0.75])
    shade = 0.35 + 0.65 * np.abs(nrm @ light)  # both sides of a shell are lit
    base = colormap("tab10")(frame.fragment % 10)[:, :3]
    colors = np.column_stack([base * shade[:, None], np.ones(len(f))])
    polys = Poly3DCollection(
        tri,
        facecolors=colors,
        edgecolors=(0, 0, 0, 0.2) if edges else "none",
        linewidths=0.1 if edges else 0.0,
    )
    ax.add_collection3d(polys)
    if crack is not None and len(crack) and front_of is not None:
        el, az = np.deg2rad(view[0]), np.deg2rad(view[1])
        eye = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        crack = crack[(crack.mean(axis=1) - np.asarray(front_of, float)) @ eye > 0]
    if crack is not None and len(crack):
        # the crack lies on the surface: draw it over the faces, not depth-sorted
        ax.computed_zorder = False
        polys.set_zorder(1)
        lines = Line3DCollection(crack, colors=[crack_color], linewidths=1.6)
        lines.set_zorder(5)
        ax.add_collection3d(lines)
    lo, hi = (x.min(axis=0), x.max(axis=0)) if bounds is None else np.asarray(bounds)
    span = np.maximum(hi - lo, 1e-3 * float(np.max(hi - lo)))
    ax.set_xlim(lo[0], lo[0] + span[0])
    ax.set_ylim(lo[1], lo[1] + span[1])
    ax.set_zlim(lo[2], lo[2] + span[2])
    try:
        ax.set_box_aspect(tuple(span), zoom=0.95)
    except TypeError:  # matplotlib < 3.6
        ax.set_box_aspect(tuple(span))
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_axis_off()
    if title:
        fig.suptitle(title)
    fig.savefig(path)
    return path


def render_state(path: str | Path, body, u=None, **render_kwargs):
    """Gather ``body``'s surface and crack (displaced by ``u``; collective) and draw them
    with :func:`render_shell` on rank 0; returns ``(frame, crack)`` (None off rank 0)."""

    frame, crack = gather_surface(body, u), gather_crack(body, u)
    if body.comm.rank == 0:
        render_shell(path, frame, crack, **render_kwargs)
    return frame, crack


def fracture_fingerprint(body) -> dict:
    """``cut_cells``, ``fragments``, ``fragment_areas`` and ``cut_cell_gid_digest`` of a
    cut shell body, the same on every rank for any number of ranks (collective)."""
    areas = fragment_areas(body)
    gids = cut_cell_gids(body)
    return dict(
        cut_cells=int(len(gids)),
        fragments=int(len(areas)),
        fragment_areas=[float(a) for a in areas],
        cut_cell_gid_digest=int(np.sum((gids + 1) * 7919 % 1000003)),
    )


def write_summary(out: Path, name: str, summary: dict, comm) -> None:
    """Write ``summary.json`` (rank 0; ``name`` is the demo's, stored as ``"demo"`` if the
    summary has none), print it as one JSON line, then where the results are."""
    summary.setdefault("demo", name)
    if comm.rank == 0:
        text = json.dumps(summary)
        (Path(out) / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(text, flush=True)
    report_results(comm, out)
