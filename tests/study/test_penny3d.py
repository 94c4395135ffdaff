"""3D penny cracks: the inclined (mixed-mode) load, the conforming gmsh peer, the
mixed-mode front integral, and rank independence. Tiny meshes (a/h = 2): these check
wiring, signs and symmetry, not accuracy (the accuracy is measured by
``vnode-study penny``, docs/accuracy.md)."""

from __future__ import annotations

import csv

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.study.penny import (
    PennyCase,
    conforming_penny_mesh,
    penny_reference,
    remote_tractions,
    run_penny,
    split_penny_nodes,
)
from vnode_dolfinx.study.sif import penny_K, penny_shear_K

pytest.importorskip("gmsh")

TINY = {"a": 0.2, "h": 0.1, "grading": 1.6, "h_far": 0.25, "stations": 4}


@pytest.mark.parametrize("nu", [0.0, 0.3])
def test_penny_shear_reference(nu):
    """Kassir and Sih: K_II(0) = 4 tau sqrt(a/pi) / (2 - nu), K_III(90) = (1 - nu) of
    that; pure tension (tilt 0) has no shear modes."""
    a, tau = 0.3, 2.0
    k2, k3 = penny_shear_K(tau, a, nu, np.deg2rad([0.0, 90.0]))
    k0 = 4 * tau * np.sqrt(a / np.pi) / (2 - nu)
    assert np.allclose([k2[0], k3[1]], [k0, (1 - nu) * k0])
    assert np.allclose([k2[1], k3[0]], 0.0, atol=1e-14)
    ref = penny_reference(PennyCase(a=a, sigma=tau, tilt=0.0), [10.0, 100.0])
    assert np.allclose(ref["K_I"], penny_K(tau, a)) and not ref["K_II"].any()


def test_remote_tractions_are_the_tilted_stress():
    """The face tractions are sigma m m^T . nu on all six faces: balanced."""
    case = PennyCase(tilt=30.0, sigma=2.0)
    tr = remote_tractions(case)
    assert len(tr) == 6
    total = np.sum([np.asarray(t.value) for t in tr], axis=0)
    assert np.allclose(total, 0.0)
    m = np.array([0.5, 0.0, np.sqrt(3) / 2])
    top = [t for t in tr if t.where(np.array([[0.3], [0.4], [case.side]]))[0]]
    assert np.allclose(np.asarray(top[0].value), 2.0 * m[2] * m)


def test_conforming_penny_mesh_is_split_on_the_disc():
    """The disc is a surface of mesh faces; its inner nodes are duplicated, the front
    nodes (on the circle) are not, and the cells below take the copies."""
    case = PennyCase(method="conforming", **TINY)
    x, cells = conforming_penny_mesh(case)
    d = x[cells[:, 1:]] - x[cells[:, :1]]
    assert (np.linalg.det(d) > 0).all()
    c = np.full(3, 0.5)
    xs, cs, m = split_penny_nodes(x, cells, c, case.a)
    assert m > 0 and len(xs) == len(x) + m
    rho = np.linalg.norm(xs[:, :2] - c[:2], axis=1)
    on = np.abs(xs[:, 2] - 0.5) < 1e-9
    front = on & (np.abs(rho - case.a) < 1e-6)
    assert front.sum() >= 8
    copies = np.arange(len(x), len(xs))
    below = xs[cs].mean(axis=1)[:, 2] < 0.5
    uses_copy = np.isin(cs, copies).any(axis=1)
    assert not (uses_copy & ~below).any() and uses_copy.any()
    with pytest.raises(ValueError, match="not a surface of mesh faces"):
        split_penny_nodes(x, cells, c + [0, 0, 0.013], case.a)


@pytest.fixture(scope="module")
def inclined():
    """Tiny inclined penny runs (tilt 45 degrees), embedded and conforming (serial)."""
    return {
        m: run_penny(PennyCase(method=m, tilt=45.0, **TINY), MPI.COMM_SELF)
        for m in ("embedded", "conforming")
    }


@pytest.mark.parametrize("method", ["embedded", "conforming"])
def test_inclined_penny_modes_have_the_right_signs(inclined, method):
    """Shear along x: K_II follows cos(phi), K_III sin(phi) with the signs of the
    reference, K_I is positive everywhere; every mode within 50 % of the reference's
    largest value even on this a/h = 2 mesh."""
    r = inclined[method]
    st = r.stations
    for s in st:
        assert s["K_I_mixed"] > 0
        for m in ("K_II", "K_III"):
            if abs(s[f"reference_{m}"]) > 0.3 * max(abs(t[f"reference_{m}"]) for t in st):
                assert np.sign(s[m]) == np.sign(s[f"reference_{m}"]), (method, m, s)
    err = r.errors()
    for m in ("K_I", "K_II", "K_III"):
        assert np.abs(err[m]).max() < 0.5, (method, m, err[m])
    d = r.as_dict()
    assert d["num_dofs"] > 0 and set(d["max_abs_error"]) >= {"K_I", "K_II", "K_III"}


