"""Gain synthesis: verdicts computed by the solver, verified gains, negative
controls, shipped gains that regenerate, and the closed loop they give."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest

import twin.control.synthesis as synthesis
from twin.cli import main
from twin.config import (
    PlantParams,
    SynthesisParams,
    load_scenario,
    paper_exogenous,
)
from twin.control.gains import PAPER_V3, gains_to_dict, load_gains, resolve_gains
from twin.control.synthesis import lmi as synthesis_lmi
from twin.control.synthesis.problem import VERTICES_16
from twin.errors import SynthesisError
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate

CASES = ("ah", "itw", "wn")
#: Printed-V3 certificates of an independent implementation (min t s.t. (16) <= t I):
#: 2.430 on the printed matrices, 52.55-52.62 on Table 1 depending on the solver coordinates.
PAPER_V3_T_STAR = {"paper": 2.430, "table1": 52.6}
#: Relative agreement asked of t*: its two scalings differed by 1.3e-3 (Table 1).
T_STAR_RTOL = 5e-3
#: The centre of the optimal face that Clarabel returns is reproducible to about the square
#: root of its 1e-8 tolerance, 1e-4 relative in the solver's coordinates, on one dependency
#: set (there it is bitwise reproducible; see test_regeneration_is_bitwise_on_the_pinned_set).
FACE_RTOL = 1e-4
#: Relative change of a verification margin allowed on another dependency set: a margin is
#: linear in the solution to first order, so the gains' bound applies (1e-2 covers it with
#: the worst cond(P2) = 106 of the shipped files). Measured, numpy 2.5.5 / scipy 1.18.1:
#: 3.7e-3 (ITW, vertex 2 of (16)).
MARGIN_RTOL = 1e-2
#: Relative change of a closed-loop metric allowed with regenerated gains: the metrics move
#: with the gains at first order with a sensitivity below 1 (measured 6e-4 relative for ITW's
#: tail error against 1.5e-3 in its L), so the gains' bound of 1e-2 covers them.
METRIC_RTOL = 1e-2
#: Absolute floor of the metric comparison: below 1e-6 rad (or V) a metric is numerical noise.
METRIC_ATOL = 1e-6
#: Settling times are read off the 1 ms record grid: allow two record periods. [s]
SETTLING_ATOL = 2e-3
#: Closed-loop metrics compared between the shipped and the regenerated gains.
PROMISED_METRICS = ("tail_max_abs_error", "max_abs_x2", "iae", "overshoot",
                    "tail_sigma_est_rms_error", "saturated_fraction")
#: Distributions whose versions decide the synthesis numbers (the pinned set must match).
SYNTHESIS_DISTRIBUTIONS = ("numpy", "scipy", "cvxpy", "clarabel")
REPO = Path(__file__).resolve().parents[1]


def _gain_tolerance(shipped) -> float:
    """Norm-wise relative tolerance of regenerated gains, from the LMI's conditioning.

    L = P2⁻¹V3 (and K, G1 through Q1 = P1⁻¹ likewise) amplify the solver's 1e-4 by up to the
    condition number of the factor that is inverted; P2 is the worst conditioned one in the
    shipped files (cond 64-106), so the bound is FACE_RTOL·cond(P2): 6e-3 to 1.1e-2. Measured
    on numpy 2.5.5 / scipy 1.18.1 (Python 3.13): at most 1.5e-3 (ITW's L).
    """
    return FACE_RTOL * float(np.linalg.cond(np.asarray(shipped.P2)))


def _pinned_versions() -> dict[str, str]:
    """``name -> version`` of constraints.txt (the pinned dependency set)."""
    pins = {}
    for line in (REPO / "constraints.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pins[name.strip().lower().replace("_", "-")] = version.strip()
    return pins


def _pinned_mismatch() -> str | None:
    """Why the installed set is not the pinned one, or None when it is."""
    from importlib import metadata

    pins = _pinned_versions()
    if sys.version_info[:2] != (3, 11):
        return f"the pinned set is for Python 3.11; this is {sys.version.split()[0]}"
    for name in SYNTHESIS_DISTRIBUTIONS:
        have = metadata.version(name)
        if pins.get(name) != have:
            return f"{name} {have} is installed; constraints.txt pins {pins.get(name)}"
    return None


def _numbers(g):
    return np.concatenate([g.K, np.ravel(g.L), g.G1, np.ravel(g.P1), np.ravel(g.P2)])


@pytest.fixture(scope="module")
def cli_gains(tmp_path_factory):
    """`twin synthesize --disturbance <case>` for each case, loaded back from its JSON."""
    folder = tmp_path_factory.mktemp("synth")
    out = {}
    for case in CASES:
        path = folder / f"gains-{case}.json"
        assert main(["synthesize", "--disturbance", case, "--out", str(path), "--quiet"]) == 0
        out[case] = load_gains(path)
    return out


# ----------------------------------------------------------------------------------------
# paper-v3: the printed V3
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("variant", ["paper", "table1"])
def test_paper_v3_is_infeasible_with_a_min_t_certificate(variant):
    with pytest.raises(SynthesisError) as info:
        synthesis.synthesize(PlantParams.for_variant(variant), paper_exogenous("ah"),
                             SynthesisParams.printed())
    err = info.value
    assert err.status == "infeasible"  # the solver's verdict on the feasibility problem
    t_star = -err.margin
    assert t_star > 0.0  # min t > 0: no point satisfies (16) << 0
    assert t_star == pytest.approx(PAPER_V3_T_STAR[variant], rel=T_STAR_RTOL)
    assert "certificate" in str(err)
    assert "\n" not in str(err)


def test_fixed_v3_path_accepts_a_seeing_v3_so_the_verdict_is_computed(cli_gains):
    """The same fixed-V3 code path accepts a non-blind V3: V3 = P2 L of a BLMI solution."""
    g = cli_gains["ah"]
    v3 = (np.asarray(g.P2) @ g.L_matrix).tolist()
    s = load_scenario("paper-ah")
    params = SynthesisParams(mode="v3", v3=v3, certification=None)
    out = synthesis.synthesize(s.plant, s.disturbance, params, reference=s.reference,
                               x0=s.simulation.x0)
    assert out.info["status"] == "optimal"
    assert min(out.info["margins"].values()) > 0.0


def test_necessary_conditions_explain_the_verdicts():
    ah, wn = paper_exogenous("ah"), paper_exogenous("wn")
    printed = SynthesisParams.printed()
    blind = synthesis.necessary_conditions(ah, printed, np.array(PAPER_V3), 4000.0)
    # errata E20 at beta = 1, varpi4 = 1: 2 tr M1 + 2 beta + 4 sqrt(c a) = 5.94 (errata E20);
    # abs=1e-3: docs/errata.md states the values to 3-4 digits (closed-form, no solver)
    assert blind["blind_v3"]["applies"]
    assert blind["blind_v3"]["lhs"] == pytest.approx(5.9437, abs=1e-3)
    assert not blind["blind_v3"]["holds"]
    # WN: sqrt(c a) = 0.613 against 0.501 at beta = 1 (fails), 0.743 at beta = 0.5 (holds)
    at1 = synthesis.necessary_conditions(wn, SynthesisParams(beta=1.0))["any_v3"]
    at05 = synthesis.necessary_conditions(wn, SynthesisParams())["any_v3"]
    assert at1["sqrt_ca"] == pytest.approx(0.6129, abs=1e-3)
    assert at1["bound"] == pytest.approx(0.5005, abs=1e-3)
    assert not at1["holds"]
    assert at05["holds"]
    cs = synthesis.necessary_conditions(wn, SynthesisParams())["ellipsoid_rho0"]
    assert cs["abs_G2_eps0"] == pytest.approx(9.7)  # |M2 eps0| = |5*2 - 0.3*1|
    assert not cs["holds"]


def test_blmi_precheck_rejects_wn_at_the_printed_decay():
    s = load_scenario("paper-wn")
    with pytest.raises(SynthesisError) as info:
        synthesis.synthesize(s.plant, s.disturbance, SynthesisParams(beta=1.0))
    assert info.value.status == "precheck_any_v3"
    assert info.value.margin < 0.0


# ----------------------------------------------------------------------------------------
# blmi: verified gains, negative controls, solver statuses
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", CASES)
def test_blmi_returns_verified_gains_on_the_default_plant(cli_gains, case):
    g = cli_gains[case]
    info = g.info
    assert info["mode"] == "blmi"
    assert info["status"] == "optimal"
    assert info["solver"] == "CLARABEL"
    assert info["iterations"] >= 2
    assert g.coordinates == "error"
    assert all(v > 0.0 for v in info["margins"].values()), info["margins"]
    # independent re-check from the file alone (parameters read back from info)
    again = synthesis.check(g, PlantParams())
    # same numbers through a JSON round trip (exact floats): only eigen-solver round-off
    assert again["margins"] == pytest.approx(info["margins"], rel=1e-9)
    # L structured to its 5th column, non-blind: L B* != 0
    L = g.L_matrix
    assert not np.any(np.delete(L, 4, axis=1))
    assert np.all(np.abs(L[:, 4]) > 0.0)
    # K_P5 below R_s = 0.6 Ω: the current loop stays stable
    assert g.K_P[4] < PlantParams().resistance


@pytest.mark.parametrize(("field", "change"), [
    ("K_P", lambda g: (*g.K_P[:4], 1.0)),  # current gain above R_s: A* + B*K unstable
    ("L", lambda g: (-g.L_matrix).tolist()),  # observer gain sign flipped
    ("K_I", lambda g: -g.K_I),  # integral action of the wrong sign
])
def test_tampered_gain_fails_verification(cli_gains, field, change):
    g = cli_gains["ah"]
    synthesis.check(g, PlantParams())  # the untouched gains pass (control of the control)
    bad = dataclasses.replace(g, **{field: change(g)})
    with pytest.raises(SynthesisError) as info:
        synthesis.check(bad, PlantParams())
    assert info.value.status in info.value.args[0]
    assert info.value.margin <= 0.0


def test_optimal_inaccurate_is_rejected(monkeypatch):
    real = synthesis_lmi._run_solver

    def inaccurate(problem, solver):
        real(problem, solver)
        return "optimal_inaccurate"

    monkeypatch.setattr(synthesis_lmi, "_run_solver", inaccurate)
    s = load_scenario("paper-ah")
    with pytest.raises(SynthesisError) as info:
        synthesis.synthesize(s.plant, s.disturbance, SynthesisParams(certification=None))
    assert info.value.status == "optimal_inaccurate"
    assert "only 'optimal' is accepted" in str(info.value)


def test_numpy_and_cvxpy_assemblies_of_16_agree(cli_gains):
    """The verification's np.block matrix equals the solver's cp.bmat expression."""
    g = cli_gains["itw"]
    s = load_scenario("paper-itw")
    params = SynthesisParams()
    d = synthesis.problem_data(s.plant, s.disturbance, params, s.reference, s.simulation.x0)
    rng = np.random.default_rng(3)
    vals = {"Q1": np.eye(6) + 0.1 * np.ones((6, 6)), "P2": np.asarray(g.P2),
            "V1": rng.normal(size=(1, 6)), "V2": rng.normal(size=(1, 6)),
            "V3": rng.normal(size=(2, 6))}
    var = {k: cp.Variable(v.shape, symmetric=k in ("Q1", "P2")) for k, v in vals.items()}
    for k, v in var.items():
        v.value = vals[k]
    for xi, xim in VERTICES_16:
        expr = synthesis.lmi16_matrix(d, *(var[k] for k in ("Q1", "P2", "V1", "V2", "V3")),
                                      xi, xim, cp)
        num = synthesis.lmi16_matrix(d, *(vals[k] for k in ("Q1", "P2", "V1", "V2", "V3")),
                                     xi, xim, np)
        assert num.shape == (13, 13)
        # the same arithmetic in two assemblies: only round-off may differ
        np.testing.assert_allclose(expr.value, num, rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------------------
# shipped default gains
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", CASES)
def test_regeneration_keeps_what_the_shipped_gains_promise(cli_gains, case):
    """On any supported dependency set: every verification passes with margins close to the
    shipped ones, the gains are within the conditioning-derived tolerance, and the closed
    loop of the scenario gives the shipped gains' metrics."""
    shipped = resolve_gains("default", case)
    new = cli_gains[case]
    assert shipped.name == new.name == f"blmi-{case}"
    assert new.info["synthesis_params"] == shipped.info["synthesis_params"]
    synthesis.check(new, PlantParams())
    assert new.info["verification"]["passed"]
    for name, margin in shipped.info["margins"].items():
        assert new.info["margins"][name] > 0.0, name
        assert new.info["margins"][name] == pytest.approx(margin, rel=MARGIN_RTOL), name
    tol = _gain_tolerance(shipped)
    for name in ("K", "L_matrix", "G1", "P1", "P2"):
        a, b = np.ravel(getattr(shipped, name)), np.ravel(getattr(new, name))
        assert np.max(np.abs(b - a)) <= tol * np.max(np.abs(a)), (name, tol)
    s = load_scenario(f"paper-{case}")
    promised, got = summarize(simulate(s, gains=shipped)), summarize(simulate(s, gains=new))
    for name in PROMISED_METRICS:
        assert got[name] == pytest.approx(promised[name], rel=METRIC_RTOL, abs=METRIC_ATOL), name
    assert got["settling_time"] == pytest.approx(promised["settling_time"], abs=SETTLING_ATOL)


#: OpenBLAS's kernels that made the shipped gains. OpenBLAS picks its kernels by CPU, and
#: the LMI's solution moves with them within its non-unique optimal face: on an AMD EPYC
#: (Zen 5), where OpenBLAS 0.3.31 falls back to its Haswell kernels, the pinned set gave the
#: AH gains up to 2.1e-2 relative off the shipped ones; with OPENBLAS_CORETYPE=SkylakeX the
#: same machine gives them bit for bit (measured 2026-12-24).
SHIPPED_BLAS_CORETYPE = "SkylakeX"
#: The CPU flags OpenBLAS's SkylakeX kernels need (AVX-512 foundation and its extensions).
SKYLAKEX_FLAGS = {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}


def _cpu_flags() -> set[str] | None:
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.partition(":")[2].split())
    return None


