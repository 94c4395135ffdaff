"""Continuous collision detection of a whole moving triangle surface.

:func:`surface_ccd` chains the broad phase (:func:`.broadphase.candidates`: swept
boxes, pairs sharing a vertex excluded) and the narrow phase (:func:`.ccd.vertex_face`
and :func:`.ccd.edge_edge` on the candidate pairs), and returns the colliding pairs
with their times of impact. Like its parts it is conservative: no colliding pair is
missed; a reported pair may be a near miss within ``tolerance``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from . import ccd
from .broadphase import Candidates, candidates, check_faces, check_positions

__all__ = ["SurfaceCCDResult", "build_queries", "surface_ccd"]


class SurfaceCCDResult(NamedTuple):
    """Colliding pairs of a moving surface.

    Attributes:
        vf: Colliding vertex-face pairs ``(vertex, face)``, shape ``(k, 2)``.
        vf_toi: Their times of impact in ``[0, 1]``, shape ``(k,)``.
        ee: Colliding edge pairs ``(edge_a, edge_b)`` (indices into ``edges``),
            shape ``(l, 2)``.
        ee_toi: Their times of impact, shape ``(l,)``.
        edges: The surface edges, shape ``(num_edges, 2)``.
        toi: Earliest time of impact over all pairs (``inf`` if none).
        num_candidates: Numbers of vertex-face and edge-edge candidates of the broad
            phase.
    """

    vf: npt.NDArray[np.int64]
    vf_toi: npt.NDArray[np.float64]
    ee: npt.NDArray[np.int64]
    ee_toi: npt.NDArray[np.float64]
    edges: npt.NDArray[np.int64]
    toi: float
    num_candidates: tuple[int, int]


def build_queries(
    cand: Candidates,
    faces: npt.ArrayLike,
    x0: npt.ArrayLike,
    x1: npt.ArrayLike,
) -> tuple[npt.NDArray[np.float64], ...]:
    """Narrow-phase query arrays of candidate pairs.

    Args:
        cand: Candidates from :func:`.broadphase.candidates`.
        faces: Triangles, shape ``(num_faces, 3)``.
        x0: Vertex positions at ``t = 0``, shape ``(num_vertices, 3)``.
        x1: Vertex positions at ``t = 1``, shape ``(num_vertices, 3)``.

    Returns:
        ``(vf_x0, vf_x1, ee_x0, ee_x1)``: vertex-face queries of shape ``(k, 4, 3)``
        (points ``v, f0, f1, f2``) and edge-edge queries of shape ``(l, 4, 3)``
        (points ``ea0, ea1, eb0, eb1``), at both times.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    a = np.asarray(x0, dtype=np.float64)
    b = np.asarray(x1, dtype=np.float64)
    vf_idx = np.concatenate((cand.vf[:, :1], f[cand.vf[:, 1]]), axis=1)  # (k, 4)
    ee_idx = np.concatenate((cand.edges[cand.ee[:, 0]], cand.edges[cand.ee[:, 1]]), axis=1)
    return a[vf_idx], b[vf_idx], a[ee_idx], b[ee_idx]


def surface_ccd(
    faces: npt.ArrayLike,
    x0: npt.ArrayLike,
    x1: npt.ArrayLike,
    tolerance: float = 1e-6,
    min_distance: float = 0.0,
    *,
    edges: npt.ArrayLike | None = None,
    cell_size: float | None = None,
    max_checks: int = 100_000,
    keep: Callable[[np.ndarray, np.ndarray, str], np.ndarray] | None = None,
) -> SurfaceCCDResult:
    """Colliding vertex-face and edge-edge pairs of a triangle surface moving linearly.

    Args:
        faces: Triangles, shape ``(num_faces, 3)`` (local vertex indices).
        x0: Vertex positions at ``t = 0``, shape ``(num_vertices, 3)``.
        x1: Vertex positions at ``t = 1``, shape ``(num_vertices, 3)``.
        tolerance: CCD tolerance (see :func:`.ccd.vertex_face`).
        min_distance: Report pairs closer than this (max-norm); the broad-phase boxes
            are inflated by the same amount.
        edges: Surface edges ``(num_edges, 2)``; by default all edges of ``faces``.
        cell_size: Broad-phase column width; by default from the mean box size.
        max_checks: CCD budget per query (box evaluations); a query over budget is a
            (conservative) hit at its earliest undecided time.
        keep: Optional filter ``keep(q0, q1, kind) -> (k,) bool`` of the narrow-phase
            queries (``q0``, ``q1``: ``(k, 4, 3)`` corner positions at ``t = 0`` and
            ``1``; ``kind``: ``"vf"`` (``p, f0, f1, f2``) or ``"ee"``
            (``a0, a1, b0, b1``)); queries it drops are not tested (e.g. pairs proved
            apart by a cheaper test).

    Returns:
        The colliding pairs with their times of impact; indices are local to
        ``faces``/``x0`` (vertices, faces) and to ``edges``.

    Raises:
        ValueError: On wrong shapes, NaN positions, bad face indices or negative
            parameters, before any work is done.
    """
    a, b = check_positions(x0, x1, "surface_ccd")
    f = check_faces(faces, a.shape[0], "surface_ccd")
    if not (np.isfinite(min_distance) and min_distance >= 0.0):
        raise ValueError(f"surface_ccd: min_distance must be finite and >= 0, got {min_distance}")
    if not (np.isfinite(tolerance) and tolerance >= 0.0):
        raise ValueError(f"surface_ccd: tolerance must be finite and >= 0, got {tolerance}")
    cand = candidates(f, a, b, inflation=min_distance, edges=edges, cell_size=cell_size)
    vf0, vf1, ee0, ee1 = build_queries(cand, f, a, b)
    if keep is None:
        vf_ids, ee_ids = np.arange(len(vf0)), np.arange(len(ee0))
    else:
        vf_ids = np.flatnonzero(keep(vf0, vf1, "vf"))
        ee_ids = np.flatnonzero(keep(ee0, ee1, "ee"))
        vf0, vf1, ee0, ee1 = vf0[vf_ids], vf1[vf_ids], ee0[ee_ids], ee1[ee_ids]
    rv = ccd.vertex_face(vf0, vf1, tolerance, min_distance, max_checks=max_checks)
    re = ccd.edge_edge(ee0, ee1, tolerance, min_distance, max_checks=max_checks)
    toi = min(
        float(rv.toi.min()) if rv.toi.size else np.inf,
        float(re.toi.min()) if re.toi.size else np.inf,
    )
    return SurfaceCCDResult(
        vf=cand.vf[vf_ids[rv.hit]],
        vf_toi=rv.toi[rv.hit],
        ee=cand.ee[ee_ids[re.hit]],
        ee_toi=re.toi[re.hit],
        edges=cand.edges,
        toi=toi,
        num_candidates=(int(cand.vf.shape[0]), int(cand.ee.shape[0])),
    )
