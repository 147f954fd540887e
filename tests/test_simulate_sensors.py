"""The loop with sensors: off = as printed; on = the controller sees only measurements."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import load_npz

from twin.config import load_scenario
from twin.io.logs import read_log, write_trajectory_log
from twin.plant.sensors import SensorParams, draw_current_noise, noise_generator
from twin.sim.simulate import simulate


@pytest.fixture
def run02(short_scenario):
    """paper-ah shortened to 0.2 s."""
    return dataclasses.replace(short_scenario, simulation=dataclasses.replace(
        short_scenario.simulation, duration=0.2))


def test_sensors_off_leave_the_run_bit_identical(run02):
    base = simulate(run02, fast=False)
    for sensors in (None, SensorParams()):  # the default is off
        traj = simulate(run02, fast=False, sensors=sensors)
        assert traj.measured is None
        for name, a in base.arrays().items():
            np.testing.assert_array_equal(traj.arrays()[name], a, err_msg=name)


def test_with_sensors_on_the_controller_sees_the_measurement(run02):
    p = SensorParams(enabled=True, latency_periods=0, current_offset=0.004)
    traj = simulate(run02, sensors=p, fast=False)
    sim = run02.simulation
    assert traj.extras["path"] == "python"
    assert traj.measured.shape == traj.x.shape
    # control period = physics step here, records every r control samples: the recorded
    # measurement is the one of the record instant (no latency)
    r = sim.record_steps // sim.control_steps
    delta = 2 * math.pi / p.link_counts
    np.testing.assert_array_equal(traj.measured[:, 0], delta * np.floor(traj.x[:, 0] / delta))
    n_samples = sim.n_steps // sim.control_steps + 1
    noise = draw_current_noise(p, n_samples, noise_generator(sim.seed))
    k = np.arange(len(traj.t)) * r
    np.testing.assert_array_equal(traj.measured[:, 4], traj.x[:, 4] + p.current_offset + noise[k])
    base = simulate(run02, fast=False)
    assert not np.array_equal(traj.u, base.u)  # negative control: u follows the measurement
    np.testing.assert_array_equal(traj.sigma, base.sigma)  # σ2 keeps its own stream


def test_sensor_noise_follows_the_seed(run02):
    p = SensorParams(enabled=True)
    a = simulate(run02, sensors=p)
    b = simulate(run02, sensors=p)
    np.testing.assert_array_equal(a.measured, b.measured)
    other = dataclasses.replace(run02, simulation=dataclasses.replace(run02.simulation, seed=1))
    assert not np.array_equal(simulate(other, sensors=p).measured[:, 4], a.measured[:, 4])


def test_a_run_with_sensors_logs_the_measured_signals(tmp_path, run02):
    traj = simulate(run02, sensors=SensorParams(enabled=True))
    back = read_log(write_trajectory_log(tmp_path / "run.csv", traj))
    assert back.source["signals"] == "measured"
    np.testing.assert_array_equal(back.q, traj.measured[:, 0])
    np.testing.assert_array_equal(back.q_dot, traj.measured[:, 1])
    np.testing.assert_array_equal(back.i_q, traj.measured[:, 4])
    assert "measured" in traj.arrays()


@pytest.mark.slow
def test_default_dobc_still_tracks_with_a_plain_drive():
    # the sensor model's acceptance: 4096-count encoders, 10 mA current noise, one period of
    # latency (the SensorParams defaults); the paper-ah scenario, 60 s (compiled when numba is
    # installed: bit-identical to the Python loop, tests/test_fast_sensors.py)
    sc = load_scenario("paper-ah")
    traj = simulate(sc, sensors=SensorParams(enabled=True))
    assert traj.measured is not None
    y_d = sc.reference.y_d
    tail = traj.t >= traj.t[-1] - 10.0  # last 10 s; the ramp 2 -> 25 rad at 1 rad/s ends at 23 s
    assert np.abs(traj.x[tail, 0] - y_d).max() <= 0.01 * y_d
    assert np.abs(traj.x[:, 1]).max() <= sc.reference.x2d


@pytest.mark.mujoco
def test_sensors_work_on_the_mujoco_engine_too(run02):
    pytest.importorskip("mujoco")
    sc = dataclasses.replace(run02, simulation=dataclasses.replace(run02.simulation,
                                                                  engine="mujoco"))
    p = SensorParams(enabled=True, latency_periods=0)
    traj = simulate(sc, sensors=p)
    assert traj.engine == "mujoco"
    delta = 2 * math.pi / p.rotor_counts
    # the rotor read-out of MuJoCo's state, floor-quantised (what the controller saw)
    np.testing.assert_array_equal(traj.measured[:, 2], delta * np.floor(traj.x[:, 2] / delta))
    ref = simulate(run02, sensors=p)
    # the engines agree to ~3e-4 rad (twin crosscheck); a count is 1.5e-3 rad, so the measured
    # link angles of the two runs differ by at most one count
    assert np.abs(traj.measured[:, 0] - ref.measured[:, 0]).max() <= delta * (1 + 1e-9)


# ----------------------------------------------------------------------------------------
# the [sensors] table of the scenario TOML
# ----------------------------------------------------------------------------------------
def _toml(tmp_path, text: str):
    p = tmp_path / "s.toml"
    p.write_text('extends = "paper-ah"\n' + text, encoding="utf-8")
    return p


def test_scenarios_without_the_table_have_sensors_off():
    from twin.config import available_scenarios

    for name in available_scenarios():
        assert load_scenario(name).sensors == SensorParams(), name
        assert not load_scenario(name).sensors.enabled, name


def test_the_sensors_table_is_read_with_its_defaults(tmp_path):
    sc = load_scenario(_toml(tmp_path, "[sensors]\nenabled = true\nlink_counts = 1024\n"))
    assert sc.sensors == SensorParams(enabled=True, link_counts=1024)


@pytest.mark.parametrize(("text", "message"), [
    ("[sensors]\nenabled = 1\n", "sensors.enabled must be true or false; got 1"),
    ("[sensors]\nrotor_count = 10\n", "sensors.rotor_count is not a known field"),
    ("[sensors]\nlatency_periods = -1\n", "sensors.latency_periods must be an integer >= 0"),
    ("sensors = 3\n", "sensors must be a table; got 3"),
])
def test_a_bad_sensors_table_is_one_line(tmp_path, text, message):
    from twin.errors import TwinError

    with pytest.raises(TwinError, match=message):
        load_scenario(_toml(tmp_path, text))


def test_the_scenario_table_drives_simulate_and_the_argument_overrides_it(run02):
    on = SensorParams(enabled=True)
    from_table = simulate(dataclasses.replace(run02, sensors=on), fast=False)
    from_argument = simulate(run02, fast=False, sensors=on)
    assert from_argument.scenario.sensors == on  # the Trajectory records what ran
    np.testing.assert_array_equal(from_table.measured, from_argument.measured)
    np.testing.assert_array_equal(from_table.u, from_argument.u)
    # enabled = false in the table: the run is the exact-state one, bit for bit
    off = simulate(dataclasses.replace(run02, sensors=SensorParams(enabled=False)), fast=False)
    base = simulate(run02, fast=False)
    assert off.measured is None
    np.testing.assert_array_equal(off.u, base.u)


def test_twin_simulate_runs_the_sensors_of_the_config(tmp_path):
    import json

    from twin.cli import main

    cfg = _toml(tmp_path, "[sensors]\nenabled = true\n")
    out = tmp_path / "out"
    assert main(["simulate", "--config", str(cfg), "--gains", "paper", "--duration", "0.2",
                 "--quiet", "--no-plots", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sensors"] is True
    assert json.loads((out / "scenario.json").read_text())["sensors"]["enabled"] is True
    data = load_npz(out / "trajectory.npz")
    assert data["measured"].shape == data["x"].shape
    assert not np.array_equal(data["measured"][:, 0], data["x"][:, 0])  # quantised
