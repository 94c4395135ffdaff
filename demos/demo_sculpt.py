# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Sculpting a block, simulating the sculpture, cutting it again (figures 10, 13, 17)
#
# This demo emphasizes: sculpting with a level set (paper section 8), an indelible
# region, and a sculpted body that is simulated and undergoes a further topology
# change during the simulation:
#
# - a block of $1 \times 1 \times 1.3$ m split into tetrahedra (499,200 by default,
#   the paper's figure 10 has 500K) becomes a `CutBody`, distributed over the ranks;
# - `body.sculpt(phi, indelible=...)` keeps the material where $\phi \le 0$: $\phi$ is
#   a smooth signed distance of a seated figure (a union of spheres, ellipsoids and
#   capsules blended by a smooth minimum: legs, belly, chest, neck, head, topknot and
#   arms). The vertices of the pedestal (the slab $z \le 0.1$ m) are indelible: $\phi$
#   is limited to $\le 0$ there, so the pedestal stays although the figure's level set
#   alone would carve it away. No tetrahedron is created: the cells the level set
#   crosses are replicated (marching tetrahedra, one embedded node per edge) and the
#   removed material is void;
# - the sculpture is simulated (figure 13): a soft neo-Hookean solid under gravity,
#   the pedestal's bottom held (on real nodes), the paper's Newmark scheme with the
#   CFL step, one frame ($1/24$ s) after another;
# - at the start of the second frame a plane cuts through the neck (figure 17,
#   "sculpted geometry admits further topology change during simulation"): the
#   virtual node algorithm rebuilds the sculpted mesh, the state is copied exactly,
#   and the head falls while the rest stays on its pedestal.
#
# Outputs in `out_sculpt/`: `frame_*.png` (the block, the sculpture, each frame),
# `surface.pvd` with `surface_*.vtu` (the material surface of every frame, open it in
# ParaView), `volume_epoch*.xdmf` (the simulation mesh with the displacement), and
# `summary.json` (sizes, the sculpt's time, seconds per frame, the cut cells by
# global parent id, the fragments and how far each fell).
#
# ```
# python demos/demo_sculpt.py                    # 499,200 tetrahedra, about 3 GB
# mpirun -n 2 python demos/demo_sculpt.py
# python demos/demo_sculpt.py --quick            # what the tests run
# ```
#
# ## The problem
#
# The sculpted body $\Omega_0 = \{X \in B : \phi(X) \le 0\} \cup P$ (block $B$,
# pedestal $P$) moves by $\rho \ddot u = \nabla \cdot P(F) + \rho g$ with $u = 0$ on
# the pedestal's bottom and no traction on the sculpted surface; after the cut the
# plane's two faces are free too. On the replica mesh every replica is a whole
# element whose forces are weighted by its material volume fraction.

# +
from __future__ import annotations

import hashlib
import json
import resource
import time

from mpi4py import MPI

import numpy as np
from _cli import DemoParser, report_results

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.frames import FrameWriter
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Gravity, Grip, PaperNewmark, Scene, ScheduledCut
from vnode_dolfinx.physics import NeoHookean

# -

# ## Parameters (SI units)

# +
BLOCK = (1.0, 1.0, 1.3)  # m
PEDESTAL_TOP = 0.1  # m: the indelible slab z <= PEDESTAL_TOP
SMOOTH = 0.05  # m: blending width of the smooth union
YOUNG = 2.0e5  # Pa, a soft rubbery solid (the belly sags visibly)
POISSON = 0.3
DENSITY = 1000.0  # kg/m^3
GRAVITY = 9.81  # m/s^2
FRAME = 1.0 / 24.0  # s of simulated time per frame
NECK_POINT = (0.5, 0.53, 0.86)  # m, a point of the cutting plane
NECK_NORMAL = (0.1, 0.0, 1.0)  # slightly slanted
# -

# ## The sculpture's level set
#
# Each part is a signed distance (exact for spheres and capsules, a scaled
# approximation for ellipsoids); a smooth minimum of width `SMOOTH` blends them into
# one closed surface, negative inside.


