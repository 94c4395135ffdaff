"""Helpers shared by the fracture demos (``demo_grain_block.py``, ``demo_notched_bar.py``,
``demo_plastic_tear.py``, ``demo_prescored_slab.py``, ``demo_three_point_bending.py``).

Not a demo itself (the demo tests glob ``demo_*.py``). Everything here is collective
where it says so, and its results do not depend on the number of ranks.

- :func:`parse_args`: the demos' command line (``--n``, ``--steps``, ``--quick``, ``--out``).
- :func:`output_dir`, :func:`distribute`: the output directory (rank 0); a
  :class:`CutBody` from a mesh built on every rank (rank 0's copy).
- :func:`notch_cut`: cut the cells of a notch layer by a coordinate plane.
- :func:`pull_grips`, :func:`quasi_static_scene`: two grips pulling the end faces apart
  along x; a linear elastic quasi-static scene with fracture.
- :func:`max_cut_offset`: how far the cut cells lie from a plane, in elements.
- :func:`write_result`: ``summary.json`` and one printed JSON line (rank 0).
"""

from __future__ import annotations

import json
from pathlib import Path

from mpi4py import MPI

import numpy as np
from _cli import DemoParser, report_results

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import cut_cells_with_planes
from vnode_dolfinx.dynamics import Grip, QuasiStatic, Scene
from vnode_dolfinx.physics import LinearElastic

__all__ = [
    "distribute",
    "max_cut_offset",
    "notch_cut",
    "output_dir",
    "parse_args",
    "pull_grips",
    "quasi_static_scene",
    "write_result",
]


def parse_args(
    argv,
    description: str,
    out: str,
    n: int,
    quick_n: int,
    along: str,
    steps: tuple[int, str] | None = None,
):
    """The demos' options: ``--n`` cells ``along`` the body (default ``n``, ``quick_n``
    with ``--quick`` unless given, :mod:`_cli`), ``--out``; ``--steps`` if
    ``steps = (default, help)``."""
    parser = DemoParser(description, out, quick_help="coarse mesh, for the tests")
    parser.add_argument("--n", type=int, default=n, quick=quick_n, help=f"cells {along}")
    if steps is not None:
        parser.add_argument("--steps", type=int, default=steps[0], help=steps[1])
    return parser.parse(argv)


def output_dir(comm, out: Path) -> Path:
    """Create ``out`` on rank 0; return it."""
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    return out


def distribute(comm, x, cells) -> CutBody:
    """A :class:`CutBody` on ``comm`` from ``x (n, 3)``, ``cells (m, 4)`` (every rank
    built them; rank 0's copy is distributed)."""
    root = comm.rank == 0
    return CutBody.from_arrays(comm, x if root else None, cells if root else None)


def notch_cut(state, x0: float, axis: int, along: int, depth: float) -> bool:
    """Cut the notch: the cells straddling the plane ``X[axis] = x0`` whose centroid has
    ``X[along] < depth``, by that plane (a core cut source for ``CutBody.apply_cut``)."""
    xv = state.parent.x[state.parent.cells]
    layer = (xv[:, :, axis].min(axis=1) < x0) & (xv[:, :, axis].max(axis=1) > x0)
    cells = np.flatnonzero(layer & (xv[:, :, along].mean(axis=1) < depth))
    nrm = np.zeros((len(cells), 3))
    nrm[:, axis] = 1.0
    return cut_cells_with_planes(state, cells, x0 * nrm, nrm)


def pull_grips(length: float, pull: float) -> list[Grip]:
    """Grips on the end faces x = 0 and x = ``length``, moving apart by ``pull`` [m] per
    unit time each."""
    return [
        Grip(lambda X: X[:, 0] < 1e-9, 0.0, velocity=(-pull, 0.0, 0.0)),
        Grip(lambda X: X[:, 0] > length - 1e-9, 0.0, velocity=(pull, 0.0, 0.0)),
    ]


def quasi_static_scene(body, young: float, poisson: float, fracture, grips, loads=()):
    """A quasi-static scene (unit load steps, direct solver) of a linear elastic
    ``body`` with ``fracture``, ``grips`` and ``loads``; no early stop."""
    return Scene(
        body,
        LinearElastic(E=young, nu=poisson, density=1.0),
        QuasiStatic(),
        dt=1.0,
        grips=grips,
        loads=list(loads),
        pc="lu",
        fracture=fracture,
        progress_min_steps=10**6,
    )


def max_cut_offset(body, x0: float, axis: int, h: float) -> float:
    """Largest ``|centroid[axis] - x0| / h`` over the cut cells of all ranks (collective)."""
    lp = body.local.parent
    own = np.flatnonzero((body.state.mask != 0) & body.local.owned)
    off = np.abs(lp.x[lp.cells[own]].mean(axis=1)[:, axis] - x0).max(initial=0.0)
    return body.comm.allreduce(float(off), op=MPI.MAX) / h


def write_result(comm, out: Path, result: dict, history: list[dict] | None = None) -> None:
    """Rank 0: ``summary.json`` (``result``, with ``history`` if given); print ``result``."""
    if comm.rank == 0:
        written = result if history is None else dict(result, history=history)
        (out / "summary.json").write_text(json.dumps(written, indent=2))
        print(json.dumps(result))
    report_results(comm, out)
