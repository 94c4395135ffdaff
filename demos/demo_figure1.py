# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Figure 1 at its size: a slab torn by stress-driven ductile fracture
#
# This demo emphasizes: the paper's showcase scene at the paper's scale. A notched
# slab of up to about 380K tetrahedra (`--n 112`; the paper's figure 1 has 380K) is
# pulled apart by grips on its top and bottom faces; the metal-like material flows
# plastically at the notch tip, then the crack runs through the slab, one ring of
# cells per step at most. Unlike `demo_plastic_tear` (backward Euler, a direct
# solver, about 1K tetrahedra) it integrates with the paper's explicit Newmark scheme,
# whose cost per step is linear in the cells, and it reports the wall seconds per
# frame (1/24 s of simulated time) next to the paper's "about twenty minutes".
#
# ```
# python demos/demo_figure1.py                  # n = 40 (19K tets), out_figure1/
# python demos/demo_figure1.py --n 112          # 414K tetrahedra (hours on 2 cores)
# mpirun -n 2 python demos/demo_figure1.py
# python demos/demo_figure1.py --quick          # what the tests run (450 tets)
# ```
#
# Outputs in `out_figure1/`: `tear_first_crack.png`, `tear_torn.png`, `surface.pvd`
# (ParaView: the material surface at those two moments), `summary.json` (cells,
# steps, step size, seconds per step and per frame, fracture events, fragments).
# docs/performance.md measures this scene (benchmarks/bench_figure1_frame.py) from 3K
# to 74K tetrahedra on 1 and 2 ranks and extrapolates to 380K and 1.5M.
#
# ## The model
#
# Neo-Hookean elasticity on $F_e = F F_p^{-1}$ with Hencky plasticity (linear
# hardening); the fracture test runs after every step on the Cauchy stress of the
# elastic part (the step's own $P$, not evaluated again), smoothed over face
# neighbours, with a propagation bias $\beta_1 p p^T$ that keeps the crack in the
# notch plane. The body starts with the grips' linear velocity field, so it stretches
# from the first step.

# +
from __future__ import annotations

import time

from mpi4py import MPI

import numpy as np
from _fracture import distribute, notch_cut, output_dir, parse_args, write_result

from vnode_dolfinx.bridge.frames import FrameWriter, gather_surface, render_surface_png
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Grip, PaperNewmark, Scene
from vnode_dolfinx.fracture import Fracture, SceneFracture
from vnode_dolfinx.physics import HenckyPlasticity, NeoHookean

# -

# ## Parameters (SI units)

# +
WIDTH, HEIGHT, THICKNESS = 2.0, 1.0, 0.2  # m
NOTCH = 0.5  # m, from the left face, at mid-height
MATERIAL = NeoHookean(E=2.0e6, nu=0.3, density=1000.0)
PLASTICITY = HenckyPlasticity(0.01, 0.2)  # yield strain, hardening
THRESHOLD = 6.0e4  # Pa, the first cut of a cell (later cuts: never)
BIAS = 2.0e4  # Pa, beta1
PULL = 1.0  # m/s, each grip
FRAME = 1.0 / 24.0  # s of simulated time per frame
PAPER_FRAME_S = 1200.0  # the paper: "about twenty minutes per frame" at 380K


