"""``FlexJointVectorEnv``: N flexible joints stepped together (numpy over the batch).

The same plant step as :class:`twin.gym.env.FlexJointEnv` (the reference engine's exact
zero-order hold with the midpoint gravity term), written once for a batch: per physics step
X <- Φ X + Γ_B v + Γ_C h, one ``einsum`` for all N environments (each with its own Φ when
the plant is randomised). Voltage actions, true-state observations, the reward and
termination of :class:`~twin.gym.env.FlexJointEnv`; sensors and the residual mode are not
batched (use the single env or ``gymnasium.vector.SyncVectorEnv`` for those).

Autoreset: Gymnasium's ``NEXT_STEP`` mode — the step after a sub-environment ends resets
it (its action is ignored, reward 0).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from twin.gym.env import FlexJointEnv
from twin.plant.engines.reference import reference_step_coefficients

__all__ = ["FlexJointVectorEnv"]


class FlexJointVectorEnv(VectorEnv):
    """N copies of :class:`~twin.gym.env.FlexJointEnv` (voltage action, state observation).

    Parameters
    ----------
    num_envs
        N.
    **kwargs
        Keywords of :class:`~twin.gym.env.FlexJointEnv` (``action`` must be ``voltage``,
        ``observe`` is ``state``, no ``sensors``).
    """

    metadata: ClassVar[dict] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, **kwargs):
        from twin.errors import ConfigError

        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ConfigError(f"num_envs must be an integer >= 1; got {num_envs!r}")
        if kwargs.get("action", "voltage") != "voltage" or kwargs.get("sensors") is not None:
            raise ConfigError("FlexJointVectorEnv must run the voltage action without sensors; "
                              "got action/sensors (use gymnasium.vector.SyncVectorEnv)")
        kwargs.pop("observe", None)
        # the single env does the validation and holds the scenario, gains and disturbance
        self._proto = FlexJointEnv(observe="state", compiled=False, **kwargs)
        p = self._proto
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
            self._set_plant(i, p._plant)

    def _set_plant(self, i: int, plant) -> None:
        co = reference_step_coefficients(plant, self._proto.scenario.simulation.dt)
        self._Phi[i] = co.Phi
        self._Gb[i] = co.Gamma_B
        self._Gc[i] = co.Gamma_C
        self._grav[i] = co.gravity_torque

    def _reset_one(self, i: int) -> None:
        p = self._proto
        if p.parameter_errors is not None:
            from twin.plant.model import make_plant

            self._set_plant(i, make_plant(p._draw_plant()))
        self._X[i] = p.scenario.simulation.x0
        self._k[i] = 0
        self._needs_reset[i] = False

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Reset every sub-environment (``seed`` seeds the shared generator)."""
        super().reset(seed=seed)
        if seed is not None:
            first = seed if isinstance(seed, int) else seed[0]
            self._proto.reset(seed=first)  # its np_random draws the randomised plants
        for i in range(self.num_envs):
            self._reset_one(i)
        return self._X.copy(), {}

    def step(self, actions):
        """One step of every sub-environment; returns batched (obs, reward, term, trunc, info)."""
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
        obs = np.nan_to_num(X, nan=0.0, posinf=sim.divergence_limit,
                            neginf=-sim.divergence_limit)
        return obs.copy(), reward, terminated, truncated, {"t": self._k * sim.dt}
