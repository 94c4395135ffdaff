"""The blocks of the section "Your own forms on a cut body" of docs/cutting.md run,
in order, in one namespace, serially and under mpirun, and compute what the text
says (exact material areas, volumes, loads)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "cutting.md"
SECTION = "## 8. Your own forms on a cut body"


@pytest.mark.mpi(2, 3)
def test_your_own_forms_section_runs(comm, assert_all, mpi_tmp_path, monkeypatch):
    text = DOC.read_text()
    assert SECTION in text, "docs/cutting.md lost its section on users' forms"
    part = text[text.index(SECTION) :]
    part = part[: part.find("\n## ", 1)] if "\n## " in part[1:] else part
    blocks = re.findall(r"^```python\n(.*?)^```$", part, flags=re.S | re.M)
    assert len(blocks) >= 5
    meshio = pytest.importorskip("meshio")  # on every rank alike
    ns = {"__name__": "__doc_example__"}
    monkeypatch.chdir(mpi_tmp_path)  # the files the blocks write
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), ns)
    assert_all(abs(ns["area"] - 1.0) < 1e-12, f"area {ns['area']}")
    assert_all(abs(ns["moment"] - 0.5) < 1e-12, f"moment {ns['moment']}")
    assert_all(abs(ns["full_area"] - 9.0) < 1e-12, f"ds(FULL) {ns['full_area']}")
    assert_all(abs(ns["hard"] - 1.0) < 1e-12, f"material 2 volume {ns['hard']}")
    V, F7 = ns["V"], ns["F7"]
    n = V.dofmap.index_map.size_local
    total = comm.allreduce(F7.x.array.reshape(-1, 3)[:n].sum(axis=0), op=ns["MPI"].SUM)
    assert_all(np.allclose(total, [0.0, 0.0, -1.0], rtol=1e-12, atol=1e-14), f"load {total}")
    err = ns["rank_dependent_error"]
    if comm.size == 1:
        assert_all(err is None, f"a serial callable raised: {err}")
    else:
        errs = comm.allgather(err)
        assert_all(
            err is not None and "at global vertex" in err and len(set(errs)) == 1,
            f"rank-dependent level set: {errs}",
        )
    if comm.rank == 0:
        m = meshio.read(ns["path"])
        ok = {"volume_fraction", "fragment", "parent_cell", "cell_tag"} <= set(m.cell_data)
    else:
        ok = True
    assert_all(ok, "the volume file lacks fields")
