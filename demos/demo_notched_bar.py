# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A notched bar cracking straight through: fracture with propagation bias
#
# This demo emphasizes: fracture that changes the topology by itself (paper section
# 7), on a distributed `CutBody`:
#
# - a bar of tetrahedra with a notch embedded by virtual nodes (no remeshing);
# - a mode I load, given as a prescribed Cauchy stress field whose principal
#   direction is tilted from the bar axis, so that without control the crack would
#   step out of the notch plane;
# - the Rankine condition on the smoothed, biased stress
#   `beta0 sigma + beta1 p p^T`, with `p` the normal of the crack next to a cell
#   (propagation bias), and fracture steps until nothing breaks;
# - a CSV of the crack growth per step, a JSON summary and a PNG of the material
#   surface (the two pieces pulled apart) in `out_notched_bar/`.
#
# ```
# python demos/demo_notched_bar.py                  # writes out_notched_bar/
# mpirun -n 2 python demos/demo_notched_bar.py
# python demos/demo_notched_bar.py --quick          # what the tests run
# ```
#
# ## The criterion
#
# With $\bar\sigma$ the stress after a few passes of volume-weighted averaging over
# face neighbours, a cell with $n$ cuts breaks when the largest eigenvalue of
#
# $$ S = \beta_0 \bar\sigma + \beta_1 p p^T $$
#
# exceeds its tensile threshold $T_{n+1}$; the crack normal is the corresponding
# eigenvector, and the cut is the candidate (corner or quad cut, snapped to the
# crack's embedded nodes) whose normal matches it best. Away from the notch, a
# cell may only break if it extends the crack: the initiation budget is zero.

# +
from __future__ import annotations

import csv

from mpi4py import MPI

import numpy as np
from _fracture import distribute, notch_cut, output_dir, parse_args, write_result

from vnode_dolfinx.bridge.frames import gather_surface, render_surface_png
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.fracture import Fracture, fracture_body_step

# -

# ## Geometry and load (SI units)
#
# A bar $[0, L] \times [0, B] \times [0, B]$; the notch plane $x = x_0$ sits in the
# middle of a layer of cells so that no vertex lies on it; the notch runs from
# $y = 0$ to $y = a$. The load is uniaxial tension $\sigma = s\, d d^T$ with $d$
# tilted by `tilt_deg` from the bar axis.

# +
length = 3.0  # bar length L [m]
width = 1.0  # cross-section B [m]
notch_depth = 0.3  # a [m]
stress = 2.0e6  # s [Pa]
tilt_deg = 20.0  # tilt of the principal direction from the bar axis [deg]
thresholds = (1.0e6, 1.0e7, 1.0e7)  # tensile thresholds of the 1st, 2nd, 3rd cut [Pa]
propagation_bias = 1.0e7  # beta1 [Pa]


def gather_cut_centroids(body):
    """Centroids ``(m, 3)`` of the owned cut cells of all ranks, on rank 0."""
    lp = body.local.parent
    cut = np.flatnonzero((body.state.mask != 0) & body.local.owned)
    parts = body.comm.gather(lp.x[lp.cells[cut]].mean(axis=1), root=0)
    return None if parts is None else np.concatenate(parts)


def plot(path, frame, x0, gap):
    """The material surface, the piece right of the crack moved ``gap`` along x so the
    crack faces show (rank 0)."""
    x = frame.x.copy()
    right = np.unique(frame.faces[frame.fragment != frame.fragment[0]])
    if frame.fragment.max() > frame.fragment.min():
        side = frame.x[frame.faces[frame.fragment == frame.fragment[0]]].mean(axis=(0, 1))[0]
        x[right] += [gap if side < x0 else -gap, 0.0, 0.0]
    moved = type(frame)(x=x, faces=frame.faces, u=frame.u, fragment=frame.fragment)
    return render_surface_png(
        path,
        moved,
        view=(25.0, -70.0),
        title="material surface after fracture (pieces pulled apart)",
    )


# -

# ## The run


# +
def main(argv=None):
    args = parse_args(
        argv,
        "Notched bar cracking in mode I.",
        out="out_notched_bar",
        n=24,
        quick_n=12,
        along="along the bar",
    )
    comm = MPI.COMM_WORLD
    out = output_dir(comm, args.out)
    nx = args.n
    ny = max(nx // 3, 2)
    h = length / nx
    x0 = length / 2 + 0.5 * h
    x, cells = box_tetrahedra((nx, ny, ny), (length, width, width))
    body = distribute(comm, x, cells)
    body.apply_cut(notch_cut, x0, 0, 1, notch_depth)  # plane x = x0, y < a

    lp = body.local.parent
    a = np.deg2rad(tilt_deg)
    d = np.array([np.cos(a), np.sin(a), 0.0])
    sigma = np.tile(stress * np.outer(d, d), (lp.num_cells, 1, 1))
    fracture = Fracture(lp, thresholds, beta1=propagation_bias, initiation_budget=0)

    rows = [dict(step=0, **body.summary())]
    for step in range(1, 4 * nx):
        if fracture_body_step(body, fracture, sigma) is None:
            break  # nothing broke: no rebuild
        rows.append(dict(step=step, **body.summary()))

    cen = gather_cut_centroids(body)
    frame = gather_surface(body)
    summary = body.summary()
    if comm.rank == 0:
        offset = float(np.abs(cen[:, 0] - x0).max() / h)
        with open(out / "growth.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        result = dict(
            ranks=comm.size,
            cells=int(len(cells)),
            steps=len(rows) - 1,
            fragments=summary["fragments"],
            cut_cells=summary["cut_cells"],
            max_offset_in_elements=offset,
        )
        result["png"] = str(plot(out / "fractured_bar.png", frame, x0, 0.3 * width))
        write_result(comm, out, result)
        assert summary["fragments"] == 2, summary
        assert offset <= 1.5, offset  # every cut cell within one layer of the notch
    return summary


if __name__ == "__main__":
    main()
# -
