"""A documented identification input and logs made from it (the stand-in for a test bench).

:func:`identification_voltage` is the open-loop excitation the tests and the benchmark use:

    v(t) = a_s sin(2π f_s t) + a_p p(t),   clipped to ±u_max,

a slow sweep (default 0.35 V at 0.05 Hz: the link swings quasi-statically through the gravity
range, |q| up to ~0.8 rad, which separates M g l from K) plus a pseudo-random binary sequence
p(t) = ±1 that holds each value for a random whole number of ``hold`` periods (1 to 4, seeded):
broadband up to ~1/hold, so it excites the resonance (~1.6 Hz), the friction and, through its
edges, the electrical time constant L_s/R_s = 0.42 ms that carries L_s.
:func:`simulate_log` runs a plant open loop on it (the reference engine, or the calibration's
predictor when Coulomb friction is wanted) and measures it with the sensor model of
:mod:`twin.plant.sensors`.
Layer: studies (6).
"""

from __future__ import annotations

import math

import numpy as np

from twin.config import PlantParams
from twin.io.logs import Log
from twin.plant.engines.reference import ReferenceEngine
from twin.plant.model import make_plant
from twin.plant.sensors import SensorModel, SensorParams, draw_current_noise, noise_generator
from twin.studies.calibration.parameters import ModelParams, from_plant
from twin.studies.calibration.predictor import predict_batch

__all__ = ["identification_voltage", "ramp_voltage", "simulate_log"]


def identification_voltage(duration: float, dt: float, *, seed: int = 0,
                           sweep_amplitude: float = 0.35, sweep_hz: float = 0.05,
                           prbs_amplitude: float = 0.3, hold: float = 0.02,
                           limit: float = 1.0) -> np.ndarray:
    """The excitation of the module docstring on the grid k·dt, k < duration/dt. [V]"""
    n = round(duration / dt)
    t = np.arange(n) * dt
    rng = np.random.default_rng([seed, 13])
    hold_n = max(1, round(hold / dt))
    p = np.empty(n)
    k, level = 0, 1.0
    while k < n:
        m = hold_n * int(rng.integers(1, 5))
        p[k:k + m] = level
        level = -level
        k += m
    v = sweep_amplitude * np.sin(2.0 * math.pi * sweep_hz * t) + prbs_amplitude * p
    return np.clip(v, -limit, limit)


def ramp_voltage(duration: float, dt: float, *, final: float) -> np.ndarray:
    """A slow ramp 0 -> ``final`` over the log (it never deflects the spring measurably). [V]"""
    n = round(duration / dt)
    return final * np.arange(n) / max(n - 1, 1)


def simulate_log(plant: PlantParams, v: np.ndarray, dt: float, *, sensors: SensorParams,
                 seed: int = 0, friction: tuple[float, float] = (0.0, 0.0),
                 friction_smoothing: float = 0.002, x0=(0.0, 0.0, 0.0, 0.0, 0.0),
                 name: str = "simulated") -> Log:
    """The measured log of ``plant`` driven open loop by ``v`` (held over each ``dt``).

    Without friction the reference engine runs (the oracle); with ``friction`` = (F_c,link,
    F_c,rotor) [N·m] the calibration's predictor with a sharper smoothing ω_ε =
    ``friction_smoothing`` [rad/s] than the fit's, so the fit's friction model is an
    approximation of the truth, as it is of a real joint. The sensors
    sample every step (control period = dt); their noise comes from ``seed``.
    """
    n = v.size
    if friction == (0.0, 0.0):
        engine = ReferenceEngine(make_plant(plant), dt)
        engine.reset(x0)
        X = np.empty((n, 5))
        for k in range(n):
            X[k] = engine.state()
            engine.step(float(v[k]))
    else:
        m: ModelParams = from_plant(plant)._replace(Fc_link=friction[0], Fc_rotor=friction[1])
        Y = predict_batch([m], pole_pairs=plant.pole_pairs, dt=dt, v=v, x0=np.asarray(x0),
                          friction_smoothing=friction_smoothing)[0]
        X = np.zeros((n, 5))
        X[:, 0], X[:, 2], X[:, 4] = Y[:, 0], Y[:, 1], Y[:, 2]  # the sensors read these only
    t = np.arange(n) * dt
    if sensors.enabled:
        model = SensorModel(sensors, dt, draw_current_noise(sensors, n, noise_generator(seed)))
        M = np.array([model.sample(X[k].tolist(), float(t[k])) for k in range(n)])
    else:
        M = X
    source = {"producer": "twin.studies.calibration.excitation", "seed": seed,
              "signals": "measured" if sensors.enabled else "true",
              "sensors": {"latency_periods": sensors.latency_periods if sensors.enabled else 0,
                          "link_counts": sensors.link_counts,
                          "rotor_counts": sensors.rotor_counts,
                          "current_noise_std": sensors.current_noise_std}}
    return Log(t=t, v=v, q=M[:, 0], q_m=M[:, 2], i_q=M[:, 4], voltage_limit=plant.voltage_limit,
               dt=dt, source={"name": name, **source})
