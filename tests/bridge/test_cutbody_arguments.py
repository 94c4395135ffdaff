"""Cut arguments of a CutBody: compared across ranks as the user gave them (before they
are localised), validated on every rank alike, the body unchanged on error."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.core import CutError, CutState, ParentMesh, build_topology, cut_level_set, sculpt
from vnode_dolfinx.core.meshgen import box_tetrahedra

X, CELLS = box_tetrahedra(4)
PHI = X[:, 0] - 0.513  # one value per global parent vertex


def _body(comm):
    root = comm.rank == 0
    return CutBody.from_arrays(comm, X if root else None, CELLS if root else None)


def _serial(cut):
    return build_topology(cut(CutState.empty(ParentMesh.from_arrays(X, CELLS)))).summary()


def _as_given_by(rank, values, dtype):
    """Rank 0 passes a Python list, the others an array of ``dtype``: the same values."""
    return list(values.tolist()) if rank == 0 else np.asarray(values, dtype=dtype)


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize(
    "body_cut, core_cut",
    [
        (
            lambda b, r: b.cut_level_set(_as_given_by(r, PHI, np.float64)),
            lambda s: cut_level_set(s, PHI),
        ),
        (lambda b, r: b.sculpt(_as_given_by(r, PHI, np.float64)), lambda s: sculpt(s, PHI)),
        (
            lambda b, r: b.sculpt(
                lambda p: p[:, 0] - 0.513, indelible=_as_given_by(r, np.array([62, 124]), np.int32)
            ),
            lambda s: sculpt(s, PHI, indelible=[62, 124]),
        ),
        (
            lambda b, r: b.sculpt(PHI, indelible=np.isin(np.arange(len(X)), [62, 124])),
            lambda s: sculpt(s, PHI, indelible=[62, 124]),
        ),
    ],
)
def test_nodal_level_sets_and_indelible_ids_give_the_serial_body(
    comm, assert_all, body_cut, core_cut
):
    body = _body(comm)
    body_cut(body, comm.rank)
    got, ref = body.summary(), _serial(core_cut)
    assert_all(got == ref, f"{got} != {ref}")


@pytest.mark.mpi(2, 3)
def test_nodal_values_that_differ_between_ranks_raise_everywhere(comm, assert_all):
    body = _body(comm)
    before = body.summary()
    phi = PHI + 0.01 * comm.rank
    if comm.size > 1:
        with pytest.raises(CutError, match="arguments differ between ranks"):
            body.cut_level_set(phi)
    assert_all(body.summary() == before, "state changed")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize(
    "indelible, match",
    [
        ([10**6, -3], r"indelible node 1000000 out of range \[0, 125\)"),
        ([-3], r"indelible node -3 out of range"),
        ([2.5], "indelible must hold integer ids, got 2.5"),
        (np.ones(7, dtype=bool), r"indelible mask needs one flag per global parent vertex"),
    ],
)
def test_bad_indelible_ids_raise_on_every_rank_and_keep_the_body(
    comm, assert_all, indelible, match
):
    body = _body(comm)
    before, mesh_before = body.summary(), body.mesh
    with pytest.raises(CutError, match=match):
        body.sculpt(lambda p: p[:, 0] - 0.4, indelible=indelible)
    assert_all(body.summary() == before and body.mesh is mesh_before, "body changed")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize(
    "phi, match",
    [
        (PHI + 1j, "phi must hold real numbers"),
        (np.zeros((len(X) // 5, 5)), r"one value per global parent vertex \(125,\)"),
        (np.full(len(X), np.nan), "phi is not finite at node 0"),
    ],
)
def test_bad_level_set_values_raise_on_every_rank(comm, assert_all, phi, match):
    body = _body(comm)
    before = body.summary()
    with pytest.raises(CutError, match=match):
        body.cut_level_set(phi)
    with pytest.raises(CutError, match=match):
        body.sculpt(phi)
    assert_all(body.summary() == before, "body changed")


@pytest.mark.mpi(2, 3)
def test_sculpting_everything_away_is_a_clear_error_and_keeps_the_body(comm, assert_all):
    body = _body(comm)
    body.cut_plane([0.5, 0.5, 0.5], [1.0, 0.1, 0.0])
    before, mesh_before, epoch = body.summary(), body.mesh, body.epoch
    state, topo = body.state, body.topology
    with pytest.raises(CutError, match="removes all the material of the body"):
        body.sculpt(lambda p: np.ones(len(p)))
    assert_all(
        body.state is state and body.topology is topo and body.mesh is mesh_before,
        "state, topology or mesh changed",
    )
    assert_all(body.epoch == epoch and body.summary() == before, "body changed")
    # the body still works: sculpting part of it away
    body.sculpt(lambda p: p[:, 0] - 0.75)
    assert_all(body.summary()["replicas"] > 0, "nothing left")


@pytest.mark.mpi(2, 3)
def test_wrong_argument_types_raise_on_every_rank(comm, assert_all):
    body = _body(comm)
    before = body.summary()
    with pytest.raises(TypeError, match="blade must be a Blade"):
        body.cut_blade(np.zeros((3, 3)))
    with pytest.raises(CutError, match="cells must hold integer ids, got 3.5"):
        body.cut_cells([3.5], [[0.5, 0.5, 0.5]], [[1.0, 0.0, 0.0]])
    with pytest.raises(CutError, match="booleans"):
        body.cut_cells([True], [[0.5, 0.5, 0.5]], [[1.0, 0.0, 0.0]])
    assert_all(body.summary() == before, "body changed")
