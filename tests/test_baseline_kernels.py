"""The compiled PID/ADRC loop against the Python loop (its oracle): bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba", reason="the compiled baseline loop needs twin[fast]")

from helpers import lqr_observer_gains

from twin.config import SineParams, load_scenario
from twin.control.baselines import AdrcController, PidController, make_controller
from twin.errors import SimulationError
from twin.sim.baseline_kernels import simulate_baselines, supported
from twin.sim.simulate import simulate
from twin.sim.trajectory import realize_disturbance


def _scenario(duration=0.8, **reference):
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=duration))
    if reference:
        s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, **reference))
    return s


def _same(a, b):
    fa, fb = a.arrays(), b.arrays()
    assert fa.keys() == fb.keys()
    for k, v in fa.items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(v, fb[k], err_msg=k)


@pytest.mark.parametrize("name", ["pid", "adrc"])
@pytest.mark.parametrize("reference", [{"kind": "planned"}, {"kind": "ramp"},
                                       {"kind": "step", "ramp_rate": 0.0},
                                       {"kind": "sine", "amplitude": 0.5, "frequency_hz": 0.5}],
                         ids=["planned", "ramp", "step", "sine"])
def test_compiled_baselines_match_the_python_loop_bit_for_bit(name, reference):
    s = _scenario(**reference)
    g = lqr_observer_gains(s.plant, s.disturbance)  # only recorded (the baselines ignore it)
    # a disturbance that acts (sine, 0.5 V) so the recorded signals are not trivial
    s = dataclasses.replace(s, disturbance=SineParams(amplitude=0.5, frequency_hz=2.0))
    py = simulate(s, controller=make_controller(name, s, g), gains=g, fast=False)
    (cc,) = simulate_baselines([s], [make_controller(name, s, g)], [realize_disturbance(s)])
    assert cc.extras["path"] == "compiled"
    assert py.extras["path"] == "python"
    _same(py, cc)
    assert np.ptp(cc.u) > 0.1  # negative control: the loop did something


def test_a_diverging_baseline_raises_the_python_loops_error():
    s = _scenario(duration=2.0)
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation,
                                                              divergence_limit=5.0))
    tuned = PidController.tuned(s)
    # a destabilising sign: the loop runs away and leaves |x| < 5 within 2 s
    kw = dict(kp=-tuned.kp, ki=tuned.ki, kd=tuned.kd, reference=tuned.reference_samples,
              limit=1.0, period=s.simulation.control_period)
    with pytest.raises(SimulationError) as py:
        simulate(s, controller=PidController(**kw), fast=False)
    (cc,) = simulate_baselines([s], [PidController(**kw)], [realize_disturbance(s)])
    assert isinstance(cc, SimulationError)
    assert str(cc) == str(py.value)
    assert cc.time == py.value.time
    _same(py.value.trajectory, cc.trajectory)


def test_runs_the_compiled_loop_cannot_reproduce_are_named():
    s = _scenario()
    g = lqr_observer_gains(s.plant, s.disturbance)
    assert supported(s, AdrcController.tuned(s)) is None
    assert "not the PID or ADRC" in supported(s, make_controller("dobc", s, g))
    mj = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, engine="mujoco"))
    assert "engine mujoco" in supported(mj, PidController.tuned(mj))
    with pytest.raises(ValueError, match="supported runs"):
        simulate_baselines([mj], [PidController.tuned(mj)], [realize_disturbance(mj)])


def test_step_coefficients_are_cached_by_value_and_handed_out_fresh():
    from twin.plant.engines.reference import reference_step_coefficients
    from twin.plant.model import make_plant

    s = _scenario()
    a = reference_step_coefficients(make_plant(s.plant), 1e-4)
    b = reference_step_coefficients(make_plant(s.plant), 1e-4)  # another Plant, same values
    assert a == b
    a.Phi[0][0] = 123.0  # a caller's change does not reach the cache or other callers
    assert reference_step_coefficients(make_plant(s.plant), 1e-4).Phi[0][0] == b.Phi[0][0]
    stiffer = dataclasses.replace(s.plant, spring_stiffness=1.1 * s.plant.spring_stiffness)
    assert reference_step_coefficients(make_plant(stiffer), 1e-4).Phi != b.Phi
    assert reference_step_coefficients(make_plant(s.plant), 2e-4).Phi != b.Phi


def test_rotor_gamma_is_cached_by_value_and_handed_out_fresh():
    from twin.plant.engines.reference import rotor_gamma
    from twin.plant.model import channel_column, channel_gamma, make_plant

    s = _scenario()
    plant = make_plant(s.plant)
    direct = channel_gamma(plant, 1e-4, channel_column(plant, "rotor_torque")).tolist()
    a = rotor_gamma(plant, 1e-4)
    assert a == direct
    a[3] = 123.0  # a caller's change does not reach the cache
    assert rotor_gamma(make_plant(s.plant), 1e-4) == direct
    softer = dataclasses.replace(s.plant, rotor_inertia=0.9 * s.plant.rotor_inertia)
    assert rotor_gamma(make_plant(softer), 1e-4) != direct
    assert rotor_gamma(plant, 2e-4) != direct
