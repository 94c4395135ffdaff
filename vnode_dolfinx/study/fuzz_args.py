"""Malformed arguments: random bad values for every argument of the cut core's and the
cut body's public functions, each of which must be refused.

A *case* replaces one argument of one valid call by a malformed value of one
*category*: a wrong shape, a wrong dtype (complex, boolean, strings), NaN or inf,
an empty array, an id out of range, a non-integer id, or a value of the wrong type
(None, a string, a dict, an object). :func:`core_cases` draws them for the NumPy core
(:mod:`vnode_dolfinx.core`), :func:`body_cases` for a
:class:`~vnode_dolfinx.bridge.CutBody` (the draws depend only on the seed, so every
rank draws the same cases). :func:`refusal_failure` says what is wrong with one call:
it must raise ValueError or TypeError (CutError and MeshError are ValueErrors) whose
message names the argument, and leave the state it was given unchanged.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vnode_dolfinx.core import (
    Blade,
    CutState,
    ParentMesh,
    Scalpel,
    build_topology,
    cut_blade,
    cut_cells_with_planes,
    cut_elements,
    cut_level_set,
    cut_plane,
    material_surface,
    sculpt,
    swept_blade,
)

__all__ = [
    "CATEGORIES",
    "Case",
    "body_cases",
    "core_cases",
    "refusal",
    "refusal_failure",
    "state_snapshot",
]

#: Categories of malformed values.
CATEGORIES = (
    "shape",
    "dtype",
    "nan",
    "inf",
    "empty",
    "range",
    "non_integer",
    "type",
)


@dataclass(frozen=True)
class Case:
    """One malformed call.

    Attributes:
        function: the function or method called (e.g. ``"cut_plane"``).
        argument: the malformed argument.
        category: one of :data:`CATEGORIES`.
        value: the malformed value (for the report).
        call: ``call(target)`` makes the call (target: a CutState or a CutBody).
        names: words of which the error message must contain one (the argument
            and its aliases in messages).
    """

    function: str
    argument: str
    category: str
    value: object
    call: Callable
    names: tuple[str, ...]

    def label(self) -> str:
        v = repr(self.value)
        return f"{self.function}({self.argument}={v[:60]}) [{self.category}]"


# ------------------------------------------------------------------ bad values
class _Opaque:
    """An object no function accepts."""

    def __repr__(self) -> str:
        return "<object>"


def _bad_type(rng: np.random.Generator):
    return [None, "abc", {"a": 1}, _Opaque(), b"\x00"][int(rng.integers(5))]


def _bad_reals(rng: np.random.Generator, good: np.ndarray, cats: tuple[str, ...]):
    """A malformed version of a real array ``good``: ``(category, value)``."""
    cat = cats[int(rng.integers(len(cats)))]
    a = np.array(good, dtype=np.float64)
    if cat == "shape":
        choice = int(rng.integers(3))
        if choice == 0:
            # one more value (1D) or two more columns (never 2 or 3 columns again)
            v = np.concatenate([a.ravel(), [0.5]])
            v = v.reshape(-1) if a.ndim == 1 else np.resize(v, (a.shape[0], a.shape[-1] + 2))
        elif choice == 1:
            v = np.stack([a, a, a, a], axis=-1)  # a trailing 4: never a gdim
        else:
            v = a.ravel()[:-1] if a.size > 1 else np.zeros((2, 2, 2))
        return cat, v
    if cat == "dtype":
        choice = int(rng.integers(3))
        if choice == 0:
            return cat, a + 1j
        if choice == 1:
            return cat, a > a.mean()
        return cat, np.full(a.shape, "x")
    if cat == "nan" or cat == "inf":
        v = a.copy()
        v.flat[int(rng.integers(v.size))] = np.nan if cat == "nan" else -np.inf
        return cat, v
    if cat == "empty":
        return cat, np.zeros((0,) + a.shape[1:])
    return "type", _bad_type(rng)


def _bad_ids(rng: np.random.Generator, good: np.ndarray, n: int, cats: tuple[str, ...]):
    """A malformed version of an id array ``good`` (ids in ``[0, n)``)."""
    cat = cats[int(rng.integers(len(cats)))]
    a = np.array(good, dtype=np.int64)
    if cat == "range":
        v = a.copy()
        v[int(rng.integers(len(v)))] = [n, -1, n + 10**6, -(10**9)][int(rng.integers(4))]
        return cat, v
    if cat == "non_integer":
        v = a.astype(np.float64)
        v[int(rng.integers(len(v)))] += [0.5, 0.25, np.nan, np.inf][int(rng.integers(4))]
        return cat, v
    if cat == "dtype":
        return cat, [np.full(a.shape, "1"), a + 0j, np.ones(a.shape, bool)][int(rng.integers(3))]
    return "type", _bad_type(rng)


# ------------------------------------------------------------------ core cases
_REAL = ("shape", "dtype", "nan", "inf", "empty", "type")
_IDS = ("range", "non_integer", "dtype", "type")


def _plane_args(parent: ParentMesh):
    g = parent.gdim
    return np.full(g, 0.5) + 0.013, np.eye(g)[0] + 0.1 * np.eye(g)[g - 1]


def _cells_args(parent: ParentMesh):
    cells = np.array([0, parent.num_cells - 1], dtype=np.int64)
    pts = parent.x[parent.cells[cells]].mean(axis=1)
    nrm = np.tile(np.eye(parent.gdim)[0] + 0.2, (2, 1))
    return cells, pts, nrm


def _core_specs(state: CutState):
    """``(function, argument, kind, good, names, call(state, value))`` of the core."""
    parent = state.parent
    p, n = _plane_args(parent)
    phi = parent.x[:, 0] - 0.513
    cells, pts, nrm = _cells_args(parent)
    g = parent.gdim
    if g == 3:
        e0 = np.array([[0.37, -0.1, 1.1], [0.37, 1.1, 1.1]])
        poses = np.stack([e0, e0 - [0.0, 0.0, 1.2]])
    else:
        poses = np.array([[0.37, -0.1], [0.37, 1.1]])
    blade = swept_blade(poses)
    nv, nc = parent.num_vertices, parent.num_cells
    le = len(parent.tables.local_edges)
    lam = np.full((1, le), 0.5)
    return [
        ("cut_plane", "point", "real", p, ("point",), lambda s, v: cut_plane(s, v, n)),
        ("cut_plane", "normal", "real", n, ("normal",), lambda s, v: cut_plane(s, p, v)),
        ("cut_level_set", "phi", "real", phi, ("phi",), lambda s, v: cut_level_set(s, v)),
        (
            "cut_level_set",
            "phi",
            "callable",
            phi,
            ("phi",),
            lambda s, v: cut_level_set(s, lambda x: v),
        ),
        (
            "cut_level_set",
            "on_conflict",
            "option",
            "skip",
            ("on_conflict",),
            lambda s, v: cut_level_set(s, phi, on_conflict=v),
        ),
        ("sculpt", "phi", "real", phi, ("phi",), lambda s, v: sculpt(s, v)),
        (
            "sculpt",
            "indelible",
            "ids",
            (np.array([0, nv - 1]), nv),
            ("indelible",),
            lambda s, v: sculpt(s, phi, indelible=v),
        ),
        (
            "cut_cells_with_planes",
            "cells",
            "ids",
            (cells, nc),
            ("cell",),
            lambda s, v: cut_cells_with_planes(s, v, pts, nrm),
        ),
        (
            "cut_cells_with_planes",
            "points",
            "real",
            pts,
            ("points", "point"),
            lambda s, v: cut_cells_with_planes(s, cells, v, nrm),
        ),
        (
            "cut_cells_with_planes",
            "normals",
            "real",
            nrm,
            ("normals", "normal"),
            lambda s, v: cut_cells_with_planes(s, cells, pts, v),
        ),
        (
            "cut_cells_with_planes",
            "on_conflict",
            "option",
            "raise",
            ("on_conflict",),
            lambda s, v: cut_cells_with_planes(s, cells, pts, nrm, on_conflict=v),
        ),
        (
            "cut_elements",
            "cells",
            "ids",
            (np.array([3]), nc),
            ("cell",),
            lambda s, v: cut_elements(s, v, [1], lam),
        ),
        (
            "cut_elements",
            "cut_bits",
            "ids",
            (np.array([1]), 1 << len(parent.tables.local_edges) + 1 if parent.k == 4 else 8),
            ("cut_bits", "bitmask", "cut comb"),
            lambda s, v: cut_elements(s, [3], v, lam),
        ),
        (
            "cut_elements",
            "lam",
            "lam",
            lam,
            ("lam", "fraction"),
            lambda s, v: cut_elements(s, [3], [1], v),
        ),
        ("cut_blade", "blade", "object", blade, ("blade",), lambda s, v: cut_blade(s, v)),
        (
            "Blade",
            "vertices",
            "real",
            blade.vertices,
            ("vertices",),
            lambda s, v: Blade(v, blade.faces),
        ),
        (
            "Blade",
            "faces",
            "ids",
            (blade.faces, len(blade.vertices)),
            ("faces",),
            lambda s, v: Blade(blade.vertices, v),
        ),
        (
            "swept_blade",
            "edge_poses",
            "real",
            poses,
            ("edge_poses", "scalpel", "poses"),
            lambda s, v: swept_blade(v),
        ),
        ("Scalpel", "edge", "real", poses[0], ("edge",), lambda s, v: Scalpel(v)),
        (
            "Scalpel.move_to",
            "edge",
            "real",
            poses[1],
            ("edge", "pose"),
            lambda s, v: Scalpel(poses[0]).move_to(v),
        ),
        ("CutState.empty", "eps", "eps", 1e-10, ("eps",), lambda s, v: CutState.empty(s.parent, v)),
        ("build_topology", "state", "object", state, ("state",), lambda s, v: build_topology(v)),
        (
            "build_topology",
            "previous",
            "object",
            None,
            ("previous",),
            lambda s, v: build_topology(s, previous=v),
        ),
        (
            "material_surface",
            "topo",
            "object",
            None,
            ("SimTopology", "topo"),
            lambda s, v: material_surface(v),
        ),
        ("cut_plane", "state", "object", state, ("state",), lambda s, v: cut_plane(v, p, n)),
        (
            "ParentMesh.from_arrays",
            "x",
            "real",
            parent.x,
            ("x", "node", "coordinate", "positions"),
            lambda s, v: ParentMesh.from_arrays(v, parent.cells),
        ),
        (
            "ParentMesh.from_arrays",
            "cells",
            "ids",
            (parent.cells, nv),
            ("cell", "vertex ids"),
            lambda s, v: ParentMesh.from_arrays(parent.x, v),
        ),
        (
            "ParentMesh.from_arrays",
            "degenerate_tol",
            "scalar",
            1e-12,
            ("degenerate_tol",),
            lambda s, v: ParentMesh.from_arrays(parent.x, parent.cells, degenerate_tol=v),
        ),
    ]


def _draw(rng: np.random.Generator, kind: str, good, allow_none: bool = False):
    """``(category, value)`` of a malformed value for an argument of ``kind``."""
    if kind == "real":
        return _bad_reals(rng, good, _REAL)
    if kind == "ids":
        cat, v = _bad_ids(rng, good[0], good[1], _IDS)
        return (cat, "abc") if v is None else (cat, v)  # None: the default of optional ids
    if kind == "lam":  # NaN and None are allowed (no new node on that edge; no lam)
        cat, v = _bad_reals(rng, good, ("shape", "dtype", "inf", "empty", "type"))
        return (cat, "abc") if v is None else (cat, v)
    if kind == "callable":  # a level set callable that returns garbage
        cat, v = _bad_reals(rng, good, ("shape", "dtype", "nan", "inf", "empty"))
        return cat, v
    if kind == "option":
        return "type", ["bogus", 3, None, ""][int(rng.integers(4))]
    if kind in ("scalar", "eps"):
        bad = [-1.0, np.inf, "1e-3", None, 1j, True] + ([0.7, 0.0] if kind == "eps" else [])
        if rng.random() < 0.3:
            return "nan", np.nan
        return "range", bad[int(rng.integers(len(bad)))]
    v = _bad_type(rng)
    if v is None and not allow_none:
        v = "abc"
    return "type", v


def core_cases(seed: int, state: CutState, n: int) -> list[Case]:
    """``n`` random malformed calls of the core on ``state`` (from ``seed``)."""
    rng = np.random.default_rng([int(seed), 19])
    specs = _core_specs(state)
    out = []
    for _ in range(int(n)):
        fn, arg, kind, good, names, call = specs[int(rng.integers(len(specs)))]
        cat, value = _draw(rng, kind, good)
        out.append(Case(fn, arg, cat, value, (lambda c, v: lambda t: c(t, v))(call, value), names))
    return out


# ------------------------------------------------------------------ body cases
def _body_specs(body, parent: ParentMesh):
    """As :func:`_core_specs`, for a CutBody (global numbering = ``parent``'s)."""
    lp = body.local
    nv, nc = lp.num_global_vertices, lp.num_global_cells
    p, n = _plane_args(parent)
    phi = np.linspace(-1.0, 1.0, nv)
    cells, pts, nrm = _cells_args(parent)
    return [
        ("CutBody.cut_plane", "point", "real", p, ("point",), lambda b, v: b.cut_plane(v, n)),
        ("CutBody.cut_plane", "normal", "real", n, ("normal",), lambda b, v: b.cut_plane(p, v)),
        ("CutBody.cut_level_set", "phi", "real", phi, ("phi",), lambda b, v: b.cut_level_set(v)),
        (
            "CutBody.cut_level_set",
            "phi",
            "callable",
            np.zeros(lp.parent.num_vertices),
            ("cut_level_set",),
            lambda b, v: b.cut_level_set(lambda x: v if len(v) != len(x) else v[: len(x)]),
        ),
        ("CutBody.sculpt", "phi", "real", phi, ("phi",), lambda b, v: b.sculpt(v)),
        (
            "CutBody.sculpt",
            "indelible",
            "ids",
            (np.array([0, nv - 1]), nv),
            ("indelible",),
            lambda b, v: b.sculpt(phi, indelible=v),
        ),
        (
            "CutBody.cut_cells",
            "cells",
            "ids",
            (cells, nc),
            ("cells", "cell"),
            lambda b, v: b.cut_cells(v, pts, nrm),
        ),
        (
            "CutBody.cut_cells",
            "points",
            "real",
            pts,
            ("points", "point"),
            lambda b, v: b.cut_cells(cells, v, nrm),
        ),
        (
            "CutBody.cut_cells",
            "normals",
            "real",
            nrm,
            ("normals", "normal"),
            lambda b, v: b.cut_cells(cells, pts, v),
        ),
        ("CutBody.cut_blade", "blade", "object", None, ("blade",), lambda b, v: b.cut_blade(v)),
        ("CutBody.apply_cut", "fn", "object", None, ("fn",), lambda b, v: b.apply_cut(v)),
    ]


def body_cases(seed: int, body, parent: ParentMesh, n: int) -> list[Case]:
    """``n`` random malformed calls of a CutBody (the same on every rank for a seed).

    Args:
        seed: the seed.
        body: the CutBody.
        parent: the serial parent mesh the body was built from (its arrays), for
            valid per-cell planes.
        n: how many.
    """
    rng = np.random.default_rng([int(seed), 23])
    specs = _body_specs(body, parent)
    out = []
    for _ in range(int(n)):
        fn, arg, kind, good, names, call = specs[int(rng.integers(len(specs)))]
        cat, value = _draw(rng, kind, good, allow_none=True)
        if kind == "callable":
            v = np.asarray(value) if not isinstance(value, np.ndarray) else value
            value = v
        out.append(Case(fn, arg, cat, value, (lambda c, v: lambda t: c(t, v))(call, value), names))
    return out


# ------------------------------------------------------------------ checking
def state_snapshot(target) -> tuple:
    """What must not change: a CutState's arrays, or a CutBody's state, mesh, epoch
    and counts."""
    st = target if isinstance(target, CutState) else target.state
    arrays = tuple(np.array(a, copy=True) for a in (st.lam, st.mask, st.void, st.centre))
    if isinstance(target, CutState):
        return (st, arrays)
    return (st, arrays, target.mesh, target.epoch, target.summary())


def _same(a: tuple, b: tuple) -> bool:
    if a[0] is not b[0] or len(a) != len(b):
        return False
    for x, y in zip(a[1], b[1]):
        if not np.array_equal(x, y, equal_nan=True):
            return False
    return all(x is y or x == y for x, y in zip(a[2:], b[2:]))


def refusal(case: Case, target) -> tuple[str | None, str]:
    """Make the call and judge it.

    Args:
        case: the malformed call.
        target: the CutState or CutBody it is made on (must be unchanged afterwards).

    Returns:
        ``(failure, raised)``: None if the call was refused as it should be, else
        what went wrong; and ``"ExceptionType: message"`` of what was raised (empty
        if nothing was), which must be the same on every rank.
    """
    before = state_snapshot(target)
    try:
        case.call(target)
    except (ValueError, TypeError) as e:
        msg = str(e)
        raised = f"{type(e).__name__}: {msg}"
        if not _same(before, state_snapshot(target)):
            return f"{case.label()}: raised but changed the state", raised
        if not any(re.search(re.escape(w), msg, flags=re.IGNORECASE) for w in case.names):
            return f"{case.label()}: the message does not name the argument: {msg[:200]}", raised
        return None, raised
    except Exception as e:
        raised = f"{type(e).__name__}: {e}"
        return f"{case.label()}: raised {raised} (not ValueError/TypeError)", raised
    return f"{case.label()}: accepted", ""


def refusal_failure(case: Case, target) -> str | None:
    """The failure of :func:`refusal` (None: refused as it should be)."""
    return refusal(case, target)[0]
