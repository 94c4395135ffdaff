"""``vnode-study stability``: quick cases in the default tier, the full study slow."""

from __future__ import annotations

import pytest

from vnode_dolfinx.study import cli, stability


@pytest.mark.mpi(2)
@pytest.mark.timeout(900)  # three Newton studies on 2 ranks: slow on a loaded machine
def test_quick_cases_pass(assert_all):
    rows = stability.run_study(cases=["explicit-step", "fragmented", "inverted"], quick=True)
    bad = [f"{r.case} {r.variant}: {r.figures_text()}" for r in rows if not r.passed]
    assert_all(not bad, "; ".join(bad))


def test_cli_writes_csv_and_markdown(mpi_tmp_path, capsys, comm):
    code = cli.main(["stability", "--quick", "--cases", "energy", "--out", str(mpi_tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    if comm.rank == 0:
        assert (mpi_tmp_path / "stability.csv").read_text().count("\n") == 3
        assert "| energy |" in (mpi_tmp_path / "stability.md").read_text()
        assert "PASS" in out


def test_unknown_case():
    with pytest.raises(ValueError, match="unknown"):
        stability.run_study(cases=["nope"])


@pytest.mark.slow
def test_full_study_passes():
    rows = stability.run_study()
    bad = [f"{r.case} {r.variant}: {r.figures_text()}" for r in rows if not r.passed]
    assert not bad, bad
    assert {r.case for r in rows} == set(stability.CASES)
