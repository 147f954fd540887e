"""``twin replay``: the twin beside a log — round trip at the noise level, a wrong plant caught."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from twin.config import SensorParams, load_scenario
from twin.control.gains import resolve_gains
from twin.io.logs import Log, log_from_trajectory, write_log
from twin.sim.simulate import simulate
from twin.studies.replay import CONSISTENCY_THRESHOLD, noise_levels, replay

GAINS = resolve_gains("default", "ah")


def _scenario(duration: float = 4.0, **plant):
    """paper-ah from hanging rest, recorded at every control period, default drive.

    The 1 rad/s ramp, explicitly: the shipped default plans its move from the shipped x0, and
    a plan from hanging rest would be solved here (cvxpy) for a slower move; the cut-log
    cases need a log in motion (|q̇| ~ 1 rad/s) at their cut times.
    """
    sc = load_scenario("paper-ah")
    return dataclasses.replace(
        sc, plant=dataclasses.replace(sc.plant, **plant), sensors=SensorParams(enabled=True),
        reference=dataclasses.replace(sc.reference, kind="ramp"),
        simulation=dataclasses.replace(sc.simulation, duration=duration, record_period=1e-4,
                                       x0=(0.0, 0.0, 0.0, 0.0, 0.0)))


@pytest.fixture(scope="module")
def logs():
    """Logs of the nominal plant and of a 10 % stiffer spring (the twin is nominal)."""
    nominal = log_from_trajectory(simulate(_scenario(), gains=GAINS))
    stiff = log_from_trajectory(simulate(_scenario(spring_stiffness=1.15 * 1.1), gains=GAINS))
    return nominal, stiff


def test_round_trip_on_the_same_plant_leaves_residuals_at_the_noise_level(logs):
    nominal, _ = logs
    r = replay(nominal, _scenario(), gains=GAINS)
    levels = noise_levels(_scenario(), 1e-4)
    # the same engine and input: the positions agree to within one count (only the start's
    # current differs, by the first noise sample), the current by the sensor's noise
    assert r.channels["q"]["max_abs"] <= 2 * np.pi / 4096 * (1 + 1e-9)
    assert r.channels["q_m"]["max_abs"] <= 2 * np.pi / 4096 * (1 + 1e-9)
    # i_q residual RMS is the 10 mA noise: within 5 % over 40 001 samples (the RMS of n
    # normal draws has a relative spread of 1/sqrt(2n) = 0.35 %)
    assert r.channels["i_q"]["rms"] == pytest.approx(0.01, rel=0.05)
    assert r.statistic <= 1.2  # ≈ 1 from the current noise, less from the positions
    assert r.consistent
    assert r.alarm is None
    assert levels["q"] == pytest.approx(2 * np.pi / 4096 / np.sqrt(6))


@pytest.mark.parametrize("cut", [1.0, 2.5])
def test_a_log_cut_to_start_in_motion_replays_at_the_noise_level(logs, cut):
    nominal, _ = logs
    k = round(cut / 1e-4)
    log = Log(**{c: getattr(nominal, c)[k:] for c in nominal.columns}, dt=nominal.dt)
    assert abs(log.q_dot[0]) > 0.5  # negative control: the cut log starts in motion
    r = replay(log, _scenario(), gains=GAINS)
    # a start fitted to the first rows: residuals at the noise level (measured J 0.34 and
    # 0.33 with the least-squares start, 0.40 and 1.61 with the parabolas alone; the first
    # row's positions with its lagging velocity estimates gave J 103 and 1425 over the first
    # 0.2 s); J ≈ 1 is the current's noise alone
    assert r.info["initial_state_from"] != "first row"
    assert r.info["initial_state_scores"]["first row"] > 10 * CONSISTENCY_THRESHOLD
    assert r.statistic <= 1.0
    assert r.consistent
    assert r.alarm is None
    # within a count and a half over the whole log (measured: one count, the quantisation)
    assert r.channels["q"]["max_abs"] <= 1.5 * 2 * np.pi / 4096
    assert r.channels["q_m"]["max_abs"] <= 1.5 * 2 * np.pi / 4096


def test_a_log_from_rest_keeps_its_first_row_as_the_start(logs):
    nominal, _ = logs
    r = replay(nominal, _scenario(), gains=GAINS)
    # a drive log from hanging rest at a count edge: the first row is exact, a fit of the
    # rotor's first counts (accelerating from rest) is not
    assert r.info["initial_state_from"] == "first row"
    assert r.info["initial_state"] == [float(getattr(nominal, c)[0]) for c in
                                       ("q", "q_dot", "q_m", "q_m_dot")] + [r.info[
                                           "initial_state"][4]]


@pytest.mark.parametrize("fast", [True, False])
def test_a_start_in_strong_acceleration_is_fitted_through_the_open_loop(fast):
    """paper-ah as shipped: a 5 rad spring deflection released at t = 0 (x0 = [2, -2, -3,
    0, 0]), logged by the default drive at 10 kHz. The parabolas through the first counts
    miss the velocities (their best start score J 39 over the first 0.2 s; this 2 s log J 165
    with them alone); the least-squares start through the twin's open loop finds the state."""
    sc = load_scenario("paper-ah")
    sc = dataclasses.replace(sc, sensors=SensorParams(enabled=True), simulation=dataclasses.replace(
        sc.simulation, duration=2.0, record_period=1e-4))
    log = log_from_trajectory(simulate(sc, gains=GAINS))
    r = replay(log, sc, gains=GAINS, fast=fast)
    scores = r.info["initial_state_scores"]
    assert r.info["initial_state_from"] == "least squares"
    # negative control: no parabola explains this start
    assert min(v for k, v in scores.items() if k.startswith("fit")) > CONSISTENCY_THRESHOLD
    assert scores["least squares"] <= 1.0  # measured 0.36
    x0 = np.array(r.info["initial_state"])
    true = np.array(sc.simulation.x0)
    # positions within a count, velocities within 0.01 rad/s (measured 5e-4), the current
    # within two of the sensor's 10 mA noise (its first sample is one draw of it)
    assert np.all(np.abs(x0[[0, 2]] - true[[0, 2]]) <= 2 * np.pi / 4096)
    assert np.all(np.abs(x0[[1, 3]] - true[[1, 3]]) <= 0.01)
    assert abs(x0[4] - true[4]) <= 0.02
    assert r.consistent
    assert r.statistic <= 1.0  # measured 0.36
    assert r.alarm is None