@pytest.fixture(scope="module")
def shipped_blas_gains(tmp_path_factory):
    """`twin synthesize` for each case in a fresh interpreter on the shipped gains' BLAS
    kernels (OpenBLAS reads OPENBLAS_CORETYPE when it loads)."""
    why = _pinned_mismatch()
    if why is not None:
        pytest.skip(f"bitwise regeneration is checked on the pinned set only: {why}")
    flags = _cpu_flags()
    if flags is None or not SKYLAKEX_FLAGS.issubset(flags):
        pytest.skip(f"bitwise regeneration needs OpenBLAS's {SHIPPED_BLAS_CORETYPE} kernels, "
                    f"which made the shipped gains; this CPU lacks AVX-512 "
                    f"({sorted(SKYLAKEX_FLAGS - (flags or set()))} missing)")
    folder = tmp_path_factory.mktemp("synth-blas")
    env = {**os.environ, "OPENBLAS_CORETYPE": SHIPPED_BLAS_CORETYPE}
    out = {}
    for case in CASES:
        path = folder / f"gains-{case}.json"
        subprocess.run([sys.executable, "-m", "twin.cli", "synthesize", "--disturbance", case,
                        "--out", str(path), "--quiet"], env=env, cwd=REPO, check=True,
                       timeout=600, capture_output=True)
        out[case] = load_gains(path)
    return out


