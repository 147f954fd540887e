"""Robust synthesis: (16) at every vertex of a parameter box, why the vertices suffice, the
infeasibility certificate, the interior of the box, the re-check on load and the CLI."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest

from twin.cli import main
from twin.config import PlantParams, RobustBox, SynthesisParams, load_scenario
from twin.control.gains import gains_to_dict, load_gains, resolve_gains
from twin.control.integrity import integrity_report, load_checked_gains
from twin.control.synthesis import box as synthesis_box
from twin.control.synthesis import largest_box, synthesize_robust, verify
from twin.control.synthesis.problem import VERTICES_16, problem_data
from twin.errors import ConfigError, SynthesisError
from twin.plant.model import extended_system, make_plant

#: A box the design satisfies (measured: every single parameter is feasible at ±20 %), small
#: (4 vertices) so that the solve takes a few seconds.
FEASIBLE_BOX = RobustBox(fraction=0.1, parameters=("K", "psi"))
#: Interpolation of the multilinear map reproduces the matrices to round-off: entries up to
#: 2.4e3, relative round-off 1e-15 per operation over 2^7 terms.
INTERPOLATION_RTOL = 1e-12
#: Random interior plants of the independent check (a seed other than the synthesis's 0).
N_INTERIOR = 200


@pytest.fixture(scope="module")
def ah():
    return load_scenario("paper-ah")


@pytest.fixture(scope="module")
def robust_gains(ah):
    return synthesize_robust(ah.plant, ah.disturbance, FEASIBLE_BOX,
                             SynthesisParams(certification=None), reference=ah.reference,
                             x0=ah.simulation.x0)


def _extended(values):
    A, B, C = synthesis_box.vertex_extended(values)
    return np.concatenate([A.ravel(), B, C])


def test_vertex_matrices_at_the_centre_are_the_plants():
    plant = PlantParams()
    ext = extended_system(make_plant(plant))
    A, B, C = synthesis_box.vertex_extended(synthesis_box.box_center(plant))
    np.testing.assert_array_equal(A, ext.A)  # the same arithmetic: exactly equal
    np.testing.assert_array_equal(B, ext.B)
    np.testing.assert_array_equal(C, ext.C)


def test_matrices_are_the_multilinear_interpolation_of_the_vertices():
    """The soundness argument: with q = (K, H, psi, R_s, 1/F, 1/J, 1/L_s) the plant at any
    point of the box is the product-weight combination of the 2^7 vertex plants."""
    center = synthesis_box.box_center(PlantParams())
    box = RobustBox(fraction=0.2)
    vertices = synthesis_box.box_vertices(center, box)
    assert len(vertices) == 2**7
    rng = np.random.default_rng(3)
    reciprocal = {"link_inertia", "rotor_inertia", "inductance"}
    for _ in range(5):
        point, lam = dict(center), {}
        for field in box.fields:
            lo, hi = center[field] * 0.8, center[field] * 1.2
            point[field] = rng.uniform(lo, hi)
            # weight of the upper end, linear in q (in 1/p for the reciprocal ones)
            lam[field] = ((1 / point[field] - 1 / lo) / (1 / hi - 1 / lo) if field in reciprocal
                          else (point[field] - lo) / (hi - lo))
        combo = np.zeros_like(_extended(center))
        for signs, v in zip(itertools.product((-1, 1), repeat=7), vertices, strict=True):
            w = np.prod([lam[f] if s > 0 else 1 - lam[f]
                         for f, s in zip(box.fields, signs, strict=True)])
            combo += w * _extended(v)
        exact = _extended(point)
        np.testing.assert_allclose(combo, exact, rtol=INTERPOLATION_RTOL,
                                   atol=INTERPOLATION_RTOL * np.abs(exact).max())


def test_interpolation_in_p_instead_of_1_over_p_is_not_exact():
    """Negative control of the test above: weights linear in F (not 1/F) miss the plant."""
    center = synthesis_box.box_center(PlantParams())
    box = RobustBox(fraction=0.2, parameters=("F",))
    lo_v, hi_v = synthesis_box.box_vertices(center, box)
    point = dict(center, link_inertia=center["link_inertia"] * 1.1)
    lam = 0.75  # F = 1.1 F0 is 3/4 of the way from 0.8 F0 to 1.2 F0
    combo = (1 - lam) * _extended(lo_v) + lam * _extended(hi_v)
    exact = _extended(point)
    moved = np.abs(_extended(hi_v) - _extended(lo_v)) > 0.0  # the entries F enters
    rel = np.abs(combo - exact)[moved] / np.abs(exact)[moved]
    # linear in F misses K/F, H/F, 1/F by ~3 %: ten orders above the exact identity's 1e-12
    assert rel.max() > 1e-2


def test_robust_gains_satisfy_16_at_every_vertex(robust_gains, ah):
    """Each of the 4 vertex plants: both saturation vertices of (16) negative definite,
    recomputed here from the stored K, G1, L, P1, P2 (not from the solver's variables)."""
    rob = robust_gains.info["robust"]
    assert rob["n_vertices"] == 4
    assert rob["box"] == FEASIBLE_BOX.to_dict()
    params = SynthesisParams.from_dict(robust_gains.info["synthesis_params"])
    d = problem_data(ah.plant, ah.disturbance, params, ah.reference, ah.simulation.x0)
    T = d.T
    Q1 = np.linalg.inv(np.asarray(robust_gains.P1))
    P2 = np.asarray(robust_gains.P2)
    G1 = np.asarray(robust_gains.G1)
    variables = (Q1 / np.outer(T, T), P2, (robust_gains.K @ Q1)[None, :] / T[None, :],
                 (G1 @ Q1)[None, :] / T[None, :], P2 @ robust_gains.L_matrix * T[None, :])
    datas = [synthesis_box.box_data(d, v)
             for v in synthesis_box.box_vertices(rob["center"], FEASIBLE_BOX)]
    m = synthesis_box.box_lmi_margins(datas, VERTICES_16, *variables)
    assert m.shape == (4, 2)
    assert (m > params.margin).all()  # strict, with the synthesis's strictness margin
    # the recorded worst margin is the one measured here (same numbers, other coordinates:
    # a congruence keeps the signs, not the values; compare the signs and the vertex)
    assert rob["worst_vertex_margin"] > 0.0
    assert int(m.min(axis=1).argmin()) == rob["worst_vertex"]


def test_nominal_gains_fail_the_box_that_robust_gains_pass(robust_gains, ah):
    """The vertex check can fail: the shipped nominal gains, given the same box, do not
    satisfy (16) at every vertex (their certificate P1, P2 is for the nominal plant)."""
    nominal = resolve_gains("default", "ah")
    info = dict(nominal.info, robust=robust_gains.info["robust"])
    out = verify(dataclasses.replace(nominal, info=info), ah.plant)
    assert not out["passed"]
    assert out["failed"].startswith("box_")
    assert verify(robust_gains, ah.plant)["passed"]


def test_robust_gains_stabilise_random_interior_plants(robust_gains, ah):
    rob = robust_gains.info["robust"]
    params = SynthesisParams.from_dict(robust_gains.info["synthesis_params"])
    d = problem_data(ah.plant, ah.disturbance, params, ah.reference, ah.simulation.x0)
    out = synthesis_box.interior_sample(robust_gains, rob["center"], FEASIBLE_BOX, d,
                                        VERTICES_16, np.random.default_rng(12345), N_INTERIOR)
    worst = out["worst_margins"]
    assert out["n"] == N_INTERIOR
    for name in ("lmi16", "hurwitz_AK", "hurwitz_AG", "hurwitz_observer",
                 "closed_loop_nominal_observer"):
        assert worst[name] > 0.0, name


def test_closed_loop_with_a_matched_observer_splits_into_controller_and_observer():
    plant = PlantParams()
    g = resolve_gains("default", "ah")
    ext = extended_system(make_plant(plant))
    m = g.design_model
    M = synthesis_box.closed_loop_matrix(ext.A, ext.B, ext.A, ext.B, g.K, g.L_matrix,
                                         np.asarray(m.M1), np.asarray(m.M2))
    expect = np.concatenate([np.linalg.eigvals(ext.A + np.outer(ext.B, g.K)),
                             np.linalg.eigvals(np.asarray(m.M1) + np.outer(g.L_matrix @ ext.B,
                                                                           np.asarray(m.M2)))])
    # block triangular: the same eigenvalues, to the round-off of eigenvalues of size 2.5e2
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(M)), np.sort_complex(expect),
                               rtol=1e-9, atol=1e-9)


