"""The recorded run: :class:`Trajectory`, its column layout, σ2 on the physics grid.

What both loops share (the Python loop of :mod:`twin.sim.loop` and the compiled one of
:mod:`twin.sim.fast`): the Trajectory value, the layout of a recorded row
(:func:`columns_from_array`), the divergence error and the disturbance and reference
realisations (both computed once before the run). Sits below
both loops so that neither imports the other.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twin.config import Scenario
from twin.control.gains import Gains
from twin.control.reference import SampledReference, scenario_reference
from twin.errors import SimulationError
from twin.plant.disturbance import realize

__all__ = [
    "ChunkFn",
    "ProgressFn",
    "Trajectory",
    "columns_from_array",
    "divergence_error",
    "realize_disturbance",
    "realize_reference",
    "with_disturbance_channel",
]


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Trajectory:
    """Recorded closed-loop run; time series are shaped (n_samples, ...).

    Attributes
    ----------
    t : (n,)
        Time. [s]
    x : (n, 5)
        Plant state [q, q̇, q_m, q̇_m, i_q]. [rad, rad/s, rad, rad/s, A]
    integral : (n,)
        ∫e, the 6th component of χ̄. [rad·s]
    u : (n,)
        Controller output u_q of (10) (before saturation). [V]
    applied : (n,)
        Voltage the plant receives, sat(u + σ2). [V]
    sigma, sigma_hat : (n,)
        Disturbance σ2 and its estimate σ̂2. [V]
    eps : (n, n_ε)
        Middle state ε of the true exogenous model (n_ε = 0 for plain signals).
    eps_hat : (n, n_ε̂)
        Observer estimate ε̂.
    aleph_hat : (n, n_ε̂, n_ε̂)
        Adaptive weight ℵ̂ of (17).
    y_d : (n,)
        Target y_d. [rad]
    reference : (n,)
        Reference r(t) the controller tracks (y_d for a step; a ramp to y_d otherwise). [rad]
    scenario, gains, engine, controller
        What was run (``gains`` is None for controllers that use none).
    wall_time
        Wall-clock time of the loop. [s]
    measured : (n, 5) or None
        With sensors on (:mod:`twin.plant.sensors`): the measurement [q, q̇, q_m, q̇_m, i_q]
        the controller saw at its last sample (held between samples); ``x`` stays the true
        state. None with sensors off. [rad, rad/s, rad, rad/s, A]
    channel
        Where the disturbance acted: one of :data:`twin.config.CHANNELS` (``sigma`` is zero
        on a torque channel), or ``payload`` (the link's F and M g l changed).
    disturbance_torque : (n,) or None
        The torque disturbance on ``channel`` at the recorded samples; None on the voltage
        channel. [N·m]
    """

    t: np.ndarray
    x: np.ndarray
    integral: np.ndarray
    u: np.ndarray
    applied: np.ndarray
    sigma: np.ndarray
    sigma_hat: np.ndarray
    eps: np.ndarray
    eps_hat: np.ndarray
    aleph_hat: np.ndarray
    y_d: np.ndarray
    reference: np.ndarray
    scenario: Scenario
    gains: Gains | None
    engine: str
    controller: str = "dobc"
    wall_time: float = 0.0
    extras: dict = field(default_factory=dict)
    measured: np.ndarray | None = None
    channel: str = "voltage"
    disturbance_torque: np.ndarray | None = None

    @property
    def y(self) -> np.ndarray:
        """Output y = x1 = q. [rad]"""
        return self.x[:, 0]

    @property
    def error(self) -> np.ndarray:
        """Tracking error e = y - y_d. [rad]"""
        return self.x[:, 0] - self.y_d

    @property
    def duration(self) -> float:
        """Simulated time covered. [s]"""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second of the loop."""
        return self.duration / self.wall_time if self.wall_time > 0 else math.inf

    def arrays(self) -> dict[str, np.ndarray]:
        """The time series by name (what ``trajectory.npz`` holds; ``measured`` if recorded)."""
        out = {name: getattr(self, name) for name in (
            "t", "x", "integral", "u", "applied", "sigma", "sigma_hat", "eps", "eps_hat",
            "aleph_hat", "y_d", "reference")}
        if self.measured is not None:
            out["measured"] = self.measured
        if self.disturbance_torque is not None:
            out["disturbance_torque"] = self.disturbance_torque
        return out


ProgressFn = Callable[[float], None]
#: ``on_chunk(arrays)`` receives the newly recorded samples as a dict shaped like
#: :meth:`Trajectory.arrays` (time series of the chunk only, read-only arrays: the loop
#: reuses them to assemble the Trajectory).
ChunkFn = Callable[[dict[str, np.ndarray]], None]


def realize_disturbance(scenario: Scenario):
    """σ2 of ``scenario`` on its physics grid k·dt, k = 0..n_steps (seeded by the scenario)."""
    sim = scenario.simulation
    t_grid = np.arange(sim.n_steps + 1) * sim.dt
    return realize(scenario.disturbance, t_grid, np.random.default_rng(sim.seed),
                   scenario.plant)


def realize_reference(scenario: Scenario, plant=None) -> SampledReference:
    """The reference of ``scenario`` at its control samples, computed once before the run.

    See :func:`twin.control.reference.scenario_reference`.
    """
    return scenario_reference(scenario, plant)


def divergence_error(k: int, dt: float, bound: float, x, partial) -> SimulationError:
    """The error of a run whose state ``x`` at step ``k`` left ``bound`` (or is non-finite)."""
    return SimulationError(
        f"simulation diverged at t = {k * dt:.6g} s: a state component left "
        f"simulation.divergence_limit = {bound:g} or became non-finite; "
        f"x = [{', '.join(f'{xi:.6g}' for xi in x)}]",
        time=k * dt, state=list(x), trajectory=partial,
    )


#: Leading fields of a record tuple: t, x (5), ∫e, u, applied, σ2, σ̂2, r; then ε̂ (n) and
#: ℵ̂ (n², row-major).
_FIXED = 12


def columns_from_array(data: np.ndarray, eps_true, r_steps, scenario, n_obs,
                       start: int = 0) -> dict[str, np.ndarray]:
    """Samples ``start:`` already as rows of an array (the layout of :data:`_FIXED`).

    ``data`` has one row per sample from index ``start`` on: t, x (5), ∫e, u, applied, σ2,
    σ̂2, r, then ε̂ (n) and ℵ̂ (n², row-major); the compiled loop records in this layout.
    """
    n = data.shape[0]
    idx = (start + np.arange(n)) * r_steps
    return {
        "t": data[:, 0],
        "x": data[:, 1:6],
        "integral": data[:, 6],
        "u": data[:, 7],
        "applied": data[:, 8],
        "sigma": data[:, 9],
        "sigma_hat": data[:, 10],
        "eps": eps_true[idx] if eps_true.shape[1] else np.zeros((n, 0)),
        "eps_hat": data[:, _FIXED:_FIXED + n_obs],
        "aleph_hat": data[:, _FIXED + n_obs:].reshape(n, n_obs, n_obs),
        "y_d": np.full(n, scenario.reference.y_d),
        "reference": data[:, 11],
    }


def with_disturbance_channel(traj: Trajectory, dist) -> Trajectory:
    """``traj`` with the channel (or ``payload``) and a torque channel's recorded torque.

    ``dist`` is the run's :class:`twin.plant.disturbance.DisturbanceTrace`; on the voltage
    channel ``traj`` is returned unchanged (the same object).
    """
    if dist.payload is not None:
        return dataclasses.replace(traj, channel="payload")
    if dist.channel == "voltage":
        return traj
    idx = np.arange(traj.t.size) * traj.scenario.simulation.record_steps
    return dataclasses.replace(traj, channel=dist.channel,
                               disturbance_torque=dist.torque_samples[idx])


def with_reference_info(traj: Trajectory, reference, controller, plant) -> Trajectory:
    """Record what the controller tracked in ``traj.extras["reference"]`` (kind, plan facts).

    The minimum-time bound comes with a planned reference; for other kinds it is taken
    from a shipped plan of the same move when there is one
    (:func:`twin.control.reference.shipped_bound`).
    """
    from twin.control.reference import shipped_bound

    ref = reference if reference is not None else getattr(controller, "reference_samples",
                                                           None)
    if ref is None:
        return traj
    info = {"kind": ref.kind, **ref.info}
    if "min_time_bound" not in info:
        s = traj.scenario
        info["min_time_bound"] = shipped_bound(plant, s.simulation.x0, s.reference.y_d,
                                               s.reference.x2d)
    traj.extras["reference"] = info
    return traj
