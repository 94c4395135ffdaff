"""Collective helpers on NumPy arrays (mpi4py and NumPy only), for the whole package.

Tier 0 of the architecture (docs/architecture.md): every module of ``vnode_dolfinx``
may import it; it imports nothing of the package.

- :func:`collective_errors`: a ``with`` block whose errors are raised on every rank.
- :func:`raise_on_all`, :func:`raise_gathered`: the same by hand, with the error
  already caught (or its description gathered along another collective).
- :func:`exchange_rows`, :func:`exscan`: all-to-all of array rows, exclusive scan.
- :func:`sharing_ranks`, :func:`merge_rank_lists`, :func:`symmetric_ghost_ranks`: the
  rendezvous that finds which ranks share a node, and per-cell rank lists (used by the
  partitioner of :func:`vnode_dolfinx._compat.keep_in_place_partitioner`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from mpi4py import MPI

import numpy as np
import numpy.typing as npt

__all__ = [
    "collective_errors",
    "exchange_rows",
    "exscan",
    "merge_rank_lists",
    "raise_gathered",
    "raise_on_all",
    "sharing_ranks",
    "symmetric_ghost_ranks",
]


# --------------------------------------------------------------------------------------
# Errors raised on every rank alike
# --------------------------------------------------------------------------------------


@contextlib.contextmanager
def collective_errors(
    comm: MPI.Comm,
    types: type[BaseException] | tuple[type[BaseException], ...] = (ValueError,),
) -> Iterator[None]:
    """Run a block on every rank; if it raises one of ``types`` on any rank, raise on all.

    Collective: every rank of ``comm`` must enter and leave the block (the exit is one
    ``allgather``). If the block raised an exception of ``types`` on some ranks, every
    rank raises the same error: the type of the lowest failing rank's exception, with
    its message followed by ``(on rank r)`` (on one rank: the exception itself). A rank
    whose own block failed chains its exception as the ``__cause__``. Code after the
    ``with`` block runs only if no rank failed::

        with collective_errors(comm, (ValueError, CutError)):
            cells = validate(cells)       # may raise on some ranks only
        build(cells)                      # every rank got here, or every rank raised

    An exception not in ``types`` passes through on its rank only, without the
    collective exit (the other ranks wait in it): list every type the block is meant
    to raise. A type whose constructor does not take one message string is raised as
    :class:`RuntimeError` with the type's name and the message.

    Args:
        comm: Communicator.
        types: Exception type, or tuple of them, to make collective (default
            ``ValueError``).
    """
    error = None
    try:
        yield
    except types as e:
        error = e
    gathered = comm.allgather(None if error is None else (type(error), str(error)))
    exc = _gathered_error(comm, gathered, error if comm.size == 1 else None)
    if exc is None:
        return
    if exc is error:
        raise error
    raise exc from error


def raise_on_all(comm: MPI.Comm, error: BaseException | None) -> None:
    """Collective: if any rank has an error, raise the lowest such rank's error on every
    rank; otherwise return.

    The lowest failing rank raises ``error`` itself, the other ranks an error of its
    type with its message and ``(on rank r)`` (:func:`collective_errors` instead raises
    the same message on every rank).

    Args:
        comm: Communicator.
        error: This rank's error, or None.
    """
    raise_gathered(
        comm, error, comm.allgather(None if error is None else (type(error), str(error)))
    )


def raise_gathered(comm: MPI.Comm, error: BaseException | None, gathered: list) -> None:
    """:func:`raise_on_all` with the per-rank ``(type, message)`` pairs (None where a rank
    has no error) already gathered, e.g. riding along another allgather.

    Args:
        comm: Communicator.
        error: This rank's error, or None.
        gathered: ``(comm.size,)`` list, entry ``r`` None or rank ``r``'s
            ``(type(error), str(error))``.
    """
    exc = _gathered_error(comm, gathered, error)
    if exc is None:
        return
    if exc is error:
        raise error
    raise exc from error


def _gathered_error(
    comm: MPI.Comm, gathered: list, own: BaseException | None
) -> BaseException | None:
    """The error to raise for the gathered ``(type, message)`` pairs, or None.

    ``own`` (this rank's error) is returned as it is if this rank is the lowest failing
    one; otherwise a new exception of the lowest failing rank's type and message.
    """
    for r, m in enumerate(gathered):
        if m is None:
            continue
        if own is not None and r == comm.rank:
            return own
        cls, text = m
        if not (isinstance(cls, type) and issubclass(cls, Exception)):
            cls = ValueError
        message = text if comm.size == 1 else f"{text} (on rank {r})"
        try:
            return cls(message)
        except Exception:  # a constructor that needs more than a message
            return RuntimeError(f"{cls.__name__}: {message}")
    return None


# --------------------------------------------------------------------------------------
# Rows and counts
# --------------------------------------------------------------------------------------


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
    """Exclusive prefix sum and total of one integer per rank (collective).

    Returns:
        ``(sum of value over the lower ranks, sum over all ranks)``.
    """
    total = comm.allreduce(int(value), op=MPI.SUM)
    before = comm.exscan(int(value), op=MPI.SUM)
    return (0 if comm.rank == 0 or before is None else int(before)), int(total)


# --------------------------------------------------------------------------------------
# Which ranks share a node: a rendezvous, and per-cell rank lists (CSR)
# --------------------------------------------------------------------------------------


def sharing_ranks(
    comm: MPI.Comm, cells: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32]]:
    """Other ranks whose cells use a node of each local cell (collective rendezvous).

    Node ``n`` meets at rank ``n * size // num_nodes``, which sends every rank that
    uses it the other ranks that do.

    Args:
        comm: Communicator.
        cells: Shape ``(num_local_cells, nodes_per_cell)``, global node indices.

    Returns:
        CSR ``(offsets (num_local_cells + 1,), ranks)``, each cell's ranks sorted and
        without this rank.
    """
    rank, size = comm.rank, comm.size
    used = np.unique(cells)
    num_nodes = comm.allreduce(int(used[-1]) + 1 if used.size else 0, op=MPI.MAX)
    post = (used * size) // max(num_nodes, 1)
    received = comm.alltoall([used[post == r] for r in range(size)])
    src = np.concatenate([np.full(len(a), r, dtype=np.int32) for r, a in enumerate(received)])
    nodes = np.concatenate(received) if received else np.empty(0, dtype=np.int64)
    order = np.lexsort((src, nodes))
    nodes, src = nodes[order], src[order]
    # For every entry (node, rank r) of a shared node, the other ranks holding it,
    # sent back to r as (node, other rank) pairs.
    nodes = np.append(nodes, -1)  # sentinel: the last group ends before it
    src = np.append(src, -1)
    starts = np.flatnonzero(np.r_[True, nodes[1:] != nodes[:-1]])
    counts = np.diff(starts)
    starts = starts[:-1]
    group = np.repeat(np.arange(len(starts)), counts)
    cnt = counts[group]
    sel = np.flatnonzero(cnt > 1)
    i_idx = np.repeat(sel, cnt[sel])
    block = np.repeat(np.cumsum(cnt[sel]) - cnt[sel], cnt[sel])
    j_idx = starts[group[i_idx]] + (np.arange(len(i_idx)) - block)
    keep = i_idx != j_idx
    i_idx, j_idx = i_idx[keep], j_idx[keep]
    dest = src[i_idx]
    payload = np.column_stack([nodes[i_idx], src[j_idx].astype(np.int64)])
    order = np.argsort(dest, kind="stable")
    split = np.searchsorted(dest[order], np.arange(size + 1))
    replies = [payload[order[split[r] : split[r + 1]]] for r in range(size)]
    back = comm.alltoall(replies)
    pairs = np.concatenate(back) if back else np.empty((0, 2), dtype=np.int64)
    pairs = np.unique(pairs, axis=0)  # (node, other rank)
    # Cells: union over their nodes.
    num_cells, npc = cells.shape
    flat = cells.ravel()
    pos = np.searchsorted(pairs[:, 0], flat, side="left")
    end = np.searchsorted(pairs[:, 0], flat, side="right")
    reps = end - pos
    cell_of = np.repeat(np.repeat(np.arange(num_cells), npc), reps)
    idx = np.repeat(pos - (np.cumsum(reps) - reps), reps) + np.arange(reps.sum())
    cr = (
        np.unique(np.column_stack([cell_of, pairs[idx, 1]]), axis=0)
        if reps.sum()
        else (np.empty((0, 2), dtype=np.int64))
    )
    cr = cr[cr[:, 1] != rank]
    offsets = np.zeros(num_cells + 1, dtype=np.int64)
    np.add.at(offsets, cr[:, 0] + 1, 1)
    return np.cumsum(offsets), cr[:, 1].astype(np.int32)


def merge_rank_lists(
    rank: int,
    num_cells: int,
    off_a: npt.NDArray[np.integer] | None,
    ranks_a: npt.NDArray[np.integer] | None,
    off_b: npt.NDArray[np.integer],
    ranks_b: npt.NDArray[np.integer],
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32]]:
    """Per-cell union of two CSR rank lists (first list's order kept, no duplicates).

    Args:
        rank: This rank, left out of the result.
        num_cells: Number of cells of both lists.
        off_a, ranks_a: First list, ``(num_cells + 1,)`` offsets and ranks (or None).
        off_b, ranks_b: Second list.

    Returns:
        CSR ``(offsets (num_cells + 1,), ranks)``.
    """
    pieces = []
    for k, (off, rk) in enumerate(((off_a, ranks_a), (off_b, ranks_b))):
        if off is None or rk is None:
            continue
        off = np.asarray(off, dtype=np.int64)
        rk = np.asarray(rk, dtype=np.int64)[off[0] : off[-1]]
        cell = np.repeat(np.arange(num_cells), np.diff(off))
        pieces.append(np.column_stack([cell, np.full(len(rk), k), np.arange(len(rk)), rk]))
    if not pieces:
        return np.zeros(num_cells + 1, dtype=np.int64), np.empty(0, dtype=np.int32)
    allr = np.concatenate(pieces)
    allr = allr[allr[:, 3] != rank]
    allr = allr[np.lexsort((allr[:, 2], allr[:, 1], allr[:, 0]))]
    _, first = np.unique(allr[:, [0, 3]], axis=0, return_index=True)
    allr = allr[np.sort(first)]
    offsets = np.zeros(num_cells + 1, dtype=np.int64)
    np.add.at(offsets, allr[:, 0] + 1, 1)
    return np.cumsum(offsets), allr[:, 3].astype(np.int32)


def symmetric_ghost_ranks(
    comm: MPI.Comm,
    num_cells: int,
    ghost_offsets: npt.NDArray[np.integer] | None,
    ghost_ranks: npt.NDArray[np.integer] | None,
) -> tuple[npt.NDArray[np.int64] | None, npt.NDArray[np.int32] | None]:
    """Make the rank-to-rank ghost pattern symmetric (collective).

    For every pair where rank a sends ghost cells to rank b but b sends none to a, b
    also sends its first cell to a as a ghost (dolfinx 0.5.2 was seen to hang in
    ``graph::build::compute_ghost_indices`` under ``mpirun -n 3`` otherwise).

    Args:
        comm: Communicator.
        num_cells: Number of local cells.
        ghost_offsets, ghost_ranks: CSR ghost ranks per local cell (or None).

    Returns:
        The CSR lists with the missing ranks added to the first cell (unchanged if none
        is missing or this rank has no cells).
    """
    if ghost_offsets is None or ghost_ranks is None:
        sends: set[int] = set()
    else:
        ghost_offsets = np.asarray(ghost_offsets, dtype=np.int64)
        ghost_ranks = np.asarray(ghost_ranks, dtype=np.int32)
        sends = set(np.unique(ghost_ranks[ghost_offsets[0] : ghost_offsets[-1]]).tolist())
    everyone = comm.allgather(sends)
    missing = sorted(
        a
        for a, targets in enumerate(everyone)
        if comm.rank in targets and a not in sends and a != comm.rank
    )
    if not missing:
        return ghost_offsets, ghost_ranks
    if num_cells == 0:
        return ghost_offsets, ghost_ranks  # nothing to send (no cells on this rank)
    if ghost_offsets is None or ghost_ranks is None:
        ghost_offsets = np.zeros(num_cells + 1, dtype=np.int64)
        ghost_ranks = np.empty(0, dtype=np.int32)
    first = ghost_ranks[ghost_offsets[0] : ghost_offsets[1]]
    rest = ghost_ranks[ghost_offsets[1] : ghost_offsets[-1]]
    new_ranks = np.concatenate([first, np.asarray(missing, dtype=np.int32), rest])
    new_offsets = ghost_offsets - ghost_offsets[0]
    new_offsets[1:] += len(missing)
    return new_offsets, new_ranks
