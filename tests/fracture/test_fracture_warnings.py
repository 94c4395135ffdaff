"""Fracture options that make fracture unconditional or impossible are warned about
through the package logger (rank 0), naming the option; sensible options are silent."""

from __future__ import annotations

import logging

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.core import CutState, ParentMesh, cut_cells_with_planes
from vnode_dolfinx.core.meshgen import box_tetrahedra
from vnode_dolfinx.fracture import Fracture

PARENT = ParentMesh.from_arrays(*box_tetrahedra(2))
NC = PARENT.num_cells


@pytest.mark.parametrize(
    "options, expected",
    [
        (dict(tensile_threshold=1.0, beta1=0.5), []),
        (
            dict(tensile_threshold=1.0, beta1=1.0),
            ["beta1 >= tensile_threshold (first cut) in every"],
        ),
        (
            dict(tensile_threshold=1.0, beta1=np.where(np.arange(NC) == 3, 2.0, 0.0)),
            ["beta1 >= tensile_threshold (first cut) in some cells"],
        ),
        (dict(tensile_threshold=(1.0, 0.1, 0.1), beta1=0.5), []),  # later cuts: p is 0
        (dict(tensile_threshold=1.0, beta2=2.0, grain=(1.0, 0.0, 0.0)), ["beta2 >= tensile"]),
        (dict(tensile_threshold=1.0, beta2=0.5, grain=(1.0, 0.0, 0.0)), []),
        (dict(tensile_threshold=1.0, beta2=5.0), []),  # no grain: beta2 does nothing
        (dict(tensile_threshold=1.0, beta0=0.0), ["beta0 <= 0 in every cell"]),
        (dict(tensile_threshold=1.0, no_crack=np.ones(NC, bool)), ["no_crack covers every cell"]),
        (
            dict(tensile_threshold=1.0, beta1=5.0, no_crack=np.arange(NC) > 0),
            ["beta1 >= tensile_threshold (first cut) in every cell"],
        ),
    ],
)
def test_options_that_make_fracture_unconditional_or_impossible_warn(caplog, options, expected):
    caplog.set_level(logging.WARNING, logger="vnode_dolfinx")
    fr = Fracture(PARENT, **options)
    assert len(fr.warnings) == len(expected), fr.warnings
    for text, want in zip(fr.warnings, expected):
        assert want in text, text
    logged = [r.getMessage() for r in caplog.records if r.name.startswith("vnode_dolfinx")]
    assert logged == (fr.warnings if MPI.COMM_WORLD.rank == 0 else [])


def test_an_unloaded_body_breaks_when_beta1_reaches_the_threshold():
    """The warned case does what the warning says: zero stress, one cut cell, and its
    neighbours along the crack break."""
    sigma = np.zeros((NC, 3, 3))
    centre = PARENT.x[PARENT.cells[0]].mean(axis=0)
    state = cut_cells_with_planes(CutState.empty(PARENT), [0], [centre], [[1.0, 0.1, 0.2]])
    for beta1, grows in ((0.99, False), (1.01, True)):
        fr = Fracture(PARENT, 1.0, beta1=beta1, min_quality=0.0)
        new = fr.step(state, sigma)
        assert (len(new.cut_cells) > len(state.cut_cells)) == grows, beta1