@pytest.mark.parametrize("case", CASES)
def test_regeneration_is_bitwise_on_the_pinned_set(shipped_blas_gains, case):
    """On the pinned set of constraints.txt, with the BLAS kernels that made them, the
    regeneration is exact (CI runs that set)."""
    shipped, new = resolve_gains("default", case), shipped_blas_gains[case]
    np.testing.assert_array_equal(_numbers(new), _numbers(shipped))


def test_shipped_gains_record_the_pinned_dependency_set():
    """Every shipped gains file says which dependency set made it, and that is the pinned one."""
    pins = _pinned_versions()
    for case in CASES:
        deps = resolve_gains("default", case).info["dependencies"]
        assert deps["python"].startswith("3.11."), case
        for name in SYNTHESIS_DISTRIBUTIONS:
            assert deps[name] == pins[name], (case, name)


def test_shipped_gains_record_the_failing_certificate_conditions():
    """The info carries the measured certification numbers, failing ones included."""
    for case in CASES:
        cert = resolve_gains("default", case).info["certification"]
        assert cert["applicable"]
        assert cert["summary"]["lyapunov_4_vertices"]
        # the ellipsoid-in-L(G) condition fails, by a measured factor (docs/synthesis.md: 9-15)
        assert cert["summary"]["max_abs_G_rho_on_E"] > 1.0
        assert not cert["summary"]["theorem2_certificate"]


