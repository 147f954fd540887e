"""twin.gym.FlexJointVectorEnv: every mode against N single envs seeded as gymnasium seeds them."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="gymnasium (extra twin[gym]) missing")

from gymnasium.utils import passive_env_checker as passive  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402

import twin.gym  # noqa: E402, F401
from twin.config import load_scenario  # noqa: E402
from twin.errors import ConfigError  # noqa: E402
from twin.gym import FlexJointEnv, FlexJointVectorEnv  # noqa: E402
from twin.plant.sensors import SensorParams  # noqa: E402
from twin.studies.campaign.spec import ParameterErrors  # noqa: E402

SENSORS = SensorParams(enabled=True)
#: The three modes the batch cannot step (sensors or the DOBC sample at every control tick).
PER_ENV_MODES = {
    "voltage+measured": {"action": "voltage", "observe": "measured", "sensors": SENSORS},
    "residual+state": {"action": "residual", "observe": "state"},
    "residual+measured": {"action": "residual", "observe": "measured", "sensors": SENSORS},
}
#: 20 ms episodes of 1 ms steps (ten control ticks each): 45 steps cross two autoresets.
SHORT = {"scenario": "paper-ah", "duration": 0.02, "action_period": 1e-3}


def _oracle(n, kwargs):
    """N single envs as gymnasium vectorises them: reset(seed=s) seeds env i with s + i."""
    return SyncVectorEnv([lambda: FlexJointEnv(**kwargs) for _ in range(n)],
                         autoreset_mode=AutoresetMode.NEXT_STEP)


def _run(venv, n_steps, *, seed, action_seed=0, scale=0.5):
    """Observations, rewards, terminations, truncations and true states over n_steps."""
    rng = np.random.default_rng(action_seed)
    obs, _ = venv.reset(seed=seed)
    out = {"obs": [obs], "reward": [], "terminated": [], "truncated": [], "state": []}
    for _ in range(n_steps):
        actions = rng.uniform(-scale, scale, size=(venv.num_envs, 1))
        obs, reward, terminated, truncated, info = venv.step(actions)
        for key, value in zip(("obs", "reward", "terminated", "truncated", "state"),
                              (obs, reward, terminated, truncated, info["state"]), strict=True):
            out[key].append(value)
    return {key: np.array(value) for key, value in out.items()}


@pytest.mark.parametrize("randomised", [False, True], ids=["nominal", "randomised"])
@pytest.mark.parametrize("mode", list(PER_ENV_MODES))
def test_every_mode_equals_n_single_envs_bit_for_bit(mode, randomised):
    n = 3
    kwargs = {**SHORT, **PER_ENV_MODES[mode]}
    if randomised:  # each sub-env draws its plants and noise seeds from its own generator
        kwargs["parameter_errors"] = ParameterErrors(magnitude=0.2)
    venv = FlexJointVectorEnv(num_envs=n, **kwargs)
    assert not venv.batched
    got = _run(venv, 45, seed=11)
    want = _run(_oracle(n, kwargs), 45, seed=11)
    # 0: each sub-env is stepped by the single env's own step, on its own generator
    for key in got:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    assert got["truncated"].sum() == 2 * n  # crossed two autoresets in every sub-env
    assert np.all(got["reward"][got["truncated"].nonzero()[0] + 1] == 0.0)  # the reset steps
    assert np.ptp(got["state"][:, :, 4]) > 0.1  # the current moved
    if mode != "residual+state":  # the measurement is not the true state
        assert not np.array_equal(got["obs"][1:], got["state"])
    if randomised:
        other = _run(FlexJointVectorEnv(num_envs=n, **kwargs), 45, seed=12)
        assert not np.array_equal(other["obs"], got["obs"])  # negative control: another seed
        assert not np.array_equal(got["state"][:, 0], got["state"][:, 1])  # other plants


def test_a_sub_env_is_the_single_env_seeded_with_seed_plus_its_index():
    kwargs = {**SHORT, **PER_ENV_MODES["residual+measured"],
              "parameter_errors": ParameterErrors(magnitude=0.2)}
    venv = FlexJointVectorEnv(num_envs=3, **kwargs)
    obs, info = venv.reset(seed=40)
    single = FlexJointEnv(**kwargs)
    ref, ref_info = single.reset(seed=42)
    np.testing.assert_array_equal(obs[2], ref)
    assert info["plant"][2] == ref_info["plant"]
    assert info["plant"][1] != ref_info["plant"]  # negative control: seed 41
    obs, _ = venv.reset(seed=[7, 42, 9])
    np.testing.assert_array_equal(obs[1], ref)


def test_the_per_env_path_terminates_and_resets_like_the_single_env():
    s = load_scenario("paper-ah")
    # from rest, 1 V drives the joint towards its no-load speed 2.06 rad/s > x_2d = 1 rad/s
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, x2d=1.0),
                            simulation=dataclasses.replace(s.simulation, x0=(0.0,) * 5))
    kwargs = {"scenario": s, "disturbance": "none", "duration": 5.0, "action_period": 1e-3,
              "sensors": SENSORS}
    venv = FlexJointVectorEnv(num_envs=2, **kwargs)
    oracle = _oracle(2, kwargs)
    venv.reset(seed=0)
    oracle.reset(seed=0)
    actions = np.array([[1.0], [0.0]])
    ended = None
    for k in range(2000):
        got, want = venv.step(actions), oracle.step(actions)
        for a, b in zip(got[:4], want[:4], strict=True):
            np.testing.assert_array_equal(a, b)
        if ended is not None:
            break
        if got[2][0]:
            ended = k
    assert ended is not None
    assert got[1][0] == 0.0  # the step after the termination resets sub-env 0
    assert not got[2][1]


@pytest.mark.parametrize("kwargs", [
    {"observe": "state", "sensors": SENSORS},
    {"observe": "measured"},  # without sensors the measurement is the state
], ids=["state-with-sensors", "measured-without-sensors"])
def test_voltage_on_the_true_state_takes_the_batch_and_matches_single_envs(kwargs):
    kwargs = {**SHORT, **kwargs, "parameter_errors": ParameterErrors(magnitude=0.2)}
    venv = FlexJointVectorEnv(num_envs=3, **kwargs)
    assert venv.batched
    rng = np.random.default_rng(0)
    oracle = _oracle(3, kwargs)
    obs, _ = venv.reset(seed=3)
    ref, _ = oracle.reset(seed=3)
    np.testing.assert_array_equal(obs, ref)  # the same randomised plants and x0
    for _ in range(45):
        actions = rng.uniform(-0.2, 0.2, size=(3, 1))
        obs, rew, term, trunc, _ = venv.step(actions)
        ref, r, rterm, rtrunc, _ = oracle.step(actions)
        # 1e-12 of the state range: einsum sums Φ x in another order than the scalar step
        np.testing.assert_allclose(obs, ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rew, r, rtol=1e-9)
        np.testing.assert_array_equal(term, rterm)
        np.testing.assert_array_equal(trunc, rtrunc)


def _same_info(got: dict, want: dict) -> None:
    """Equal batched infos: the same keys and masks, the state to 1e-12 (the batch's einsum),
    every other value exactly where its mask is set."""
    assert set(got) == set(want)
    for key in want:
        if key.startswith("_"):
            np.testing.assert_array_equal(got[key], want[key], err_msg=key)
            continue
        assert got[key].dtype == want[key].dtype, key
        mask = want[f"_{key}"]
        if key in ("state", "applied_mean"):
            np.testing.assert_allclose(got[key][mask], want[key][mask], rtol=1e-12, atol=1e-12,
                                       err_msg=key)
        else:
            assert list(got[key][mask]) == list(want[key][mask]), key


def test_the_batched_path_returns_the_single_envs_infos_batched_as_gymnasium_does():
    """reset and step infos (keys, masks, values) equal SyncVectorEnv's over two autoresets,
    with randomised plants: a sub-environment reset in a step reports its reset info."""
    kwargs = {**SHORT, "observe": "state", "parameter_errors": ParameterErrors(magnitude=0.2)}
    venv = FlexJointVectorEnv(num_envs=3, **kwargs)
    assert venv.batched
    oracle = _oracle(3, kwargs)
    _, info = venv.reset(seed=5)
    _, ref = oracle.reset(seed=5)
    _same_info(info, ref)
    rng = np.random.default_rng(1)
    resets = 0
    for _ in range(45):
        actions = rng.uniform(-0.2, 0.2, size=(3, 1))
        *_, info = venv.step(actions)
        *_, ref = oracle.step(actions)
        _same_info(info, ref)
        resets += 3 - int(ref.get("_applied_mean", np.zeros(3, dtype=bool)).sum())
    assert resets == 2 * 3  # the reset steps were compared too
    assert len({repr(p) for p in info["plant"]}) == 3  # three randomised plants


@pytest.mark.parametrize("mode", ["voltage+state", *PER_ENV_MODES])
def test_gymnasiums_checks_pass_for_every_mode_without_warnings(mode):
    """Gymnasium 1.4 has no vector-env checker: its passive checks that apply to a batch
    (spaces, reset signature and observation, data not reused between calls), and
    check_env on a sub-environment."""
    kwargs = {**SHORT, **PER_ENV_MODES.get(mode, {"observe": "state"})}
    venv = FlexJointVectorEnv(num_envs=2, **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        passive.check_space(venv.observation_space, "observation",
                            passive._check_box_observation_space)
        passive.check_space(venv.action_space, "action", passive._check_box_action_space)
        previous = passive.env_reset_passive_checker(venv, seed=0)
        for k in range(25):
            obs, reward, terminated, truncated, info = venv.step(venv.action_space.sample())
            passive.check_obs(obs, venv.observation_space, "step")
            assert reward.shape == terminated.shape == truncated.shape == (2,)
            assert terminated.dtype == truncated.dtype == np.bool_
            passive.env_data_reuse_passive_checker(previous, (obs, info), f"step {k - 1}",
                                                   f"step {k}")
            previous = (obs, info)
        # a replica is not made by gymnasium.make (no spec); the env has no render modes
        check_env(venv._envs[1], skip_render_check=True)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"num_envs": 0}, r"num_envs must be an integer >= 1; got 0$"),
    ({"action": "torque"}, r"action must be one of voltage, residual; got 'torque'$"),
    ({"observe": "all"}, r"observe must be one of measured, state; got 'all'$"),
    ({"action_period": 1.5e-4}, "action_period must be a whole number of control periods"),
])
def test_bad_vector_env_options_raise_one_clear_error(kwargs, match):
    with pytest.raises(ConfigError, match=match) as e:
        FlexJointVectorEnv(**{"num_envs": 2, **kwargs})
    assert "\n" not in str(e.value)


def test_a_seed_list_of_the_wrong_length_raises_one_clear_error():
    venv = FlexJointVectorEnv(num_envs=2, **SHORT)
    with pytest.raises(ConfigError, match=r"seed must be None, an int or a list of "
                                          r"num_envs = 2 ints; got \[1, 2, 3\]$"):
        venv.reset(seed=[1, 2, 3])


def test_a_diverged_batched_sub_env_is_observed_as_the_single_env_clipped_to_the_box():
    s = load_scenario("paper-ah")
    # 1 V from rest drives i_q past 0.05 A within the first 1 ms step: "divergence"
    s = dataclasses.replace(s, simulation=dataclasses.replace(
        s.simulation, x0=(0.0,) * 5, divergence_limit=0.05))
    kwargs = {"scenario": s, "disturbance": "none", "duration": 5.0, "action_period": 1e-3,
              "observe": "state"}
    venv = FlexJointVectorEnv(num_envs=2, **kwargs)
    assert venv.batched
    oracle = _oracle(2, kwargs)
    venv.reset(seed=0)
    oracle.reset(seed=0)
    actions = np.array([[1.0], [0.0]])
    obs, _, term, _, _ = venv.step(actions)
    ref, _, ref_term, _, info = oracle.step(actions)
    assert term[0]
    assert info["diverged"][0]
    assert not term[1]
    assert venv._X[0, 4] > 0.05  # the true current is beyond the box: the clip is exercised
    assert venv.observation_space.contains(obs)
    np.testing.assert_allclose(obs, ref, rtol=1e-12, atol=1e-12)  # 1e-12: einsum, as above
    np.testing.assert_array_equal(term, ref_term)
