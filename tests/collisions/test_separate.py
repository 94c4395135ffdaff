"""Parting a freshly cracked surface (:func:`.untangle.separate`): only the faces the
exact test finds intersecting move, into their own material; shells stay in plane; a
surface already free of intersections is left exactly as it is."""

from __future__ import annotations

import numpy as np
import pytest
from _surfaces import two_cubes

from vnode_dolfinx.collisions.intersect import surface_self_intersections
from vnode_dolfinx.collisions.untangle import retreat_directions, separate
from vnode_dolfinx.core.meshgen import sheet_triangles


def two_sheets_rim_to_rim(gap: float, n: int = 4):
    """Two unit sheets in z = 0 whose rims x = 1 and x = 1 + gap face each other (a
    cracked shell; gap 0: coincident rims)."""
    xa, fa = sheet_triangles(n, (1.0, 1.0), 0.0)
    xb = xa.copy()
    xb[:, 0] += 1.0 + gap
    return np.vstack((xa, xb)), np.vstack((fa, fa + len(xa)))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_coincident_crack_faces_part_by_the_amount(n):
    x, f, _ = two_cubes((1.0, 0.2, 0.1), n)  # cracked in place: faces touch
    before = surface_self_intersections(f, x)
    assert len(before) > 0
    amount = 1e-6
    xs, moved, info = separate(f, x, amount, 1e-3)
    assert info.pairs_before == len(before) and info.pairs_after == 0 and info.rounds >= 1
    assert len(surface_self_intersections(f, xs)) == 0
    # only faces of intersecting pairs moved; every other vertex is bit-for-bit unchanged
    flagged = np.zeros(len(f), bool)
    flagged[before.ravel()] = True
    assert np.array_equal(moved, flagged)
    still = np.setdiff1d(np.arange(len(x)), np.unique(f[flagged]))
    assert np.array_equal(xs[still], x[still])
    assert np.abs(xs - x).max() <= amount * (2**info.rounds) and info.amount > 0


@pytest.mark.parametrize("gap", [0.0, -1e-7])
def test_shell_rims_part_in_their_plane(gap):
    x, f = two_sheets_rim_to_rim(gap)
    assert len(surface_self_intersections(f, x)) > 0
    xs, _, info = separate(f, x, 1e-8, 1e-4)
    assert info.pairs_after == 0
    assert np.array_equal(xs[:, 2], x[:, 2]), "a shell's rim left its plane"
    d = retreat_directions(f, x)
    rim = np.isclose(x[:, 0], 1.0) & (np.arange(len(x)) < len(x) // 2)
    rim &= (x[:, 1] > 0) & (x[:, 1] < 1)  # not the corners
    assert np.allclose(d[rim], [-1.0, 0.0, 0.0])  # into its own sheet


@pytest.mark.parametrize("gap", [1e-9, 1e-3])
def test_surface_free_of_intersections_is_unchanged(gap):
    x, f = two_sheets_rim_to_rim(gap)  # perturb_cracks' rims: already apart
    assert len(surface_self_intersections(f, x)) == 0
    xs, moved, info = separate(f, x, 1e-5, 1e-3)
    assert np.array_equal(xs, x) and not moved.any() and info.rounds == 0


def test_near_rims_part_in_plane_with_a_margin():
    x, f = two_sheets_rim_to_rim(1e-9)  # apart, but closer than CCD's tolerance
    xs, moved, info = separate(f, x, 1e-6, 1e-4, margin=1e-6)
    assert moved.any() and info.rounds == 1 and info.pairs_after == 0
    assert np.array_equal(xs[:, 2], x[:, 2])
    gap = xs[len(x) // 2 :, 0].min() - xs[: len(x) // 2, 0].max()
    assert gap > 1e-6


def test_bad_amounts_raise():
    x, f, _ = two_cubes((1.0, 0.2, 0.1))
    for amount, cap in ((0.0, 1.0), (np.nan, 1.0), (1e-3, 1e-4)):
        with pytest.raises(ValueError, match="amount"):
            separate(f, x, amount, cap)
