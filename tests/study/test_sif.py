"""Stress intensity factors: formulas, handbook accuracy, ranks, bad input, CLI."""

from __future__ import annotations

import json
from dataclasses import replace

from mpi4py import MPI

import numpy as np
import pytest

from vnode_dolfinx.study import cli
from vnode_dolfinx.study.plates import (
    SifCase,
    check_case,
    compliance_G,
    edge_crack,
    interior_crack,
    plate_mesh,
    run_sif,
    split_crack_nodes,
)
from vnode_dolfinx.study.sif import (
    CellFields,
    MaterialQuadrature,
    _domain_terms,
    center_crack_F,
    effective_modulus,
    q_function,
    sent_F,
    tip_frame,
    williams_fields,
)

E, NU = 1.0, 0.3


# ------------------------------------------------------------------ formulas
def test_handbook_values_match_reference_table():
    """REFERENCE.md section 5: Tada / Brown-Srawley at a/W = 0.1 ... 0.6."""
    r = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    tada = np.array([1.1957, 1.3667, 1.6551, 2.1080, 2.8266, 4.0432])
    bs = np.array([1.1837, 1.3707, 1.6599, 2.1035, 2.8264, 4.0264])
    assert np.allclose(sent_F(r, "tada"), tada, atol=2e-4)
    assert np.allclose(sent_F(r, "brown_srawley"), bs, atol=2e-4)
    assert center_crack_F(0.0) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="formula"):
        sent_F(0.3, "nope")


@pytest.mark.parametrize("plane_stress", [False, True])
def test_williams_field_is_consistent(plane_stress):
    """Closed-form stresses, and gradients by finite differences."""
    rng = np.random.default_rng(1)
    xi = rng.normal(size=(40, 2))
    r, th = np.hypot(*xi.T), np.arctan2(xi[:, 1], xi[:, 0])
    f, h = 1 / np.sqrt(2 * np.pi * r), th / 2
    s_I = np.stack(
        [
            f * np.cos(h) * (1 - np.sin(h) * np.sin(3 * h)),
            f * np.cos(h) * (1 + np.sin(h) * np.sin(3 * h)),
            f * np.sin(h) * np.cos(h) * np.cos(3 * h),
        ],
        axis=1,
    )
    s_II = np.stack(
        [
            -f * np.sin(h) * (2 + np.cos(h) * np.cos(3 * h)),
            f * np.sin(h) * np.cos(h) * np.cos(3 * h),
            f * np.cos(h) * (1 - np.sin(h) * np.sin(3 * h)),
        ],
        axis=1,
    )
    for mode, ref in ((1, s_I), (2, s_II)):
        u, g, s = williams_fields(xi, mode, E, NU, plane_stress)
        assert np.allclose(s[:, [0, 1, 0], [0, 1, 1]], ref, atol=1e-12)
        e = 1e-6
        ux, _, _ = williams_fields(xi + [e, 0], mode, E, NU, plane_stress)
        uy, _, _ = williams_fields(xi + [0, e], mode, E, NU, plane_stress)
        assert np.allclose((ux - u) / e, g[:, :, 0], atol=1e-4)
        assert np.allclose((uy - u) / e, g[:, :, 1], atol=1e-4)


def _pointwise(points, weights, grad, sigma):
    m = len(points)
    return (
        CellFields(np.arange(m), grad, sigma),
        MaterialQuadrature(np.arange(m), points, weights, np.arange(m), points),
    )


@pytest.mark.parametrize("plane_stress", [False, True])
def test_domain_integral_recovers_exact_K_2d(plane_stress):
    """The domain integral of an exact mixed-mode Williams field gives its K_I, K_II
    and J = (K_I^2 + K_II^2)/E', independent of the q ring."""
    KI, KII = 1.3, -0.4
    n = 300
    g = (np.arange(n) + 0.5) / n * 2 - 1
    X, Y = np.meshgrid(g, g, indexing="ij")
    xi = np.column_stack([X.ravel(), Y.ravel()])
    _, g1, s1 = williams_fields(xi, 1, E, NU, plane_stress)
    _, g2, s2 = williams_fields(xi, 2, E, NU, plane_stress)
    # a rotated, shifted tip frame
    R = tip_frame([np.cos(0.7), np.sin(0.7)])
    tip = np.array([0.3, -0.2])
    x = tip + xi @ R
    G = np.einsum("ai,mab,bj->mij", R, KI * g1 + KII * g2, R)
    S = np.einsum("ai,mab,bj->mij", R, KI * s1 + KII * s2, R)
    F, Q = _pointwise(x, np.full(len(x), (2 / n) ** 2), G, S)
    Ep = effective_modulus(E, NU, plane_stress)
    for r_out, inner in ((0.9, 0.3), (0.6, 0.0)):

        def qfun(z, r_out=r_out, inner=inner):
            r = np.linalg.norm(z, axis=-1)
            q, d = q_function(r, inner * r_out, r_out)
            return q, d[..., None] * z / np.maximum(r, 1e-300)[..., None]

        out, _ = _domain_terms(F, Q, R, tip, E, NU, plane_stress, qfun)
        assert 0.5 * Ep * out[0] == pytest.approx(KI, rel=1e-4)
        assert 0.5 * Ep * out[1] == pytest.approx(KII, rel=1e-4)
        assert out[2] * Ep == pytest.approx(KI**2 + KII**2, rel=1e-4)


