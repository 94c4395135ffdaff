"""vnode_dolfinx: the virtual node algorithm (Molino, Bao, Fedkiw 2004) for dolfinx.

The package is split into rooms that only depend "downstream":

- :mod:`vnode_dolfinx.core`: the virtual node algorithm, pure NumPy/SciPy.
- :mod:`vnode_dolfinx.bridge`: hand-off of a cut topology to dolfinx.
- :mod:`vnode_dolfinx.physics`: constitutive models and integrators.
- :mod:`vnode_dolfinx.collisions`: collisions of the embedded material surface.

Importing the package imports none of dolfinx, PETSc or MPI; the rooms that need
them import them themselves.

:func:`configure_logging` is for applications (demos, ``vnode-study``, scripts): it
shows the package's log records of a chosen level on rank 0, and the form compiler's
only at DEBUG; the library itself never configures logging.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from ._log import configure_logging

try:
    __version__ = version("vnode_dolfinx")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = ["__version__", "configure_logging"]
