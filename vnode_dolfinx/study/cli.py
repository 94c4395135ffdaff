"""``vnode-study``: one command line for studies and reports, with a subcommand registry.

Adding a subcommand ``foo`` takes one new module, ``vnode_dolfinx/study/cmd_foo.py``,
that defines three names::

    HELP = "one line shown by vnode-study --help"

    def add_arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--n", type=int, default=8, help="cells per side")

    def run(args: argparse.Namespace) -> int:
        ...  # import dolfinx here, not at module level
        return 0  # the exit code

Modules are discovered by name (``cmd_*``), so ``vnode-study --help`` imports them:
keep their top level light (no dolfinx, no MPI initialisation). Subcommands outside
the package can be added with :func:`register`. Underscores in module names become
dashes in command names (``cmd_crack_growth`` -> ``crack-growth``).
"""

from __future__ import annotations

import argparse
import pkgutil
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from vnode_dolfinx._lazy import module

__all__ = ["Subcommand", "build_parser", "discover", "main", "register"]


@dataclass(frozen=True)
class Subcommand:
    """One ``vnode-study`` subcommand.

    Attributes:
        name: Command name, e.g. ``"info"``.
        help: One-line description.
        add_arguments: Adds the subcommand's options to its parser.
        run: Runs it; returns the process exit code.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


_REGISTRY: dict[str, Subcommand] = {}


def register(cmd: Subcommand) -> Subcommand:
    """Add a subcommand (a later registration of the same name replaces the earlier).

    Args:
        cmd: The subcommand.

    Returns:
        ``cmd``.
    """
    _REGISTRY[cmd.name] = cmd
    return cmd


def discover() -> dict[str, Subcommand]:
    """Import every ``vnode_dolfinx.study.cmd_*`` module and register its subcommand.

    Returns:
        All registered subcommands by name, sorted.
    """
    package = __name__.rpartition(".")[0]
    for info in pkgutil.iter_modules([str(Path(__file__).parent)]):
        if not info.name.startswith("cmd_"):
            continue
        mod = module(f"{package}.{info.name}")
        name = info.name[len("cmd_") :].replace("_", "-")
        if name not in _REGISTRY:
            register(
                Subcommand(
                    name=name,
                    help=getattr(mod, "HELP", (mod.__doc__ or "").strip().split("\n")[0]),
                    add_arguments=getattr(mod, "add_arguments", lambda parser: None),
                    run=mod.run,
                )
            )
    return dict(sorted(_REGISTRY.items()))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with one subparser per registered subcommand.

    Returns:
        The parser; ``args.subcommand`` names the chosen subcommand.
    """
    parser = argparse.ArgumentParser(
        prog="vnode-study",
        description="Studies and reports of vnode_dolfinx (virtual node algorithm for dolfinx).",
    )
    sub = parser.add_subparsers(dest="subcommand", metavar="SUBCOMMAND")
    sub.required = True
    for name, cmd in discover().items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.help)
        cmd.add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``vnode-study``.

    Args:
        argv: Arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        The exit code of the subcommand.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(_REGISTRY[args.subcommand].run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