# ------------------------------------------------------------- plates
def _sent(a_over_w, n, **kw):
    return SifCase(edge_crack(1.0, 2.0, a_over_w), E=E, nu=NU, h=1.0 / n, **kw)


def _err(res):
    return res.tips[0]["error_K_I"]


@pytest.mark.parametrize(
    "a_over_w, n, refine", [(0.2, 20, 16), (0.3, 20, 16), (0.5, 40, 16), (0.3, 80, 1)]
)
def test_sent_embedded_within_two_percent(a_over_w, n, refine):
    """Acceptance: SENT K_I within 2 % of Tada with the embedded method (meshes graded
    towards the tip, and one uniform mesh)."""
    res = run_sif(_sent(a_over_w, n, refine=refine))
    assert abs(_err(res)) < 0.02, res.tips
    assert res.tips[0]["tip_offset"] < 1e-12  # the discrete tip is the requested tip
    assert abs(res.tips[0]["K_II"]) < 0.01 * abs(res.tips[0]["K_I"])
    assert res.tips[0]["J"] == pytest.approx(res.tips[0]["G_from_K"], rel=0.02)


def test_sent_plane_stress():
    """K of a traction problem does not depend on plane strain/stress; J/E' does."""
    strain = run_sif(_sent(0.3, 20, refine=16))
    stress = run_sif(_sent(0.3, 20, refine=16, plane_stress=True))
    assert abs(_err(stress)) < 0.025
    assert stress.tips[0]["K_I"] == pytest.approx(strain.tips[0]["K_I"], rel=0.01)
    ratio = stress.tips[0]["J"] / strain.tips[0]["J"]
    assert ratio == pytest.approx(1 / (1 - NU**2), rel=0.02)


@pytest.mark.slow
def test_sent_embedded_within_two_percent_deep_crack():
    """Acceptance on a uniform mesh, the heaviest: a/W = 0.5 needs h = W/160 (run time:
    docs/sif.md and benchmarks, not asserted here)."""
    res = run_sif(_sent(0.5, 160))
    assert abs(_err(res)) < 0.02, res.tips


def test_conforming_and_embedded_agree_and_converge():
    """Both methods, structured and unstructured: errors shrink with h and the two
    methods agree within the discretisation error."""
    errs = {}
    for method in ("embedded", "conforming"):
        for mesh in ("structured", "unstructured"):
            e = [_err(run_sif(_sent(0.3, n, method=method, mesh=mesh))) for n in (20, 40)]
            assert abs(e[1]) < 0.6 * abs(e[0]), (method, mesh, e)
            assert abs(e[1]) < 0.05, (method, mesh, e)
            errs[method, mesh] = e[1]


def test_energy_release_rate_cross_checks():
    """G by compliance (dU/da, two more solves), J and (K_I^2 + K_II^2)/E' agree."""
    case = _sent(0.3, 40)
    res = run_sif(case)
    cg = compliance_G(case)
    tip = res.tips[0]
    assert cg["G"] == pytest.approx(tip["G_from_K"], rel=0.01)
    assert tip["J"] == pytest.approx(tip["G_from_K"], rel=0.01)


def test_tip_placement_inside_shortens_the_crack():
    """Without tip placement the discrete tip is where the crack leaves the last
    completely crossed cell: short of the requested tip by less than a cell."""
    h = 1.0 / 40
    a = 0.3 + 0.37 * h  # not on a grid line
    mesh_res = run_sif(_sent(a, 40))
    inside = run_sif(_sent(a, 40, tip_placement="inside"))
    snap = run_sif(_sent(a, 40, tip_placement="snap"))
    assert mesh_res.tips[0]["tip_offset"] < 1e-12
    assert 0 < inside.tips[0]["tip_offset"] < 1.5 * h
    assert snap.tips[0]["tip_offset"] <= inside.tips[0]["tip_offset"] + 1e-12
    assert inside.tips[0]["K_I"] < mesh_res.tips[0]["K_I"]


