"""An identification experiment on the twin itself: a stand-in for a test bench.

The "true" plant is the one a scenario names (perhaps perturbed, perhaps with the Coulomb and
rotor friction only the MuJoCo model has); it runs on the ``mujoco`` engine with the sensors
on, and the log of what the drive measured is written with a ``truth.json`` of the plant that
produced it, so that a fitting step (``twin calibrate``) can be tested against a plant it
never sees. The controller of the bench is designed on the *nominal* plant of the same
variant (``PlantParams.for_variant``), as a bench's would be.

Excitation (docs/experiment.md), added to the controller's command before the saturation:

- a **slow position sweep** through the whole gravity range: the reference is the ramp of
  ``reference.ramp_rate`` (:func:`twin.control.controller.reference_value`) from the hanging
  rest q = 0 to ``sweep_end`` (default 2π, a full turn: sin q takes every value in [-1, 1]),
  then held;
- a **multisine** e(t) = A Σ_k sin(2π f_k t + φ_k) / max|·|: ``lines`` frequencies spaced
  logarithmically over [f_min, f_max] and rounded to the ``resolution`` grid, Schroeder
  phases φ_k = -π k (k - 1)/N (a low crest factor), scaled to the peak ``amplitude`` [V] and
  held over each control period (a drive applies it at its sample rate).

The bench keeps |v| <= voltage_limit by the saturation sat(u + e) itself; |x2| <= x_2d is
checked after the run (:attr:`ExperimentResult.envelope_ok`). The controller is ``k-only``
(the state feedback + integral of (10) without the observer) by default, so that the
observer does not estimate and cancel the excitation; ``dobc`` is the alternative.
Layer: studies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.config import NoDisturbanceParams, PlantParams, Scenario
from twin.errors import ConfigError
from twin.plant.disturbance import DisturbanceTrace

__all__ = [
    "CONTROLLERS",
    "Excitation",
    "ExperimentResult",
    "experiment_scenario",
    "multisine",
    "run_experiment",
]

#: Controllers the bench may run (:func:`twin.control.baselines.make_controller` names).
CONTROLLERS = ("k-only", "dobc")


@dataclass(frozen=True, slots=True, kw_only=True)
class Excitation:
    """The documented excitation (module docstring).

    Attributes
    ----------
    amplitude
        Peak of the multisine. [V]
    f_min, f_max
        Band of the multisine lines. [Hz]
    lines
        Number of lines requested (coinciding ones after rounding are merged).
    resolution
        Frequency grid the lines are rounded to (the multisine's period is 1/resolution). [Hz]
    sweep_rate
        Rate of the position sweep (the reference ramp). [rad/s]
    sweep_end
        Link angle the sweep ends at, from the hanging rest q = 0. [rad]
    """

    amplitude: float = 0.3
    f_min: float = 0.5
    f_max: float = 40.0
    lines: int = 24
    resolution: float = 0.1
    sweep_rate: float = 0.5
    sweep_end: float = 2.0 * math.pi

    def __post_init__(self) -> None:
        for name, unit in (("amplitude", "V"), ("f_min", "Hz"), ("f_max", "Hz"),
                           ("resolution", "Hz"), ("sweep_rate", "rad/s")):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"excitation.{name} must be a positive number; got "
                                  f"{value!r} [{unit}]")
        if not math.isfinite(self.sweep_end):
            raise ConfigError(f"excitation.sweep_end must be finite; got {self.sweep_end} [rad]")
        if self.f_max <= self.f_min:
            raise ConfigError(f"excitation.f_max must be > f_min = {self.f_min:g} Hz; got "
                              f"{self.f_max:g} [Hz]")
        if isinstance(self.lines, bool) or not isinstance(self.lines, int) or self.lines < 1:
            raise ConfigError(f"excitation.lines must be an integer >= 1; got {self.lines!r}")

    def frequencies(self) -> np.ndarray:
        """The multisine's line frequencies, shape (N,). [Hz]"""
        f = np.geomspace(self.f_min, self.f_max, self.lines)
        return np.unique(np.maximum(1, np.round(f / self.resolution))) * self.resolution


def multisine(ex: Excitation, t: np.ndarray, hold: float) -> np.ndarray:
    """e(t) of ``ex`` on the grid ``t`` [s], held over periods of ``hold`` [s]; shape (n,). [V]

    The peak is taken over one full period 1/resolution of the held signal, so |e| <=
    amplitude on every grid, whatever the duration.
    """
    f = ex.frequencies()
    n = f.size
    k = np.arange(1, n + 1)
    phase = -np.pi * k * (k - 1) / n  # Schroeder phases: a low crest factor

    def raw(times: np.ndarray) -> np.ndarray:
        held = np.floor(times / hold + 1e-9) * hold  # ZOH at the control period
        return np.sin(2.0 * np.pi * np.outer(held, f) + phase).sum(axis=1)

    period = np.arange(0.0, 1.0 / ex.resolution, hold)
    peak = float(np.abs(raw(period)).max())
    return ex.amplitude / peak * raw(np.asarray(t, dtype=float))


def experiment_scenario(truth: Scenario, ex: Excitation, *, duration: float) -> Scenario:
    """The bench's scenario: ``truth``'s plant and sensors (turned on), MuJoCo, the sweep.

    The run starts at rest hanging down (x0 = 0), records every control period (the log
    holds every value v took), and has no ``[disturbance]`` (the excitation replaces it).
    The reference is the sweep's ramp (``reference.kind = "ramp"``) for any ``truth``.
    """
    sim = dataclasses.replace(truth.simulation, engine="mujoco", duration=duration,
                              record_period=truth.simulation.control_period,
                              x0=(0.0, 0.0, 0.0, 0.0, 0.0))
    # the ramp, explicitly, whatever truth's reference.kind (the shipped scenarios plan their
    # move): the sweep must pass slowly through every angle for identification
    reference = dataclasses.replace(truth.reference, kind="ramp", y_d=ex.sweep_end,
                                    ramp_rate=ex.sweep_rate)
    sensors = dataclasses.replace(truth.sensors, enabled=True)
    return dataclasses.replace(truth, disturbance=NoDisturbanceParams(), reference=reference,
                               simulation=sim, sensors=sensors)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ExperimentResult:
    """What :func:`run_experiment` produced.

    Attributes
    ----------
    trajectory
        The bench run (true state in ``x``, the drive's measurement in ``measured``).
    excitation
        The excitation used.
    nominal_plant
        The plant the bench's controller was designed on.
    max_abs_x2, max_abs_v
        Peaks over the run. [rad/s], [V]
    saturated_fraction
        Share of samples with |v| at the limit.
    envelope_ok
        |x2| <= x_2d over the whole run (|v| <= the limit holds by the saturation).
    """

    trajectory: Any
    excitation: Excitation
    nominal_plant: PlantParams
    max_abs_x2: float
    max_abs_v: float
    saturated_fraction: float
    envelope_ok: bool

    def truth(self) -> dict[str, Any]:
        """The content of ``truth.json``: the plant that produced the log, and how."""
        traj = self.trajectory
        sc = traj.scenario
        return {
            "format": "twin-experiment-truth",
            "version": 1,
            "plant": dataclasses.asdict(sc.plant),
            "sensors": dataclasses.asdict(sc.sensors),
            "engine": traj.engine,
            "dt": sc.simulation.dt,
            "control_period": sc.simulation.control_period,
            "duration": sc.simulation.duration,
            "seed": sc.simulation.seed,
            "controller": traj.controller,
            "gains": None if traj.gains is None else traj.gains.name,
            "controller_plant": dataclasses.asdict(self.nominal_plant),
            "excitation": {**dataclasses.asdict(self.excitation), "kind": "multisine + sweep",
                           "frequencies_hz": self.excitation.frequencies().tolist()},
            "envelope": {"max_abs_x2": self.max_abs_x2, "x2d": sc.reference.x2d,
                         "max_abs_v": self.max_abs_v,
                         "voltage_limit": sc.plant.voltage_limit,
                         "saturated_fraction": self.saturated_fraction,
                         "ok": self.envelope_ok},
        }


def run_experiment(truth: Scenario, *, excitation: Excitation | None = None,
                   duration: float = 20.0, controller: str = "k-only",
                   fast: bool | None = None, progress=None) -> ExperimentResult:
    """Run the bench on the true plant of ``truth`` (module docstring).

    Parameters
    ----------
    truth
        Its plant (friction included), sensors (turned on whatever ``enabled`` says), seed,
        time grid and gains spec are used; the engine is MuJoCo.
    excitation
        Default :class:`Excitation`.
    duration
        Length of the log. [s]
    controller
        One of :data:`CONTROLLERS`, designed on the nominal plant of ``truth``'s variant.
    """
    from twin.control.baselines import make_controller
    from twin.control.integrity import load_checked_gains
    from twin.sim.simulate import simulate

    if controller not in CONTROLLERS:
        raise ConfigError(f"controller must be one of {', '.join(CONTROLLERS)}; got "
                          f"{controller!r}")
    ex = Excitation() if excitation is None else excitation
    sc = experiment_scenario(truth, ex, duration=duration)
    nominal = PlantParams.for_variant(sc.plant.variant, gravity=sc.plant.gravity,
                                      voltage_limit=sc.plant.voltage_limit)
    bench = dataclasses.replace(sc, plant=nominal)
    gains = load_checked_gains(sc.controller.gains, disturbance=truth.disturbance.name,
                               plant=nominal)
    ctl = make_controller(controller, bench, gains)
    sim = sc.simulation
    t = np.arange(sim.n_steps + 1) * sim.dt
    e = multisine(ex, t, sim.control_period)
    dist = DisturbanceTrace(t=t, sigma=e, eps=np.zeros((t.size, 0)))
    traj = simulate(sc, gains=gains, controller=ctl, disturbance=dist, fast=fast,
                    progress=progress)
    x2 = float(np.abs(traj.x[:, 1]).max())
    v = np.abs(traj.applied)
    limit = sc.plant.voltage_limit
    return ExperimentResult(
        trajectory=traj, excitation=ex, nominal_plant=nominal, max_abs_x2=x2,
        max_abs_v=float(v.max()), saturated_fraction=float(np.mean(v >= limit * (1 - 1e-12))),
        envelope_ok=bool(x2 <= sc.reference.x2d and v.max() <= limit))