def test_analysis_of_given_gains_measures_the_slab_and_x2_bound():
    g = resolve_gains("default", "itw")
    s = load_scenario("paper-itw")
    a = synthesis.analyse(g, s.plant, reference=s.reference, x0=s.simulation.x0)
    assert a["vertices_4"]["holds"]
    slab = a["min_slab_on_invariant_E"]["slab"]
    assert 1.0 < slab < 100.0  # docs/synthesis.md: 15.0 for the shipped ITW gains
    # ITW is the one case whose invariant ellipsoid through rho0 respects |x2| <= 30
    assert a["min_x2_bound_rho0_in_E"]["x2_bound"] <= s.reference.x2d
    assert a["min_x2_bound_rho0_in_E"]["V_rho0"] <= 1.0 + 1e-6  # rho0 in E, solver tol


def test_json_round_trip_keeps_the_certificate(cli_gains, tmp_path):
    g = cli_gains["wn"]
    p = tmp_path / "g.json"
    p.write_text(json.dumps(gains_to_dict(g)))
    back = load_gains(p)
    np.testing.assert_array_equal(_numbers(back), _numbers(g))
    assert back.info["margins"] == g.info["margins"]


def test_model_and_simulate_do_not_import_cvxpy():
    code = "import sys, twin.plant.model, twin.sim.simulate; sys.exit('cvxpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


