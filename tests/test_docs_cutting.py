"""Every python block of docs/cutting.md runs, in order, in one namespace (also under
mpirun: the bridge examples are collective)."""

from __future__ import annotations

import re
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "cutting.md"


def test_cutting_doc_examples_run(monkeypatch, mpi_tmp_path, assert_all):
    blocks = re.findall(r"^```python\n(.*?)^```$", DOC.read_text(), flags=re.S | re.M)
    assert len(blocks) >= 8, "docs/cutting.md lost its examples"
    if MPI.COMM_WORLD.rank == 0:
        (mpi_tmp_path / "meshes").symlink_to(ROOT / "meshes")
    MPI.COMM_WORLD.barrier()
    monkeypatch.chdir(mpi_tmp_path)
    namespace = {"__name__": "__doc_example__"}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), namespace)
    MPI.COMM_WORLD.barrier()
    assert_all((mpi_tmp_path / "out_cutting" / "run" / "surface.pvd").exists(), "no pvd")