def test_a_log_shorter_than_twice_the_start_horizon_gets_no_least_squares_start(logs):
    """Its J would mostly score the rows the start was fitted to."""
    nominal, _ = logs
    k = round(1.0 / 1e-4)
    for rows, fitted in ((3000, False), (4002, True)):
        log = Log(**{c: getattr(nominal, c)[k:k + rows] for c in nominal.columns},
                  dt=nominal.dt)
        r = replay(log, _scenario(), gains=GAINS)
        assert ("least squares" in r.info["initial_state_scores"]) is fitted


def test_a_ten_percent_stiffer_spring_fails_the_check_and_moves_sigma_hat(logs):
    nominal, stiff = logs
    twin = _scenario()
    good, bad = replay(nominal, twin, gains=GAINS), replay(stiff, twin, gains=GAINS)
    assert not bad.consistent
    assert bad.statistic > 10 * CONSISTENCY_THRESHOLD  # far outside, not at the edge
    assert bad.alarm is not None
    assert bad.alarm["channel"] in ("q", "q_m")
    assert bad.alarm["start"] == 0.0  # the mismatch shows within the first window
    # σ̂2 with the twin's current carries the back-EMF of the rotor-speed mismatch: its mean
    # over the second half is zero-mean noise for the right plant (measured 2e-5 V) and
    # measured 2e-3 V for the stiff spring; 5x leaves room for the noise of the mean
    good_mean = abs(good.summary()["sigma_hat_twin_current"]["mean_second_half"])
    bad_mean = abs(bad.summary()["sigma_hat_twin_current"]["mean_second_half"])
    assert bad_mean > 5 * good_mean
    assert bad_mean > 5e-4  # visibly non-zero: half a millivolt at least


def test_the_observer_fed_the_commanded_input_estimates_what_was_added_to_it():
    # an oracle of the observer pass: with w = sat(u) instead of v, σ̂2 must equal v - sat(u)
    # (the voltage added to the command), here the paper's AH disturbance (exact state)
    sc = dataclasses.replace(_scenario(duration=6.0), sensors=SensorParams())
    log = log_from_trajectory(simulate(sc, gains=GAINS))
    fake = Log(t=log.t, v=np.clip(log.u, -1, 1), q=log.q, q_m=log.q_m, i_q=log.i_q,
               q_dot=log.q_dot, q_m_dot=log.q_m_dot, dt=log.dt)
    r = replay(fake, sc, gains=GAINS)
    tail = log.t > 5.0  # after the observer's start transient has decayed
    added = log.v - np.clip(log.u, -1, 1)
    assert np.abs(added[tail]).max() > 0.01  # negative control: there is something to see
    # the plant is the model exactly (reference engine, exact state); what is left after 5 s
    # is the adaptive weight ℵ̂ of (17) still converging (measured 0.16 % of the signal, and
    # 3e-12 V after 10 s from another start): 1 % of its RMS
    err = np.sqrt(np.mean((r.sigma_hat[tail] - added[tail]) ** 2))
    assert err < 0.01 * np.sqrt(np.mean(added[tail] ** 2))


