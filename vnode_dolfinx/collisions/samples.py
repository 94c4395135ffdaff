"""Reader for the CCD sample queries (Wang et al. 2021 benchmark format).

The benchmark stores every coordinate as a rational number ``numerator/denominator``
with a power-of-two denominator, so parsing both as Python integers and dividing gives
the exact ``float64`` value (Python's ``int / int`` is correctly rounded).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = ["SampleQueries", "load_sample_file", "load_sample_queries", "sample_files"]


class SampleQueries(NamedTuple):
    """Queries of one kind read from the sample data.

    Attributes:
        x0: Positions at ``t = 0``, shape ``(n, 4, 3)``.
        x1: Positions at ``t = 1``, shape ``(n, 4, 3)``.
        truth: Exact ground truth, shape ``(n,)``, ``True`` where the query collides.
        scene: Scene (directory) name of each query, shape ``(n,)``.
    """

    x0: npt.NDArray[np.float64]
    x1: npt.NDArray[np.float64]
    truth: npt.NDArray[np.bool_]
    scene: npt.NDArray[np.str_]


def load_sample_file(path: str | Path) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """Read one CSV file of the sample queries.

    Args:
        path: A ``data_*.csv`` file: 8 rows per query, 7 integer columns per row.

    Returns:
        ``(x, truth)``: positions of shape ``(n, 8, 3)`` (rows in file order: the four
        points at ``t = 0``, then the four at ``t = 1``) and the ground truth ``(n,)``.

    Raises:
        ValueError: If the file is not a whole number of 8-row queries of 7 columns.
    """
    with open(path, newline="") as fh:
        rows = [row for row in csv.reader(fh) if row]
    if len(rows) % 8 or any(len(r) != 7 for r in rows):
        raise ValueError(f"{path}: expected 8 rows of 7 integers per query")
    vals = [[int(r[2 * k]) / int(r[2 * k + 1]) for k in range(3)] for r in rows]
    x = np.asarray(vals, dtype=np.float64).reshape(-1, 8, 3)
    truth = np.asarray([int(r[6]) for r in rows[::8]], dtype=np.int64) == 1
    return x, truth


def sample_files(root: str | Path, kind: str) -> list[Path]:
    """CSV files of one kind under the sample data root.

    Args:
        root: The ``ccd-sample-queries`` directory.
        kind: ``"vertex-face"`` or ``"edge-edge"``.

    Returns:
        The files, sorted by path.
    """
    return sorted(Path(root).glob(f"*/{kind}/*.csv"))


def load_sample_queries(root: str | Path, kind: str) -> SampleQueries:
    """Read every query of one kind under the sample data root (all scenes).

    Args:
        root: The ``ccd-sample-queries`` directory.
        kind: ``"vertex-face"`` or ``"edge-edge"``.

    Returns:
        All queries of that kind, concatenated over scenes and files.

    Raises:
        FileNotFoundError: If no file of that kind exists under ``root``.
    """
    if kind not in ("vertex-face", "edge-edge"):
        raise ValueError(f"kind must be 'vertex-face' or 'edge-edge', got {kind!r}")
    files = sample_files(root, kind)
    if not files:
        raise FileNotFoundError(f"no {kind} CSV files under {root}")
    xs, truths, scenes = [], [], []
    for f in files:
        x, truth = load_sample_file(f)
        xs.append(x)
        truths.append(truth)
        scenes.append(np.full(len(truth), f.parts[-3]))
    x = np.concatenate(xs)
    return SampleQueries(
        x0=np.ascontiguousarray(x[:, :4]),
        x1=np.ascontiguousarray(x[:, 4:]),
        truth=np.concatenate(truths),
        scene=np.concatenate(scenes),
    )
