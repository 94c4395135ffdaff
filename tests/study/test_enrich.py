"""Crack-tip enrichment of the virtual node replicas: branch functions, quadrature, an
exact Williams field, SENT accuracy against the plain methods, ranks, bad options."""

from __future__ import annotations

import json
from dataclasses import replace

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.bridge.cutbody import CutBody
from vnode_dolfinx.bridge.quasistatic import Grip, solve_quasistatic
from vnode_dolfinx.study import cli
from vnode_dolfinx.study.enrich import (
    TipEnrichment,
    branch_functions,
    check_enrich,
    parse_enrich,
    tip_rule,
)
from vnode_dolfinx.study.plates import (
    SifCase,
    check_case,
    crack_cuts,
    edge_crack,
    interior_crack,
    plate_mesh,
    run_sif,
)
from vnode_dolfinx.study.sif import interaction_integral, williams_fields

E, NU = 1.0, 0.3


def _err(res, i=0):
    return res.tips[i]["error_K_I"]


# ------------------------------------------------------------- ingredients
def test_branch_functions_match_finite_differences():
    rng = np.random.default_rng(3)
    xi = rng.normal(size=(50, 2))
    th = np.arctan2(xi[:, 1], xi[:, 0])
    F, dF = branch_functions(xi, th)
    r = np.hypot(xi[:, 0], xi[:, 1])
    assert np.allclose(F[:, 0], np.sqrt(r) * np.sin(th / 2))
    assert np.allclose(F[:, 3], np.sqrt(r) * np.cos(th / 2) * np.sin(th))
    eps = 1e-6
    for j in range(2):
        d = np.zeros(2)
        d[j] = eps
        xp, xm = xi + d, xi - d
        # stay on the branch of the point (no point sits within eps of the crack line)
        fp = branch_functions(xp, th + np.angle(np.exp(1j * (np.arctan2(xp[:, 1], xp[:, 0]) - th))))
        fm = branch_functions(xm, th + np.angle(np.exp(1j * (np.arctan2(xm[:, 1], xm[:, 0]) - th))))
        fd = (fp[0] - fm[0]) / (2 * eps)
        assert np.allclose(dF[:, :, j], fd, atol=1e-6 / np.sqrt(r.min()))
    # the Williams mode I displacement is a combination of the four functions
    u = williams_fields(xi, 1, E, NU)[0]
    coef, *_ = np.linalg.lstsq(F, u[:, 0], rcond=None)
    assert np.allclose(F @ coef, u[:, 0], atol=1e-12)


def test_tip_rule_integrates_one_over_r():
    """int_T 1/r dA over the unit right triangle with the singular corner at 0:
    sqrt(2) ln(1 + sqrt(2))."""
    bary, w = tip_rule(8)
    assert w.sum() == pytest.approx(0.5)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    x = bary @ tri
    got = 2 * 0.5 * np.sum(w / np.hypot(x[:, 0], x[:, 1]))  # |det| = 1
    assert got == pytest.approx(np.sqrt(2) * np.log(1 + np.sqrt(2)), rel=1e-6)


def test_enrich_options():
    assert parse_enrich("none") == "none"
    assert parse_enrich("tip") == "tip"
    assert parse_enrich("0.02") == 0.02
    assert parse_enrich(0.5) == 0.5
    for bad in ("foo", "-1", 0.0, float("nan"), "inf"):
        with pytest.raises(ValueError, match="enrich must be"):
            parse_enrich(bad)
    assert check_enrich(0.1, 0.15) == 0.1
    with pytest.raises(ValueError, match="half the distance"):
        check_enrich(0.2, 0.15)
    with pytest.raises(ValueError, match="half the crack length"):
        check_enrich(0.1, 0.3, half_length=0.05)
    sent = SifCase(edge_crack(1.0, 2.0, 0.3), enrich=0.2)
    with pytest.raises(ValueError, match="enrichment radius"):
        check_case(sent)
    centre = SifCase(interior_crack(1.0, 2.0, (0.45, 1.0), (0.55, 1.0)), enrich=0.06)
    with pytest.raises(ValueError, match="enrichment radius 0.06"):
        check_case(centre)
    with pytest.raises(ValueError, match="enrich must be"):
        check_case(replace(sent, enrich="ring"))