def test_compiled_replay_is_bit_identical_to_the_python_passes(logs):
    pytest.importorskip("numba")
    nominal, _ = logs
    short = Log(**{c: getattr(nominal, c)[:3000] for c in nominal.columns}, dt=nominal.dt)
    a = replay(short, _scenario(), gains=GAINS, fast=True)
    b = replay(short, _scenario(), gains=GAINS, fast=False)
    for name in ("predicted", "state", "sigma_hat", "sigma_hat_twin_current"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_a_non_uniform_log_is_refused_unless_resampled():
    from twin.errors import ConfigError

    t = np.array([0.0, 1e-3, 2e-3, 3.5e-3, 4.5e-3])
    log = Log(t=t, v=np.zeros(5), q=np.zeros(5), q_m=np.zeros(5))
    with pytest.raises(ConfigError, match=r"^log: column 't' must have a uniform period for "
                                          r"replay .*; got a step of 0.0015 s after row 3"):
        replay(log, _scenario(), gains=GAINS)


def _write(tmp_path, log, name="run.csv"):
    return write_log(tmp_path / name, log)


def test_twin_replay_writes_json_figures_and_a_recording(tmp_path, logs):
    from twin.cli import main

    nominal, stiff = logs
    cfg = tmp_path / "twin.toml"
    cfg.write_text('extends = "paper-ah"\n[sensors]\nenabled = true\n', encoding="utf-8")
    path = _write(tmp_path, nominal)
    out = tmp_path / "rep"
    assert main(["replay", str(path), "--config", str(cfg), "--out", str(out), "--check",
                 "--quiet"]) == 0
    s = json.loads((out / "replay.json").read_text())
    assert s["consistency"]["consistent"] is True
    assert set(s["channels"]) == {"q", "q_dot", "q_m", "q_m_dot", "i_q"}
    for name in ("replay-signals.png", "replay-residuals.png", "replay.rrd"):
        assert (out / name).stat().st_size > 0, name
    # the stiff spring: --check fails with exit 5 and names the window
    bad = _write(tmp_path, stiff, "stiff.csv")
    assert main(["replay", str(bad), "--config", str(cfg), "--out", str(tmp_path / "b"),
                 "--check", "--quiet", "--no-plots", "--no-rerun"]) == 5
    assert json.loads((tmp_path / "b" / "replay.json").read_text())["drift_alarm"] is not None


def test_twin_replay_recording_holds_measured_and_twin_on_one_timeline(tmp_path, logs):
    pytest.importorskip("rerun")
    try:
        from rerun.chunk import RrdReader
    except ImportError:
        pytest.skip("reading .rrd back needs rerun-sdk[catalog]")
    from twin.io.replay_output import write_replay_recording

    nominal, _ = logs
    short = Log(**{c: getattr(nominal, c)[:500] for c in nominal.columns}, dt=nominal.dt)
    r = replay(short, _scenario(), gains=GAINS)
    path = write_replay_recording(tmp_path / "r.rrd", r)
    df = RrdReader(path).stream().collect().reader(index="log_time",
                                                   contents="/**").to_pandas()
    cols = " ".join(map(str, df.columns))
    assert "/measured/q" in cols
    assert "/twin/q" in cols
    assert len(df) == 500


def test_twin_replay_refuses_a_bad_log_with_exit_2(tmp_path, capsys):
    from twin.cli import main

    p = tmp_path / "bad.csv"
    p.write_text("# units: t=s, v=V, q=rad, q_m=rad\nt,v,q,q_m\n0,0,0,0\n0,0,0,0\n",
                 encoding="utf-8")
    assert main(["replay", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "must not repeat the time of row 1 (duplicated time)" in err[0]


@pytest.mark.slow  # ~10 s on the loaded 2-core machine: two Python sensor passes over 30 001
# samples (simulate_log) and the calibration predictor's first compile or cache load
def test_coulomb_friction_the_twin_lacks_fails_the_consistency_check():
    # Coulomb friction in the true plant, none in the model. The calibration's
    # side (the fit degrades, fitting friction recovers it) is
    # tests/test_calibration.py::test_coulomb_friction_degrades_the_fit_and_fitting_it_recovers_it;
    # this is the replay's: the same kind of log (open-loop identification voltage, the
    # predictor with a sharp friction, default drive) fails the check of a frictionless twin
    from twin.config import PlantParams
    from twin.studies.calibration.excitation import identification_voltage, simulate_log

    plant, sensors = PlantParams(), SensorParams(enabled=True)
    twin = dataclasses.replace(load_scenario("paper-ah"), plant=plant, sensors=sensors)
    v = identification_voltage(3.0, 1e-4, seed=5)
    clean = replay(simulate_log(plant, v, 1e-4, sensors=sensors, seed=5), twin, gains=GAINS)
    rubbing = replay(simulate_log(plant, v, 1e-4, sensors=sensors, seed=5,
                                  friction=(0.005, 0.0075)), twin, gains=GAINS)
    # negative control: without the friction the same input replays at the noise level
    # (measured J 0.33)
    assert clean.consistent
    assert clean.statistic <= 1.2
    assert clean.alarm is None
    # a quarter of the calibration test's friction (0.005 and 0.0075 N·m, 1-2 % of the
    # gravity torque): measured J 262, q off by 4 mrad RMS within the first second
    assert not rubbing.consistent
    assert rubbing.statistic > 10 * CONSISTENCY_THRESHOLD
    assert rubbing.alarm is not None
    assert rubbing.alarm["channel"] in ("q", "q_m", "i_q")
    assert rubbing.alarm["start"] == 0.0
