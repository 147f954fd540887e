"""Sensors on the compiled path: bit-identical to the Python loop (the oracle), batches too."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba", reason="the compiled path needs numba (twin[fast])")

from twin.config import SensorParams, load_scenario
from twin.sim.fast import simulate_batch
from twin.sim.simulate import simulate


def _scenario(engine: str = "reference", duration: float = 0.3, seed: int = 0, **sensors):
    sc = load_scenario("paper-ah")
    return dataclasses.replace(sc, simulation=dataclasses.replace(
        sc.simulation, engine=engine, duration=duration, seed=seed),
        sensors=SensorParams(enabled=True, **sensors))


def _assert_identical(a, b):
    # bit for bit: the kernels run the same restricted-style sources (twin.plant.sensors,
    # the controller, the engines) with the same IEEE operations in the same order
    assert a.measured is not None
    assert b.measured is not None
    for name, value in b.arrays().items():
        np.testing.assert_array_equal(a.arrays()[name], value, err_msg=name)


@pytest.mark.parametrize("sensors", [
    {"latency_periods": 0, "current_offset": 0.003},
    {"latency_periods": 2, "quantisation": "round", "link_counts": 1000},
    {"latency_periods": 1, "rotor_counts": 0, "velocity_cutoff_hz": 30.0},
])
def test_compiled_reference_loop_with_sensors_is_bit_identical_to_python(sensors):
    s = _scenario(**sensors)
    a, b = simulate(s, fast=True), simulate(s, fast=False)
    assert (a.extras["path"], b.extras["path"]) == ("compiled", "python")
    _assert_identical(a, b)
    # negative control: the sensors change what the controller does
    off = simulate(dataclasses.replace(s, sensors=SensorParams()), fast=True)
    assert off.measured is None
    assert not np.array_equal(off.u, a.u)


@pytest.mark.mujoco
def test_compiled_mujoco_callback_with_sensors_is_bit_identical_to_python():
    pytest.importorskip("mujoco")
    s = _scenario("mujoco", latency_periods=1)
    a, b = simulate(s, fast=True), simulate(s, fast=False)
    assert (a.extras["path"], a.engine) == ("compiled", "mujoco")
    _assert_identical(a, b)


def test_control_period_longer_than_the_step_samples_the_sensors_once_per_period():
    s = _scenario(latency_periods=1)
    s = dataclasses.replace(s, simulation=dataclasses.replace(
        s.simulation, control_period=5e-4, record_period=1e-3))
    _assert_identical(simulate(s, fast=True), simulate(s, fast=False))


def test_batch_with_sensors_equals_single_runs_and_reruns_alike():
    from twin.sim.fast import prepare_reference_batch, prepare_scenario

    scenarios = [_scenario(seed=k, duration=0.2) for k in range(3)]
    batch = simulate_batch(scenarios)
    for s, traj in zip(scenarios, batch, strict=True):
        _assert_identical(traj, simulate(s, fast=False))
    # the seeds differ, so do the noises (negative control)
    assert not np.array_equal(batch[0].measured[:, 4], batch[1].measured[:, 4])
    prepared = prepare_reference_batch([prepare_scenario(s) for s in scenarios])
    first, _ = prepared.run()
    again, _ = prepared.run()  # run() resets the sensor state it reuses
    np.testing.assert_array_equal(first, again)


def test_divergence_with_sensors_keeps_the_measured_part():
    from twin.errors import SimulationError

    s = _scenario(duration=0.3)
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation,
                                                              divergence_limit=3.2))
    with pytest.raises(SimulationError) as fast_error:
        simulate(s, fast=True)
    with pytest.raises(SimulationError) as python_error:
        simulate(s, fast=False)
    a, b = fast_error.value.trajectory, python_error.value.trajectory
    assert a.t.size > 0  # the part recorded before (|q̇| passes 3.2 rad/s within ms)
    _assert_identical(a, b)


@pytest.mark.parametrize("name", ["pid", "adrc", "k-only", "lqr"])
def test_every_baseline_sees_only_the_measurement(name):
    from twin.control.baselines import make_controller
    from twin.control.gains import resolve_gains

    s = _scenario(duration=0.2, latency_periods=0)
    gains = resolve_gains("default", "ah")
    on = simulate(s, controller=make_controller(name, s, gains), gains=gains)
    assert on.measured is not None
    off_scenario = dataclasses.replace(s, sensors=SensorParams())
    off = simulate(off_scenario, controller=make_controller(name, off_scenario, gains),
                   gains=gains)
    assert off.measured is None
    # the command differs once the measurement does (quantised q, noisy i_q)
    assert not np.array_equal(on.u, off.u)
    if name in ("k-only", "lqr"):  # DobcControllers: the compiled path is bit-identical
        ref = simulate(s, controller=make_controller(name, s, gains), gains=gains, fast=False)
        fast = simulate(s, controller=make_controller(name, s, gains), gains=gains, fast=True)
        _assert_identical(fast, ref)
