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

One convention for every subcommand (and every demo): bad usage prints
``error: ...`` on stderr and exits with status 2 before any work is done; status 1
means a check of the study failed. A subcommand reports bad usage by raising
:class:`UsageError` (from ``run``, before its work starts); an ``--out`` directory or
an ``--output`` file that cannot be written is found by :func:`main` before ``run``
(:func:`check_output_dir`). ``-v`` / ``--log-level`` choose what the logs show
(default WARNING: nothing from the form compiler), through
:func:`vnode_dolfinx._log.configure_logging`.
"""

from __future__ import annotations

import argparse
import logging
import os
import pkgutil
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from vnode_dolfinx._lazy import module
from vnode_dolfinx._log import configure_logging, parse_level, world_rank

__all__ = [
    "UsageError",
    "Subcommand",
    "add_logging_arguments",
    "build_parser",
    "check_output_dir",
    "discover",
    "log_level",
    "main",
    "register",
]


class UsageError(ValueError):
    """Bad usage of a command (an option's value): ``error: ...``, exit status 2."""


def check_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Make sure ``path`` is a directory this process can write into, creating it.

    Every rank may call it (``mkdir`` with ``exist_ok``; each rank probes with its own
    temporary file), so no communication is needed.

    Args:
        path: The output directory.
        option: The option that named it (for the message).

    Returns:
        ``Path(path)``.

    Raises:
        UsageError: ``path`` cannot be created (e.g. it lies under a file, or in
            ``/proc``) or is not writable; the message names the option and path.
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        reason = e.strerror or str(e)
        raise UsageError(f"{option} {out}: not a writable directory ({reason})") from None
    return out


def add_logging_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``-v`` (INFO; ``-vv``: DEBUG, the form compiler's records too) and
    ``--log-level LEVEL`` to ``parser``."""
    g = parser.add_argument_group("logging")
    g.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="show the plugin's INFO logs (-vv: DEBUG, with the form compiler's)",
    )
    g.add_argument(
        "--log-level",
        default=None,
        metavar="LEVEL",
        help="DEBUG, INFO, WARNING (default), ERROR or CRITICAL; overrides -v",
    )


def log_level(args: argparse.Namespace) -> int:
    """The level chosen by :func:`add_logging_arguments`' options.

    Raises:
        UsageError: ``--log-level`` names no level.
    """
    if args.log_level is not None:
        try:
            return parse_level(args.log_level)
        except ValueError as e:
            raise UsageError(f"--log-level: {e}") from None
    return {0: logging.WARNING, 1: logging.INFO}.get(args.verbose, logging.DEBUG)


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
    add_logging_arguments(parser)
    sub = parser.add_subparsers(dest="subcommand", metavar="SUBCOMMAND")
    sub.required = True
    for name, cmd in discover().items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.help)
        cmd.add_arguments(p)
    return parser


def _usage_error(message: str) -> int:
    if world_rank() == 0:
        print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``vnode-study``.

    Args:
        argv: Arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        The exit code of the subcommand; 2 (after ``error: ...`` on stderr) for bad
        usage, found before any work (argparse's own errors exit with 2 as well).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    root = logging.getLogger()
    saved = list(root.handlers), root.level
    try:  # logging as asked for the command's duration (main may be called in-process)
        configure_logging(log_level(args))
        if getattr(args, "out", None) is not None:
            check_output_dir(args.out, "--out")
        if getattr(args, "output", None) is not None:
            check_output_dir(Path(args.output).parent, "--output")
        return int(_REGISTRY[args.subcommand].run(args) or 0)
    except UsageError as e:
        return _usage_error(str(e))
    finally:
        for h in list(root.handlers):
            root.removeHandler(h)
        for h in saved[0]:
            root.addHandler(h)
        root.setLevel(saved[1])


if __name__ == "__main__":  # pragma: no cover
    # run as the package's module, so that the subcommands' UsageError is this one's
    from vnode_dolfinx.study import cli as _cli

    sys.exit(_cli.main())
