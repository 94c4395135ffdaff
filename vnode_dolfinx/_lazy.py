"""The one place where vnode_dolfinx imports at call time (tier 0, standard library only).

Everything else imports at module level (``scripts/check_architecture.py`` checks it).
Two kinds of deferred imports go through here:

- optional third-party parts (gmsh, meshio, matplotlib, h5py, ipctk): :func:`optional`
  imports one on first use and says what needs it when it is missing;
  :func:`available` asks whether it is installed without importing it;
- the names a package exposes without importing its heavy modules (dolfinx, PETSc)
  until they are used: :func:`lazy_attributes` makes the module ``__getattr__`` and
  ``__dir__`` of PEP 562 from a table ``name -> module``; :func:`module` imports one
  module of the package by name (the study command line finds its subcommands so).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable, Iterable, Mapping
from types import ModuleType

__all__ = ["available", "lazy_attributes", "module", "optional"]


def optional(name: str, *, needed_for: str = "", install: str = "") -> ModuleType:
    """Import the optional third-party module ``name`` (e.g. ``"meshio"``, ``"gmsh"``,
    ``"matplotlib.pyplot"``) on first use.

    Args:
        name: Dotted module name.
        needed_for: What needs it, for the error message (e.g. ``"write_surface"``).
        install: How to install it, for the error message (e.g.
            ``"apt-get install python3-meshio"``).

    Returns:
        The module.

    Raises:
        ImportError: naming the module, what needs it and how to install it.
    """
    try:
        return importlib.import_module(name)
    except ImportError as e:
        what = f" (needed for {needed_for})" if needed_for else ""
        how = f"; install it with {install}" if install else ""
        raise ImportError(f"the optional package {name!r} is not available{what}{how}") from e


def available(name: str) -> bool:
    """Whether the module ``name`` can be imported (without importing it if it is not
    loaded yet; a dotted name imports its parent packages)."""
    if name in sys.modules:
        return True
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def module(name: str) -> ModuleType:
    """Import the module ``name`` (absolute dotted name) now.

    Args:
        name: For example ``"vnode_dolfinx.study.cmd_sif"``.

    Returns:
        The module.
    """
    return importlib.import_module(name)


def lazy_attributes(
    package: str, names: Mapping[str, str], submodules: Iterable[str] = ()
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """PEP 562 ``__getattr__`` and ``__dir__`` for a package whose names load on use.

    Use in a package ``__init__``::

        __getattr__, __dir__ = lazy_attributes(
            __name__, {"CutBody": "vnode_dolfinx.bridge.cutbody"}
        )

    The first access of ``package.CutBody`` imports ``vnode_dolfinx.bridge.cutbody``
    and caches ``CutBody`` in the package's namespace; names the table does not hold
    raise :class:`AttributeError` as usual.

    Args:
        package: ``__name__`` of the package.
        names: Attribute name -> absolute name of the module (or package) that
            defines or re-exports it.
        submodules: Names of submodules of ``package`` that load on first access too.

    Returns:
        ``(__getattr__, __dir__)`` for the package's module namespace.
    """
    table = dict(names)
    subs = frozenset(submodules)

    def __getattr__(name: str) -> object:
        if name in table:
            value = getattr(importlib.import_module(table[name]), name)
        elif name in subs:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(table) | subs)

    return __getattr__, __dir__
