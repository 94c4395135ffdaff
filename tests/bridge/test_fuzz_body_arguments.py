"""Random malformed arguments to a CutBody's cut methods: refused on every rank alike
(the same error type and message), naming the argument, the body unchanged."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.study import fuzz, fuzz_args

CASES = 60


@pytest.fixture(scope="module")
def body():
    comm = MPI.COMM_WORLD
    x, cells = fuzz.body_arrays("tet", 0)
    b = CutBody.from_arrays(comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None)
    b.cut_plane([0.5, 0.5, 0.5], [1.0, 0.2, 0.2])
    return b


@pytest.mark.mpi(2, 3)
def test_random_malformed_body_arguments_are_refused_on_every_rank(comm, assert_all, body):
    failures = []
    for case in fuzz_args.body_cases(0, body, fuzz.fuzz_mesh("tet"), CASES):
        failure, raised = fuzz_args.refusal(case, body)
        if failure is not None:
            failures.append(failure)
        if len(set(comm.allgather(raised))) > 1:
            failures.append(f"{case.label()}: the ranks raised different errors")
    assert_all(not failures, "\n".join(failures[:5]))


@pytest.mark.mpi(2, 3)
def test_non_callable_cut_and_a_bad_plane_on_another_rank_are_refused(comm, assert_all, body):
    before = body.summary()
    with pytest.raises(TypeError, match="apply_cut: fn must be a callable, got str"):
        body.apply_cut("cut_plane")
    parent = fuzz.fuzz_mesh("tet")
    last = parent.num_cells - 1
    pts = parent.x[parent.cells[[0, last]]].mean(axis=1)
    pts[1, 2] = np.nan  # the last cell's point; the first cell's plane is valid
    with pytest.raises(ValueError, match=f"cut_cells: cell {last}: plane point and normal"):
        body.cut_cells([0, last], pts, [[1.0, 0.0, 0.0]] * 2)
    assert_all(body.summary() == before, "the body changed")
