"""Small bodies shared by the dynamics tests (kept small: 2 cores)."""

from __future__ import annotations

from mpi4py import MPI

import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.meshes import box_simplices


def make_body(n=(8, 4), upper=(2.0, 1.0)):
    comm = MPI.COMM_WORLD
    x, cells = box_simplices(n, upper=upper)
    return CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )


@pytest.fixture
def body2d():
    return make_body()


@pytest.fixture
def body3d():
    return make_body((3, 2, 2), (1.5, 1.0, 1.0))