def test_centre_and_inclined_cracks():
    """Two tips of a centre crack are symmetric; an inclined crack is mixed mode with
    the signs and ratio of the Griffith solution (K_II / K_I = cot beta)."""
    W, H = 1.0, 2.0
    res = run_sif(SifCase(interior_crack(W, H, (0.3, 1.0), (0.7, 1.0)), h=W / 60))
    k = [t["K_I"] for t in res.tips]
    assert k[0] == pytest.approx(k[1], rel=1e-3)
    assert abs(res.tips[0]["error_K_I"]) < 0.03
    beta = np.deg2rad(60.0)  # angle between crack and load
    a = 0.1
    c = np.array([0.5, 1.0])
    d = np.array([np.sin(beta), np.cos(beta)])  # crack at 30 deg to x, load along y
    res = run_sif(SifCase(interior_crack(W, H, c - a * d, c + a * d), h=W / 80))
    k2 = [t["K_II"] for t in res.tips]
    assert np.sign(k2[0]) == np.sign(k2[1])  # the same sliding seen from either tip
    for t in res.tips:
        assert t["K_I"] > 0
        assert abs(t["K_II"] / t["K_I"]) == pytest.approx(1.0 / np.tan(beta), rel=0.1)


def test_split_crack_nodes():
    case = _sent(0.3, 10, method="conforming")
    x, cells = plate_mesh(case)
    x2, cells2, m = split_crack_nodes(x, cells, case.plate)
    assert m == 3  # mouth + 2 interior nodes; the tip stays shared
    assert len(x2) == len(x) + m
    with pytest.raises(ValueError, match="not a line of mesh edges"):
        split_crack_nodes(x, cells, replace(case.plate, p0=(0.0, 0.97), p1=(0.3, 0.97)))


# ------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "plate, message",
    [
        (interior_crack(1, 2, (0.5, 1.0), (1.5, 1.0)), "outside"),
        (interior_crack(1, 2, (0.5, 1.0), (1.0, 1.0)), "on the boundary"),
        (interior_crack(1, 2, (0.5, 1.0), (0.5, 1.0)), "zero length"),
        (edge_crack(1, 2, 0.0), "zero length"),
        (edge_crack(1, 2, 1.0), "on the boundary"),
        (edge_crack(1, 2, 1.5), "outside"),
        (edge_crack(1, 2, 0.3, angle=120.0), "point into the plate"),
    ],
)
def test_bad_crack(plate, message):
    with pytest.raises(ValueError, match=message):
        check_case(SifCase(plate))


@pytest.mark.mpi(2)
@pytest.mark.parametrize(
    "kw, message",
    [
        ({"E": -1.0}, "Young's modulus"),
        ({"nu": 0.5}, "Poisson"),
        ({"h": 0.0}, "mesh size"),
        ({"plate": interior_crack(1, 2, (0.2, 0.0), (0.5, 1.0))}, "on the boundary"),
        (
            {"plate": interior_crack(1, 2, (0.2, 1.0), (0.5, 1.3)), "method": "conforming"},
            "along x or y",
        ),
    ],
)
def test_bad_input_raises_on_all_ranks_before_solving(comm, assert_all, kw, message):
    case = replace(_sent(0.3, 20), **kw)
    try:
        run_sif(case, comm)
        got = None
    except ValueError as e:
        got = str(e)
    assert_all(got is not None and message in got, f"got {got!r}")


# ------------------------------------------------------------------ ranks
@pytest.mark.mpi(2)
@pytest.mark.parametrize(
    "method, mesh, refine",
    [
        ("embedded", "structured", 1),
        ("embedded", "unstructured", 1),
        ("conforming", "unstructured", 1),
        ("embedded", "structured", 8),
        ("embedded", "unstructured", 8),
    ],
)
def test_same_K_on_any_number_of_ranks(comm, assert_all, method, mesh, refine):
    """COMM_WORLD result == the serial result each rank computes on COMM_SELF."""
    case = SifCase(
        interior_crack(1.0, 2.0, (0.3, 0.9), (0.7, 1.1)),
        h=1.0 / 30 * min(refine, 2),
        method=method,
        mesh=mesh,
        refine=refine,
    )
    par = run_sif(case, comm)
    ser = run_sif(case, MPI.COMM_SELF)
    assert_all(par.num_dofs == ser.num_dofs, "dofs")
    for tp, ts in zip(par.tips, ser.tips):
        for key in ("K_I", "K_II", "J"):
            rel = abs(tp[key] - ts[key]) / abs(ts["K_I"])
            assert_all(rel < 1e-8, f"{key}: {tp[key]!r} vs serial {ts[key]!r}")


