"""Figure 18 at the paper's scale: seconds per frame of the 40K-triangle panel cut by a
scalpel while the shell simulates (paper section 8: "simulating the 40K triangles in
figure 18 runs at roughly ten minutes per frame").

The scene is ``demos/demo_shell_figure18.py`` (39762 triangles, ``--quick``: 1152):
the curved panel hanging from two grips under gravity, the paper's Newmark scheme, one
scalpel move per frame of 1/24 s. Measured on 1 rank and (a re-run under ``mpirun -n
2``) on 2 ranks: the seconds of a step, of a cut event (blade cut, virtual nodes, new
dolfinx mesh, and within it the rebuild of the shell system with the exact state copy),
of the critical-step estimate (the element bound, and the former Gershgorin bound of
the assembled tangent for comparison), and the peak memory of each rank.

Records:

- ``figure18_frame``: value the seconds per frame (``steps_per_frame * step + cut
  event``) on 1 rank; baseline the paper's 600 s; target 0.05 (30 s).
- ``figure18_cut_event``: value the cut event minus the rebuild, in steps; baseline 1;
  target 2 (a cut event costs at most 2 steps plus the rebuild).
- ``figure18_speedup``: value the 2-rank seconds per frame, baseline the 1-rank one;
  ``better = lower``, target 1 / 1.6.
"""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "demos"))

import demo_shell_figure18 as demo
import numpy as np
from _harness import emit, is_child, parse_args, report_to_parent, run_on_ranks, timer

from vnode_dolfinx.core import Scalpel
from vnode_dolfinx.dynamics import ScheduledCut


def measure(comm, n: int, steps: int, moves: int) -> dict:
    """One rank count's figures (collective; equal on all ranks)."""
    with timer(comm) as t_setup:
        body, scene, ntri = demo.panel_scene(comm, n)
        scene.run(steps=1)  # the first force and step estimate
    with timer(comm) as t_steps:
        scene.run(steps=steps)
    step_s = t_steps.seconds / steps
    sys_ = scene.system
    dt = sys_.t / sys_.step_count
    with timer(comm) as t_est:
        sys_.element_critical_step()
    with timer(comm) as t_gersh:
        sys_.gershgorin_critical_step()
    scalpel = Scalpel(demo.edge_at(0.0))
    events, rebuilds = [], []
    for k in range(1, moves + 1):
        blade = scalpel.move_to(demo.edge_at(0.6 * demo.PATH_LENGTH * k / moves))
        scene.cuts.append(ScheduledCut(sys_.t, lambda b, blade=blade: b.cut_blade(blade)))
        before = dict(scene.timings)
        with timer(comm) as t_event:
            scene.run(steps=1)  # the cut, the rebuild, the state copy, the estimate, a step
        rebuild = scene.timings.get("transfer", 0.0) - before.get("transfer", 0.0)
        events.append(t_event.seconds - step_s)
        rebuilds.append(comm.allreduce(rebuild, op=MPI.MAX))
    with timer(comm) as t_cut_steps:
        scene.run(steps=steps)
    step_cut_s = t_cut_steps.seconds / steps
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # MiB (Linux: KiB)
    summary = body.summary()
    event = float(np.mean(events))
    rebuild = float(np.mean(rebuilds))
    per_frame = demo.FRAME / dt
    return dict(
        ranks=comm.size,
        triangles=ntri,
        setup_s=t_setup.seconds,
        dt=dt,
        steps_per_frame=per_frame,
        step_s=step_s,
        step_cut_s=step_cut_s,
        cut_event_s=event,
        rebuild_s=rebuild,
        cut_event_steps=(event - rebuild) / step_cut_s,
        estimate_s=t_est.seconds,
        gershgorin_estimate_s=t_gersh.seconds,
        seconds_per_frame=per_frame * step_cut_s + event,
        peak_mib_per_rank=comm.allgather(peak),
        cut_cells=summary["cut_cells"],
        fragments=summary["fragments"],
    )


def main() -> None:
    args = parse_args(__doc__.split("\n")[0])
    comm = MPI.COMM_WORLD
    n, steps, moves = (24, 10, 2) if args.quick else (141, 10, 2)
    argv = ["--quick"] if args.quick else []
    if is_child():
        report_to_parent(comm, measure(comm, n, steps, moves))
        return
    t0 = time.perf_counter()
    one = measure(comm, n, steps, moves)
    two = run_on_ranks(__file__, argv, ranks=2) if comm.size == 1 else None
    params = dict(one, paper_s_per_frame=600.0, frame_s=demo.FRAME, wall_s=0.0)
    if two is not None:
        params["two_ranks"] = two
    params["wall_s"] = time.perf_counter() - t0
    emit(
        "figure18_frame",
        value=one["seconds_per_frame"],
        baseline=600.0,
        target=0.05,
        params=params,
        notes="value: seconds per 1/24 s frame of the 40K panel with one scalpel move per "
        "frame (1 rank); baseline: the paper's about ten minutes per frame",
    )
    emit(
        "figure18_cut_event",
        value=one["cut_event_steps"],
        baseline=1.0,
        target=2.0,
        unit="steps",
        params=dict(
            cut_event_s=one["cut_event_s"], rebuild_s=one["rebuild_s"], step_s=one["step_cut_s"]
        ),
        notes="value: a cut event minus the rebuild of the shell system, in steps of the cut panel",
    )
    if two is not None:
        emit(
            "figure18_speedup",
            value=two["seconds_per_frame"],
            baseline=one["seconds_per_frame"],
            target=1.0 / 1.6,
            params=dict(
                one_rank_s=one["seconds_per_frame"],
                two_ranks_s=two["seconds_per_frame"],
                same_cut=two["cut_cells"] == one["cut_cells"]
                and two["fragments"] == one["fragments"],
                peak_mib_per_rank=two["peak_mib_per_rank"],
            ),
            notes="value: seconds per frame on 2 ranks; baseline: on 1 rank (speedup = 1 / ratio)",
        )


if __name__ == "__main__":
    main()
