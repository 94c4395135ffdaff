"""Package logging and timing.

The package logs through the ``vnode_dolfinx`` logger (and its children, one per
module: ``logging.getLogger(__name__)``). As a library it installs only a
:class:`logging.NullHandler` and never calls :func:`logging.basicConfig`; the
application decides what is shown. Under MPI, :func:`rank_filter` keeps the records
of one rank so that a message is not printed once per rank::

    import logging
    from vnode_dolfinx import logger, rank_filter

    handler = logging.StreamHandler()
    handler.addFilter(rank_filter())  # rank 0 of COMM_WORLD only
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)

:func:`timed` measures a costly stage; when dolfinx is loaded it also runs a
:class:`dolfinx.common.Timer` of the same name, so the stage appears in
``dolfinx.common.list_timings`` (it never imports dolfinx itself: the array tier logs
through this module too).

An application (a demo, ``vnode-study``, a user's script) that wants the package's
records on the terminal calls :func:`configure_logging` once: it shows records of
``level`` and above on rank 0 and keeps the form compiler quiet (Debian's ffcx 0.5
calls ``logging.basicConfig`` at import, and the C compiler run of every JIT
compilation then logs ``INFO:root:running build_ext`` through the root logger)::

    import logging
    import vnode_dolfinx as vn

    vn.configure_logging(logging.INFO)  # the plugin's INFO records; the compiler's only at DEBUG
"""

from __future__ import annotations

import contextlib
import logging
import sys
import time
import typing
from collections.abc import Iterator
from dataclasses import dataclass

from vnode_dolfinx._lazy import optional

__all__ = [
    "RankFilter",
    "StageTime",
    "configure_logging",
    "get_logger",
    "logger",
    "parse_level",
    "rank_filter",
    "timed",
    "world_rank",
]

#: The package logger. Handlers are the application's business.
logger = logging.getLogger("vnode_dolfinx")
logger.addHandler(logging.NullHandler())


def get_logger(name: str) -> logging.Logger:
    """A child of the package logger.

    Args:
        name: Usually ``__name__`` of a module inside ``vnode_dolfinx``.

    Returns:
        ``logging.getLogger(name)`` if it lies under ``vnode_dolfinx``, else the
        child ``vnode_dolfinx.<name>``.
    """
    if name == "vnode_dolfinx" or name.startswith("vnode_dolfinx."):
        return logging.getLogger(name)
    return logger.getChild(name)


def world_rank() -> int:
    """This process's rank in ``MPI.COMM_WORLD`` (0 without mpi4py)."""
    try:
        return optional("mpi4py.MPI").COMM_WORLD.rank
    except ImportError:  # pragma: no cover - mpi4py is a prerequisite of dolfinx
        return 0


class RankFilter(logging.Filter):
    """Let records through on one rank only.

    Args:
        rank: The rank whose records pass.
        comm: Communicator that defines ``rank`` (default ``MPI.COMM_WORLD``).
    """

    def __init__(self, rank: int = 0, comm: typing.Any = None) -> None:
        super().__init__()
        self.rank = rank
        self._my_rank = comm.rank if comm is not None else world_rank()

    def filter(self, record: logging.LogRecord) -> bool:
        return self._my_rank == self.rank


def rank_filter(rank: int = 0, comm: typing.Any = None) -> RankFilter:
    """Filter for a handler that shows records of ``rank`` only (default rank 0).

    Args:
        rank: The rank whose records pass.
        comm: Communicator (default ``MPI.COMM_WORLD``).

    Returns:
        A :class:`RankFilter`.
    """
    return RankFilter(rank, comm)


class _ThirdPartyBelow(logging.Filter):
    """Drop records below ``level`` that do not come from the package's loggers."""

    def __init__(self, level: int) -> None:
        super().__init__()
        self.level = level

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno >= self.level:
            return True
        return record.name == "vnode_dolfinx" or record.name.startswith("vnode_dolfinx.")


class _ConsoleHandler(logging.StreamHandler):
    """The handler :func:`configure_logging` installs (a later call replaces it)."""


def parse_level(level: int | str) -> int:
    """A logging level from a number or a name (``"info"``, ``"WARNING"``, ``"10"``).

    Args:
        level: Level number or name (case-insensitive).

    Returns:
        The level number.

    Raises:
        ValueError: ``level`` names no level (the message lists the names).
    """
    if isinstance(level, int):
        return level
    text = str(level).strip()
    if text.isdigit():
        return int(text)
    number = logging.getLevelName(text.upper())
    if not isinstance(number, int):
        raise ValueError(
            f"unknown log level {level!r}; choose from DEBUG, INFO, WARNING, ERROR, CRITICAL"
        )
    return number


def configure_logging(
    level: int | str = logging.WARNING,
    rank: int = 0,
    comm: typing.Any = None,
    stream: typing.TextIO | None = None,
) -> logging.Handler:
    """Show log records on one rank's terminal: for applications, never called by the
    library itself.

    Installs one stream handler on the root logger that shows records of ``level`` and
    above from rank ``rank`` only. It replaces the plain stream handlers of the root
    logger (the one ``logging.basicConfig`` makes, as Debian's ffcx 0.5 does at import,
    and one installed by an earlier call); other handlers (files, pytest's capture)
    are kept. Records of other libraries (the form compiler, the C compiler run of a
    JIT compilation, which sets the root logger to INFO while it runs) are shown from
    WARNING up unless ``level`` is DEBUG or lower.

    Args:
        level: Lowest level shown (number or name; default WARNING).
        rank: The rank whose records are shown.
        comm: Communicator that defines ``rank`` (default ``MPI.COMM_WORLD``).
        stream: Where to write (default ``sys.stderr``).

    Returns:
        The installed handler.
    """
    level = parse_level(level)
    root = logging.getLogger()
    for h in list(root.handlers):
        if type(h) in (logging.StreamHandler, _ConsoleHandler):
            root.removeHandler(h)
    handler = _ConsoleHandler(stream)
    handler.setLevel(level)
    handler.addFilter(rank_filter(rank, comm))
    if level > logging.DEBUG:
        handler.addFilter(_ThirdPartyBelow(logging.WARNING))
    handler.setFormatter(logging.Formatter("%(levelname)s:%(name)s:%(message)s"))
    root.addHandler(handler)
    root.setLevel(level)
    return handler


@dataclass
class StageTime:
    """Wall time of a stage measured by :func:`timed` (seconds; set on exit)."""

    name: str
    seconds: float = float("nan")


def _dolfinx_timer(name: str) -> typing.Any:
    """A running ``dolfinx.common.Timer`` if dolfinx is loaded, else None."""
    common = sys.modules.get("dolfinx.common")
    return None if common is None else common.Timer(name)


@contextlib.contextmanager
def timed(
    name: str, log: logging.Logger | None = None, level: int = logging.DEBUG
) -> Iterator[StageTime]:
    """Time a stage on this rank (wall clock), also as a dolfinx Timer.

    Args:
        name: Stage name, e.g. ``"vnode: create_mesh"`` (dolfinx aggregates timers
            of the same name).
        log: Logger for a record on exit (default the package logger).
        level: Level of that record.

    Yields:
        A :class:`StageTime` whose ``seconds`` is set when the block exits.
    """
    stage = StageTime(name)
    timer = _dolfinx_timer(name)
    t0 = time.perf_counter()
    try:
        yield stage
    finally:
        stage.seconds = time.perf_counter() - t0
        if timer is not None:
            timer.stop()
        (log or logger).log(level, "%s: %.3f s", name, stage.seconds)