# ---------------------------------------------------- exact Williams field
def _patch_body(n: int, comm):
    """A 2 x 2 plate with an edge crack to its centre (the tip at (1, 1))."""
    plate = edge_crack(2.0, 2.0, 1.0)
    x = cells = cuts = None
    if comm.rank == 0:
        x, cells = plate_mesh(SifCase(plate, h=2.0 / n))
        sel, pts, nrm, _ = crack_cuts(x, cells, plate, "mesh")
        cuts = (sel, pts, nrm)
    cuts = comm.bcast(cuts, root=0)
    return CutBody.from_arrays(comm, x, cells, cuts=cuts)


def _patch_K(body, mode, K=(1.0, 0.5)):
    """The exact mixed-mode Williams displacement on the outer boundary; K by the
    interaction integral (radius 0.5) from the (enriched) solution."""
    tip, d = np.array([1.0, 1.0]), np.array([1.0, 0.0])

    def exact(p):
        xi = p[:, :2] - tip
        return K[0] * williams_fields(xi, 1, E, NU)[0] + K[1] * williams_fields(xi, 2, E, NU)[0]

    def outer(p):
        return (
            np.isclose(p[:, 0], 0) | np.isclose(p[:, 0], 2)
            | np.isclose(p[:, 1], 0) | np.isclose(p[:, 1], 2)
        )  # fmt: skip

    enr = []

    def augment(V, A, b, null_vecs):
        enr.append(TipEnrichment(body, V, [(tip, d)], mode, E, NU))
        return enr[0].augment(V, A, b, null_vecs)

    res = solve_quasistatic(
        body,
        E,
        NU,
        grips=[Grip(outer, lambda t, X: exact(X))],
        pc="lu",
        augment=None if mode == "none" else augment,
    )
    t = interaction_integral(
        body, res.u, [(tip, d)], E, NU, radius=0.5, enrichment=enr[0] if enr else None
    )[0]
    return abs(t.K_I / K[0] - 1), abs(t.K_II / K[1] - 1), (enr[0] if enr else None)


def test_enrichment_recovers_an_exact_williams_field(comm, assert_all):
    """The exact K field imposed on the boundary: P1 misses K by about 4 % (n = 20);
    the tip-cell enrichment cuts that by 4 to 8 times, the geometric one (radius 0.3)
    by more than 25 times."""
    body = _patch_body(20, comm)
    p1 = _patch_K(body, "none")[:2]
    tip = _patch_K(body, "tip")
    geo = _patch_K(body, 0.3)
    assert_all(min(p1) > 0.02, f"P1 {p1}")
    assert_all(max(tip[0] / p1[0], tip[1] / p1[1]) < 0.3, f"tip {tip[:2]} vs P1 {p1}")
    assert_all(max(geo[:2]) < 0.004, f"geometric {geo[:2]} vs P1 {p1}")
    assert_all(geo[2].info["relative_residual"] < 1e-10, str(geo[2].info))
    assert_all(geo[2].info["enriched_nodes"] == [30], str(geo[2].info))


def test_enrichment_must_not_touch_grips(comm, assert_all):
    body = _patch_body(10, comm)
    try:
        _patch_K(body, 0.95)
        got = None
    except ValueError as e:
        got = str(e)
    assert_all(got is not None and "Dirichlet" in got, f"got {got!r}")


# ------------------------------------------------------------------- SENT
def _sent(a_over_w, n, **kw):
    return SifCase(edge_crack(1.0, 2.0, a_over_w), h=1.0 / n, **kw)


@pytest.mark.parametrize("a_over_w, n, refine", [(0.2, 20, 16), (0.3, 40, 1), (0.5, 20, 16)])
def test_sent_enriched_within_two_percent(a_over_w, n, refine):
    """Acceptance band with the tip enrichment, at meshes where plain P1 needs more
    (a/W = 0.3 uniform n = 40: -4.0 % plain, -1.2 % enriched)."""
    res = run_sif(_sent(a_over_w, n, refine=refine, enrich="tip"))
    assert abs(_err(res)) < 0.02, res.tips
    t = res.tips[0]
    assert abs(t["K_II"]) < 0.01 * abs(t["K_I"])
    assert t["J"] == pytest.approx(t["G_from_K"], rel=0.01)
    assert res.info["enrichment"]["enriched_nodes"] == [5]  # 2 replicas + the cell ahead


