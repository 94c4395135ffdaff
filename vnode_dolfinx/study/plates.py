"""Cracked plates under remote tension: geometry, meshes, the two crack
representations, the solve and the stress intensity factors.

Two ways to put a straight crack into a rectangular plate ``[0, W] x [0, H]``:

- ``method="embedded"``: a background mesh that does not follow the crack, cut with
  the virtual node algorithm (:func:`crack_cuts`, given to the body's constructor, or
  :func:`cut_crack` on a live body): every cell the crack segment
  crosses completely is cut by the crack line, so the crack opens only there and the
  discrete tip is the point where the crack leaves the last cut cell.
  ``tip_placement`` decides where that point lies:

  - ``"mesh"`` (default): the background mesh is made so that each tip lies on an
    element edge (structured: a grid line through the tip, the crack crossing the
    middle of a row of cells; unstructured: one gmsh edge across the crack with the
    tip at its middle). The discrete crack then has exactly the given length.
  - ``"inside"``: a mesh that ignores the tips; only cells the crack crosses
    completely are cut, so the crack is shorter by up to one cell.
  - ``"snap"``: the same mesh; the cell holding the tip is cut when more than half
    of its chord lies on the crack, so the discrete tip is within half a chord.

  K is always extracted at the discrete tip; the JSON reports its position.
- ``SifCase.refine > 1`` grades either mesh towards the tips (cells of ``h / refine``
  there), the same for both methods.
- ``method="conforming"``: the crack is a line of the mesh (a grid line, or a line
  embedded in the gmsh surface) and its nodes, except the tips, are duplicated: cells
  on the negative side of the crack line take the copies.

Both go through the same :class:`~vnode_dolfinx.bridge.cutbody.CutBody`, the same
solver (:func:`~vnode_dolfinx.bridge.quasistatic.solve_quasistatic`, direct LU; the
plate floats free under balanced tractions, its rigid modes are the solver's null
space) and the same K extraction (:func:`~vnode_dolfinx.study.sif.interaction_integral`).

Arrays: ``x (num_nodes, 2)``, ``cells (num_cells, 3)``; meshes are built on rank 0
and distributed by the body, so results do not depend on the number of ranks.

One concern per module: :mod:`.plate_cases` (the plate, the case, its checks),
:mod:`.plate_meshes` (structured graded and gmsh meshes), :mod:`.plate_embedded` (the
cuts of an embedded crack), :mod:`.plate_conforming` (split crack nodes); this module
loads and solves the plate and extracts K (its names re-export theirs).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._log import get_logger
from vnode_dolfinx._mpi import collective_errors
from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import Traction, solve_quasistatic

from .enrich import TipEnrichment, parse_enrich
from .plate_cases import (
    CrackedPlate,
    SifCase,
    auto_radius,
    check_case,
    edge_crack,
    interior_crack,
    reference_K,
)
from .plate_conforming import split_crack_nodes
from .plate_embedded import NO_CUT, crack_chords, crack_cuts, cut_crack
from .plate_meshes import gmsh_plate, plate_mesh
from .sif import effective_modulus, interaction_integral

__all__ = [
    "CrackedPlate",
    "SifCase",
    "SifResult",
    "check_case",
    "compliance_G",
    "crack_chords",
    "crack_cuts",
    "cut_crack",
    "edge_crack",
    "gmsh_plate",
    "interior_crack",
    "plate_mesh",
    "reference_K",
    "run_sif",
    "solve_plate",
    "split_crack_nodes",
]

_log = get_logger(__name__)
Array = npt.NDArray[np.float64]


# ----------------------------------------------------------------------- run
@dataclass
class SifResult:
    """What :func:`run_sif` returns (equal on all ranks)."""

    case: SifCase
    tips: list
    num_dofs: int
    num_cells: int
    energy: float
    wall_time: float
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "case": self.case.as_dict(),
            "tips": self.tips,
            "num_dofs": self.num_dofs,
            "num_cells": self.num_cells,
            "energy": self.energy,
            "wall_time": self.wall_time,
            "timings": self.timings,
            **self.info,
        }


def _build_body(comm: MPI.Comm, case: SifCase):
    """Mesh on rank 0, split nodes (conforming), distribute, cut (embedded)."""
    x = cells = cuts = None
    nsplit = 0
    tips = [t[0] for t in case.plate.tips()]
    t0 = time.perf_counter()
    with collective_errors(comm, (ValueError,)):
        if comm.rank == 0:
            x, cells = plate_mesh(case)
            if case.method == "conforming":
                x, cells, nsplit = split_crack_nodes(x, cells, case.plate)
            else:
                sel, pts, nrm, tips = crack_cuts(x, cells, case.plate, case.tip_placement)
                if len(sel) == 0:
                    raise ValueError(NO_CUT)
                cuts = (sel, pts, nrm)
    t_mesh = comm.bcast(time.perf_counter() - t0, root=0)
    if case.method == "embedded":
        # the cuts go into the body's constructor: one simulation mesh, already cut
        cuts, tips = comm.bcast((cuts, tips), root=0)
    body = CutBody.from_arrays(comm, x, cells, cuts=cuts)
    return body, tips, {"split_nodes": comm.bcast(nsplit, root=0), "mesh_generation": t_mesh}


def solve_plate(body, case: SifCase, tips=None):
    """Remote tension ``sigma`` on the top and bottom sides, direct solver.

    Args:
        body, case: the cut plate and its case.
        tips: ``[(tip (2,), direction (2,)), ...]`` the discrete tips, needed when
            ``case.enrich`` is not ``"none"``.

    Returns:
        The :class:`~vnode_dolfinx.bridge.quasistatic.QuasiStaticResult` and the
        :class:`~vnode_dolfinx.study.enrich.TipEnrichment` (or None).
    """
    H = case.plate.height
    tr = [
        Traction(lambda p: np.isclose(p[1], H), [0.0, case.sigma]),
        Traction(lambda p: np.isclose(p[1], 0.0), [0.0, -case.sigma]),
    ]
    enr = []

    def augment(V, A, b, null_vecs):
        e = TipEnrichment(body, V, tips, case.enrich, case.E, case.nu, case.plane_stress)
        enr.append(e)
        return e.augment(V, A, b, null_vecs)

    res = solve_quasistatic(
        body,
        case.E,
        case.nu,
        grips=[],
        tractions=tr,
        plane_stress=case.plane_stress,
        pc="lu",
        augment=None if parse_enrich(case.enrich) == "none" else augment,
    )
    return res, (enr[0] if enr else None)


def run_sif(case: SifCase, comm: MPI.Comm = MPI.COMM_WORLD) -> SifResult:
    """K_I, K_II, J at every tip of a cracked plate (collective).

    Args:
        case: the problem and the method.
        comm: communicator.

    Returns:
        The result; ``wall_time`` is the whole computation (mesh, crack, solve, K;
        max over ranks), ``timings`` its stages.

    Raises:
        ValueError: on every rank, for bad input, before anything is built.
    """
    with collective_errors(comm, (ValueError,)):
        check_case(case)
    timings = {}
    comm.barrier()
    t0 = time.perf_counter()
    body, tips, built = _build_body(comm, case)
    t1 = time.perf_counter()
    plate = case.plate
    want = plate.tips()
    discrete = [(q, dd) for q, (_, dd) in zip(tips, want)]
    res, enr = solve_plate(body, case, discrete)
    t2 = time.perf_counter()
    radii = [case.radius or auto_radius(plate, q) for q, _ in want]
    kt = interaction_integral(
        body,
        res.u,
        discrete,
        case.E,
        case.nu,
        plane_stress=case.plane_stress,
        radius=radii,
        inner=case.inner,
        enrichment=enr,
    )
    t3 = time.perf_counter()
    timings = {
        "mesh_generation": built["mesh_generation"],
        "mesh_and_crack": t1 - t0,
        "solve": t2 - t1,
        "sif": t3 - t2,
        **{f"solver_{k}": v for k, v in res.timings.items()},
    }
    timings = {k: comm.allreduce(v, op=MPI.MAX) for k, v in timings.items()}
    wall = comm.allreduce(t3 - t0, op=MPI.MAX)
    ref = reference_K(plate, case.sigma)
    Ep = effective_modulus(case.E, case.nu, case.plane_stress)
    out_tips = []
    p0 = np.asarray(plate.p0, dtype=np.float64)
    for t, (q, _) in zip(kt, want):
        rec = t.as_dict()
        rec["requested_tip"] = [float(v) for v in q]
        rec["tip_offset"] = float(np.linalg.norm(t.tip - q))
        rec["crack_length"] = float(
            np.linalg.norm(np.asarray(tips[-1]) - (p0 if plate.edge else np.asarray(tips[0])))
        )
        rec["K_from_J"] = float(np.sqrt(max(t.J, 0.0) * Ep))
        if ref is not None:
            rec["reference_K_I"] = ref["K_I"]
            rec["reference"] = ref["formula"]
            rec["error_K_I"] = float(t.K_I / ref["K_I"] - 1.0)
            if "alt" in ref:
                rec["error_K_I_alt"] = float(t.K_I / ref["alt"]["K_I"] - 1.0)
        out_tips.append(rec)
    summ = body.summary()
    ncells = int(comm.allreduce(body.mesh.topology.index_map(2).size_local, op=MPI.SUM))
    info = {
        "ranks": comm.size,
        "split_nodes": built["split_nodes"],
        "cut_cells": summ["cut_cells"],
        "virtual_nodes": summ["virtual_nodes"],
        "iterations": res.iterations,
        "free_fragments": len(res.free_fragments),
        "unbalanced_load": res.unbalanced_load,
        "enrichment": {"enrich": "none"} if enr is None else enr.info,
    }
    return SifResult(
        case=case,
        tips=out_tips,
        num_dofs=res.num_dofs,
        num_cells=ncells,
        energy=res.energy,
        wall_time=wall,
        timings=timings,
        info=info,
    )


def compliance_G(
    case: SifCase, delta: float | None = None, comm: MPI.Comm = MPI.COMM_WORLD
) -> dict:
    """Energy release rate at the last tip by compliance: ``G = dU/da`` at fixed load
    (``U`` the strain energy per unit thickness), central difference over ``a +- delta``
    on one background mesh that places a tip at all three lengths (collective).

    Args:
        case: the case (its crack length is the centre of the difference).
        delta: crack length step (default: the mesh size).

    Returns:
        ``{"G": ..., "delta": ..., "energies": [U(a - delta), U(a + delta)]}``.
    """
    p = case.plate
    dl = case.h if delta is None else float(delta)
    L = p.length
    energies = []
    for s in (-dl, dl):
        p1 = tuple(float(v) for v in np.asarray(p.p0) + (L + s) * p.direction)
        plate = replace(p, p1=p1)
        c = replace(case, plate=plate, extra_tips=(L - dl, L, L + dl))
        check_case(c)
        body, disc, _ = _build_body(comm, c)
        tips = [(q, dd) for q, (_, dd) in zip(disc, c.plate.tips())]
        energies.append(solve_plate(body, c, tips)[0].energy)
    return {"G": (energies[1] - energies[0]) / (2 * dl), "delta": dl, "energies": energies}
