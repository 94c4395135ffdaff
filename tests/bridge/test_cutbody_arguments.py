"""Cut arguments of a CutBody: compared across ranks as the user gave them (before they
are localised), validated on every rank alike, the body unchanged on error."""

from __future__ import annotations

import re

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


def _error_on_every_rank(comm, call):
    """The message of the CutError ``call()`` raises on this rank (None if none)."""
    try:
        call()
    except CutError as e:
        return str(e)
    return None


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("method", ["cut_level_set", "sculpt"])
def test_a_rank_dependent_level_set_callable_raises_the_same_error_everywhere(
    comm, assert_all, method
):
    body = _body(comm)
    before, state = body.summary(), body.state
    rank = comm.rank
    msg = _error_on_every_rank(
        comm, lambda: getattr(body, method)(lambda p: p[:, 0] - 0.513 + 0.01 * rank)
    )
    msgs = comm.allgather(msg)
    if comm.size == 1:
        assert_all(msg is None, f"a serial callable raised: {msg}")
    else:
        assert_all(msg is not None, "no error on this rank")
        assert_all(len(set(msgs)) == 1, f"the messages differ between ranks: {msgs}")
        assert_all(
            msg is not None and "different values on different ranks at global vertex" in msg,
            f"unclear message: {msg}",
        )
        assert_all(msg is not None and msg.startswith(method), f"method not named: {msg}")
    if comm.size > 1:
        assert_all(body.state is state and body.summary() == before, "body changed")


@pytest.mark.mpi(2, 3)
def test_a_rank_dependent_callable_names_the_global_vertex_where_it_differs(comm, assert_all):
    """Only vertex 62 (global id) gets a rank-dependent value: the error names it."""
    body = _body(comm)
    rank = comm.rank
    target = X[62]

    def phi(p):
        at = np.all(p == target, axis=1)
        return p[:, 0] - 0.513 + np.where(at, 0.01 * rank, 0.0)

    msg = _error_on_every_rank(comm, lambda: body.cut_level_set(phi))
    holders = comm.allreduce(int(np.any(body.local.vertex_gid == 62)))
    if holders > 1:
        assert_all(msg is not None and "at global vertex 62 " in msg, f"message: {msg}")
    else:
        assert_all(msg is None, f"raised with one holder: {msg}")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize(
    "phi, match",
    [
        (lambda p: np.zeros(3), r"cut_level_set: the level set callable must return one value"),
        (lambda p: p[:, 0] / 0.0 * 0.0, "cut_level_set is not finite at global vertex"),
        (lambda p: 1 / 0, "cut_level_set: the level set callable raised ZeroDivisionError"),
    ],
)
def test_bad_level_set_callables_raise_on_every_rank(comm, assert_all, phi, match):
    body = _body(comm)
    before = body.summary()
    with np.errstate(all="ignore"):
        msg = _error_on_every_rank(comm, lambda: body.cut_level_set(phi))
    assert_all(msg is not None and re.search(match, msg) is not None, f"message: {msg}")
    assert_all(body.summary() == before, "body changed")


@pytest.mark.mpi(2, 3)
def test_a_rank_independent_callable_cuts_like_its_nodal_values(comm, assert_all):
    body = _body(comm)
    body.cut_level_set(lambda p: np.sin(3.0 * p[:, 0]) - 0.5 * p[:, 1] - 0.3)
    ref = _serial(lambda s: cut_level_set(s, np.sin(3.0 * X[:, 0]) - 0.5 * X[:, 1] - 0.3))
    got = body.summary()
    assert_all(got == ref, f"{got} != {ref}")
