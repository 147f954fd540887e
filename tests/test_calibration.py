"""twin calibrate: output-error identification of the plant from logs, with uncertainty.

The logs come from :mod:`twin.studies.calibration.excitation`: the reference engine (or, with
Coulomb friction, the predictor with a sharper friction) driven open loop by a seeded
sweep + PRBS voltage, measured by the sensor model (4096-count flooring encoders, 10 mA
current noise, one sample of latency). The true plant is hidden from the fit: every parameter
of the consistent plant is perturbed by a seeded factor in [0.8, 1.2].
Default-suite logs are 3 s long; the 20 s acceptance run is marked slow.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from twin.config import PlantParams, load_scenario
from twin.errors import CalibrationError, ConfigError
from twin.io.logs import Log, write_log
from twin.plant.engines.reference import ReferenceEngine
from twin.plant.model import make_plant
from twin.plant.sensors import SensorParams
from twin.studies.calibration import calibrate, log_data
from twin.studies.calibration.excitation import (
    identification_voltage,
    ramp_voltage,
    simulate_log,
)
from twin.studies.calibration.fit import estimate_latency
from twin.studies.calibration.initial import equation_error_start
from twin.studies.calibration.parameters import PHYSICAL, ModelParams, from_plant, to_plant
from twin.studies.calibration.predictor import numba_available, predict_batch
from twin.studies.calibration.uncertainty import uncertainty
from twin.studies.calibration.validation import validate

DT = 1e-4
SENSORS = SensorParams(enabled=True)  # 4096 counts, 10 mA, latency 1: the bench
NOMINAL = PlantParams()


def perturbed_truth(seed: int) -> tuple[PlantParams, ModelParams]:
    m = from_plant(NOMINAL)
    f = np.random.default_rng(seed).uniform(0.8, 1.2, len(PHYSICAL))
    tm = m._replace(**{n: getattr(m, n) * fi for n, fi in zip(PHYSICAL, f, strict=True)})
    return to_plant(tm, NOMINAL), tm


def make_log(plant, seed, duration=3.0, **kw):
    return simulate_log(plant, identification_voltage(duration, DT, seed=seed), DT,
                        sensors=SENSORS, seed=seed, **kw)


@pytest.fixture(scope="module")
def truth():
    return perturbed_truth(7)


@pytest.fixture(scope="module")
def logs(truth):
    plant, _ = truth
    return [log_data(make_log(plant, s), f"log{s}.csv") for s in (1, 2)]


@pytest.fixture(scope="module")
def fitted(logs):
    return calibrate(logs[:1], NOMINAL, seed=0)


# ----------------------------------------------------------------------------------------
# the predictor
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(
    not numba_available(), reason="numba not installed"))])
def test_predictor_is_the_reference_engine_step(compiled):
    plant, tm = perturbed_truth(3)
    v = identification_voltage(0.3, DT, seed=3)
    x0 = [0.2, 0.1, 0.15, -0.1, 0.05]
    eng = ReferenceEngine(make_plant(plant), DT)
    eng.reset(x0)
    X = np.empty((v.size, 5))
    for k in range(v.size):
        X[k] = eng.state()
        eng.step(float(v[k]))
    Y = predict_batch([tm], pole_pairs=plant.pole_pairs, dt=DT, v=v, x0=np.array(x0),
                      compiled=compiled)[0]
    # the same exact-ZOH step, but one matrix exponential of an 8x8 instead of a 7x7
    # augmented matrix: agreement to a few ulps of the signals (|q| ~ 0.3, |i| ~ 1)
    assert np.max(np.abs(Y - X[:, [0, 2, 4]])) < 1e-12
    Y1 = predict_batch([tm], pole_pairs=plant.pole_pairs, dt=DT, v=v, x0=np.array(x0),
                       latency=2, compiled=compiled)[0]
    assert np.array_equal(Y1[2:], Y[:-2])  # latency = a shift by whole samples
    assert np.array_equal(Y1[:2], np.repeat(Y[:1], 2, axis=0))


def test_predictor_friction_opposes_the_motion():
    m = from_plant(NOMINAL)._replace(mgl=0.0)
    v = np.full(5000, 0.3)
    free = predict_batch([m], pole_pairs=6, dt=DT, v=v, x0=np.zeros(5))[0]
    rubbed = predict_batch([m._replace(Fc_rotor=0.05)], pole_pairs=6, dt=DT, v=v,
                           x0=np.zeros(5))[0]
    assert 0.0 < rubbed[-1, 1] < 0.95 * free[-1, 1]  # a friction torque slows the rotor down
    # ... and the motor draws more current against it (rest: k_t i = F_c)
    assert rubbed[-1, 2] > free[-1, 2]


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_latency_is_estimated_from_voltage_and_current(latency):
    import dataclasses

    sensors = dataclasses.replace(SENSORS, latency_periods=latency)
    log = simulate_log(NOMINAL, identification_voltage(0.5, DT, seed=9), DT, sensors=sensors,
                       seed=9)
    assert estimate_latency(log.v, log.i_q) == latency
    undeclared = dataclasses.replace(log, source={})
    assert log_data(undeclared, "x.csv").latency == latency


# ----------------------------------------------------------------------------------------
# the start and the fit
# ----------------------------------------------------------------------------------------
def test_equation_error_start_is_within_5_percent(logs, truth):
    _, tm = truth
    start, notes = equation_error_start(logs[:1], from_plant(NOMINAL), list(PHYSICAL),
                                        pole_pairs=6)
    for n in ("K", "F", "H", "J", "R_s", "psi", "mgl"):
        # the filtered equations are exact, the quantised signals bias them a little; 5 %
        # is what the nonlinear fit then has to close (L_s, measured ~17 % off, is excluded:
        # its term is small at the filters' cut-offs)
        assert abs(getattr(start, n) / getattr(tm, n) - 1) < 0.05, n
    assert notes == []


def test_perturbed_plant_is_recovered_within_2_percent_and_3_std_errors(fitted, truth, logs):
    _, tm = truth
    assert set(fitted.free) == set(PHYSICAL)
    assert all(fitted.identified.values()), fitted.reasons
    for n in fitted.free:
        err = fitted.values[n] - getattr(tm, n)
        assert abs(err) < 0.02 * getattr(tm, n), n  # the 2 %
        assert abs(err) < 3.0 * fitted.std_errors[n], n  # and the reported uncertainty holds
    # the channel weights are the noise levels: 10 mA and the encoder's Δ/√12 = 0.44 mrad,
    # within 10 % (the residual also holds the tiny model error of the floor quantisation)
    assert fitted.sigma["i_q"] == pytest.approx(0.01, rel=0.1)
    assert fitted.sigma["q"] == pytest.approx(2 * math.pi / 4096 / math.sqrt(12), rel=0.1)
    # a flooring encoder reads Δ/2 low on average: the fitted offset finds it (±20 %)
    assert fitted.offsets["q"] == pytest.approx(-math.pi / 4096, rel=0.2)
    val = validate(fitted, logs[1:])
    assert val.nrmse["log2.csv"]["q"] <= 0.01  # the held-out NRMSE of q
    assert not val.flagged


def test_start_50_percent_off_converges(logs, truth):
    _, tm = truth
    base = from_plant(NOMINAL)
    far = base._replace(**{n: getattr(base, n) * (1.5 if k % 2 else 0.5)
                           for k, n in enumerate(PHYSICAL)})
    res = calibrate(logs[:1], NOMINAL, start=far)
    for n in res.free:
        assert abs(res.values[n] / getattr(tm, n) - 1) < 0.02, n


def test_slow_ramp_leaves_K_unidentified():
    plant = PlantParams(gravity=False)
    # 0 -> 50 mV over 3 s, gravity off: the rotor creeps (< 0.1 rad/s) and the spring
    # deflects by H ω / K < 4 mrad, a few encoder counts, slowly: K is barely seen
    log = simulate_log(plant, ramp_voltage(3.0, DT, final=0.05), DT, sensors=SENSORS, seed=4)
    res = calibrate([log_data(log, "ramp.csv")], plant, free=("K", "psi"))
    assert not res.identified["K"]
    assert "relative standard error" in res.reasons["K"]  # measured ~4 % > 1 %
    # negative control: the back-EMF v ≈ k_t ω of the same log pins ψ (measured ~0.1 %)
    assert res.identified["psi"]


@pytest.mark.slow  # ~25 s on a loaded 2-core machine: the fit without friction takes ~40 iterations
def test_coulomb_friction_degrades_the_fit_and_fitting_it_recovers_it():
    plant = NOMINAL
    fc = (0.02, 0.03)  # [N·m]: 5 % and 7 % of the gravity torque
    fit_log = log_data(make_log(plant, 5, friction=fc), "rub5.csv")
    held = log_data(make_log(plant, 6, friction=fc), "rub6.csv")
    plain = calibrate([fit_log], plant)
    rubbing = calibrate([fit_log], plant, friction=("link", "rotor"))
    v_plain, v_rub = validate(plain, [held]), validate(rubbing, [held])
    q_plain, q_rub = v_plain.nrmse["rub6.csv"]["q"], v_rub.nrmse["rub6.csv"]["q"]
    # without friction the model cannot follow the sticking: measured 0.075 against 0.013
    assert q_plain > 3 * q_rub
    assert v_plain.flagged  # good on its own log (0.042), bad on the held-out one
    assert not v_rub.flagged
    # the fit's tanh friction (ω_ε = 0.01 rad/s) is 5x smoother than the truth's
    # (0.002 rad/s): the held-out q stays at ~1.3 %, and the frictions within ~4 %
    assert q_rub <= 0.02
    assert rubbing.values["Fc_link"] == pytest.approx(fc[0], rel=0.1)
    assert rubbing.values["Fc_rotor"] == pytest.approx(fc[1], rel=0.1)


def test_same_logs_and_seed_give_the_same_numbers(logs, fitted):
    again = calibrate(logs[:1], NOMINAL, seed=0)
    assert again.values == fitted.values
    assert again.std_errors == fitted.std_errors
    # negative control: another log of the same plant gives other numbers
    other = calibrate(logs[1:], NOMINAL, seed=0)
    assert other.values != fitted.values


def test_without_current_the_scale_combination_is_named():
    import dataclasses

    log = dataclasses.replace(make_log(NOMINAL, 3, duration=2.0), i_q=None)
    res = calibrate([log_data(log, "noi.csv", latency=1)], NOMINAL)  # all eight free
    assert not any(res.identified[n] for n in ("K", "F", "H", "J", "R_s", "mgl"))
    # the lost scale: the mechanics up, R_s down, by the same factor (module parameters)
    scale = [c for c in res.combinations if "J^" in c and "R_s^" in c]
    assert len(scale) == 1
    assert "R_s^-" in scale[0] or "J^-" in scale[0]  # opposite signs
    assert res.identified["psi"]  # the back-EMF is seen in q_m alone


def test_two_logs_fit_together_and_shrink_the_errors(logs, truth, fitted):
    _, tm = truth
    both = calibrate(logs, NOMINAL)
    assert set(both.nrmse) == {"log1.csv", "log2.csv"}
    for n in both.free:
        assert abs(both.values[n] / getattr(tm, n) - 1) < 0.02, n
    # twice the data: errors ~1/sqrt(2) of one log's; the mean ratio below 0.9 leaves room
    # for the block estimate's own scatter (a few blocks per log)
    ratios = [both.std_errors[n] / fitted.std_errors[n] for n in both.free]
    assert np.mean(ratios) < 0.9


# ----------------------------------------------------------------------------------------
# uncertainty on a linear problem with a known answer
# ----------------------------------------------------------------------------------------
def test_standard_errors_of_a_linear_fit_and_a_flat_combination():
    rng = np.random.default_rng(0)
    N = 4000
    X = rng.standard_normal((N, 3))
    r = 0.1 * rng.standard_normal(N)
    u = uncertainty(X, r, (np.arange(N) * 40) // N, n_physical=3, names=["a", "b", "c"],
                    relative_scale=[1, 1, 1], rse_max=0.01)
    exact = np.sqrt(np.diag(np.linalg.inv(X.T @ X)) * (r @ r) / (N - 3))
    assert np.allclose(u.se_white, exact, rtol=1e-10)
    assert all(u.identified)  # SE ~ 0.1/sqrt(4000) = 0.0016 < 0.01
    # b and c enter only as b + c: the direction b - c is flat and named
    Y = np.column_stack([X[:, 0], X[:, 1], X[:, 1]])
    u2 = uncertainty(Y, r, (np.arange(N) * 40) // N, n_physical=3, names=["a", "b", "c"],
                     relative_scale=[1, 1, 1], rse_max=0.01)
    assert u2.identified == (True, False, False)
    assert len(u2.combinations) == 1
    assert "b^" in u2.combinations[0]
    assert "c^" in u2.combinations[0]


# ----------------------------------------------------------------------------------------
# bad input and the CLI
# ----------------------------------------------------------------------------------------
def test_unknown_free_parameter_is_refused(logs):
    with pytest.raises(ConfigError, match="--free must name parameters among"):
        calibrate(logs[:1], NOMINAL, free=("K", "stiffness"))


def test_mgl_cannot_be_free_with_gravity_off(logs):
    with pytest.raises(ConfigError, match="free parameter mgl must start positive"):
        calibrate(logs[:1], PlantParams(gravity=False), free=("K", "mgl"))


def test_non_uniform_time_is_refused():
    t = np.array([0.0, 1e-4, 2e-4, 3.5e-4, 4.5e-4])
    z = np.zeros(5)
    with pytest.raises(ConfigError, match="time steps must be uniform"):
        log_data(Log(t=t, v=z, q=z, q_m=z), "jitter.csv")


def test_a_fit_that_cannot_converge_raises():
    plant, _ = perturbed_truth(7)
    d = log_data(make_log(plant, 1, duration=0.5), "short.csv")
    with pytest.raises(CalibrationError, match="did not converge in 1 evaluations"):
        calibrate([d], NOMINAL, max_iterations=1, restarts=0)


def test_cli_calibrate_writes_the_promised_files(tmp_path, truth, capsys):
    from twin.cli import main

    plant, tm = truth
    fit = write_log(tmp_path / "bench.csv", make_log(plant, 1, duration=2.0))
    held = write_log(tmp_path / "held.csv", make_log(plant, 2, duration=2.0))
    out = tmp_path / "cal"
    start = tmp_path / "start.toml"  # a start plant from a scenario file, K 10 % low
    start.write_text('extends = "paper-ah"\n[plant]\nvariant = "consistent"\n'
                     'spring_stiffness = 1.035\n')
    assert main(["calibrate", str(fit), "--validate", str(held), "--out", str(out),
                 "--config", str(start), "--free", "K,F,J,psi,mgl,R_s,H,L_s"]) == 0
    err = capsys.readouterr().err
    assert "iteration 1: cost" in err  # progress per iteration on stderr
    rec = json.loads((out / "calibration.json").read_text())
    assert rec["logs"] == ["bench.csv"]
    assert rec["latency_samples"] == {"bench.csv": 1}
    assert set(rec["parameters"]) == set(PHYSICAL)
    assert rec["parameters"]["K"]["start"] == 1.035
    assert rec["validation"]["nrmse"]["held.csv"]["q"] < 0.01
    assert rec["parameters"]["K"]["value"] == pytest.approx(tm.K, rel=0.02)
    for name in ("report.md", "fit-bench.png", "validate-held.png", "plant.toml"):
        assert (out / name).stat().st_size > 0, name
    # plant.toml is a scenario the other commands accept, with the fitted plant
    s = load_scenario(out / "plant.toml")
    assert s.plant.spring_stiffness == rec["parameters"]["K"]["value"]
    assert s.plant.gravity_torque == pytest.approx(rec["parameters"]["mgl"]["value"], rel=1e-12)
    assert tomllib.loads((out / "plant.toml").read_text())["extends"] == "paper-ah"
    # calibrate -> synthesize gains for the calibrated plant -> simulate with them (the
    # shipped gains were designed for the nominal plant and fail the re-check on this one)
    gains = tmp_path / "gains.json"
    assert main(["synthesize", "--config", str(out / "plant.toml"), "--no-analysis",
                 "--out", str(gains), "--quiet"]) == 0
    # --reference ramp, explicitly: this fitted plant's motor is ~20 % weaker than nominal
    # against the same gravity and the default's planned move does not solve on it (the
    # planner's first solve fails numerically at horizon_factor 1.2; its gravity SCP does not
    # converge at 1.3-1.5); the chain calibrate -> synthesize -> simulate is what is tested
    assert main(["simulate", "--config", str(out / "plant.toml"), "--gains", str(gains),
                 "--reference", "ramp", "--duration", "0.2", "--out", str(tmp_path / "sim"),
                 "--no-plots", "--quiet"]) == 0
    summary = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert summary["plant"] == "consistent"
    assert not summary["diverged"]


def test_cli_calibrate_exit_codes(tmp_path, truth, capsys):
    from twin.cli import main

    plant, _ = truth
    fit = write_log(tmp_path / "bench.csv", make_log(plant, 1, duration=0.5))
    assert main(["calibrate", str(fit), "--out", str(tmp_path / "a"), "--free", "K,X"]) == 2
    assert "--free must name parameters among" in capsys.readouterr().err
    assert main(["calibrate", str(fit), "--out", str(tmp_path / "b"), "--max-iter", "1",
                 "--restarts", "0", "--quiet"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "calibration must converge" in err[0]
    assert not (tmp_path / "b" / "calibration.json").exists()
    # synthesize takes the plant of --config; naming another variant as well is refused
    assert main(["synthesize", "--config", str(tmp_path / "x.toml"), "--plant", "paper",
                 "--out", str(tmp_path / "g.json")]) == 2
    assert "--plant and --config must not be given together" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------
# the acceptance run: 20 s logs
# ----------------------------------------------------------------------------------------
@pytest.mark.slow
def test_acceptance_20s_log_perturbed_plant():
    plant, tm = perturbed_truth(11)
    fit = log_data(make_log(plant, 21, duration=20.0), "fit.csv")
    held = log_data(make_log(plant, 22, duration=20.0), "held.csv")
    res = calibrate([fit], NOMINAL, seed=0)
    for n in res.free:
        assert res.identified[n], res.reasons[n]
        err = res.values[n] - getattr(tm, n)
        assert abs(err) < 0.02 * getattr(tm, n), n
        assert abs(err) < 3.0 * res.std_errors[n], n
    assert validate(res, [held]).nrmse["held.csv"]["q"] <= 0.01


def _experiment_log(plant: PlantParams, *, amplitude: float, sweep_rate: float, seed: int,
                    duration: float = 20.0):
    """A `twin experiment` log (MuJoCo, k-only bench, multisine + sweep) of ``plant``."""
    import dataclasses

    from twin.io.logs import log_from_trajectory
    from twin.studies.experiment import Excitation, run_experiment

    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, plant=plant, sensors=SensorParams(enabled=True),
                            simulation=dataclasses.replace(s.simulation, seed=seed))
    res = run_experiment(s, excitation=Excitation(amplitude=amplitude, sweep_rate=sweep_rate),
                         duration=duration)
    return log_from_trajectory(res.trajectory)


@pytest.mark.slow
@pytest.mark.mujoco
def test_acceptance_on_twin_experiment_logs():
    plant, tm = perturbed_truth(11)
    fit = log_data(_experiment_log(plant, amplitude=0.3, sweep_rate=0.5, seed=1), "fit.csv")
    held = log_data(_experiment_log(plant, amplitude=0.2, sweep_rate=0.3, seed=2), "held.csv")
    assert fit.latency == 1  # estimated from v and i_q (the log does not declare it)
    res = calibrate([fit], NOMINAL, seed=0)
    for n in res.free:
        assert res.identified[n], res.reasons[n]
        err = res.values[n] - getattr(tm, n)
        # MuJoCo integrates the mechanics with its own (Euler) scheme, not the exact ZOH of
        # the fit: measured errors below 0.05 %, far inside the 2 %
        assert abs(err) < 0.02 * getattr(tm, n), n
        assert abs(err) < 3.0 * res.std_errors[n], n
    assert validate(res, [held]).nrmse["held.csv"]["q"] <= 0.01


@pytest.mark.slow
@pytest.mark.mujoco
def test_acceptance_mujoco_coulomb_friction_is_recovered():
    import dataclasses

    plant = dataclasses.replace(NOMINAL, link_coulomb_friction=0.02, rotor_coulomb_friction=0.03)
    fit = log_data(_experiment_log(plant, amplitude=0.3, sweep_rate=0.5, seed=1), "fit.csv")
    held = log_data(_experiment_log(plant, amplitude=0.2, sweep_rate=0.3, seed=2), "held.csv")
    plain = calibrate([fit], NOMINAL)
    rubbing = calibrate([fit], NOMINAL, friction=("link", "rotor"))
    q_plain = validate(plain, [held]).nrmse["held.csv"]["q"]
    q_rub = validate(rubbing, [held]).nrmse["held.csv"]["q"]
    assert q_rub < q_plain / 2  # the fit with friction is better on held-out data
    # MuJoCo's frictionloss is a constraint (true sticking), the fit's a tanh with
    # ω_ε = 0.01 rad/s: 15 % on the torques
    assert rubbing.values["Fc_link"] == pytest.approx(0.02, rel=0.15)
    assert rubbing.values["Fc_rotor"] == pytest.approx(0.03, rel=0.15)