# ----------------------------------------------------------------------------------------
# closed loop with the shipped gains (the scenarios as shipped: gains "default", ζ = 0.1)
# ----------------------------------------------------------------------------------------
#: Acceptance of the shipped gains: |y - y_d| <= 1 % of y_d over the last 20 %.
TRACKING_FRACTION = 0.01
#: RMS(σ2 - σ̂2) below 10 % of RMS(σ2) over the last 20 %; absolute 1e-3 when RMS(σ2) < 1e-2.
ESTIMATION_RATIO = 0.1
ESTIMATION_ABS = 1e-3
DECAYED_SIGMA_RMS = 1e-2


def _check_acceptance(traj):
    s = traj.scenario
    m = summarize(traj)
    assert traj.duration == pytest.approx(s.simulation.duration)  # ran to the end: no divergence
    assert np.all(np.isfinite(traj.x))
    assert m["tail_max_abs_error"] <= TRACKING_FRACTION * abs(s.reference.y_d), m
    assert m["max_abs_x2"] <= s.reference.x2d, m
    assert m["max_abs_u_applied"] <= s.plant.voltage_limit, m  # the clip returns the limit
    if m["tail_sigma_rms"] < DECAYED_SIGMA_RMS:
        assert m["tail_sigma_est_rms_error"] < ESTIMATION_ABS, m
    else:
        assert m["tail_sigma_est_rms_error"] < ESTIMATION_RATIO * m["tail_sigma_rms"], m
    return m


def _shipped_scenario(case):
    s = load_scenario(f"paper-{case}")
    # the acceptance is asked of the scenarios exactly as shipped
    assert s.controller.gains == "default"
    assert s.controller.observer.adaptation_rate == pytest.approx(0.1)
    assert (s.reference.y_d, s.reference.x2d, s.simulation.duration) == (25.0, 30.0, 60.0)
    return s


@pytest.mark.parametrize("case", CASES)
def test_shipped_gains_meet_the_acceptance_on_the_consistent_plant(case):
    s = _shipped_scenario(case)
    assert s.plant.variant == "consistent"
    assert s.plant.gravity
    _check_acceptance(simulate(s))


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_shipped_gains_meet_the_acceptance_on_table1_without_gravity(case):
    s = _shipped_scenario(case)
    s = dataclasses.replace(s, plant=PlantParams.table1(gravity=False))
    _check_acceptance(simulate(s))