def smooth_min(a: np.ndarray, b: np.ndarray, k: float = SMOOTH) -> np.ndarray:
    """Polynomial smooth minimum of two level sets ``(n,)`` (blending width ``k``)."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def sphere(X: np.ndarray, centre, radius: float) -> np.ndarray:
    return np.linalg.norm(X - np.asarray(centre), axis=1) - radius


def ellipsoid(X: np.ndarray, centre, radii) -> np.ndarray:
    r = np.asarray(radii, dtype=float)
    return (np.linalg.norm((X - np.asarray(centre)) / r, axis=1) - 1.0) * r.min()


def capsule(X: np.ndarray, a, b, radius: float) -> np.ndarray:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = b - a
    t = np.clip((X - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(X - a - t[:, None] * d, axis=1) - radius


def figure(X: np.ndarray) -> np.ndarray:
    """``(n,)`` level set of the seated figure at rest positions ``X (n, 3)``."""
    parts = [
        ellipsoid(X, (0.5, 0.5, 0.2), (0.42, 0.32, 0.13)),  # crossed legs
        sphere(X, (0.5, 0.43, 0.42), 0.24),  # belly
        ellipsoid(X, (0.5, 0.53, 0.62), (0.24, 0.18, 0.2)),  # chest
        capsule(X, (0.5, 0.53, 0.75), (0.5, 0.53, 0.9), 0.07),  # neck
        sphere(X, (0.5, 0.53, 0.95), 0.14),  # head
        sphere(X, (0.5, 0.53, 1.1), 0.06),  # topknot
        capsule(X, (0.28, 0.53, 0.72), (0.36, 0.3, 0.36), 0.06),  # arms
        capsule(X, (0.72, 0.53, 0.72), (0.64, 0.3, 0.36), 0.06),
    ]
    phi = parts[0]
    for p in parts[1:]:
        phi = smooth_min(phi, p)
    return phi


def in_pedestal(X: np.ndarray) -> np.ndarray:
    """``(n,)`` True for the indelible pedestal's rest positions ``X (n, 3)``."""
    return X[:, 2] <= PEDESTAL_TOP + 1e-9


# ## What the ranks agree on
#
# Everything in the summary is global: counts, the digest of the sorted global ids
# of the cut parent cells, the material volume of each fragment and how far it fell.


def cut_cell_digest(body: CutBody) -> tuple[int, str]:
    """Number and SHA-1 of the sorted global ids of the cut parent cells (collective)."""
    lp, st = body.local, body.state
    mine = lp.cell_gid[((st.mask != 0) | (st.void != 0)) & lp.owned]
    ids = np.sort(np.concatenate(body.comm.allgather(mine))).astype(np.int64)
    return len(ids), hashlib.sha1(ids.tobytes()).hexdigest()


def fragment_motion(scene) -> list[dict]:
    """Material volume and mean vertical displacement of each fragment (collective)."""
    body, sys = scene.body, scene.system
    labels, nfrag = body.fragment_labels()
    n = len(labels)
    vol = body.topology.material_volume[body.cell_replica[:n]]
    uz = (sys.positions - sys.kin.X)[sys.kin.dofs[:n], 2].mean(axis=1)
    v = body.comm.allreduce(np.bincount(labels, weights=vol, minlength=nfrag), op=MPI.SUM)
    m = body.comm.allreduce(np.bincount(labels, weights=vol * uz, minlength=nfrag), op=MPI.SUM)
    return [
        {"volume_m3": float(a), "mean_uz_m": float(b / a) if a > 0 else 0.0} for a, b in zip(v, m)
    ]


def indelible_kept(body: CutBody) -> tuple[int, bool]:
    """Number of indelible parent vertices and whether every one kept a real node."""
    lp, topo = body.local, body.topology
    owned_v = lp.vertex_owner == body.comm.rank
    ind = owned_v & in_pedestal(lp.parent.x)
    count = body.comm.allreduce(int(ind.sum()), op=MPI.SUM)
    ok = body.comm.allreduce(bool((topo.real_of_vertex[ind] >= 0).all()), op=MPI.LAND)
    return count, ok


# ## The run


