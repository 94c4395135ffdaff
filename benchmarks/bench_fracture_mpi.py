"""Distributed fracture: bytes each rank sends per fracture test, and the test's share
of a dynamics step, in the same run.

A box of ``6 n^3`` tetrahedra (n = 20: 48K; ``--quick``: n = 6) with a notch (the
cells of the layer x = 0.5 below y = 0.3, cut by that plane). Timed: one explicit step
of the paper's Newmark scheme, the material's Cauchy stress after it, and the fracture
test ``SceneFracture`` runs after every step (replicas to parent cells, smoothing,
Rankine test) on that stress (quiet: an exact bound shows nothing can break, so
nothing is smoothed) and on a stress near the threshold in every cell (the full test;
nothing breaks). Then one test on a tension that extends the
notch (smoothing, decisions exchanged, one ring of cuts; the rebuild is not counted in
the bytes). Bytes are the payload this rank sends through
:class:`~vnode_dolfinx.fracture.body.GhostExchange` (plus its offer of initiation
candidates); the ghost layer's bytes are one stress tensor (``3 x 3`` float64) per
ghost cell this rank holds.

- ``fracture_bytes_per_rank``: value: bytes the worst rank sends per breaking test, at
  2 and 3 ranks (the larger ratio); baseline: that rank's ghost layer bytes; target
  ratio <= 4 (it grows with the partition boundary, not the mesh).
- ``fracture_test_vs_elastic_step``: value: one full fracture test (near the
  threshold, nothing breaks) on 2 ranks [s]; baseline: one explicit step of the
  elastic (no plasticity) box on 2 ranks [s]; target <= 0.25. The share in the
  figure-1 scene, with plasticity, is ``fracture_step_share``
  (``bench_fracture_step_share.py``).

The script re-runs itself under ``mpirun -n 2`` and ``-n 3``.

    .venv/bin/python benchmarks/bench_fracture_mpi.py [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import emit, is_child, parse_args, report_to_parent, run_on_ranks, timer

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import cut_cells_with_planes
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Mechanics, PaperNewmark
from vnode_dolfinx.fracture import Fracture, fracture_body_step, replicas_to_parent
from vnode_dolfinx.fracture.body import ghost_exchange
from vnode_dolfinx.physics import NeoHookean

MAT = NeoHookean(E=1e6, nu=0.3, density=1000.0)
THRESHOLD = 1.0e5  # Pa, far above the stress of one step: the timed test breaks nothing


def _notch(n):
    x0 = 0.5 + 0.5 / n

    def notch(st):
        xv = st.parent.x[st.parent.cells]
        lay = (xv[:, :, 0].min(axis=1) < x0) & (xv[:, :, 0].max(axis=1) > x0)
        cells = np.flatnonzero(lay & (xv[:, :, 1].mean(axis=1) < 0.3))
        nrm = np.tile([1.0, 0.0, 0.0], (len(cells), 1))
        return cut_cells_with_planes(st, cells, x0 * nrm, nrm)

    return notch


def measure(n: int) -> dict:
    """All figures on this communicator (collective); times are max over ranks."""
    comm = MPI.COMM_WORLD
    x, c = box_tetrahedra(n) if comm.rank == 0 else (None, None)
    body = CutBody.from_arrays(comm, x, c)
    body.apply_cut(_notch(n))
    lp = body.local.parent
    sys_ = Mechanics(body, MAT)
    integ = PaperNewmark(cfl=0.5)
    dt = integ.suggested_dt(sys_)
    sys_.v.x.array[:] = 0.01 * np.sin(np.arange(sys_.v.x.array.size))  # some strain
    integ.step(sys_, dt)  # warm up: forms compiled
    with timer(comm) as t_step:
        integ.step(sys_, dt)
    fr = Fracture(lp, THRESHOLD, beta1=0.5 * THRESHOLD, initiation_budget=0)
    plan = ghost_exchange(body)  # built once per body (not counted)

    with timer(comm) as t_stress:
        sim_sigma = sys_.cauchy_stress()  # the material's Cauchy stress (not fracture)

    plain = Fracture(lp, THRESHOLD, initiation_budget=0)  # no bias: "near" stays whole

    def test(sim):
        return fracture_body_step(body, plain, replicas_to_parent(body, sim))

    test(sim_sigma)  # warm up
    with timer(comm) as t_quiet:
        quiet = test(sim_sigma)  # the exact bound shows nothing can break: no smoothing
    # near the threshold everywhere (bound above it, eigenvalues below): the full test
    a, b = 0.5 * THRESHOLD, 0.4 * THRESHOLD  # eigenvalues a + b (twice), a - 2 b
    near = np.array([[a, b, -b], [b, a, b], [-b, b, a]])
    near_sim = np.tile(near, (len(sim_sigma), 1, 1))
    with timer(comm) as t_test:
        quiet = quiet or test(near_sim)
    # a breaking test: uniaxial tension along x extends the notch by a ring
    before = plan.bytes_sent
    pull = np.tile(np.diag([2.0 * THRESHOLD, 0.0, 0.0]), (lp.num_cells, 1, 1))
    cut_before = body.summary()["cut_cells"]
    fracture_body_step(body, fr, pull)
    sent = plan.bytes_sent - before
    ghost_bytes = plan.num_ghost_cells * 9 * 8
    ratio = sent / ghost_bytes if ghost_bytes else 0.0
    per_rank = comm.allgather((sent, ghost_bytes, ratio))
    worst = max(range(comm.size), key=lambda r: per_rank[r][2])
    return {
        "ranks": comm.size,
        "cells": 6 * n**3,
        "step_s": t_step.seconds,
        "test_s": t_test.seconds,
        "quiet_test_s": t_quiet.seconds,
        "cauchy_stress_s": t_stress.seconds,
        "test_broke": quiet is not None,
        "new_cut_cells": body.summary()["cut_cells"] - cut_before,
        "bytes_sent": [p[0] for p in per_rank],
        "ghost_layer_bytes": [p[1] for p in per_rank],
        "ratio": [p[2] for p in per_rank],
        "worst_rank": worst,
    }


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    n = 6 if args.quick else 20
    comm = MPI.COMM_WORLD
    if is_child():
        report_to_parent(comm, measure(n))
        return
    if comm.size != 1:
        raise SystemExit("run this benchmark serially; it starts its own 2- and 3-rank runs")
    one = measure(n)
    two = run_on_ranks(__file__, sys.argv[1:], ranks=2)
    three = run_on_ranks(__file__, sys.argv[1:], ranks=3)
    runs = {"one_rank": one, "two_ranks": two, "three_ranks": three}
    worst = max((two, three), key=lambda r: r["ratio"][r["worst_rank"]])
    w = worst["worst_rank"]
    emit(
        "fracture_bytes_per_rank",
        value=float(worst["bytes_sent"][w]),
        baseline=float(worst["ghost_layer_bytes"][w]),
        target=4.0,
        params={**runs, "worst_at_ranks": worst["ranks"]},
        unit="B",
        notes="value: bytes the worst rank sends in one breaking fracture test (2 and 3 "
        "ranks, the larger ratio); baseline: its ghost layer, one 3x3 float64 per ghost cell",
    )
    emit(
        "fracture_test_vs_elastic_step",
        value=two["test_s"],
        baseline=two["step_s"],
        target=0.25,
        params={
            **runs,
            "share_1_rank": one["test_s"] / one["step_s"],
            "quiet_share_2_ranks": two["quiet_test_s"] / two["step_s"],
            "share_with_cauchy_stress_2_ranks": (two["test_s"] + two["cauchy_stress_s"])
            / two["step_s"],
        },
        notes="value: one fracture test on a stress near the threshold everywhere "
        "(replicas to parents, smoothing, Rankine test; nothing breaks), 2 ranks [s]; "
        "baseline: one explicit Newmark step, 2 ranks [s]; the material's Cauchy stress "
        "(cauchy_stress_s) and the quiet test (exact bound, no smoothing) in params",
    )


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
