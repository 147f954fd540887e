"""``FlexJointEnv``: the flexible joint as a Gymnasium environment.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access: plant (4), disturbance (5), controller (10); readings per the project's
``docs/errata.md``.

One environment step is ``action_period`` (a whole number of control periods T). Within it
the loop contract of :mod:`twin.sim.loop` holds exactly: the plant receives
v = sat(u + σ2(t_k)) held over each physics step dt, the sensor model (if on) samples at
every control tick, and in ``residual`` mode the DOBC (10) runs at every control tick with the
action added to its output. So with ``action_period = T`` and the DOBC as the policy, an
episode reproduces ``twin simulate`` sample for sample (tests/test_gym.py).

Observation (``observe``)
    ``"measured"`` (default): what the drive measures at the start of the step,
    [q, q̇, q_m, q̇_m, i_q], in rad, rad/s, rad, rad/s, A through the sensor model
    (:mod:`twin.plant.sensors`; with sensors off it is the exact state). ``"state"``: the
    true state. ``info`` always carries the true ``state``, ``t`` [s], ``reference`` [rad]
    and ``sigma2`` [V].

Action (``action``)
    ``"voltage"``: the q-axis command u [V], shape (1,). ``"residual"``: δu [V] added to the
    DOBC's u. The box is ±``voltage_limit``; actions outside it are accepted, the plant
    saturates u + σ2 as in (1).

Reward, per step of length Δ = ``action_period`` (so an episode's return approximates
minus an integral cost, independent of Δ; weights in :class:`RewardWeights`)::

    r = -Δ·[ (q - y_d)² / e_scale²  +  w_u·(v̄ / v_max)²
            + w_x2·max(0, |q̇| - x_2d)² / x_2d² ]  -  P_term·[terminated]

with v̄ the mean applied voltage over the step. Termination: |q̇| > x_2d (the paper's
angular-velocity constraint, at a physics step) or divergence (a state component beyond
``simulation.divergence_limit`` or non-finite). Truncation: t >= the episode duration.

Domain randomisation: with ``parameter_errors``
(:class:`twin.studies.campaign.ParameterErrors`), each reset draws one random plant from the
seeded generator of the environment, as a campaign's random draws do
(:func:`twin.studies.campaign.expansion.error_sets`); the controller keeps its nominal gains.

Engine: the reference engine; its step is compiled with numba when installed (the same
source as the plain-Python oracle, :func:`twin.plant.engines.reference.build_reference_step`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from twin.config import PAPER_PRESETS, Scenario, default_disturbance, load_scenario
from twin.control.controller import DobcController, scenario_dobc
from twin.control.gains import Gains
from twin.control.integrity import load_checked_gains
from twin.errors import ConfigError, ParameterError
from twin.plant.engines.reference import (
    ReferenceStepCoefficients,
    build_reference_step,
    reference_step_coefficients,
)
from twin.plant.model import make_plant
from twin.plant.sensors import SensorModel, SensorParams, draw_current_noise, noise_generator
from twin.sim.trajectory import realize_disturbance
from twin.studies.campaign.expansion import error_sets, perturbed_plant
from twin.studies.campaign.spec import ParameterErrors

__all__ = ["ACTIONS", "OBSERVATIONS", "FlexJointEnv", "RewardWeights"]

ACTIONS = ("voltage", "residual")
OBSERVATIONS = ("measured", "state")
#: Draws of a random plant per reset before giving up (a draw can violate PlantParams).
MAX_PLANT_DRAWS = 20


@dataclass(frozen=True, slots=True, kw_only=True)
class RewardWeights:
    """Weights of the reward (module docstring).

    Attributes
    ----------
    error_scale
        e_scale: a tracking error of this size costs 1 per second. [rad]
    voltage
        w_u, weight of the mean applied voltage relative to v_max. [-]
    velocity
        w_x2, weight of the excess of |q̇| over x_2d. [-]
    termination
        P_term, one-off penalty when the episode terminates (constraint or divergence). [-]
    """

    error_scale: float = 1.0
    voltage: float = 0.01
    velocity: float = 10.0
    termination: float = 100.0

    def __post_init__(self) -> None:
        for name in ("error_scale", "voltage", "velocity", "termination"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"reward.{name} must be a finite number >= 0; got {value!r}")
        if self.error_scale == 0.0:
            raise ConfigError("reward.error_scale must be positive; got 0 [rad]")


def _advance_source(jit=None):
    """``advance(x, u, sig, k0, n, limit, x2d, Phi, Gb, Gc, grav, half_dt) -> (Σv, steps, hit)``.

    n physics steps with u held: v_k = sat(u + σ2[k]) (eq. (1)) over each step, the
    reference engine's step (:func:`twin.plant.engines.reference.build_reference_step`, its
    coefficients passed unpacked). Stops early when |x2| leaves ``x2d`` (or is NaN), so the
    termination is found at the physics step; ``steps`` says how many were made, ``hit``
    whether |x2| left ``x2d``.
    """
    step = build_reference_step(jit)
    make = ReferenceStepCoefficients

    def advance(x, u, sig, k0, n, limit, x2d, Phi, Gb, Gc, grav, half_dt):
        co = make(Phi, Gb, Gc, grav, half_dt)
        total = 0.0
        for j in range(n):
            v = u + sig[k0 + j]
            if v > limit:
                v = limit
            elif v < -limit:
                v = -limit
            step(x, v, co)
            total += v
            if not abs(x[1]) <= x2d:  # also NaN
                return total, j + 1, True
        return total, n, False

    return advance if jit is None else jit(advance)


_COMPILED: dict[str, Any] = {}


def _compiled_advance():
    """The numba build of :func:`_advance_source` (None without numba)."""
    if "advance" not in _COMPILED:
        try:
            import numba
        except ImportError:
            _COMPILED["advance"] = None
        else:
            _COMPILED["advance"] = _advance_source(numba.njit(cache=False))
    return _COMPILED["advance"]


def _array_coefficients(co: ReferenceStepCoefficients) -> ReferenceStepCoefficients:
    return ReferenceStepCoefficients(Phi=np.array(co.Phi), Gamma_B=np.array(co.Gamma_B),
                                     Gamma_C=np.array(co.Gamma_C),
                                     gravity_torque=float(co.gravity_torque),
                                     half_dt=float(co.half_dt))


def _resolve_scenario(scenario: str | Scenario, disturbance: str | None = None) -> Scenario:
    if not isinstance(scenario, Scenario):
        if not isinstance(scenario, str):
            raise ConfigError(f"scenario must be a Scenario or a shipped name/TOML path; got "
                              f"{type(scenario).__name__}")
        scenario = load_scenario(scenario)
    if disturbance is None:
        return scenario
    new = default_disturbance(disturbance)
    controller = scenario.controller
    old = scenario.disturbance.name
    if controller.gains in ("paper", "default") and old in PAPER_PRESETS:
        # the scenario's gains are designed for its own disturbance model (as the CLI does)
        controller = dataclasses.replace(controller, gains=f"{controller.gains}-{old}")
    return dataclasses.replace(scenario, disturbance=new, controller=controller)


class FlexJointEnv(gym.Env):
    """The PMSM-driven flexible joint under a disturbance, stepped at ``action_period``.

    See the module docstring for observation, action, reward, termination and
    randomisation.

    Parameters
    ----------
    scenario
        A :class:`twin.config.Scenario` or a shipped scenario name / TOML path
        [``paper-ah``]. Its engine must be ``reference``.
    disturbance
        Replace the scenario's disturbance by this kind (``twin simulate --disturbance``:
        ah, itw, wn, none, step, sine, triangle, noise); the gains stay the scenario's.
    action
        ``"voltage"`` or ``"residual"`` (on top of the DOBC).
    observe
        ``"measured"`` or ``"state"``.
    action_period
        Length of one step, a whole number of control periods [s]; default one period.
    duration
        Episode length [s]; default the scenario's ``simulation.duration``.
    gains
        Gains of the DOBC (residual mode; also what ``dobc_policy`` uses); default the
        scenario's, re-checked on load.
    sensors
        The sensor model; default off (the measurement is the exact state).
    parameter_errors
        Domain randomisation of the plant (module docstring); default none.
    reward
        :class:`RewardWeights`.
    compiled
        Use the numba-compiled engine step (default: when numba is installed).
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, scenario: str | Scenario = "paper-ah", *, disturbance: str | None = None,
                 action: str = "voltage",
                 observe: str = "measured", action_period: float | None = None,
                 duration: float | None = None, gains: Gains | None = None,
                 sensors: SensorParams | None = None,
                 parameter_errors: ParameterErrors | None = None,
                 reward: RewardWeights | None = None, compiled: bool | None = None):
        super().__init__()
        s = _resolve_scenario(scenario, disturbance)
        if s.simulation.engine != "reference":
            raise ConfigError(f"FlexJointEnv scenario.simulation.engine must be reference; got "
                              f"{s.simulation.engine!r}")
        if action not in ACTIONS:
            raise ConfigError(f"action must be one of {', '.join(ACTIONS)}; got {action!r}")
        if observe not in OBSERVATIONS:
            raise ConfigError(f"observe must be one of {', '.join(OBSERVATIONS)}; "
                              f"got {observe!r}")
        sim = s.simulation
        if duration is not None:
            if not (isinstance(duration, int | float) and math.isfinite(duration)
                    and duration >= sim.dt):
                raise ConfigError(f"duration must be a finite number >= simulation.dt; got "
                                  f"{duration!r} [s]")
            sim = dataclasses.replace(sim, duration=float(duration))
            s = dataclasses.replace(s, simulation=sim)
        period = sim.control_period if action_period is None else action_period
        ratio = period / sim.control_period if isinstance(period, int | float) else math.nan
        if not (math.isfinite(ratio) and round(ratio) >= 1
                and abs(ratio - round(ratio)) <= 1e-6 * ratio):
            raise ConfigError(f"action_period must be a whole number of control periods "
                              f"({sim.control_period:g} s); got {period!r} [s]")
        self.scenario = s
        self.action_mode = action
        self.observe = observe
        self.ticks_per_step = round(ratio)
        self.action_period = self.ticks_per_step * sim.control_period
        self.sensors = sensors if sensors is not None and sensors.enabled else None
        self.parameter_errors = parameter_errors
        self.reward_weights = reward if reward is not None else RewardWeights()
        self.gains = gains if gains is not None else load_checked_gains(
            s.controller.gains, disturbance=s.disturbance.name, plant=s.plant)
        self._advance = _compiled_advance() if compiled in (None, True) else None
        if compiled and self._advance is None:
            raise ConfigError("compiled must be false when numba is not installed; got true")
        self._compiled = self._advance is not None
        if self._advance is None:
            self._advance = _advance_source()
        limit = s.plant.voltage_limit
        self.action_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float64)
        bound = sim.divergence_limit  # beyond it the episode ends (divergence)
        self.observation_space = spaces.Box(-bound, bound, shape=(5,), dtype=np.float64)
        self._c_steps, self._limit, self._x2d = sim.control_steps, limit, s.reference.x2d
        self._dt, self._bound, self._y_d = sim.dt, bound, s.reference.y_d
        sigma = np.ascontiguousarray(realize_disturbance(s).sigma, dtype=float)
        self._sigma = sigma
        self._sig = sigma if self._compiled else sigma.tolist()  # what advance() indexes
        self._n_steps = sim.n_steps
        self._plant_params = s.plant
        self._setup_plant(s.plant)
        self._clear_episode()

    def _clear_episode(self) -> None:
        """The per-episode state before the first reset."""
        self._x = np.zeros(5)
        self._k = 0
        self._obs = np.zeros(5)
        self._y = np.zeros(5)
        self._dobc: DobcController | None = None
        self._sensor: SensorModel | None = None

    def _replica(self) -> FlexJointEnv:
        """A fresh, unseeded environment with these settings (for the vector env).

        It shares the read-only parts (scenario, gains, the disturbance samples σ2, the
        nominal plant's step coefficients, the spaces) and has its own episode state and
        its own generator: resetting it with a seed gives exactly what a new
        ``FlexJointEnv`` built with the same arguments gives.
        """
        twin = copy.copy(self)
        twin._np_random = None
        twin._np_random_seed = None
        if self.parameter_errors is not None:
            twin._setup_plant(self.scenario.plant)
        twin._clear_episode()
        return twin

    # ------------------------------------------------------------------ plant and controller
    def _setup_plant(self, params) -> None:
        self._plant_params = params
        self._plant = make_plant(params)
        co = reference_step_coefficients(self._plant, self.scenario.simulation.dt)
        self._co = _array_coefficients(co) if self._compiled else co

    def _new_dobc(self) -> DobcController:
        # the controller's model is the nominal plant; the scenario's reference and
        # anti-windup as twin simulate runs them (reference sampled from the true x0)
        return scenario_dobc(self.scenario, self.gains, make_plant(self.scenario.plant))

    def dobc_policy(self):
        """A fresh DOBC as a policy ``policy(observation) -> action`` for the voltage mode.

        It is the controller ``twin simulate`` runs (same gains, observer and reference);
        call it once per step with the observation. Needs ``action_period`` = one control
        period (the DOBC samples every period).
        """
        if self.ticks_per_step != 1:
            raise ConfigError(f"dobc_policy must run at one control period per step; got "
                              f"action_period = {self.action_period:g} s")
        ctl = self._new_dobc()

        def policy(observation):
            return np.array([ctl.sample(observation)])

        policy.controller = ctl
        return policy

    # ---------------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode at ``simulation.x0``; a new random plant when randomising."""
        super().reset(seed=seed)
        s = self.scenario
        if self.parameter_errors is not None:
            self._setup_plant(self._draw_plant())
        self._x = np.array(s.simulation.x0, dtype=float)
        self._k = 0
        self._dobc = self._new_dobc() if self.action_mode == "residual" else None
        if self.sensors is not None:
            sim = s.simulation
            n_samples = sim.n_steps // sim.control_steps + 1
            noise_seed = (sim.seed if self.parameter_errors is None
                          else int(self.np_random.integers(2**31)))
            self._sensor = SensorModel(self.sensors, sim.control_period, draw_current_noise(
                self.sensors, n_samples, noise_generator(noise_seed)))
        self._obs = self._observe()
        return self._obs.copy(), self._info()

    def _draw_plant(self):
        errors = dataclasses.replace(self.parameter_errors, nominal=False, levels=(), random=1)
        last = None
        for _ in range(MAX_PLANT_DRAWS):
            (draw,) = error_sets(errors, self.np_random)
            try:
                return perturbed_plant(self.scenario.plant, draw)
            except ParameterError as e:
                last = e
        raise ParameterError(f"parameter_errors must allow a valid plant within "
                             f"{MAX_PLANT_DRAWS} draws; got {last}")

    def _observe(self) -> np.ndarray:
        """Sample the sensors at the current tick; returns the observation."""
        x = self._x
        if self._sensor is None:
            self._y = x.copy()
        else:
            self._y = np.array(self._sensor.sample(x.tolist(),
                                                   self._k * self.scenario.simulation.dt))
        return self._y.copy() if self.observe == "measured" else x.copy()

    def _info(self) -> dict[str, Any]:
        k = min(self._k, self._n_steps)
        return {"state": self._x.copy(), "t": self._k * self._dt, "reference": self._y_d,
                "sigma2": float(self._sigma[k]), "plant": self._plant_params}

    def step(self, action):
        """Advance ``action_period``; returns (observation, reward, terminated, truncated, info)."""
        a = float(np.asarray(action, dtype=float).reshape(-1)[0])
        c_steps, limit, x2d, dt = self._c_steps, self._limit, self._x2d, self._dt
        co = self._co
        v_sum, done_steps, hit = 0.0, 0, False
        ticks, per_tick = self.ticks_per_step, c_steps
        if self._dobc is None and self._sensor is None:
            # nothing samples between the ticks: one call for the whole step (same result)
            ticks, per_tick = 1, self.ticks_per_step * c_steps
        for tick in range(ticks):
            if tick > 0:
                self._observe()  # the sensors and the DOBC sample every control tick
            # residual mode: the action on top of the DOBC's u of (10)
            u = a if self._dobc is None else self._dobc.sample(self._y) + a
            n = min(per_tick, self._n_steps - self._k)
            if n <= 0:
                break
            total, made, hit = self._advance(self._x, u, self._sig, self._k, n, limit, x2d,
                                        co.Phi, co.Gamma_B, co.Gamma_C, co.gravity_torque,
                                        co.half_dt)
            v_sum += total
            done_steps += made
            self._k += made
            if hit:
                break
        xs = self._x.tolist()
        bound = self._bound
        diverged = not all(abs(v) < bound for v in xs)  # also NaN
        terminated = hit or diverged
        truncated = not terminated and self._k >= self._n_steps
        w = self.reward_weights
        e = xs[0] - self._y_d
        v_mean = v_sum / done_steps if done_steps else 0.0
        excess = max(0.0, abs(xs[1]) - x2d) if math.isfinite(xs[1]) else x2d
        reward = -done_steps * dt * ((e / w.error_scale) ** 2 + w.voltage * (v_mean / limit) ** 2
                                     + w.velocity * (excess / x2d) ** 2)
        if not math.isfinite(reward):
            reward = 0.0
        if terminated:
            reward -= w.termination
        if diverged:
            self._obs = np.clip(np.nan_to_num(self._x, nan=0.0), -bound, bound)
        else:
            self._obs = self._observe()
        info = self._info()
        info["applied_mean"] = v_mean
        info["diverged"] = diverged
        return self._obs.copy(), reward, terminated, truncated, info