def test_sent_enriched_beats_plain_embedded_and_conforming():
    """Same mesh: the enriched embedded crack is 3 times more accurate than the plain
    conforming mesh on a uniform mesh, 1.5 times on a graded one."""
    for n, refine, factor in ((40, 1, 0.4), (20, 16, 0.7)):
        conf = _err(run_sif(_sent(0.3, n, refine=refine, method="conforming")))
        emb = _err(run_sif(_sent(0.3, n, refine=refine)))
        enr = _err(run_sif(_sent(0.3, n, refine=refine, enrich="tip")))
        assert abs(enr) < factor * min(abs(conf), abs(emb)), (n, refine, enr, conf, emb)
    geo = _err(run_sif(_sent(0.3, 80, enrich=0.04)))
    assert abs(geo) < 0.002, geo


def test_centre_crack_enriched_on_gmsh():
    res = run_sif(
        SifCase(
            interior_crack(1.0, 2.0, (0.3, 1.0), (0.7, 1.0)),
            h=1.0 / 40,
            mesh="unstructured",
            enrich="tip",
        )
    )
    assert max(abs(_err(res, 0)), abs(_err(res, 1))) < 0.005, res.tips
    assert res.info["enrichment"]["enrichment_dofs"] == 80


def test_conforming_mesh_takes_the_enrichment_too():
    """The same enrichment on a conforming crack mesh (the tip at a vertex: the 8
    nodes of the cells around it)."""
    plain = run_sif(_sent(0.3, 40, method="conforming"))
    enr = run_sif(_sent(0.3, 40, method="conforming", enrich="tip"))
    assert abs(_err(enr)) < 0.35 * abs(_err(plain)), (_err(enr), _err(plain))
    assert enr.info["enrichment"]["enriched_nodes"] == [8]


@pytest.mark.mpi(2)
def test_tip_regions_sharing_a_cell_raise_on_all_ranks(comm, assert_all):
    case = SifCase(interior_crack(1.0, 2.0, (0.3, 1.0), (0.7, 1.0)), h=0.2, enrich="tip")
    try:
        run_sif(case, comm)
        got = None
    except ValueError as e:
        got = str(e)
    assert_all(got is not None and "share a cell" in got, f"got {got!r}")


# ------------------------------------------------------------------ ranks
@pytest.mark.mpi(2, 3)
@pytest.mark.parametrize(
    "mesh, refine, enrich",
    [("structured", 1, "tip"), ("unstructured", 1, 0.05), ("structured", 8, 0.02)],
)
def test_enriched_K_same_on_any_number_of_ranks(comm, assert_all, mesh, refine, enrich):
    case = SifCase(
        interior_crack(1.0, 2.0, (0.3, 0.9), (0.7, 1.1)),
        h=1.0 / 30 * min(refine, 2),
        mesh=mesh,
        refine=refine,
        enrich=enrich,
    )
    par = run_sif(case, comm)
    ser = run_sif(case, MPI.COMM_SELF)
    pe, se = par.info["enrichment"], ser.info["enrichment"]
    assert_all(pe["enriched_nodes"] == se["enriched_nodes"], f"{pe} vs {se}")
    for tp, ts in zip(par.tips, ser.tips):
        for key in ("K_I", "K_II", "J"):
            rel = abs(tp[key] - ts[key]) / abs(ts["K_I"])
            assert_all(rel < 1e-8, f"{key}: {tp[key]!r} vs serial {ts[key]!r}")


# -------------------------------------------------------------------- CLI
def test_cli_sif_enrich(capsys, comm):
    args = ["sif", "--edge-crack", "0.3", "--h", "0.025", "--enrich", "tip", "--indent", "0"]
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    if comm.rank == 0:
        d = json.loads(out)
        assert d["case"]["enrich"] == "tip"
        assert d["enrichment"]["enrichment_dofs"] == 40
        assert abs(d["tips"][0]["error_K_I"]) < 0.015
    assert cli.main(["sif", "--edge-crack", "0.3", "--enrich", "ring"]) == 2
    assert cli.main(["sif", "--penny", "0.15", "--enrich", "tip"]) == 2
    err = capsys.readouterr().err
    if comm.rank == 0:
        assert "enrich must be" in err and "2D only" in err


def test_cli_convergence_with_enrichment(mpi_tmp_path, comm, capsys):
    out = mpi_tmp_path / "conv"
    args = ["convergence", "--cases", "sent", "--n", "10", "20", "--meshes", "structured"]
    args += ["--enrich", "none", "tip", "--out", str(out)]
    assert cli.main(args) == 0
    comm.barrier()
    text = (out / "sif_convergence.md").read_text()
    assert "embedded+tip, structured" in text
    assert "embedded+tip, structured / conforming, structured" in text
    csv = (out / "sif_convergence.csv").read_text()
    assert "enrichment_dofs" in csv.splitlines()[0]