def slab_cells(n: int) -> int:
    """Tetrahedra of the slab of size ``n``: ``6 n (n/2) max(n/10, 1)``."""
    return 6 * n * 2 * max(n // 4, 1) * max(n // 10, 1)


def make_scene(comm, n: int, cfl: float = 0.5):
    """The notched slab of size ``n`` and its scene (collective).

    Returns:
        ``(scene, fracture component, notch plane height y0)``.
    """
    ny, nz = 2 * max(n // 4, 1), max(n // 10, 1)  # ny even: the notch plane is mid-layer
    x, c = box_tetrahedra((n, ny, nz), (WIDTH, HEIGHT, THICKNESS))
    body = distribute(comm, x, c)
    y0 = 0.5 * HEIGHT + 0.5 * HEIGHT / ny  # no vertex on the notch plane
    body.apply_cut(notch_cut, y0, 1, 0, NOTCH)
    frac = SceneFracture(
        Fracture(body.local.parent, (THRESHOLD, 1e12, 1e12), beta1=BIAS, initiation_budget=0)
    )
    top = Grip(lambda X: X[:, 1] > HEIGHT - 1e-9, 0.0, velocity=(0.0, PULL, 0.0))
    bottom = Grip(lambda X: X[:, 1] < 1e-9, 0.0, velocity=(0.0, -PULL, 0.0))
    scene = Scene(
        body,
        MATERIAL,
        PaperNewmark(cfl=cfl),
        plasticity=PLASTICITY,
        grips=[top, bottom],
        fracture=frac,
        progress=False,
    )
    sys_ = scene.system
    sys_.arr(sys_.v)[:, 1] = PULL * (2.0 * sys_.kin.X[:, 1] / HEIGHT - 1.0)
    return scene, frac, y0


def max_plastic_strain(sys_) -> float:
    n = sys_.kin.num_owned_cells
    a = float(sys_.plastic.plastic_strain[:n].max()) if n else 0.0
    return sys_.comm.allreduce(a, op=MPI.MAX)


# -

# ## The run


# +
def main(argv=None):
    args = parse_args(
        argv,
        "Figure 1 at scale: a notched slab torn by ductile fracture (explicit).",
        out="out_figure1",
        n=40,
        quick_n=12,
        along="along the slab",
        steps=(4000, "maximum time steps"),
    )
    comm = MPI.COMM_WORLD
    out = output_dir(comm, args.out)
    scene, frac, y0 = make_scene(comm, args.n)
    body, sys_ = scene.body, scene.system
    bounds = np.array([[-0.05, -0.3, 0.0], [WIDTH + 0.05, HEIGHT + 0.3, THICKNESS]])
    writer = FrameWriter(out, comm, png=False, bounds=bounds)
    pictures = []

    def picture(tag):
        writer.write(body, sys_.t, sys_.u)  # surface.pvd (ParaView) and the volume XDMF
        title = f"t = {sys_.t * 1e3:.1f} ms, {body.summary()['fragments']} fragment(s)"
        frame = gather_surface(body, sys_.u)
        if comm.rank == 0:
            p = render_surface_png(
                out / f"tear_{tag}.png", frame, title=title, view=(62.0, -90.0), bounds=bounds
            )
            pictures.append(str(p))

    t0 = time.perf_counter()
    first_plastic = None
    for _ in range(args.steps):
        scene.step()
        if len(frac.events) == 1 and frac.events[0].step == sys_.step_count:
            first_plastic = frac.events[0].max_plastic_strain
            picture("first_crack")
        if body.summary()["fragments"] >= 2:
            break
    for _ in range(3):  # the halves a little further apart
        scene.step()
    wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    picture("torn")
    writer.close()
    steps = sys_.step_count
    s = body.summary()
    result = dict(
        ranks=comm.size,
        cells=slab_cells(args.n),
        steps=steps,
        dt_s=sys_.t / steps,
        t_end_s=sys_.t,
        seconds_per_step=wall / steps,
        seconds_per_frame=wall / sys_.t * FRAME,
        paper_seconds_per_frame=PAPER_FRAME_S,
        fracture_events=len(frac.events),
        plastic_strain_at_first_fracture=first_plastic,
        final_max_plastic_strain=max_plastic_strain(sys_),
        stage_seconds=dict(scene.timings),
        pictures=pictures,
        **s,
    )
    write_result(comm, out, result)
    assert first_plastic is not None and first_plastic > 0, "no ductile tearing"
    assert s["fragments"] == 2, s
    return result


if __name__ == "__main__":
    main()
# -

# The first cut appears once the notch tip has flowed plastically
# (`plastic_strain_at_first_fracture` > 0), and the slab ends in two pieces.
# `seconds_per_frame` is this run's wall time per 1/24 s of simulated time.
