"""``vnode-study info``: versions of the stack, as JSON."""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import sys
import typing
from importlib.metadata import version

from vnode_dolfinx._lazy import module, optional

__all__ = ["HELP", "add_arguments", "collect", "run", "stack_name"]

HELP = "print the versions of Python, dolfinx, PETSc, MPI and friends as JSON"

_MODULES = ("numpy", "scipy", "ufl", "basix", "ffcx", "meshio", "gmsh", "matplotlib")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--indent", type=int, default=2, help="JSON indentation (default 2)")


def _version(name: str) -> str | None:
    try:
        mod = optional(name)
    except Exception:
        return None
    for attr in ("__version__", "version", "__VERSION__"):
        v = getattr(mod, attr, None)
        if isinstance(v, str):
            return v
    try:
        return version(name)
    except Exception:
        return "unknown"


def collect() -> dict[str, typing.Any]:
    """Versions and stack facts of this process.

    Returns:
        A JSON-serialisable dict; a package that does not import is ``null``.
    """
    info: dict[str, typing.Any] = {
        "vnode_dolfinx": _version("vnode_dolfinx"),
        "python": sys.version.split()[0],
        "executable": sys.executable,
        "platform": platform.platform(),
    }
    try:
        MPI = optional("mpi4py.MPI")
        info["mpi4py"] = _version("mpi4py")
        info["mpi_library"] = MPI.Get_library_version().strip("\x00 \n").splitlines()[0]
        info["mpi_size"] = MPI.COMM_WORLD.size
    except Exception:
        info["mpi4py"] = None
    try:
        PETSc = optional("petsc4py.PETSc")
        info["petsc4py"] = _version("petsc4py")
        info["petsc"] = ".".join(str(v) for v in PETSc.Sys.getVersion())
        info["petsc_scalar"] = str(PETSc.ScalarType.__name__)
    except Exception:
        info["petsc4py"] = None
    info["dolfinx"] = _version("dolfinx")
    for name in _MODULES:
        info[name] = _version(name)
    if info["dolfinx"] is not None:
        compat = module("vnode_dolfinx._compat")
        info["dolfinx_version_parsed"] = ".".join(map(str, compat.DOLFINX_VERSION))
    info["stack"] = stack_name()
    return info


def stack_name() -> str | None:
    """Where dolfinx comes from.

    Returns:
        ``"debian"`` (apt, under ``/usr/lib``), ``"pypi"`` (the ``dolfinx-solver-real``
        wheel), ``"other"`` (conda, docker, source build) or ``None`` (no dolfinx).
    """
    spec = importlib.util.find_spec("dolfinx")
    if spec is None or spec.origin is None:
        return None
    if spec.origin.startswith("/usr/lib/"):
        return "debian"
    try:
        version("dolfinx-solver-real")
        return "pypi"
    except Exception:
        return "other"


def run(args: argparse.Namespace) -> int:
    info = collect()
    comm_rank = 0
    try:
        comm_rank = optional("mpi4py.MPI").COMM_WORLD.rank
    except Exception:
        pass
    if comm_rank == 0:
        print(json.dumps(info, indent=args.indent))
    return 0
