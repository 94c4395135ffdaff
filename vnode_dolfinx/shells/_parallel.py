"""Distributed sums and gathers by global dof index (NumPy + mpi4py, both dolfinx stacks).

Shell hinges couple nodes of two triangles that may live on different ranks, so their
contributions are assembled by *global* index: :class:`RowSum` sends each entry to the
owner of its row once (the pattern), then only the values, and sums them into owned
rows (a vector) or into the CSR of the owned rows (a PETSc matrix);
:class:`BlockGather` fetches the values of arbitrary global dof blocks from their
owners. Exchanges keep a fixed order, so the pattern is built once per mesh.
"""

from __future__ import annotations

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import numpy.typing as npt

from vnode_dolfinx._mpi import exchange_rows

__all__ = ["BlockGather", "BlockRowSum", "RowSum", "ownership_ranges"]


class _Exchange:
    """A fixed all-to-all pattern: row ``i`` goes to rank ``dest[i]``; the counts are
    exchanged once, then every :meth:`send` is a single ``Alltoallv`` (received rows
    grouped by source rank, in rank order, as :func:`exchange_rows`)."""

    def __init__(self, comm: MPI.Comm, dest: npt.NDArray[np.integer]):
        self.comm = comm
        dest = np.asarray(dest, dtype=np.int64)
        self.order = np.argsort(dest, kind="stable")
        self.counts = np.bincount(dest, minlength=comm.size).astype(np.int64)
        self.rcounts = np.array(comm.alltoall(self.counts.tolist()), dtype=np.int64)

    def send(self, rows: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        rows = np.asarray(rows, dtype=np.float64)
        q = rows.shape[1]
        send = np.ascontiguousarray(rows[self.order])
        recv = np.empty((int(self.rcounts.sum()), q))
        if self.comm.size == 1:
            recv[:] = send
            return recv
        sd = np.r_[0, np.cumsum(self.counts)[:-1]] * q
        rd = np.r_[0, np.cumsum(self.rcounts)[:-1]] * q
        self.comm.Alltoallv(
            [send, (self.counts * q, sd), MPI.DOUBLE], [recv, (self.rcounts * q, rd), MPI.DOUBLE]
        )
        return recv


def ownership_ranges(comm: MPI.Comm, n_local: int) -> npt.NDArray[np.int64]:
    """``(size + 1,)`` offsets of each rank's contiguous block of a global numbering."""
    sizes = np.array(comm.allgather(int(n_local)), dtype=np.int64)
    return np.r_[0, np.cumsum(sizes)].astype(np.int64)


class RowSum:
    """Sum contributions into the owned rows of a distributed vector.

    (Matrices: :class:`BlockRowSum`.)

    Args:
        comm: communicator.
        ranges: ``(size + 1,)`` scalar ownership offsets (PETSc layout).
        rows: ``(m,)`` global scalar row of each contribution.
    """

    def __init__(self, comm: MPI.Comm, ranges, rows):
        rank = comm.rank
        rows = np.asarray(rows, dtype=np.int64)
        owner = np.searchsorted(ranges, rows, side="right") - 1
        self.local = owner == rank
        dest = owner[~self.local]
        self.n = int(ranges[rank + 1] - ranges[rank])
        self._ex = _Exchange(comm, dest)
        got, _ = exchange_rows(comm, dest, rows[~self.local][:, None])
        self.pos = np.concatenate([rows[self.local], got[:, 0]]) - int(ranges[rank])
        self._all_local = bool(self.local.all()) and comm.size == 1

    def sum(self, values: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Summed values ``(n_owned_rows,)`` (collective)."""
        values = np.asarray(values, dtype=np.float64)
        if self._all_local:  # one rank: no exchange, no masks
            return np.bincount(self.pos, weights=values, minlength=self.n)
        got = self._ex.send(values[~self.local][:, None])
        v = np.concatenate([values[self.local], got[:, 0]])
        return np.bincount(self.pos, weights=v, minlength=self.n)


class BlockGather:
    """Values of global dof blocks, wherever they are owned.

    Args:
        comm: communicator.
        block_ranges: ``(size + 1,)`` block ownership offsets.
        blocks: ``(m,)`` global block ids wanted on this rank.
    """

    def __init__(self, comm: MPI.Comm, block_ranges, blocks):
        self.comm = comm
        blocks = np.asarray(blocks, dtype=np.int64)
        ub, inv = np.unique(blocks, return_inverse=True)
        self.inv = inv.ravel()
        self.num_unique = len(ub)
        owner = np.searchsorted(block_ranges, ub, side="right") - 1
        self.order = np.argsort(owner, kind="stable")
        req, src = exchange_rows(comm, owner, ub[:, None])
        self.req_local = req[:, 0] - int(block_ranges[comm.rank])
        self._ex = _Exchange(comm, src)
        # out[order] = received rows, then out[inv]: one composed index into them
        slot = np.empty(self.num_unique, dtype=np.int64)
        slot[self.order] = np.arange(self.num_unique)
        self._pos = slot[self.inv]
        # one rank: the received rows are owned[req_local[ex.order]]
        self._direct = self.req_local[self._ex.order][self._pos] if comm.size == 1 else None

    def __call__(self, owned: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Gather rows of ``owned`` (``(num_owned_blocks, q)``, this rank's owned
        blocks) for the wanted blocks: ``(m, q)`` (collective)."""
        owned = np.asarray(owned, dtype=np.float64)
        if self._direct is not None:
            return np.take(owned, self._direct, axis=0)
        q = owned.shape[1]
        got = self._ex.send(owned[self.req_local].reshape(-1, q))
        return np.take(got, self._pos, axis=0)


class BlockRowSum:
    """Sum dense ``bs x bs`` blocks into the owned rows of a distributed PETSc AIJ matrix.

    The pattern is built on blocks (``bs^2`` times fewer entries than scalars), then
    expanded to the scalar CSR PETSc stores.

    Args:
        comm: communicator.
        block_ranges: ``(size + 1,)`` block ownership offsets.
        row_blocks, col_blocks: ``(m,)`` global block row and column of each block.
        bs: block size.
    """

    def __init__(self, comm: MPI.Comm, block_ranges, row_blocks, col_blocks, bs: int = 3):
        self.comm, self.bs = comm, bs
        rank = comm.rank
        R = np.asarray(row_blocks, dtype=np.int64)
        C = np.asarray(col_blocks, dtype=np.int64)
        owner = np.searchsorted(block_ranges, R, side="right") - 1
        self.local = owner == rank
        dest = owner[~self.local]
        self._ex = _Exchange(comm, dest)
        got, _ = exchange_rows(comm, dest, np.column_stack([R, C])[~self.local])
        rstart = int(block_ranges[rank])
        nb_rows = int(block_ranges[rank + 1] - block_ranges[rank])
        NB = max(int(block_ranges[-1]), 1)
        r_all = np.concatenate([R[self.local], got[:, 0]]) - rstart
        c_all = np.concatenate([C[self.local], got[:, 1]])
        uk, inv = np.unique(r_all * NB + c_all, return_inverse=True)
        ru, cu = uk // NB, uk % NB
        nb = np.bincount(ru, minlength=nb_rows)
        bstart = np.r_[0, np.cumsum(nb)[:-1]]
        k = np.arange(len(uk)) - bstart[ru]
        i = np.arange(bs)
        # scalar CSR position of entry (i, j) of each unique block
        P = (
            (bs * bs * bstart[ru])[:, None, None]
            + i[None, :, None] * (bs * nb[ru])[:, None, None]
            + (bs * k)[:, None, None]
            + i[None, None, :]
        )
        self.pos = P[inv.ravel()].reshape(-1)
        self.nnz = bs * bs * len(uk)
        self.n = nb_rows * bs
        self.N = int(block_ranges[-1]) * bs
        rows_per = np.repeat(bs * nb, bs)
        self.indptr = np.r_[0, np.cumsum(rows_per)].astype(PETSc.IntType)
        indices = np.empty(self.nnz, dtype=np.int64)
        indices[P.reshape(-1)] = np.broadcast_to(
            (bs * cu)[:, None, None] + i[None, None, :], P.shape
        ).reshape(-1)
        self.indices = indices.astype(PETSc.IntType)
        self.mat = None

    def matrix(self, blocks: npt.ArrayLike) -> PETSc.Mat:
        """The PETSc matrix with these summed ``(m, bs, bs)`` blocks (created once, then
        updated in place; collective)."""
        bs = self.bs
        blocks = np.asarray(blocks, dtype=np.float64).reshape(-1, bs * bs)
        got = self._ex.send(blocks[~self.local])
        v = np.concatenate([blocks[self.local], got]).reshape(-1)
        data = np.bincount(self.pos, weights=v, minlength=self.nnz)
        if self.mat is None:
            self.mat = PETSc.Mat().createAIJ(
                ((self.n, self.N), (self.n, self.N)),
                bsize=bs,
                csr=(self.indptr, self.indices, data),
                comm=self.comm,
            )
        else:
            self.mat.setValuesCSR(self.indptr, self.indices, data)
        self.mat.assemble()
        return self.mat
