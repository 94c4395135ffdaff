"""The package-wide MPI helpers (vnode_dolfinx._mpi): collective errors, rows, scans."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx import _mpi
from vnode_dolfinx.core import CutError


def _outcome(comm, fail_ranks, types=(ValueError,), make=ValueError):
    """Run a collective_errors block that raises ``make`` on ``fail_ranks``.

    Returns (reached the code after the block, the exception or None, the exception
    object raised inside the block on this rank or None).
    """
    inner = make(f"bad cell {10 + comm.rank}") if comm.rank in fail_ranks else None
    try:
        with _mpi.collective_errors(comm, types):
            if inner is not None:
                raise inner
        return True, None, inner
    except Exception as e:
        return False, e, inner


@pytest.mark.mpi(2, 3)
def test_no_error_runs_the_code_after(comm, assert_all):
    after, err, _ = _outcome(comm, set())
    assert_all(after and err is None, f"raised {err!r}")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("which", ["first", "last", "all"])
def test_error_on_some_ranks_raises_on_every_rank(comm, assert_all, which):
    fail = {"first": {0}, "last": {comm.size - 1}, "all": set(range(comm.size))}[which]
    lowest = min(fail)
    after, err, inner = _outcome(comm, fail)
    assert_all(not after and isinstance(err, ValueError), f"got {err!r}")
    text = str(err)
    want = f"bad cell {10 + lowest}" + ("" if comm.size == 1 else f" (on rank {lowest})")
    assert_all(text == want, f"message {text!r}, expected {want!r}")
    if comm.size == 1:
        assert_all(err is inner, "on one rank the exception itself")
    elif inner is not None:
        assert_all(err.__cause__ is inner, "another failing rank chains its own error")
    else:
        assert_all(err.__cause__ is None, f"cause {err.__cause__!r} on a rank that did not fail")


@pytest.mark.mpi(2, 3)
def test_tuple_of_types_keeps_the_lowest_ranks_type(comm, assert_all):
    """Rank 0 raises a CutError, the others a KeyError: all raise CutError."""
    make = (lambda m: CutError(m)) if comm.rank == 0 else (lambda m: KeyError(m))
    after, err, _ = _outcome(comm, set(range(comm.size)), (KeyError, CutError), make)
    assert_all(not after and type(err) is CutError, f"got {err!r}")
    assert_all("bad cell 10" in str(err), str(err))


class _TwoArgError(ValueError):
    def __init__(self, cell: int, why: str):
        super().__init__(f"cell {cell}: {why}")


@pytest.mark.mpi(2, 3)
def test_type_that_takes_no_message_becomes_runtime_error(comm, assert_all):
    inner = _TwoArgError(7, "inverted") if comm.rank == 0 else None
    try:
        with _mpi.collective_errors(comm):
            if inner is not None:
                raise inner
        err = None
    except Exception as e:
        err = e
    if comm.size == 1:
        assert_all(err is inner, repr(err))
    else:
        ok = type(err) is RuntimeError and "_TwoArgError: cell 7: inverted (on rank 0)" in str(err)
        assert_all(ok, repr(err))


def test_other_types_pass_through_without_the_collective():
    """A type not listed is not caught (on one rank: nothing waits for it)."""
    with pytest.raises(KeyError):
        with _mpi.collective_errors(MPI.COMM_SELF, (ValueError,)):
            raise KeyError("k")


@pytest.mark.mpi(2, 3)
def test_raise_on_all_and_raise_gathered(comm, assert_all):
    error = ValueError("edge 3") if comm.rank == comm.size - 1 else None
    try:
        _mpi.raise_on_all(comm, error)
        got = None
    except ValueError as e:
        got = str(e)
    # the failing rank raises its own error, the others name it
    mine = comm.rank == comm.size - 1
    want = "edge 3" if mine else f"edge 3 (on rank {comm.size - 1})"
    assert_all(got == want, repr(got))
    gathered = [None] * comm.size
    _mpi.raise_gathered(comm, None, gathered)  # nothing to raise: returns


@pytest.mark.mpi(2, 3)
def test_exscan_and_exchange_rows(comm, assert_all):
    before, total = _mpi.exscan(comm, comm.rank + 1)
    assert_all(before == comm.rank * (comm.rank + 1) // 2, f"exscan {before}")
    assert_all(total == comm.size * (comm.size + 1) // 2, f"total {total}")
    # every rank sends row (rank, d) to every rank d
    dest = np.arange(comm.size)
    rows = np.column_stack([np.full(comm.size, comm.rank), dest]).astype(np.int64)
    recv, src = _mpi.exchange_rows(comm, dest, rows)
    expected = np.column_stack([np.arange(comm.size), np.full(comm.size, comm.rank)])
    assert_all(np.array_equal(recv, expected), f"received {recv.tolist()}")
    assert_all(np.array_equal(src, np.arange(comm.size)), f"sources {src.tolist()}")


@pytest.mark.mpi(2, 3)
def test_sharing_ranks_of_a_chain(comm, assert_all):
    """Rank r holds the segment (r, r + 1): it shares node r with r - 1, r + 1 with r + 1."""
    cells = np.array([[comm.rank, comm.rank + 1]], dtype=np.int64)
    offsets, ranks = _mpi.sharing_ranks(comm, cells)
    want = [r for r in (comm.rank - 1, comm.rank + 1) if 0 <= r < comm.size]
    assert_all(offsets.tolist() == [0, len(want)], f"offsets {offsets.tolist()}")
    assert_all(sorted(ranks.tolist()) == want, f"ranks {ranks.tolist()}")


def test_merge_rank_lists_keeps_first_order_without_duplicates():
    off, ranks = _mpi.merge_rank_lists(
        0, 2, np.array([0, 2, 2]), np.array([3, 1]), np.array([0, 2, 3]), np.array([1, 0, 2])
    )
    assert off.tolist() == [0, 2, 3]
    assert ranks.tolist() == [3, 1, 2]
