"""Package logger, rank filter and timing."""

from __future__ import annotations

import logging

import pytest

from vnode_dolfinx import _log


def test_package_logger_has_null_handler_only():
    assert any(isinstance(h, logging.NullHandler) for h in _log.logger.handlers)
    assert _log.get_logger("vnode_dolfinx.core").parent is not None
    assert _log.get_logger("foo").name == "vnode_dolfinx.foo"


def test_rank_filter(comm):
    record = logging.LogRecord("vnode_dolfinx", logging.INFO, __file__, 1, "m", (), None)
    assert _log.rank_filter(comm.rank, comm).filter(record)
    assert not _log.rank_filter(comm.rank + 1, comm).filter(record)


def test_timed_logs_and_measures(caplog):
    with caplog.at_level(logging.DEBUG, logger="vnode_dolfinx"):
        with _log.timed("vnode: test stage") as t:
            sum(range(1000))
    assert t.seconds >= 0.0
    assert "vnode: test stage" in caplog.text


def test_timed_measures_even_on_error():
    with pytest.raises(RuntimeError):
        with _log.timed("vnode: failing stage") as t:
            raise RuntimeError("boom")
    assert t.seconds >= 0.0
