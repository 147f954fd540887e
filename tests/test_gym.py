"""twin.gym: the Gymnasium environment against twin simulate, check_env, randomisation."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="gymnasium (extra twin[gym]) missing")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import twin.gym  # noqa: E402
from twin.config import load_scenario  # noqa: E402
from twin.errors import ConfigError  # noqa: E402
from twin.gym import ENV_IDS, FlexJointEnv, FlexJointVectorEnv  # noqa: E402
from twin.plant.sensors import SensorParams  # noqa: E402
from twin.sim.simulate import simulate  # noqa: E402
from twin.studies.campaign.spec import ParameterErrors  # noqa: E402


def _episode(env, policy, *, seed=0):
    obs, info = env.reset(seed=seed)
    states, actions, rewards = [info["state"]], [], []
    while True:
        a = policy(obs)
        obs, r, terminated, truncated, info = env.step(a)
        states.append(info["state"])
        actions.append(float(a[0]))
        rewards.append(r)
        if terminated or truncated:
            return np.array(states), np.array(actions), np.array(rewards), terminated


def test_check_env_passes_for_the_registered_env_without_warnings():
    env = gym.make("twin/FlexJoint-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_check_env_passes_with_sensors_and_the_residual_action():
    env = gym.make("twin/FlexJoint-v0", action="residual", duration=0.5,
                   sensors=SensorParams(enabled=True))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("compiled", [False, True])
def test_the_dobc_as_policy_reproduces_twin_simulate(compiled):
    """Same loop contract, same floating-point operations in the same order: exact."""
    if compiled:
        pytest.importorskip("numba", reason="numba (extra twin[fast]) missing")
    env = FlexJointEnv("paper-ah", duration=1.0, compiled=compiled)
    X, U, _, terminated = _episode(env, env.dobc_policy())
    assert not terminated
    traj = simulate(env.scenario, gains=env.gains, fast=False)
    rs = env.scenario.simulation.record_steps
    # 0: the env runs the engine's own step source (numba without fastmath keeps the IEEE
    # operations) and the controller simulate runs, on the same σ2 samples; measured 0.0
    np.testing.assert_array_equal(X[::rs], traj.x)
    np.testing.assert_array_equal(U[::rs], traj.u[:-1])
    assert np.ptp(traj.x[:, 0]) > 0.5  # the link moved


def test_the_dobc_through_the_sensors_reproduces_twin_simulate_with_sensors():
    sensors = SensorParams(enabled=True)
    env = FlexJointEnv("paper-ah", duration=0.5, sensors=sensors, compiled=False)
    X, U, _, _ = _episode(env, env.dobc_policy())
    traj = simulate(env.scenario, gains=env.gains, sensors=sensors)
    rs = env.scenario.simulation.record_steps
    np.testing.assert_array_equal(X[::rs], traj.x)  # exact, as above (same noise draws)
    np.testing.assert_array_equal(U[::rs], traj.u[:-1])


def test_a_zero_residual_at_coarse_steps_is_the_dobc_loop():
    """Residual mode runs the DOBC at every control tick inside a 1 ms step."""
    env = FlexJointEnv("paper-ah", duration=0.5, action="residual", action_period=1e-3)
    assert env.ticks_per_step == 10
    X, _, rewards, _ = _episode(env, lambda obs: np.zeros(1))
    traj = simulate(env.scenario, gains=env.gains, fast=False)
    rs = env.scenario.simulation.record_steps
    assert rs == 10  # records every 1 ms: one per env step
    np.testing.assert_array_equal(X, traj.x)  # exact, as above
    assert np.all(rewards < 0.0)


def test_leaving_x2d_terminates_with_the_penalty():
    s = load_scenario("paper-ah")
    # from rest, 1 V drives the joint towards its no-load speed 2.06 rad/s > x_2d = 1 rad/s
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, x2d=1.0),
                            simulation=dataclasses.replace(s.simulation, x0=(0.0,) * 5))
    env = FlexJointEnv(s, duration=5.0, action_period=1e-3)
    X, _, rewards, terminated = _episode(env, lambda obs: np.array([1.0]))
    assert terminated
    assert abs(X[-1, 1]) > 1.0
    assert np.all(np.abs(X[:-1, 1]) <= 1.0)  # terminated at the first step that left
    # the last reward carries P_term = 100; a step's running cost is below 1 here
    assert rewards[-1] < -env.reward_weights.termination
    assert rewards[:-1].min() > -1.0


def test_seeded_reset_draws_a_reproducible_random_plant():
    errors = ParameterErrors(magnitude=0.2)
    env = FlexJointEnv("paper-ah", duration=0.1, parameter_errors=errors)
    plants = []
    for seed in (7, 7, 8):
        _, info = env.reset(seed=seed)
        plants.append(info["plant"])
    assert plants[0] == plants[1]
    assert plants[0] != plants[2]  # negative control: another seed, another plant
    nominal = env.scenario.plant
    for name in errors.parameters:
        ratio = getattr(plants[0], name) / getattr(nominal, name)
        assert 0.8 <= ratio <= 1.2
        assert ratio != 1.0


def test_the_vector_env_matches_the_single_env():
    n = 3
    # no disturbance: the AH signal saturates sat(u + σ2) early on whatever the action
    venv = gym.make_vec("twin/FlexJoint-None-v0", num_envs=n,
                        vectorization_mode="vector_entry_point", duration=0.2)
    single = FlexJointEnv("paper-ah", disturbance="none", duration=0.2, action_period=1e-3,
                          observe="state")
    obs, _ = venv.reset(seed=0)
    ref, _ = single.reset(seed=0)
    np.testing.assert_array_equal(obs[0], ref)
    actions = np.array([[0.3], [-0.2], [0.3]])
    for _ in range(50):
        obs, rew, *_ = venv.step(actions)
        ref, r, *_ = single.step(actions[0])
        # 1e-12 of the state range: einsum sums Φ x in another order than the scalar step
        np.testing.assert_allclose(obs[0], ref, rtol=1e-12, atol=1e-12)
        assert rew[0] == pytest.approx(r, rel=1e-9)
    np.testing.assert_allclose(obs[0], obs[2], rtol=0, atol=0)  # same action, same state
    assert not np.allclose(obs[0], obs[1])


def test_the_vector_env_resets_an_ended_sub_env_on_the_next_step():
    s = load_scenario("paper-ah")
    # from rest, 1 V drives the joint towards its no-load speed 2.06 rad/s > x_2d = 1 rad/s
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, x2d=1.0),
                            simulation=dataclasses.replace(s.simulation, x0=(0.0,) * 5))
    venv = FlexJointVectorEnv(num_envs=2, scenario=s, disturbance="none", duration=5.0,
                              action_period=1e-3)
    venv.reset(seed=0)
    actions = np.array([[1.0], [0.0]])
    for _ in range(2000):
        obs, rew, term, _, _ = venv.step(actions)
        if term[0]:
            break
    assert term[0]
    assert not term[1]
    obs, rew, term, _, _ = venv.step(actions)
    np.testing.assert_array_equal(obs[0], s.simulation.x0)  # reset, action ignored
    assert rew[0] == 0.0


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_registered_id_makes_an_env(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=1)
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    assert isinstance(env.unwrapped, twin.gym.FlexJointEnv)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"action": "torque"}, "action must be one of voltage, residual; got 'torque'"),
    ({"observe": "all"}, "observe must be one of measured, state; got 'all'"),
    ({"action_period": 1.5e-4}, "action_period must be a whole number of control periods"),
    ({"duration": -1.0}, "duration must be a finite number >= simulation.dt; got -1.0"),
])
def test_bad_env_options_raise_one_clear_error(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        FlexJointEnv("paper-ah", **kwargs)
