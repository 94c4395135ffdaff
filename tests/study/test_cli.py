"""The vnode-study command line."""

from __future__ import annotations

import json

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
