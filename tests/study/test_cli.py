"""The vnode-study command line."""

from __future__ import annotations

import json
import logging

import pytest

from vnode_dolfinx.study import cli


def test_info_prints_json(capsys, comm):
    assert cli.main(["info"]) == 0
    out = capsys.readouterr().out
    if comm.rank == 0:
        info = json.loads(out)
        assert info["dolfinx"] is not None
        assert info["stack"] in {"debian", "pypi", "other"}
        assert info["mpi_size"] == comm.size


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    assert "info" in capsys.readouterr().out


def test_register_custom_subcommand(capsys):
    cli.register(
        cli.Subcommand(
            "hello-test",
            "say hello",
            lambda p: p.add_argument("--x"),
            lambda args: print(f"hello {args.x}") or 3,
        )
    )
    assert cli.main(["hello-test", "--x", "y"]) == 3
    assert "hello y" in capsys.readouterr().out


# One convention for every subcommand: ``error: ...`` on stderr and status 2 for bad
# usage, found before any work; status 1 only for a failing check.
def _file_under(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    return str(f / "sub")


BAD_USAGE = {
    "stability-unknown-case": lambda tmp: ["stability", "--cases", "bogus", "--out", str(tmp)],
    "stability-out-in-proc": lambda tmp: ["stability", "--cases", "stiff", "--out", "/proc/x"],
    "stability-out-under-file": lambda tmp: ["stability", "--out", _file_under(tmp)],
    "convergence-out-under-file": lambda tmp: ["convergence", "--out", _file_under(tmp)],
    "sif-output-under-file": lambda tmp: ["sif", "--output", _file_under(tmp) + "/k.json"],
    "bad-log-level": lambda tmp: ["--log-level", "chatty", "info"],
}


@pytest.mark.parametrize("name", sorted(BAD_USAGE))
def test_bad_usage_is_error_and_status_2(name, tmp_path_factory, capsys, comm):
    tmp = tmp_path_factory.mktemp("cli")
    code = cli.main(BAD_USAGE[name](tmp))
    err = capsys.readouterr().err
    assert code == 2
    if comm.rank == 0:
        assert err.startswith("error: "), err  # nothing else: no work started
        assert len(err.splitlines()) == 1, err


def test_stability_unknown_case_names_the_case(capsys, tmp_path_factory, comm):
    tmp = tmp_path_factory.mktemp("cli")
    assert cli.main(["stability", "--cases", "stiff,bogus", "--out", str(tmp)]) == 2
    if comm.rank == 0:
        err = capsys.readouterr().err
        assert "bogus" in err and "stiff" in err  # the offender and the valid names


def test_argparse_errors_are_status_2(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["stability", "--no-such-option"])
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [[], ["-v"], ["-vv"], ["--log-level", "error"]])
def test_log_level_options(argv):
    args = cli.build_parser().parse_args([*argv, "info"])
    expected = {(): 30, ("-v",): 20, ("-vv",): 10, ("--log-level", "error"): 40}[tuple(argv)]
    assert cli.log_level(args) == expected


def test_check_output_dir_creates(tmp_path):
    out = cli.check_output_dir(tmp_path / "a" / "b")
    assert out.is_dir() and not any(out.iterdir())


def test_main_restores_logging():
    root = logging.getLogger()
    before = list(root.handlers), root.level
    assert cli.main(["-v", "info", "--indent", "0"]) == 0
    assert (list(root.handlers), root.level) == before
