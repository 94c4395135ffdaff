"""Package logger, rank filter and timing."""

from __future__ import annotations

import io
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


@pytest.fixture
def root_state():
    """The root logger, restored after the test (handlers, levels); the package logger
    at NOTSET meanwhile (another test or a docs example may have set its level)."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    package_level = _log.logger.level
    _log.logger.setLevel(logging.NOTSET)
    yield root
    _log.logger.setLevel(package_level)
    for h in list(root.handlers):
        root.removeHandler(h)
    for h in handlers:
        root.addHandler(h)
    root.setLevel(level)


def _emit_all(root):
    """What a JIT compilation does: the C compiler run logs INFO through the root logger
    after setting it to INFO (cffi, setuptools' distutils.log); the plugin and another
    library (not ffcx's logger: a JIT sets its level) log through their own loggers."""
    saved = root.level
    root.setLevel(logging.INFO)  # as cffi does while the compiler runs
    root.info("running build_ext")
    root.setLevel(saved)
    logging.getLogger("test_log.compiler").info("compiling form")
    _log.get_logger("vnode_dolfinx.test").info("plugin info")
    _log.get_logger("vnode_dolfinx.test").debug("plugin debug")
    _log.get_logger("vnode_dolfinx.test").warning("plugin warning")
    logging.getLogger("test_log.compiler").warning("compiler warning")


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize(
    "level,shown",
    [
        ("WARNING", {"plugin warning", "compiler warning"}),
        ("info", {"plugin info", "plugin warning", "compiler warning"}),
        (
            logging.DEBUG,
            {
                "running build_ext",
                "compiling form",
                "plugin info",
                "plugin debug",
                "plugin warning",
                "compiler warning",
            },
        ),
    ],
)
def test_configure_logging_levels_and_rank(root_state, comm, level, shown, assert_all):
    stream = io.StringIO()
    _log.configure_logging(level, comm=comm, stream=stream)
    _emit_all(root_state)
    got = {line.rsplit(":", 1)[-1] for line in stream.getvalue().splitlines()}
    assert_all(got == (shown if comm.rank == 0 else set()), f"{got}")


def test_configure_logging_replaces_basic_config_keeps_others(root_state):
    logging.basicConfig()  # what Debian's ffcx 0.5 does at import
    plain = [h for h in root_state.handlers if type(h) is logging.StreamHandler]
    other = logging.NullHandler()
    root_state.addHandler(other)
    h1 = _log.configure_logging(stream=io.StringIO())
    h2 = _log.configure_logging(stream=io.StringIO())
    assert not any(h in root_state.handlers for h in plain)
    assert other in root_state.handlers and h2 in root_state.handlers
    assert h1 not in root_state.handlers  # a second call replaces the first


def test_basic_config_alone_shows_the_compiler(root_state):
    """Without configure_logging, the JIT lines reach the terminal (the noise fixed)."""
    for h in list(root_state.handlers):
        root_state.removeHandler(h)
    stream = io.StringIO()
    logging.basicConfig(stream=stream)
    _emit_all(root_state)
    assert "INFO:root:running build_ext" in stream.getvalue()


@pytest.mark.parametrize("text,level", [("DEBUG", 10), ("warning", 30), ("25", 25), (40, 40)])
def test_parse_level(text, level):
    assert _log.parse_level(text) == level


def test_parse_level_unknown():
    with pytest.raises(ValueError, match="chatty"):
        _log.parse_level("chatty")