def test_full_box_at_20_percent_is_proven_infeasible(ah):
    with pytest.raises(SynthesisError, match="infeasible: the convex relaxation") as e:
        synthesize_robust(ah.plant, ah.disturbance, RobustBox(fraction=0.2),
                          SynthesisParams(certification=None), reference=ah.reference,
                          x0=ah.simulation.x0)
    assert e.value.status == "infeasible_box"
    assert e.value.margin < 0.0  # margin = -t*, t* > 0 proves infeasibility


@pytest.mark.slow  # 4 robust solves of up to 128 vertices: ~1-3 min on 2 cores
def test_largest_box_brackets_feasible_and_infeasible(ah):
    out = largest_box(ah.plant, ah.disturbance, ("K", "F", "J", "H", "R_s", "L_s", "psi"),
                      SynthesisParams(certification=None), hi=0.2, tol=0.05,
                      reference=ah.reference, x0=ah.simulation.x0)
    assert out["infeasible"] is not None
    # proven, or a solve that ended inaccurate: never reported as feasible
    assert out["infeasible_status"] in ("infeasible_box", "not_found", "optimal_inaccurate")
    assert 0.0 < out["feasible"] < out["infeasible"] <= 0.2
    assert out["infeasible"] - out["feasible"] <= 0.05
    assert out["gains"].info["robust"]["box"]["fraction"] == out["feasible"]


