# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A block that fractures along its grain (grain control)
#
# This demo emphasizes: heterogeneous anisotropy. Three grain regions are seeded in
# a block and grown over the mesh (`grain_regions`: multi-source growth over face
# adjacency, blended by smoothing), each with its own grain direction, the normal
# of the planes the material prefers to split along. The block is pulled along its
# length by grips on both ends (quasi-static `Scene`). The Rankine condition is
# applied to `sigma + beta2 G`, with `G` the blended grain tensor mapped to the
# deformed body (`F^{-T} g`); one crack may start in each region (per-seed
# initiation budgets), and the cracks follow the grain of the region they run in,
# not the load direction.
#
# ```
# python demos/demo_grain_block.py                 # writes out_grain_block/
# mpirun -n 2 python demos/demo_grain_block.py
# python demos/demo_grain_block.py --quick         # what the tests run
# ```

# +
from __future__ import annotations

from mpi4py import MPI

import numpy as np
from _fracture import (
    distribute,
    output_dir,
    parse_args,
    pull_grips,
    quasi_static_scene,
    write_result,
)

from vnode_dolfinx.bridge.frames import gather_surface, render_surface_png
from vnode_dolfinx.core import ParentMesh
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.fracture import Fracture, SceneFracture, cut_normals, grain_regions

LENGTH, HEIGHT, THICKNESS = 3.0, 1.0, 0.25  # m
YOUNG_MODULUS = 1.0e6  # Pa
POISSON_RATIO = 0.25
TENSILE_THRESHOLD = 2.0e4  # Pa
GRAIN_BIAS = 1.5e4  # Pa, beta2
PULL = 0.008  # m per load step, each end
SEEDS = np.array([[0.5, 0.5, 0.125], [1.5, 0.5, 0.125], [2.5, 0.5, 0.125]])  # m
GRAIN_DEG = np.array([35.0, -10.0, -40.0])  # grain normal angle from the x axis [deg]


# -

# ## Grains
#
# The regions are grown on the whole parent mesh (every rank computes the same field,
# in global cell numbering) and handed to each rank's `Fracture` by global cell id.


# +
def grain_field(x, cells):
    a = np.deg2rad(GRAIN_DEG)
    directions = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    return grain_regions(ParentMesh.from_arrays(x, cells), SEEDS, directions, passes=2)


def main(argv=None):
    args = parse_args(
        argv,
        "A block fracturing along grains.",
        out="out_grain_block",
        n=24,
        quick_n=18,
        along="along the block",
        steps=(40, "maximum load steps"),
    )
    comm = MPI.COMM_WORLD
    out = output_dir(comm, args.out)
    n = args.n
    x, cells = box_tetrahedra((n, n // 3, 1), (LENGTH, HEIGHT, THICKNESS))
    field = grain_field(x, cells)
    body = distribute(comm, x, cells)
    gid = body.local.cell_gid
    h = LENGTH / n
    fracture = SceneFracture(
        Fracture(
            body.local.parent,
            (TENSILE_THRESHOLD, 1e12, 1e12),
            beta2=GRAIN_BIAS,
            grain=field.tensor[gid],
            seeds=SEEDS,
            seed_radii=0.75 * h,
            seed_budget=1,
            initiation_budget=None,
            min_quality=0.6,
        )
    )
    grips = pull_grips(LENGTH, PULL)
    scene = quasi_static_scene(body, YOUNG_MODULUS, POISSON_RATIO, fracture, grips)
    for _ in range(args.steps):
        scene.step()
        if body.summary()["fragments"] >= 2:
            break
    # how well the cracks follow their region's grain: |n_cut . g| per cut, by region
    cut, nrm = cut_normals(body.state)
    mine = body.local.owned[cut] & (field.strength[gid[cut]] > 0.99)
    reg = field.region[gid[cut[mine]]]
    align = np.abs(np.einsum("ij,ij->i", nrm[mine], field.direction[gid[cut[mine]]]))
    parts = comm.allgather((reg, align))
    reg = np.concatenate([p[0] for p in parts])
    align = np.concatenate([p[1] for p in parts])
    per_region = {
        int(r): dict(
            cuts=int((reg == r).sum()), min_alignment=float(align[reg == r].min(initial=1.0))
        )
        for r in range(len(SEEDS))
    }
    frame = gather_surface(body, scene.system.u, scale=5.0)
    summary = body.summary()
    result = dict(
        ranks=comm.size,
        load_steps=scene.system.step_count,
        initiations=fracture.fracture.region_used.tolist(),
        per_region=per_region,
        **summary,
    )
    if comm.rank == 0:
        png = render_surface_png(
            out / "grain_block.png",
            frame,
            view=(70.0, -90.0),
            title=f"grains at {GRAIN_DEG.tolist()} deg: "
            f"{summary['fragments']} pieces (displacement x5)",
        )
        result["png"] = str(png)
    write_result(comm, out, result)
    assert summary["fragments"] >= 2, summary
    assert all(v["min_alignment"] >= 0.6 for v in per_region.values()), per_region
    return result


if __name__ == "__main__":
    main()
# -

# Each region's crack runs across the block at its own grain angle
# (`per_region[...]["min_alignment"]`, the smallest `|n_cut . g|` inside a region,
# stays above the quality threshold 0.6). The crack that first runs through the block
# unloads it (each piece is then held by one grip only); the others remain partial
# cracks, slanted at their own grain angles although the block is pulled straight.
