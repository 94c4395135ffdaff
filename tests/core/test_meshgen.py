"""The one structured mesher: triangles and Kuhn tetrahedra on graded per-axis grids."""

from __future__ import annotations

from math import factorial

import numpy as np
import pytest

from vnode_dolfinx.core.meshgen import (
    box_tetrahedra,
    graded_axis,
    rectangle_triangles,
    sized_axis,
    structured_simplices,
)

GRADED = {
    2: [graded_axis(1.0, 0.4, 0.6, 0.05, 1.5), sized_axis(2.0, [0.7], 0.2, [0.7], 0.02)],
    3: [
        graded_axis(1.0, 0.3, 0.5, 0.1, 1.4),
        np.array([0.0, 0.1, 0.5, 0.6]),
        sized_axis(1.0, [], 0.25),
    ],
}


def _signed_volumes(x, cells):
    d = x[cells[:, 1:]] - x[cells[:, :1]]
    return np.linalg.det(d) / factorial(x.shape[1])


def _facets(cells):
    k = cells.shape[1]
    f = np.concatenate([np.delete(cells, i, axis=1) for i in range(k)])
    _, counts = np.unique(np.sort(f, axis=1), axis=0, return_counts=True)
    return counts


@pytest.mark.parametrize("dim, diagonal", [(2, "right"), (2, "crossed"), (3, "right")])
def test_graded_grid_is_a_positive_conforming_tiling(dim, diagonal):
    axes = GRADED[dim]
    x, cells = structured_simplices(axes, diagonal)
    n = [len(g) - 1 for g in axes]
    assert x.shape == (int(np.prod([m + 1 for m in n])), dim)
    assert cells.shape == ((2 if dim == 2 else 6) * int(np.prod(n)), dim + 1)
    vol = _signed_volumes(x, cells)
    assert (vol > 0).all()
    assert vol.sum() == pytest.approx(np.prod([g[-1] - g[0] for g in axes]))
    counts = _facets(cells)  # every facet in one (boundary) or two cells (conforming)
    assert set(np.unique(counts)) <= {1, 2}
    # the grid lines are the given coordinates
    for d, g in enumerate(axes):
        assert np.array_equal(np.unique(x[:, d]), g)


def test_uniform_boxes_are_the_mesher_on_uniform_axes():
    axes = [np.linspace(0, 2.0, 4) + 0.5, np.linspace(0, 1.0, 3) - 1.0]
    assert all(
        np.array_equal(a, b)
        for a, b in zip(
            rectangle_triangles((3, 2), (2.0, 1.0), (0.5, -1.0)), structured_simplices(axes)
        )
    )
    x, cells = box_tetrahedra(2)
    assert (_signed_volumes(x, cells) > 0).all()


@pytest.mark.parametrize(
    "axes, diagonal, match",
    [
        ([np.arange(3.0)], "right", "2 or 3 axes"),
        ([np.arange(3.0), np.array([0.0, 1.0, 1.0])], "right", "axis 1"),
        ([np.arange(3.0), np.array([1.0])], "right", "axis 1"),
        ([np.arange(3.0)] * 2, "left", "diagonal"),
        ([np.arange(3.0)] * 3, "crossed", "2 axes"),
    ],
)
def test_bad_axes_are_rejected(axes, diagonal, match):
    with pytest.raises(ValueError, match=match):
        structured_simplices(axes, diagonal)


def test_graded_axis_spacing():
    """Spacing h_tip at the focus, growing by at most about `growth` per cell, capped at h;
    fixed points are grid lines; no grading when h_tip >= h."""
    h, ht, g = 0.1, 0.1 / 16, 1.25
    xs = sized_axis(2.0, [0.7 - ht / 2, 0.7 + ht / 2], h, [0.7], ht, g)
    dx = np.diff(xs)
    assert xs[0] == 0.0 and xs[-1] == 2.0 and np.all(dx > 0)
    assert np.isclose(xs, 0.7 - ht / 2).any() and np.isclose(xs, 0.7 + ht / 2).any()
    near = np.abs(xs[:-1] + 0.5 * dx - 0.7) <= 2 * ht
    assert dx[near].max() <= 1.5 * ht
    assert dx.max() <= 1.05 * h
    ratio = dx[1:] / dx[:-1]
    assert ratio.max() < g * 1.1 and ratio.min() > 1 / (g * 1.1)
    assert len(xs) < 2.0 / h + 40  # grading adds a few lines, not a uniform fine grid
    uniform = sized_axis(2.0, [0.7], h, [0.7], None, g)
    assert np.allclose(np.diff(uniform), np.diff(uniform)[0], rtol=0.2)
