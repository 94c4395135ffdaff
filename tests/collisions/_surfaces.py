"""Closed triangle surfaces for the self-collision tests."""

from __future__ import annotations

import numpy as np


def cube_surface(n: int = 2, lower=(0.0, 0.0, 0.0), size: float = 1.0):
    """Outward-oriented surface of an axis-aligned cube, ``n`` by ``n`` quads per side.

    Returns:
        ``(x, faces)``: vertices ``(6 n^2 + 2, 3)`` and triangles ``(12 n^2, 3)``.
    """
    s = np.linspace(0.0, 1.0, n + 1)
    e = np.eye(3)
    pts, faces = [], []
    for origin, du, dv in (
        (np.zeros(3), e[1], e[0]),
        (e[2], e[0], e[1]),
        (np.zeros(3), e[0], e[2]),
        (e[1], e[2], e[0]),
        (np.zeros(3), e[2], e[1]),
        (e[0], e[1], e[2]),
    ):
        base = len(pts)
        pts += [origin + a * du + b * dv for a in s for b in s]
        for i in range(n):
            for j in range(n):
                a = base + i * (n + 1) + j
                b = a + n + 1
                faces += [[a, b, b + 1], [a, b + 1, a + 1]]
    x = np.array(pts)
    uniq, inv = np.unique(np.round(x, 12), axis=0, return_inverse=True)
    f = np.ravel(inv)[np.array(faces)]
    return uniq * size + np.asarray(lower, dtype=float), f.astype(np.int64)


def two_cubes(offset, n: int = 2):
    """Two unit cubes, the second shifted by ``offset``; ``(x, faces, n_first)``."""
    xa, fa = cube_surface(n)
    xb, fb = cube_surface(n, lower=offset)
    return np.vstack((xa, xb)), np.vstack((fa, fb + len(xa))), len(xa)
