"""Baseline controllers to compare the DOBC with, behind the same :class:`Controller` interface.

All of them command the q-axis voltage u, which the plant receives as sat(u + σ2), and track
the same sampled reference as the DOBC (:mod:`twin.control.reference`: the step, the ramp of
``reference.ramp_rate``, the planned move, or the moving kinds sine, trajectory and
multi_step), with its feedforward: the DOBC-type laws read x_ref and v_ff, the PID ṙ on
its derivative term plus v_ff, the ADRC ṙ and r̈ in its law).
Every tuning below is derived from the plant parameters, not fitted to a scenario:

``k-only``
    The composite law (10) without its observer: u = K (χ̄ - χ̄_ref), the synthesized K with
    L = 0 (σ̂2 ≡ 0). Shows what the disturbance observer adds.
``lqr``
    u = K_lqr (χ̄ - χ̄_ref) with K_lqr from the continuous LQR of the extended system (7)
    (weights :data:`LQR_Q`, :data:`LQR_R`), no observer.
``pid``
    PID on the link angle with derivative on the measured q̇ and back-calculation anti-windup.
    Tuned on the rigid-body model q/u = (l_p ψ/R_s) / (s ((F+J) s + H + (l_p ψ)²/R_s)) for a
    crossover :data:`PID_CROSSOVER` well below the link anti-resonance sqrt(K/F) = 7.1 rad/s
    (the non-collocated link loses phase fast above it).
``adrc``
    Linear active-disturbance-rejection control (Gao's bandwidth parametrisation) on the same
    rigid-body model q̈ = b0 u + f: a third-order extended-state observer estimates q, q̇ and
    the total disturbance f (which includes b0·σ2 when unsaturated) from q and the applied
    command; u = (k_p (r - ẑ1) - k_d ẑ2 - ẑ3)/b0. Bandwidths :data:`ADRC_CONTROL_BANDWIDTH`
    and :data:`ADRC_OBSERVER_BANDWIDTH`, limited by the same anti-resonance.
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import scipy.linalg as sl

from twin.config import ExogenousParams, PlantParams, Scenario
from twin.control.controller import Controller, scenario_dobc
from twin.control.gains import Gains
from twin.control.reference import (
    REF_FF,
    REF_R,
    REF_R_DDOT,
    REF_R_DOT,
    SampledReference,
    scenario_reference,
)
from twin.errors import ConfigError
from twin.plant.model import extended_system, make_plant, saturate

__all__ = [
    "BASELINES",
    "AdrcController",
    "PidController",
    "fair_tuning",
    "lqr_gains",
    "lqr_observer_gains",
    "make_controller",
    "without_observer",
]

#: Controllers :func:`make_controller` builds.
BASELINES = ("dobc", "k-only", "lqr", "pid", "adrc")

#: LQR weights on [q - r, q̇, q_m - r, q̇_m, i_q, ∫e]: position and integral dominate, the
#: current is nearly free; R large so that |u| stays near the 1 V limit for errors of ~1 rad.
LQR_Q = np.diag([10.0, 1.0, 1.0, 0.1, 0.01, 1.0])
LQR_R = 1e3

#: PID crossover: a fifth of the link anti-resonance sqrt(K/F) = 7.07 rad/s. [rad/s]
PID_CROSSOVER = 1.5
#: PID integral time, 8 crossover periods / 2π (a slow integral that does not eat margin). [s]
PID_INTEGRAL_TIME = 8.0
#: PID derivative time (phase lead near crossover). [s]
PID_DERIVATIVE_TIME = 0.1

#: ADRC controller bandwidth (closed-loop poles at -ω_c, double). [rad/s]
ADRC_CONTROL_BANDWIDTH = 1.5
#: ADRC observer bandwidth (ESO poles at -ω_o, triple), 4x the controller's. [rad/s]
ADRC_OBSERVER_BANDWIDTH = 6.0
#: Observer error poles of M1 + L B* M2 placed by :func:`lqr_observer_gains`. [1/s]
OBSERVER_POLES = (-20.0, -25.0)


def _rigid_body(p: PlantParams) -> tuple[float, float]:
    """Rigid-body model q̈ = -a q̇ + b0 u of the link+rotor at steady current.

    Returns b0 = l_p ψ/(R_s (F+J)) [rad/(s²·V)] and a = (H + (l_p ψ)²/R_s)/(F+J) [1/s].
    """
    inertia = p.link_inertia + p.rotor_inertia
    kt = p.torque_constant
    return kt / (p.resistance * inertia), (p.link_friction + kt**2 / p.resistance) / inertia


class PidController(Controller):
    """PID on the link angle with back-calculation anti-windup (see the module docstring).

    u = v_ff - (k_p e + k_i ∫e + k_d (q̇ - ṙ_d)), e = q - r, with ∫e driven by
    e + (sat(u) - u)/(k_i T_t), T_t = sqrt(T_i T_d) (the usual tracking time). ṙ_d is the
    reference's ṙ for the kinds of :data:`RATE_KINDS` (the planned move, sine, trajectory,
    multi_step) and 0 for the step and the ramp (the derivative acts on the measured q̇, as
    before).

    Parameters
    ----------
    kp, ki, kd
        Gains on e [V/rad], ∫e [V/(rad·s)], q̇ [V·s/rad].
    reference
        The sampled reference (:mod:`twin.control.reference`).
    limit
        Voltage limit the anti-windup assumes. [V]
    period
        Sample period. [s]
    """

    name = "pid"

    def __init__(self, *, kp: float, ki: float, kd: float, reference: SampledReference,
                 limit: float, period: float):
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.reference_samples = reference
        self._table = reference.table()
        self._rate_ref = 1.0 if reference.kind in RATE_KINDS else 0.0
        self.limit, self.period = float(limit), float(period)
        self.tracking_time = math.sqrt((kp / ki) * (kd / kp)) if ki > 0 and kd > 0 else 1.0
        self.reset()

    @classmethod
    def tuned(cls, scenario: Scenario, crossover: float = PID_CROSSOVER) -> PidController:
        """Gains from the rigid-body model at ``crossover`` [rad/s] (module docstring)."""
        b0, a = _rigid_body(scenario.plant)
        w = float(crossover)
        kp = w * math.hypot(w, a) / b0  # |k_p G(jω_c)| = 1 for G = b0 / (s (s + a))
        return cls(kp=kp, ki=kp / PID_INTEGRAL_TIME, kd=kp * PID_DERIVATIVE_TIME,
                   reference=scenario_reference(scenario), limit=scenario.plant.voltage_limit,
                   period=scenario.simulation.control_period)

    def reset(self) -> None:
        self._z = 0.0
        self._k = 0
        self._r = math.nan
        self._aw = 0.0

    def sample(self, x) -> float:
        if self._k > 0:
            self._z += self.period * self._aw
        row = self._table[min(self._k, self._table.shape[0] - 1)].tolist()
        r = row[REF_R]
        self._k += 1
        self._r = r
        e = x[0] - r
        u = -(self.kp * e + self.ki * self._z + self.kd * x[1])
        if self._rate_ref:
            u += self.kd * row[REF_R_DOT] + row[REF_FF]  # derivative on q̇ - ṙ, feedforward
        windup = (saturate(u, self.limit) - u) / (self.ki * self.tracking_time) if self.ki else 0
        self._aw = e - windup  # integrand held until the next sample
        return u

    @property
    def integral(self) -> float:
        return self._z

    @property
    def reference(self) -> float:
        return self._r


class AdrcController(Controller):
    """Linear ADRC on the link angle (see the module docstring).

    ESO: ẑ1' = ẑ2 + β1 (q - ẑ1), ẑ2' = ẑ3 + b0 ū + β2 (q - ẑ1), ẑ3' = β3 (q - ẑ1), with
    (β1, β2, β3) = (3ω_o, 3ω_o², ω_o³) and ū = sat(u) the command as the controller knows it;
    u = (ω_c² (r - ẑ1) - 2ω_c ẑ2 - ẑ3)/b0, and about a planned reference
    u = (ω_c² (r - ẑ1) + 2ω_c (ṙ - ẑ2) + r̈ - ẑ3)/b0 (the usual reference derivatives; the
    ESO's ẑ3 absorbs what the rigid-body model misses, so no separate feedforward). The ESO
    is advanced by forward Euler.

    The recorded ``sigma_hat`` is ẑ3/b0: the total disturbance expressed as an input voltage.
    """

    name = "adrc"

    def __init__(self, *, b0: float, control_bandwidth: float, observer_bandwidth: float,
                 reference: SampledReference, limit: float, period: float):
        self.b0 = float(b0)
        self.wc, self.wo = float(control_bandwidth), float(observer_bandwidth)
        self.reference_samples = reference
        self._table = reference.table()
        self._rate_ref = 1.0 if reference.kind in RATE_KINDS else 0.0
        self.limit, self.period = float(limit), float(period)
        self.reset()

    @classmethod
    def tuned(cls, scenario: Scenario, control_bandwidth: float = ADRC_CONTROL_BANDWIDTH,
              observer_bandwidth: float = ADRC_OBSERVER_BANDWIDTH) -> AdrcController:
        """b0 from the rigid-body model; bandwidths [rad/s] as documented in the module."""
        b0, _ = _rigid_body(scenario.plant)
        return cls(b0=b0, control_bandwidth=control_bandwidth,
                   observer_bandwidth=observer_bandwidth,
                   reference=scenario_reference(scenario), limit=scenario.plant.voltage_limit,
                   period=scenario.simulation.control_period)

    def reset(self) -> None:
        self._z = [0.0, 0.0, 0.0]
        self._k = 0
        self._r = math.nan
        self._u = 0.0

    def sample(self, x) -> float:
        z1, z2, z3 = self._z
        if self._k == 0:
            z1, z2 = x[0], x[1]
        else:
            T, wo, y = self.period, self.wo, x[0]
            err = y - z1
            z1, z2, z3 = (z1 + T * (z2 + 3.0 * wo * err),
                          z2 + T * (z3 + self.b0 * saturate(self._u, self.limit)
                                    + 3.0 * wo * wo * err),
                          z3 + T * wo**3 * err)
        self._z = [z1, z2, z3]
        row = self._table[min(self._k, self._table.shape[0] - 1)].tolist()
        r = row[REF_R]
        self._k += 1
        self._r = r
        if self._rate_ref:
            u = (self.wc**2 * (r - z1) + 2.0 * self.wc * (row[REF_R_DOT] - z2)
                 + row[REF_R_DDOT] - z3) / self.b0
        else:
            u = (self.wc**2 * (r - z1) - 2.0 * self.wc * z2 - z3) / self.b0
        self._u = u
        return u

    @property
    def sigma_hat(self) -> float:
        return self._z[2] / self.b0

    @property
    def reference(self) -> float:
        return self._r


def without_observer(gains: Gains) -> Gains:
    """The same K with L = 0: the composite law (10) without disturbance estimation."""
    n = gains.design_model.order
    return Gains(name=f"{gains.name}-k-only", K_P=gains.K_P, K_I=gains.K_I,
                 L=[[0.0] * 6 for _ in range(n)], G1=gains.G1, design_model=gains.design_model,
                 coordinates=gains.coordinates, info={"derived_from": gains.name,
                                                      "observer": "removed (L = 0)"})


def lqr_gains(plant_params: PlantParams, model: ExogenousParams, *, Q: np.ndarray = LQR_Q,
              R: float = LQR_R) -> Gains:
    """Continuous LQR of the extended system (7) in error coordinates, without observer."""
    ext = extended_system(make_plant(plant_params))
    B = ext.B[:, None]
    P = sl.solve_continuous_are(ext.A, B, Q, np.array([[R]]))
    K = -(B.T @ P).ravel() / R
    n = model.order
    return Gains(name="lqr", K_P=tuple(K[:5]), K_I=float(K[5]),
                 L=[[0.0] * 6 for _ in range(n)], design_model=model, coordinates="error",
                 info={"design": "continuous LQR on (7)", "Q_diag": np.diag(Q).tolist(), "R": R})


def lqr_observer_gains(plant_params: PlantParams, model: ExogenousParams,
                       poles=OBSERVER_POLES) -> Gains:
    """The LQR's K (error coordinates) plus an observer L placing eig(M1 + L B* M2) at ``poles``.

    A working DOBC design without synthesis (an LQR-designed K with a non-blind
    observer tracks on the default plant); used by tests and ``twin bench``. Only L's
    5th column is nonzero (the only one that enters L B*).
    """
    from scipy.signal import place_poles

    ext = extended_system(make_plant(plant_params))
    M1, M2 = np.asarray(model.M1), np.asarray(model.M2)
    # eig(M1 + lb M2) = poles  <=>  eig(M1^T - M2^T (-lb^T)) = poles, lb = L B*
    lb = place_poles(M1.T, -M2[:, None], list(poles)).gain_matrix.ravel()
    L = np.zeros((model.order, 6))
    L[:, 4] = lb / ext.B[4]
    g = lqr_gains(plant_params, model)
    return Gains(name="lqr-observer", K_P=g.K_P, K_I=g.K_I, L=L.tolist(), design_model=model,
                 coordinates="error", info={"design": "LQR K + observer poles",
                                            "poles": list(poles)})


#: Reference kinds whose ṙ (and r̈) and feedforward voltage the baselines use: the planned
#: move and the moving kinds (the step and the ramp keep the printed-style laws bit for bit).
RATE_KINDS = ("planned", "sine", "trajectory", "multi_step")

#: Where the fair tuning of :func:`fair_tuning` is shipped (``scripts/tune_baselines.py``).
TUNING_FILE = "baseline-tuning.json"


@functools.cache
def fair_tuning() -> dict:
    """The shipped fair tuning of the baselines (``twin/control/data/baseline-tuning.json``).

    Written by ``scripts/tune_baselines.py``: each baseline's one design knob (PID crossover,
    ADRC controller bandwidth with the observer at 4x, LQR input weight R) minimises the worst
    IAE of y - r over the nominal plant and K, F, J, R_s, L_s, ψ one at a time at ±20 % (the
    controller designed for the nominal plant; the default ``paper-ah`` run: planned
    reference, conditional anti-windup, AH disturbance, 60 s) subject to |x2| <= x_2d and a
    tail max |e| <= 1 % of y_d on every plant; ``k-only`` has no knob (it is the DOBC's K).
    Empty when the file is absent (then the rule-of-thumb constants of this module apply).
    """
    from importlib import resources

    f = resources.files("twin.control.data").joinpath(TUNING_FILE)
    return json.loads(f.read_text(encoding="utf-8")) if f.is_file() else {}


def make_controller(name: str, scenario: Scenario, gains: Gains, *,
                    tuning: str = "fair") -> Controller:
    """Build controller ``name`` (one of :data:`BASELINES`) for ``scenario``.

    ``gains`` are the DOBC's (``dobc`` uses them, ``k-only`` drops their observer, the others
    only read the exogenous design model for shape). ``tuning``: ``"fair"`` (default) uses
    the shipped tuning of :func:`fair_tuning`, ``"rule"`` the module's constants.

    Every tuning reads ``scenario.plant`` (the DOBC's observer model A*, B*, C*; the LQR's
    (7); the rigid-body b0 of PID and ADRC): to study model error, build the controller from
    the nominal scenario and simulate the perturbed one with it,
    ``simulate(perturbed, controller=make_controller(name, nominal, gains))``, as
    :mod:`twin.studies.campaign` does.
    """
    if tuning not in ("fair", "rule"):
        raise ConfigError(f"tuning must be fair or rule; got {tuning!r}")
    knobs = fair_tuning() if tuning == "fair" else {}
    plant = make_plant(scenario.plant)
    if name in ("dobc", "k-only", "lqr"):
        g = {"dobc": lambda: gains, "k-only": lambda: without_observer(gains),
             "lqr": lambda: lqr_gains(scenario.plant, gains.design_model,
                                      R=knobs.get("lqr", {}).get("R", LQR_R))}[name]()
        return scenario_dobc(scenario, g, plant, name=name)
    if name == "pid":
        return PidController.tuned(scenario, knobs.get("pid", {}).get("crossover",
                                                                      PID_CROSSOVER))
    if name == "adrc":
        k = knobs.get("adrc", {})
        return AdrcController.tuned(
            scenario, k.get("control_bandwidth", ADRC_CONTROL_BANDWIDTH),
            k.get("observer_bandwidth", ADRC_OBSERVER_BANDWIDTH))
    raise ConfigError(f"controller must be one of {', '.join(BASELINES)}; got {name!r}")
