"""Re-export of :mod:`vnode_dolfinx._mpi` for the branches still importing it here
(removed at merge: import from ``vnode_dolfinx._mpi``)."""

from vnode_dolfinx._mpi import exchange_rows, exscan, raise_gathered, raise_on_all  # noqa: F401