# ----------------------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------------------
def test_cli_synthesize_infeasible_is_one_line_and_exit_3(tmp_path, capsys):
    out = tmp_path / "g.json"
    assert main(["synthesize", "--mode", "paper-v3", "--plant", "paper", "--out",
                 str(out)]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "infeasible" in err
    assert "Traceback" not in err
    assert not out.exists()


def test_cli_synthesize_prints_the_table_and_the_paper_comparison(tmp_path, capsys):
    out = tmp_path / "g.json"
    assert main(["synthesize", "--disturbance", "wn", "--no-analysis", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for key in ("status        optimal", "margins", "K_P", "eig(A*+B*K)", "eig(M1+LB*M2)",
                "(16)-verified", "printed gains paper-wn", "L B* = [0, 0]"):
        assert key in text, key
    assert load_gains(out).info.get("certification") is None


def test_cli_simulate_uses_a_synthesized_gains_file(cli_gains, tmp_path):
    gfile = tmp_path / "g.json"
    gfile.write_text(json.dumps(gains_to_dict(cli_gains["ah"])))
    run = tmp_path / "run"
    assert main(["simulate", "--gains", str(gfile), "--duration", "0.2", "--quiet",
                 "--no-plots", "--out", str(run)]) == 0
    assert json.loads((run / "summary.json").read_text())["gains"] == "blmi-ah"


@pytest.mark.parametrize(("args", "match"), [
    (["--varpi", "1,2"], "synthesis.varpi must have 3 entries"),
    (["--mode", "v3"], "synthesis.v3 must be given"),
    (["--impose", "31"], "synthesis.conditions must be one of"),
    (["--beta", "-1"], "synthesis.beta must be >= 0"),
])
def test_cli_synthesize_bad_input_is_exit_2(tmp_path, capsys, args, match):
    assert main(["synthesize", *args, "--out", str(tmp_path / "g.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert match in err


# ----------------------------------------------------------------------------------------
# parameters and options
# ----------------------------------------------------------------------------------------
def test_synthesis_params_round_trip_and_validation():
    p = SynthesisParams(varpi=(1.0, 1.0, 0.8), conditions=("30",), vertex_weights=(0.3, 0.7))
    assert SynthesisParams.from_dict(json.loads(json.dumps(p.to_dict()))) == p
    assert SynthesisParams.printed().coordinates == "raw"
    assert SynthesisParams().coordinates == "error"
    with pytest.raises(ValueError, match=r"synthesis\.vertex_weights must be >= 0 and sum to 1"):
        SynthesisParams(vertex_weights=(0.5, 0.6))
    with pytest.raises(ValueError, match=r"synthesis\.frobnicate is not a known field"):
        SynthesisParams.from_dict({"frobnicate": 1})
    with pytest.raises(ValueError, match=r"synthesis\.varpi must be given"):
        synthesis.synthesize(PlantParams(), dataclasses.replace(paper_exogenous("ah"),
                                                                name="custom"))


def test_lipschitz_option_adds_the_proofs_pi_block():
    s = load_scenario("paper-ah")
    params = SynthesisParams(lipschitz_lambda=1.0, certification=None)
    d = synthesis.problem_data(s.plant, s.disturbance, params, s.reference, s.simulation.x0)
    M = synthesis.lmi16_matrix(d, np.eye(6), np.eye(2), np.zeros((1, 6)), np.zeros((1, 6)),
                               np.zeros((2, 6)), 1.0, 0.0, np)
    assert M.shape == (14, 14)
    assert M[-1, -1] == -1.0  # -λ1²
    g = synthesis.synthesize(s.plant, s.disturbance, params, reference=s.reference,
                             x0=s.simulation.x0)
    assert all(v > 0.0 for v in g.info["margins"].values())


@pytest.mark.mujoco
@pytest.mark.parametrize("case", [
    "ah", pytest.param("itw", marks=pytest.mark.slow), pytest.param("wn", marks=pytest.mark.slow)])
def test_shipped_gains_meet_the_acceptance_on_the_mujoco_twin(case):
    """The MuJoCo closed loop meets the same numbers as the reference engine."""
    pytest.importorskip("mujoco")
    s = _shipped_scenario(case)
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, engine="mujoco"))
    m = _check_acceptance(simulate(s))
    ref = summarize(simulate(_shipped_scenario(case)))
    # the engines agree to ~3e-4 rad (twin crosscheck): the metrics must agree as closely
    assert m["max_abs_x2"] == pytest.approx(ref["max_abs_x2"], abs=0.05)
    assert m["final_abs_error"] == pytest.approx(ref["final_abs_error"], abs=1e-3)


@pytest.mark.parametrize("case", ["ah", "wn"])
def test_the_saturation_aware_observer_is_needed(case):
    """Why it is the default: with the printed observer input w = u the estimate winds up
    under saturation.

    The ramp without anti-windup, explicitly (the regime errata E14 was measured in): it keeps
    the loop saturated for most of the move. The shipped planned move with conditional
    anti-windup leaves the loop saturated only 2-3 % of the time, and there the printed input
    survives on the nominal plant (measured tail σ̂ RMS error 9e-7 V on AH, 1.2e-5 V on WN, as
    with the saturation-aware input); the ramp with conditional anti-windup still fails on AH
    (3.6e3 V) and on WN (2.3e-3 V, over the 1e-3 V criterion).
    """
    s = _shipped_scenario(case)
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, kind="ramp"),
                            controller=dataclasses.replace(s.controller, anti_windup="none"))
    printed = dataclasses.replace(s, controller=dataclasses.replace(
        s.controller, observer=dataclasses.replace(s.controller.observer, variant="printed")))
    m = summarize(simulate(printed))
    assert m["tail_sigma_est_rms_error"] > 10 * ESTIMATION_ABS  # fails the estimation criterion
