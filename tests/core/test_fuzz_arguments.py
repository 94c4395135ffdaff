"""Random malformed arguments to every public function of the cut core are refused
with a ValueError or TypeError naming the argument, the state unchanged
(vnode_dolfinx.study.fuzz_args; docs/reliability.md)."""

from __future__ import annotations

import numpy as np
import pytest

from vnode_dolfinx.core import (
    Blade,
    CutError,
    CutState,
    MeshError,
    ParentMesh,
    Scalpel,
    cut_plane,
    swept_blade,
)
from vnode_dolfinx.study import fuzz, fuzz_args

CASES_PER_KIND = 1000


@pytest.fixture(scope="module", params=fuzz.KINDS)
def state(request):
    parent = fuzz.fuzz_mesh(request.param)
    g = parent.gdim
    return cut_plane(CutState.empty(parent), np.full(g, 0.5), np.r_[1.0, np.full(g - 1, 0.2)])


def test_random_malformed_core_arguments_are_refused(state):
    cases = fuzz_args.core_cases(0, state, CASES_PER_KIND)
    assert {c.category for c in cases} >= {"shape", "dtype", "nan", "range", "type"}
    failures = [f for c in cases if (f := fuzz_args.refusal_failure(c, state)) is not None]
    assert not failures, "\n".join(failures[:10])


def test_an_accepted_argument_is_a_failure(state):
    """The judge can fail: a valid call is reported as accepted."""
    ok = fuzz_args.Case("cut_plane", "point", "none", None, lambda s: s, ("point",))
    assert fuzz_args.refusal_failure(ok, state).endswith("accepted")


TET3 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda: Blade(TET3, [[0, 1, 2.5]]), CutError, "blade faces must hold integer ids"),
        (lambda: Blade(TET3, [["0", "1", "2"]]), CutError, "blade faces must hold integer"),
        (lambda: Blade(TET3 + 1j, [[0, 1, 2]]), CutError, "blade vertices must hold real"),
        (lambda: Blade(object(), [[0, 1, 2]]), CutError, "blade vertices"),
        (lambda: swept_blade([[0.0, np.nan], [1.0, 1.0]]), CutError, "edge_poses must be finite"),
        (lambda: swept_blade("ab"), CutError, "edge_poses must hold real"),
        (lambda: Scalpel([0.5, np.inf]), CutError, "edge must be finite"),
        (lambda: Scalpel([0.5 + 1j, 0.5]), CutError, "edge must hold real"),
        (lambda: Scalpel([0.5, 0.5]).move_to({"a": 1}), CutError, "edge must"),
        (lambda: Scalpel([0.5, 0.5]).move_to([True, False]), CutError, "edge must hold real"),
        (lambda: CutState.empty(fuzz.fuzz_mesh("tri"), None), CutError, "eps must lie in"),
        (lambda: CutState.empty(fuzz.fuzz_mesh("tri"), 1j), CutError, "eps must lie in"),
        (lambda: CutState.empty(fuzz.fuzz_mesh("tri"), True), CutError, "eps must lie in"),
        (lambda: ParentMesh.from_arrays(object(), [[0, 1, 2]]), MeshError, "x must hold real"),
        (lambda: ParentMesh.from_arrays(TET3[:, :2] + 1j, [[0, 1, 2]]), MeshError, "x must"),
        (
            lambda: ParentMesh.from_arrays(TET3[:, :2], [[0, 1, 2]], degenerate_tol=True),
            MeshError,
            "degenerate_tol must be a finite number",
        ),
        (lambda: ParentMesh.from_arrays(TET3[:, :2], [[0, 1, np.nan]]), MeshError, "integer"),
    ],
)
def test_malformed_values_found_by_the_fuzzer_are_refused(call, error, match):
    with pytest.raises(error, match=match):
        call()