@pytest.mark.mpi
@pytest.mark.parametrize("method", ["embedded"])
def test_penny_errors_same_on_any_number_of_ranks(comm, assert_all, method):
    """COMM_WORLD errors == the serial ones each rank computes on COMM_SELF (1e-10).

    CG stops at rtol 1e-12 (rank differences measured 2e-12 on 2 and 3 ranks); at
    1e-14 the residual reaches round-off (5e-14) and CG may report an indefinite
    preconditioner (PETSc reason -8), which failed a CI run."""
    if comm.size == 1:
        pytest.skip("nothing to compare on one rank")
    case = PennyCase(method=method, tilt=45.0, rtol=1e-12, **TINY)
    par = run_penny(case, comm).errors()
    ser = run_penny(case, MPI.COMM_SELF).errors()
    for key, e in ser.items():
        diff = float(np.abs(par[key] - e).max())
        assert_all(diff < 1e-10, f"{method} {key}: {diff:.3g}")


# ------------------------------------------------------- sharper 2D references
def test_richardson_recovers_a_power_law():
    """K(n) = K_inf + C n^-p: exact for p in [0.5, 3]; first order otherwise."""
    from vnode_dolfinx.study.references import doubling_limit

    ns = [20, 40, 80, 160]
    for p in (0.7, 1.0, 2.0):
        K = [1.5 - 0.8 * n**-p for n in ns]
        K_inf, q = doubling_limit(ns, K)
        assert abs(K_inf - 1.5) < 1e-12 and abs(q - p) < 1e-9
    K_inf, q = doubling_limit(ns, [1.0, 1.2, 1.1, 1.15])  # not monotone: first order
    assert q == 1.0 and abs(K_inf - 1.2) < 1e-12
    with pytest.raises(ValueError, match="double"):
        doubling_limit([10, 30, 90], [1, 2, 3])


def test_rescore_and_reference_cache(tmp_path):
    """Rows rescored against a cached reference; a missing case is an error."""
    from vnode_dolfinx.study.convergence import read_rows
    from vnode_dolfinx.study.references import load_reference, rescore, write_references

    rows = [
        {
            "curve": "conforming, structured",
            "method": "conforming",
            "mesh": "structured",
            "tip_placement": "mesh",
            "refine": 1.0,
            "enrich": "none",
            "n": n,
            "dofs": 10 * n,
            "wall_time": 0.01 * n,
            "solve_time": 0.0,
            "mesh_time": 0.0,
            "body_time": 0.0,
            "sif_time": 0.0,
            "K_I": 2.0 - 1.0 / n,
            "K_ref": 1.99,
            "error": 0.0,
            "signed_error": 0.0,
        }
        for n in (10, 20, 40)
    ]
    with open(tmp_path / "x.csv", "w", newline="") as f:  # as write_report writes it
        w = csv.DictWriter(f, fieldnames=["case", *rows[0]])
        w.writeheader()
        for r in rows:
            w.writerow({"case": "sent", **r})
    [(case, back)] = read_rows(tmp_path / "x.csv")
    assert case == "sent" and back[2]["n"] == 40
    path = write_references([{"case": "sent", "K_ref": 2.0}], tmp_path / "ref.json")
    ref = load_reference(path, "sent")
    new = rescore(back, ref["K_ref"])
    assert np.allclose([r["signed_error"] for r in new], [-0.05, -0.025, -0.0125])
    with pytest.raises(ValueError, match="no case 'centre'"):
        load_reference(path, "centre")


@pytest.mark.slow
def test_cli_reference_rescore_and_penny_bad_input(tmp_path, capsys):
    """``vnode-study reference --rescore`` writes the rescored report; ``penny`` with
    a resolution coarser than a/2 is an error (exit 2)."""
    from vnode_dolfinx.study import cli

    rows = [
        {
            "case": "sent",
            "curve": "conforming, structured",
            "method": "conforming",
            "mesh": "structured",
            "tip_placement": "mesh",
            "refine": 1.0,
            "enrich": "none",
            "n": n,
            "dofs": 10 * n,
            "wall_time": 0.01 * n,
            "solve_time": 0.0,
            "mesh_time": 0.0,
            "body_time": 0.0,
            "sif_time": 0.0,
            "K_I": 2.0 - 1.0 / n,
            "K_ref": 1.99,
            "error": 0.0,
            "signed_error": 0.0,
        }
        for n in (10, 20, 40)
    ]
    with open(tmp_path / "c.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    ref = tmp_path / "ref.json"
    ref.write_text('{"sent": {"case": "sent", "K_ref": 2.0, "relative_error_estimate": 1e-4}}')
    args = ["reference", "--rescore", str(tmp_path / "c.csv"), "--output", str(ref)]
    assert cli.main([*args, "--out", str(tmp_path / "o"), "--name", "s"]) == 0
    text = (tmp_path / "o" / "s.md").read_text()
    assert "Reference K_I = 2.00000 (sharp reference" in text and "-1.25 %" in text
    assert cli.main(["penny", "--a-over-h", "1", "--out", str(tmp_path / "p")]) == 2
    assert "mesh size h" in capsys.readouterr().err