def main(argv=None) -> dict:
    parser = DemoParser(
        "Sculpt a block, simulate the sculpture, cut it again.",
        out="out_sculpt",
        quick_help="a 3,840-tetrahedron block and two short frames",
    )
    parser.add_argument(
        "--cells",
        type=int,
        nargs=3,
        default=(40, 40, 52),
        quick=(8, 8, 10),
        help="cubes along x, y, z (6 tetrahedra each)",
    )
    parser.add_argument("--frames", type=int, default=2, help="frames; the cut starts frame 2")
    parser.add_argument(
        "--frame-time", type=float, default=FRAME, quick=0.005, help="simulated s per frame"
    )
    parser.add_argument("--png", type=int, default=1, help="render PNG pictures (0: none)")
    args = parser.parse(argv)
    comm = MPI.COMM_WORLD
    wall = {}  # wall seconds (max over ranks); cpu: process time, for a loaded machine

    # the block, on rank 0, distributed by dolfinx
    t0 = time.perf_counter()
    x, cells = box_tetrahedra(tuple(args.cells), BLOCK) if comm.rank == 0 else (None, None)
    body = CutBody.from_arrays(comm, x, cells)
    del x, cells
    wall["block_s"] = time.perf_counter() - t0
    block = body.summary()
    bounds = [[-0.05, -0.05, -0.05], [BLOCK[0] + 0.05, BLOCK[1] + 0.05, BLOCK[2] + 0.05]]
    writer = FrameWriter(args.out, comm, png=bool(args.png), bounds=bounds)
    writer.write(body, 0.0, title=f"the block: {body.local.num_global_cells:,} tetrahedra")

    # figure 10: sculpt (the indelible pedestal given as a mask of the global vertices)
    n_global = body.local.num_global_vertices
    mask = np.zeros(n_global, dtype=bool)
    mine = body.local.vertex_gid[in_pedestal(body.local.parent.x)]
    mask[np.concatenate(comm.allgather(mine))] = True
    comm.barrier()
    t0 = time.perf_counter()
    body.sculpt(figure, indelible=mask)
    wall["sculpt_s"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    sculpted = body.summary()
    n_ind, kept = indelible_kept(body)
    ncut, digest = cut_cell_digest(body)
    writer.write(
        body,
        0.0,
        title=f"sculpted: {sculpted['replicas']:,} replicas, {ncut:,} cut cells",
    )

    # figure 13: the sculpture under gravity, pedestal held; figure 17: a cut at t = FRAME
    material = NeoHookean(E=YOUNG, nu=POISSON, density=DENSITY)
    cut = ScheduledCut(args.frame_time, lambda b: b.cut_plane(NECK_POINT, NECK_NORMAL))
    scene = Scene(
        body,
        material,
        PaperNewmark(cfl=0.5),
        loads=[Gravity((0.0, 0.0, -GRAVITY))],
        grips=[Grip(lambda X: X[:, 2] < 1e-9, 0.0)],
        cuts=[cut],
    )
    sysm = scene.system
    frames, steps = [], 0
    for f in range(1, args.frames + 1):
        t_end = f * args.frame_time
        comm.barrier()
        t0, c0 = time.perf_counter(), time.process_time()
        k = 0
        while sysm.t < t_end * (1 - 1e-12):
            scene.step(min(scene.integrator.suggested_dt(sysm), t_end - sysm.t))
            k += 1
        seconds = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
        cpu = comm.allreduce(time.process_time() - c0, op=MPI.MAX)
        steps += k
        s = body.summary()
        motion = fragment_motion(scene)
        frames.append(
            {
                "frame": f,
                "t_s": sysm.t,
                "steps": k,
                "seconds": seconds,
                "cpu_seconds": cpu,
                "fragments": s["fragments"],
                "replicas": s["replicas"],
                "cut": cut.done and f == 2,
                "fragment_motion": motion,
            }
        )
        title = (
            f"t = {sysm.t * 1e3:.1f} ms: {s['fragments']} fragment(s), "
            f"{s['replicas']:,} replicas, {comm.size} rank(s)"
        )
        writer.write(body, sysm.t, sysm.u, title=title)
    writer.close()

    final = body.summary()
    ncut_final, digest_final = cut_cell_digest(body)
    motion = frames[-1]["fragment_motion"]
    summary = {
        "ranks": comm.size,
        "block_cells": body.local.num_global_cells,
        "block_vertices": block["nodes"],
        "sculpt_seconds": wall["sculpt_s"],
        "block_seconds": wall["block_s"],
        "sculpted": sculpted,
        "sculpted_cut_cells": ncut,
        "sculpted_cut_cells_digest": digest,
        "indelible_vertices": n_ind,
        "indelible_vertices_kept": kept,
        "material_volume_m3": body.material_volume(),
        **final,
        "cut_cells_digest": digest_final,
        "steps": steps,
        "t_end_s": sysm.t,
        "frames": frames,
        "seconds_per_frame": [fr["seconds"] for fr in frames],
        "cpu_seconds_per_frame": [fr["cpu_seconds"] for fr in frames],
        "fragment_volumes_m3": [m["volume_m3"] for m in motion],
        "fragment_mean_uz_m": [m["mean_uz_m"] for m in motion],
        "timings_s": {k: round(v, 4) for k, v in scene.timings.items()},
        "peak_rss_mb_per_rank": [
            round(m / 1024.0, 1)
            for m in comm.allgather(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
        ],
    }
    if comm.rank == 0:
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(json.dumps({k: v for k, v in summary.items() if k != "frames"}))
    report_results(comm, args.out)
    return summary


# After the cut the head (the smaller fragment) falls freely, by about
# $g t^2 / 2$, while the rest of the sculpture sags a little on its held pedestal.

if __name__ == "__main__":
    main()
