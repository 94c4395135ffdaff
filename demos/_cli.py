"""The command line every demo shares (not a demo itself: the tests glob ``demo_*.py``).

Every demo takes ``--quick`` (the shortest meaningful run, what the tests use),
``--out DIR`` (where all its files go), ``-v`` / ``--log-level LEVEL`` (default
WARNING: nothing from the form compiler) and options of its own.

One rule for ``--quick`` and the other options: **an option given on the command line
wins over ``--quick``'s default for it** (``--quick --n 8`` is the quick run with 8
cells). An option with a quick value is declared with ``quick=`` (a value, or a
function of the parsed options for a value that depends on another option)::

    parser = DemoParser("A crack in a shell.", out="out_shell_crack")
    parser.add_argument("--n", type=int, default=7, quick=4, help="sphere frequency")
    args = parser.parse(argv)

Bad usage (an unknown option, an unwritable ``--out``, e.g. ``/proc/x`` or a path under
a file) prints ``error: ...`` on stderr and exits with status 2 before any work, on
every rank alike (the convention of ``vnode-study``). :func:`report_results` prints
where the results are, at the end of a run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vnode_dolfinx import configure_logging
from vnode_dolfinx.study.cli import UsageError, add_logging_arguments, check_output_dir, log_level

__all__ = ["DemoParser", "report_results"]


class _NotGiven:
    """Default of an option with a quick value: tells "not on the command line"."""

    def __repr__(self) -> str:
        return "<not given>"


_NOT_GIVEN = _NotGiven()


class DemoParser(argparse.ArgumentParser):
    """The demos' parser: ``--out``, ``--quick``, ``-v``, ``--log-level`` and the demo's
    own options; :meth:`parse` applies the ``--quick`` rule, checks ``--out`` and sets
    up logging.

    Args:
        description: What the demo shows (one line).
        out: Default output directory.
        quick_help: Help of ``--quick`` (what the quick run is).
    """

    def __init__(self, description: str, out: str, quick_help: str = "short run, for the tests"):
        super().__init__(description=description)
        self._quick: dict[str, tuple[object, object]] = {}
        super().add_argument(
            "--quick",
            action="store_true",
            help=f"{quick_help}; options given explicitly win over its defaults",
        )
        super().add_argument(
            "--out", type=Path, default=Path(out), help=f"output directory (default {out})"
        )
        add_logging_arguments(self)

    def add_argument(self, *names, quick=_NOT_GIVEN, **kwargs):
        """:meth:`argparse.ArgumentParser.add_argument` with ``quick=``: the option's
        value under ``--quick`` unless it is given (a value or ``f(args)``)."""
        if quick is _NOT_GIVEN:
            return super().add_argument(*names, **kwargs)
        default = kwargs.pop("default", None)
        shown = "depends on the other options" if callable(quick) else quick
        kwargs["help"] = f"{kwargs.get('help', '')} (default {default}; {shown} with --quick)"
        action = super().add_argument(*names, default=_NOT_GIVEN, **kwargs)
        self._quick[action.dest] = (default, quick)
        return action

    def parse(self, argv=None) -> argparse.Namespace:
        """Parse ``argv`` (default ``sys.argv[1:]``), fill in the defaults (``--quick``'s
        for the options not given), check ``--out`` (created) and set up logging.

        Exits with status 2 after ``error: ...`` on bad usage.
        """
        args = self.parse_args(argv)
        for dest, (default, quick) in self._quick.items():
            if getattr(args, dest) is _NOT_GIVEN:
                value = quick if args.quick else default
                setattr(args, dest, value(args) if callable(value) else value)
        try:
            configure_logging(log_level(args))
            check_output_dir(args.out)
        except UsageError as e:
            self.exit(2, f"error: {e}\n")
        return args


def report_results(comm, out: Path, stream=None) -> None:
    """Rank 0 prints where the results are: ``results in OUT/: file, file, ...``."""
    if comm.rank != 0:
        return
    names = sorted(p.name for p in Path(out).iterdir())
    shown = ", ".join(names[:12]) + (f", ... ({len(names)} files)" if len(names) > 12 else "")
    print(f"results in {out}/: {shown}", file=stream or sys.stdout, flush=True)
