"""Small collective helpers on NumPy arrays (mpi4py), used by the distributed body."""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

__all__ = ["exchange_rows", "exscan", "raise_gathered", "raise_on_all"]


def exchange_rows(
    comm: MPI.Comm, dest: npt.NDArray[np.integer], rows: npt.NDArray
) -> tuple[npt.NDArray, npt.NDArray[np.int32]]:
    """Send row ``i`` of ``rows`` to rank ``dest[i]`` (all-to-all, collective).

    Args:
        comm: communicator.
        dest: ``(n,)`` destination ranks.
        rows: ``(n, m)`` rows of one dtype.

    Returns:
        The received rows ``(r, m)`` (grouped by source rank, in rank order) and their
        source ranks ``(r,)``.
    """
    rows = np.ascontiguousarray(rows)
    m = rows.shape[1]
    order = np.argsort(dest, kind="stable")
    send = np.ascontiguousarray(rows[order])
    counts = np.bincount(np.asarray(dest)[order], minlength=comm.size).astype(np.int64)
    rcounts = np.array(comm.alltoall(counts.tolist()), dtype=np.int64)
    recv = np.empty((int(rcounts.sum()), m), dtype=rows.dtype)
    if comm.size == 1:
        recv[:] = send
    else:
        mpitype = MPI._typedict[rows.dtype.char]
        sdispl = np.r_[0, np.cumsum(counts)[:-1]] * m
        rdispl = np.r_[0, np.cumsum(rcounts)[:-1]] * m
        comm.Alltoallv(
            [send, (counts * m, sdispl), mpitype], [recv, (rcounts * m, rdispl), mpitype]
        )
    src = np.repeat(np.arange(comm.size, dtype=np.int32), rcounts)
    return recv, src


def exscan(comm: MPI.Comm, value: int) -> tuple[int, int]:
    """Exclusive prefix sum and total of one integer per rank."""
    total = comm.allreduce(int(value), op=MPI.SUM)
    before = comm.exscan(int(value), op=MPI.SUM)
    return (0 if comm.rank == 0 or before is None else int(before)), int(total)


def raise_on_all(comm: MPI.Comm, error: Exception | None) -> None:
    """Collective: if any rank has an error, raise the lowest such rank's error, with
    the same type and message, on every rank; otherwise return."""
    raise_gathered(
        comm, error, comm.allgather(None if error is None else (type(error), str(error)))
    )


def raise_gathered(comm: MPI.Comm, error: Exception | None, gathered: list) -> None:
    """:func:`raise_on_all` with the per-rank ``(type, message)`` pairs (None where a rank
    has no error) already gathered, e.g. riding along another allgather."""
    for r, m in enumerate(gathered):
        if m is None:
            continue
        if error is not None and r == comm.rank:
            raise error
        cls, text = m
        if not (isinstance(cls, type) and issubclass(cls, Exception)):
            cls = ValueError
        raise cls(text if comm.size == 1 else f"{text} (on rank {r})")