def test_robust_gains_pass_the_recheck_on_load_and_tampering_fails(robust_gains, ah,
                                                                   tmp_path):
    path = tmp_path / "robust.json"
    path.write_text(json.dumps(gains_to_dict(robust_gains)), encoding="utf-8")
    g = load_checked_gains(str(path), disturbance="ah", plant=ah.plant)
    assert g.info["verification"]["certificate"]
    assert g.info["margins"]["box_lmi16"] > 0.0
    # a plant inside the box passes too (the box covers it), one far outside is refused
    inside = dataclasses.replace(ah.plant, flux_linkage=ah.plant.flux_linkage * 1.08)
    assert integrity_report(load_gains(path), inside)["passed"]
    data = gains_to_dict(robust_gains)
    data["info"]["robust"]["box"]["fraction"] = 0.6  # claims a box the gains do not satisfy
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data), encoding="utf-8")
    with pytest.raises(SynthesisError, match="box_"):
        load_checked_gains(str(bad), disturbance="ah", plant=ah.plant)


def test_robust_box_validation():
    with pytest.raises(ConfigError, match=r"robust\.fraction must be < 1"):
        RobustBox(fraction=1.0)
    with pytest.raises(ConfigError, match=r"robust\.parameters must be one of"):
        RobustBox(fraction=0.1, parameters=("K", "M"))
    with pytest.raises(ConfigError, match=r"robust\.parameters must not repeat"):
        RobustBox(fraction=0.1, parameters=("K", "K"))
    assert RobustBox(fraction=0.1, parameters=("psi", "K")).parameters == ("K", "psi")
    with pytest.raises(ConfigError, match="variant 'paper'"):
        synthesis_box.box_center(PlantParams.paper())


@pytest.mark.parametrize("value", ["1.5", "0", "-0.2", "abc", "nan"])
def test_cli_refuses_a_bad_robust_value_in_one_line(value, capsys, tmp_path):
    assert main(["synthesize", "--robust", value, "--out", str(tmp_path / "g.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--robust" in err[0]
    assert "between 0 and 1" in err[0]
    assert repr(value) in err[0]
    assert not (tmp_path / "g.json").exists()


@pytest.mark.parametrize("stem", ["gains-robust-ah", "gains-robust-electrical-ah"])
def test_shipped_robust_gains_pass_the_recheck_on_load_and_record_their_box(stem, ah):
    from importlib import resources

    path = resources.files("twin.control.data").joinpath(f"{stem}.json")
    g = load_checked_gains(str(path), disturbance="ah", plant=ah.plant)
    rob = g.info["robust"]
    assert g.info["margins"]["box_lmi16"] > 0.0
    assert rob["worst_vertex_margin"] > 0.0
    assert rob["n_vertices"] == 2 ** len(rob["box"]["parameters"])
    assert rob["interior_sample"]["n"] > 0
    # the bound is imposed at the solved vertices; B* = 1/L_s varies by (1 + f)/(1 - f) at most
    f = rob["box"]["fraction"] if "L_s" in rob["box"]["parameters"] else 0.0
    assert rob["max_observer_gain_on_vertices"] <= rob["observer_bound"] * (1 + f) / (1 - f)