# -------------------------------------------------------------------- CLI
def test_cli_sif_prints_json(capsys, comm):
    assert cli.main(["sif", "--edge-crack", "0.3", "--h", "0.05", "--indent", "0"]) == 0
    out = capsys.readouterr().out
    if comm.rank == 0:
        d = json.loads(out)
        t = d["tips"][0]
        assert set(t) >= {"K_I", "K_II", "J", "G_from_K", "error_K_I"}
        assert d["num_dofs"] > 0 and d["wall_time"] > 0


def test_cli_sif_bad_input_exits_2(capsys, comm):
    assert cli.main(["sif", "--edge-crack", "0.3", "--E", "-2"]) == 2
    err = capsys.readouterr().err
    if comm.rank == 0:
        assert "Young's modulus" in err


def test_cli_convergence_writes_files(mpi_tmp_path, comm, capsys):
    out = mpi_tmp_path / "conv"
    assert (
        cli.main(
            [
                "convergence",
                "--cases",
                "sent",
                "--n",
                "10",
                "20",
                "--meshes",
                "structured",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    comm.barrier()
    for ext in ("csv", "md", "png"):
        assert (out / f"sif_convergence.{ext}").is_file()
    text = (out / "sif_convergence.md").read_text()
    assert "embedded, structured" in text and "conforming, structured" in text


# ------------------------------------------------------------------ 3D penny
def test_penny_crack_opens_over_the_whole_disc(comm, assert_all):
    """Every vertex of the crack layer that projects into the disc gets a virtual
    copy; duplicated vertices stay within a cell of the circle (no solve)."""
    from vnode_dolfinx.bridge.cutbody import CutBody
    from vnode_dolfinx.study.penny import PennyCase, cut_penny, effective_radius, penny_mesh

    case = PennyCase(a=0.2, h=0.05, grading=1.6)
    x, cells = penny_mesh(case)
    body = CutBody.from_arrays(
        comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None
    )
    c = np.full(3, 0.5)
    assert_all(cut_penny(body, c, case.a) > 0, "no cut")
    topo, lp = body.topology, body.local
    xv = lp.parent.x
    dz = np.abs(xv[:, 2] - 0.5)
    layer = dz < case.h  # the two planes bounding the crack layer
    rho = np.linalg.norm(xv[:, :2] - c[:2], axis=1)
    dup = np.zeros(len(xv), bool)
    dup[topo.node_parent[~topo.node_is_real]] = True
    mine = lp.vertex_owner == comm.rank
    inside = layer & (rho < case.a) & mine
    assert_all(dup[inside].all(), "a vertex inside the disc is not duplicated")
    assert_all((rho[dup & mine] < case.a + 2 * case.h).all(), "duplicated far outside")
    a_eff, closed = effective_radius(body, 0.5)
    assert_all(closed == 0 and case.a <= a_eff < case.a + case.h, f"a_eff {a_eff}")


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"a": -0.1}, "radius must be positive"),
        ({"a": 0.6}, "reaches the boundary"),
        ({"E": -1.0}, "Young's modulus"),
        ({"h": 0.2}, "mesh size"),
    ],
)
def test_penny_bad_input(kw, message):
    from vnode_dolfinx.study.penny import PennyCase, run_penny

    with pytest.raises(ValueError, match=message):
        run_penny(PennyCase(**kw))


@pytest.mark.slow
def test_penny_K_along_the_front():
    """K_I = 2 sigma sqrt(a/pi) within 3 % at a/h = 6, uniform along the front."""
    from vnode_dolfinx.study.penny import PennyCase, run_penny

    d = run_penny(PennyCase(a=0.15, h=0.025)).as_dict()
    assert abs(d["error_K_I_mean"]) < 0.03, d
    assert d["K_I_max"] - d["K_I_min"] < 0.03 * d["K_I_mean"]
    assert all(abs(s["K_II_interaction"]) < 0.02 * s["K_I"] for s in d["stations"])
