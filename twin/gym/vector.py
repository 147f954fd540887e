"""``FlexJointVectorEnv``: N flexible joints stepped together.

Every option of :class:`twin.gym.env.FlexJointEnv` is available (``observe``, ``action``,
``sensors``, ``parameter_errors``, ...), with the same defaults. The N sub-environments are
replicas of one :class:`~twin.gym.env.FlexJointEnv` (:meth:`FlexJointEnv._replica
<twin.gym.env.FlexJointEnv._replica>`: one scenario, one set of gains, one array of
disturbance samples σ2 shared read-only; each replica its own state, random generator, sensor
model and DOBC). Two ways of stepping them:

Batched (``action="voltage"`` and what is observed is the true state: ``observe="state"``,
or no sensors)
    Nothing samples between the control ticks, so the plant step (the reference engine's
    exact zero-order hold with the midpoint gravity term) is written once for the batch: per
    physics step X <- Φ X + Γ_B v + Γ_C h, one ``einsum`` for all N (each with its own Φ when
    the plant is randomised). It agrees with N single environments to 1e-12 (``einsum``
    sums Φ x in another order than the scalar step).
Per sub-environment (``action="residual"``, or ``observe="measured"`` with sensors)
    The sensor model samples, and the DOBC (10) runs, at every control tick inside a step
    (the loop contract of :mod:`twin.gym.env`), which the batch cannot do: each replica is
    stepped in turn by its own :meth:`~twin.gym.env.FlexJointEnv.step` (the compiled engine
    step, its sensor model, its DOBC). The results are those of N single environments, bit
    for bit.

Seeding (gymnasium's :class:`~gymnasium.vector.SyncVectorEnv` rule, so that this env equals
``SyncVectorEnv([FlexJointEnv(**kwargs)] * N, autoreset_mode=NEXT_STEP)``):
``reset(seed=s)`` resets sub-environment i with seed s + i, ``reset(seed=[s_0, ...,
s_{N-1}])`` with s_i, ``reset()`` without reseeding. Each sub-environment then draws its
randomised plants and its sensor-noise seed from its own generator, as a single env does on
each reset (so without ``parameter_errors`` every sub-environment measures with the noise of
``simulation.seed``, as the single env and ``twin simulate`` do).

Autoreset: Gymnasium's ``NEXT_STEP`` mode — the step after a sub-environment ends resets
it (its action is ignored, reward 0, not terminated, not truncated).

Info: both paths return the single envs' infos batched as gymnasium does (each key an
array, with its ``_key`` mask): ``state``, ``t``, ``reference``, ``sigma2``, ``plant`` and,
after a step, ``applied_mean`` and ``diverged``; the batched path builds them from its
arrays (its state to 1e-12, as its observations).

Cost (``scripts/bench_interfaces.py``, ``vector_modes``: N = 8, steps of 1 ms = ten control
ticks, scenario ``paper-ah``, numba installed, best of three 1 s rates; three runs on
2026-12-21 on 2 cores shared with other jobs, load average 2.2-4.1, so the spread is the
machine's, and the ratios mean more than the values), in vector steps/s (x 8 for env steps/s):

| mode | this env | ``SyncVectorEnv`` of 8 single envs |
|---|---:|---:|
| voltage + state (batched) | 2,100-3,400 | 4,400-10,100 |
| voltage + measured, sensors | 1,950-2,650 | 1,750-1,870 |
| residual + state | 490-620 | 460-600 |
| residual + measured, sensors | 480-650 | 530-760 |

The per-sub-environment modes cost what a ``SyncVectorEnv`` of single envs costs: per
vector step 80 sensor samples and, in residual mode, 80 DOBC samples in Python (about
6 µs a tick with sensors only, 25 µs with the DOBC). At N = 8 the numpy batch is slower
than the single envs' compiled step called one after another: its ~40 µs of numpy calls per
physics step are paid once for the whole batch, so it gains with N (same runs: N = 16,
41,500 env steps/s, still below the 35,000-80,000 of single envs in a row; N = 256,
265,000 env steps/s = 2.6 million physics steps/s).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from twin.errors import ConfigError
from twin.gym.env import FlexJointEnv

__all__ = ["FlexJointVectorEnv"]


class FlexJointVectorEnv(VectorEnv):
    """N copies of :class:`~twin.gym.env.FlexJointEnv` (module docstring).

    Parameters
    ----------
    num_envs
        N.
    **kwargs
        Keywords of :class:`~twin.gym.env.FlexJointEnv`, validated by it.
    """

    metadata: ClassVar[dict] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, **kwargs):
        if not (isinstance(num_envs, int) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ConfigError(f"num_envs must be an integer >= 1; got {num_envs!r}")
        # the single env does the validation and holds the scenario, gains and disturbance
        self._proto = p = FlexJointEnv(**kwargs)
        self._envs = [p._replica() for _ in range(num_envs)]
        #: True: the numpy batch steps the plants (nothing samples between the ticks).
        self.batched = p.action_mode == "voltage" and (p.sensors is None or p.observe == "state")
        self.num_envs = num_envs
        self.single_action_space = p.action_space
        self.single_observation_space = p.observation_space
        self.action_space = batch_space(p.action_space, num_envs)
        self.observation_space = batch_space(p.observation_space, num_envs)
        s = p.scenario
        self._steps_per_action = p.ticks_per_step * s.simulation.control_steps
        self._X = np.zeros((num_envs, 5))
        self._k = np.zeros(num_envs, dtype=np.int64)
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._Phi = np.zeros((num_envs, 5, 5))
        self._Gb = np.zeros((num_envs, 5))
        self._Gc = np.zeros((num_envs, 5))
        self._grav = np.zeros(num_envs)
        self._half_dt = 0.5 * s.simulation.dt
        self._limit = s.plant.voltage_limit
        for i in range(num_envs):
            self._load_plant(i)

    def _load_plant(self, i: int) -> None:
        """Copy sub-environment i's plant step coefficients into the batch."""
        co = self._envs[i]._co
        self._Phi[i] = co.Phi
        self._Gb[i] = co.Gamma_B
        self._Gc[i] = co.Gamma_C
        self._grav[i] = co.gravity_torque

    def _reset_one(self, i: int, seed: int | None = None) -> tuple[np.ndarray, dict]:
        obs, info = self._envs[i].reset(seed=seed)
        if self.batched:
            self._load_plant(i)
            self._X[i] = self._envs[i]._x
            self._k[i] = 0
        self._needs_reset[i] = False
        return obs, info

    def _seeds(self, seed) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, int) and not isinstance(seed, bool):
            return [seed + i for i in range(n)]
        if isinstance(seed, list | tuple) and len(seed) == n and all(
                s is None or (isinstance(s, int) and not isinstance(s, bool)) for s in seed):
            return list(seed)
        raise ConfigError(f"seed must be None, an int or a list of num_envs = {n} ints; "
                          f"got {seed!r}")

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every sub-environment: sub-environment i with ``seed + i`` (module docstring)."""
        seeds = self._seeds(seed)
        super().reset(seed=seed if isinstance(seed, int) else None)
        infos: dict = {}
        obs = np.zeros((self.num_envs, 5))
        for i, si in enumerate(seeds):
            obs[i], info = self._reset_one(i, si)
            infos = self._add_info(infos, info, i)
        return obs, infos

    def step(self, actions):
        """One step of every sub-environment; returns batched (obs, reward, term, trunc, info)."""
        if not self.batched:
            return self._step_each(actions)
        p = self._proto
        s = p.scenario
        sim = s.simulation
        U = np.asarray(actions, dtype=float).reshape(self.num_envs)
        resetting = self._needs_reset.copy()
        for i in np.nonzero(resetting)[0]:
            self._reset_one(int(i))
        active = ~resetting
        x2d = s.reference.x2d
        sig = p._sigma
        n_total = p._n_steps
        v_sum = np.zeros(self.num_envs)
        made = np.zeros(self.num_envs, dtype=np.int64)
        hit = np.zeros(self.num_envs, dtype=bool)
        X = self._X
        for _ in range(self._steps_per_action):
            run = active & ~hit & (self._k < n_total)
            if not run.any():
                break
            k = np.minimum(self._k, n_total)
            V = np.clip(U + sig[k], -self._limit, self._limit)  # sat(u + σ2), eq. (1)
            g = -self._grav * np.sin(X[:, 0] + self._half_dt * X[:, 1])  # h, eq. (4)
            new = (np.einsum("nij,nj->ni", self._Phi, X) + self._Gb * V[:, None]
                   + self._Gc * g[:, None])
            X[run] = new[run]
            v_sum[run] += V[run]
            made[run] += 1
            self._k[run] += 1
            with np.errstate(invalid="ignore"):
                hit |= run & ~(np.abs(X[:, 1]) <= x2d)
        finite = np.all(np.isfinite(X), axis=1)
        diverged = active & ~(finite & (np.abs(np.where(np.isfinite(X), X, np.inf)).max(axis=1)
                                        < sim.divergence_limit))
        terminated = active & (hit | diverged)
        truncated = active & ~terminated & (self._k >= n_total)
        w = p.reward_weights
        span = made * sim.dt
        e = X[:, 0] - s.reference.y_d
        v_mean = np.divide(v_sum, made, out=np.zeros(self.num_envs), where=made > 0)
        excess = np.maximum(0.0, np.abs(X[:, 1]) - x2d)
        with np.errstate(invalid="ignore", over="ignore"):
            reward = -span * ((e / w.error_scale) ** 2 + w.voltage * (v_mean / self._limit) ** 2
                              + w.velocity * (excess / x2d) ** 2)
        reward = np.where(np.isfinite(reward), reward, 0.0) - w.termination * terminated
        reward[resetting] = 0.0
        self._needs_reset = terminated | truncated
        # as the single env: a diverged state is observed clipped to the observation box
        bound = sim.divergence_limit
        obs = np.clip(np.nan_to_num(X, nan=0.0), -bound, bound)
        return obs, reward, terminated, truncated, self._batch_info(active, v_mean, diverged)

    def _batch_info(self, active: np.ndarray, v_mean: np.ndarray, diverged: np.ndarray) -> dict:
        """The single envs' step infos as gymnasium batches them (each key an array with its
        ``_key`` mask), built from the batch's arrays: a sub-environment reset in this step
        reports its reset info, without ``applied_mean`` and ``diverged`` (NEXT_STEP)."""
        p = self._proto
        n = self.num_envs
        every = np.ones(n, dtype=bool)
        plants = np.full(n, None, dtype=object)
        for i, env in enumerate(self._envs):
            plants[i] = env._plant_params
        k = np.minimum(self._k, p._n_steps)
        info = {"state": self._X.copy(), "_state": every,
                "t": self._k * p.scenario.simulation.dt, "_t": every.copy(),
                "reference": np.full(n, float(p._y_d)), "_reference": every.copy(),
                "sigma2": np.asarray(p._sigma, dtype=float)[k], "_sigma2": every.copy(),
                "plant": plants, "_plant": every.copy()}
        if active.any():  # keys only a step's info has (none when every sub-env resets)
            info.update({"applied_mean": np.where(active, v_mean, 0.0),
                         "_applied_mean": active.copy(),
                         "diverged": diverged & active, "_diverged": active.copy()})
        return info

    def _step_each(self, actions):
        """Each sub-environment's own step (sensors and DOBC sample at every control tick)."""
        n = self.num_envs
        A = np.asarray(actions, dtype=float).reshape(n, 1)
        obs = np.zeros((n, 5))
        reward = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        infos: dict = {}
        for i, env in enumerate(self._envs):
            if self._needs_reset[i]:
                obs[i], info = self._reset_one(i)
            else:
                obs[i], reward[i], terminated[i], truncated[i], info = env.step(A[i])
            infos = self._add_info(infos, info, i)
        self._needs_reset = terminated | truncated
        return obs, reward, terminated, truncated, infos
