"""Meaningless grips are warned about through the package logger (rank 0, once per
cause, counted globally): a grip whose region selects no real node, and grips that
hold every node. The quasi-static solve and the dynamics alike."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import Grip, QuasiStaticElasticity
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.dynamics import Mechanics
from vnode_dolfinx.physics import LinearElastic

LOGGER = "vnode_dolfinx"
LIN = LinearElastic(E=1e6, nu=0.3, density=1000.0)
CLAMP = Grip(lambda X: X[:, 0] < 1e-9)
NOWHERE = Grip(lambda X: X[:, 0] < -1.0, displacement=(0.1, 0.0, 0.0))
EVERYWHERE = Grip(lambda X: np.ones(len(X), dtype=bool))
# a grip whose region is a single node far from rank 0's part on more than one rank
ONE_NODE = Grip(lambda X: np.all(np.abs(X - 1.0) < 1e-9, axis=1))


def _cube(comm, n=3):
    x, cells = box_tetrahedra(n)
    root = comm.rank == 0
    return CutBody.from_arrays(comm, x if root else None, cells if root else None)


def _warnings(caplog):
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]


CASES = [
    ([CLAMP, NOWHERE], ["grip 1 selects no real node"]),
    ([CLAMP, ONE_NODE], []),
    ([EVERYWHERE], ["grip 0 holds every real node of the body (64) in every component"]),
    (
        [Grip(lambda X: X[:, 0] < 0.5), Grip(lambda X: X[:, 0] >= 0.5)],
        ["the grips together hold every real node of the body (64)"],
    ),
    ([CLAMP, Grip(lambda X: np.ones(len(X), dtype=bool), components=(0,))], []),
]


@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize("grips, expected", CASES)
@pytest.mark.parametrize("where", ["quasistatic", "dynamics"])
def test_meaningless_grips_are_warned_about_on_rank_0(
    comm, assert_all, caplog, grips, expected, where
):
    caplog.set_level(logging.WARNING, logger=LOGGER)
    if where == "quasistatic":
        QuasiStaticElasticity(_cube(comm), 1e6, 0.3, grips, pc="lu").destroy()
    else:
        Mechanics(_cube(comm), LIN, grips=grips, pc="lu")
    got = _warnings(caplog)
    if comm.rank == 0:
        ok = len(got) == len(expected) and all(e in g for e, g in zip(expected, got))
        assert_all(ok, f"warnings {got}, expected {expected}")
    else:
        assert_all(got == [], f"a warning on rank {comm.rank}: {got}")


@pytest.mark.mpi(2, 3)
def test_the_dynamics_warn_once_per_cause_over_rebuilds(comm, assert_all, caplog):
    caplog.set_level(logging.WARNING, logger=LOGGER)
    body = _cube(comm)
    system = Mechanics(body, LIN, grips=[CLAMP, NOWHERE], pc="lu")
    system.on_topology_change(body.cut_plane([0.5, 0.5, 0.5], [1.0, 0.2, 0.1]))
    system.on_topology_change(body.cut_plane([0.5, 0.31, 0.5], [0.0, 1.0, 0.1]))
    got = _warnings(caplog)
    n = 1 if comm.rank == 0 else 0
    assert_all(len(got) == n, f"{got}")
