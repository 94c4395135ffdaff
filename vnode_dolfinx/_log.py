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

__all__ = ["RankFilter", "StageTime", "get_logger", "logger", "rank_filter", "timed"]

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


def _world_rank() -> int:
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
        self._my_rank = comm.rank if comm is not None else _world_rank()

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
