"""Test conventions shared by every test of vnode_dolfinx, serial and under mpirun.

The same test files run serially and under ``mpirun -n 2`` / ``-n 3`` with
``python -m mpi4py -m pytest`` (an uncaught exception then aborts all ranks instead
of hanging them). Every rank runs every collected test, except the serial ones below.

Markers (registered in ``pyproject.toml``):

- ``@pytest.mark.mpi(2, 3)``: a collective test that is worth running on these
  numbers of ranks (it always runs serially too). Under mpirun with another size it
  is skipped. ``@pytest.mark.mpi(min_size=2)`` skips it below 2 ranks (also serially).
  ``--only-mpi`` keeps only the ``mpi`` tests meant for the current size: the
  Makefile's 3-rank leg uses it.
- ``@pytest.mark.slow``: more than a few seconds; the Makefile runs these serially only.
- ``@pytest.mark.serial`` (as a module's ``pytestmark``): no communicator is involved,
  so under mpirun the test would only repeat its serial run once per rank; it is
  deselected there (unless it is also marked ``mpi``). Every test under
  :data:`SERIAL_DIRS` (the tier-1 array packages, which may not import mpi4py or
  dolfinx) is serial without the mark.

Fixtures:

- ``comm``: ``MPI.COMM_WORLD``.
- ``mpi_tmp_path``: one temporary directory shared by all ranks (rank 0 creates it
  and broadcasts the path; removed after the test).
- ``assert_all``: collective assertion, ``assert_all(ok, "message")``; the verdict is
  reduced over ``COMM_WORLD`` so every rank fails together, with the failing ranks'
  messages. A rank-local ``assert`` in a collective test would hang the other ranks
  (pytest-timeout with ``method = thread`` is the last resort).

After every test: ``gc.collect()`` (PETSc objects are destroyed collectively) and a
barrier. Hypothesis runs derandomized without a database under mpirun, so every
rank draws the same examples.
"""

from __future__ import annotations

import gc
import shutil
import tempfile
from pathlib import Path

from mpi4py import MPI

import pytest

try:
    from hypothesis import settings as _hyp_settings
except ImportError:  # pragma: no cover - hypothesis is a test requirement
    _hyp_settings = None

if _hyp_settings is not None:
    _hyp_settings.register_profile("vnode", deadline=None)
    # Under mpirun every rank runs every example: the same ones, and fewer of them.
    _hyp_settings.register_profile(
        "vnode-mpi", deadline=None, database=None, derandomize=True, max_examples=25
    )
    _hyp_settings.load_profile("vnode-mpi" if MPI.COMM_WORLD.size > 1 else "vnode")


# The longest test files, started first so that the serial leg's xdist workers
# (--dist loadfile, files handed out in collection order) finish together.
LONGEST_FIRST = ("test_demos.py",)

# Test directories of the tier-1 array packages (docs/architecture.md): serial only.
SERIAL_DIRS = ("core", "physics")
_TESTS = Path(__file__).resolve().parent


def _is_serial(item: pytest.Item) -> bool:
    if item.get_closest_marker("serial") is not None:
        return True
    rel = Path(str(item.fspath)).resolve().relative_to(_TESTS)
    return len(rel.parts) > 1 and rel.parts[0] in SERIAL_DIRS


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--only-mpi",
        action="store_true",
        default=False,
        help="run only tests marked mpi(...) that include the current number of ranks",
    )


def _mpi_marker(item: pytest.Item) -> tuple[tuple[int, ...], int] | None:
    marker = item.get_closest_marker("mpi")
    if marker is None:
        return None
    sizes = tuple(int(s) for s in marker.args) or tuple(marker.kwargs.get("sizes", ()))
    return sizes, int(marker.kwargs.get("min_size", 1))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    size = MPI.COMM_WORLD.size
    only_mpi = config.getoption("--only-mpi")
    keep, drop = [], []
    for item in items:
        spec = _mpi_marker(item)
        if spec is None:
            (drop if only_mpi or (size > 1 and _is_serial(item)) else keep).append(item)
            continue
        sizes, min_size = spec
        wanted = size == 1 or not sizes or size in sizes
        if only_mpi and (size == 1 or not wanted):
            drop.append(item)
            continue
        keep.append(item)
        if size < min_size:
            item.add_marker(pytest.mark.skip(reason=f"needs at least {min_size} MPI ranks"))
        elif not wanted:
            item.add_marker(pytest.mark.skip(reason=f"meant for {sizes} ranks, not {size}"))
    if drop:
        config.hook.pytest_deselected(items=drop)
    keep.sort(key=lambda item: Path(str(item.fspath)).name not in LONGEST_FIRST)  # stable
    items[:] = keep


@pytest.fixture(autouse=True)
def _collect_and_barrier():
    yield
    gc.collect()
    MPI.COMM_WORLD.barrier()


@pytest.fixture
def comm() -> MPI.Comm:
    return MPI.COMM_WORLD


@pytest.fixture
def mpi_tmp_path():
    """A temporary directory, the same path on all ranks of COMM_WORLD."""
    world = MPI.COMM_WORLD
    path = tempfile.mkdtemp(prefix="vnode-test-") if world.rank == 0 else None
    path = Path(world.bcast(path, root=0))
    yield path
    gc.collect()
    world.barrier()
    if world.rank == 0:
        shutil.rmtree(path, ignore_errors=True)


def _assert_all(ok: bool, message: str = "", comm: MPI.Comm | None = None) -> None:
    comm = MPI.COMM_WORLD if comm is None else comm
    verdicts = comm.allgather((bool(ok), str(message)))
    failed = [(rank, msg) for rank, (good, msg) in enumerate(verdicts) if not good]
    if failed:
        lines = [f"rank {rank}: {msg}" for rank, msg in failed]
        raise AssertionError("collective assertion failed on " + "; ".join(lines))


@pytest.fixture
def assert_all():
    """``assert_all(ok, message, comm=None)``: fail on every rank if any rank fails."""
    return _assert_all
