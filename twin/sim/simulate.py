"""The closed loop: engine + disturbance + sampled DOBC controller -> Trajectory. No I/O.

Source: Zhou, Lin, Yi, IEEE Access (shared ``paper/paper.md``): plant (4), disturbance (5),
observer (9), controller (10), adaptive law (17).

Timing (zero-order hold everywhere): at physics step k (t_k = k·dt) the controller samples
when k is a multiple of the control period, the plant receives v_k = sat(u + σ2(t_k)) held
over [t_k, t_k + dt), and every ``record_period`` the state and signals at t_k are recorded.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import chain

import numpy as np

from twin.controller import Controller, DobcController, dobc_coefficients
from twin.disturbance import realize
from twin.engines import Engine, make_engine
from twin.errors import SimulationError
from twin.gains import Gains, resolve_gains
from twin.model import make_plant
from twin.params import Scenario

__all__ = ["Trajectory", "divergence_error", "realize_disturbance", "simulate"]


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
        """The time series by name (what ``trajectory.npz`` holds)."""
        return {name: getattr(self, name) for name in (
            "t", "x", "integral", "u", "applied", "sigma", "sigma_hat", "eps", "eps_hat",
            "aleph_hat", "y_d", "reference")}


ProgressFn = Callable[[float], None]
#: ``on_chunk(arrays)`` receives the newly recorded samples as a dict shaped like
#: :meth:`Trajectory.arrays` (time series of the chunk only, read-only arrays: the loop
#: reuses them to assemble the Trajectory).
ChunkFn = Callable[[dict[str, np.ndarray]], None]


def simulate(scenario: Scenario, *, gains: Gains | None = None, engine: Engine | None = None,
             controller: Controller | None = None, progress: ProgressFn | None = None,
             on_chunk: ChunkFn | None = None, chunk_size: int = 2000,
             fast: bool | None = None) -> Trajectory:
    """Run one closed-loop scenario.

    Parameters
    ----------
    scenario
        What to run.
    gains
        Gains of the DOBC; default: resolved from ``scenario.controller.gains``.
    controller
        Another controller to run instead of the DOBC (e.g. a baseline); ``gains`` is then
        only recorded.
    engine
        A ready engine; default: built from ``scenario.simulation.engine``.
    progress
        Called with the completed fraction (0..1) about a hundred times per run.
    on_chunk
        Called with every ``chunk_size`` newly recorded samples (and the remainder at the
        end), e.g. to stream a live recording; see :data:`ChunkFn`.
    fast
        Run the compiled path of :mod:`twin.fast` (the same loop without Python per step):
        ``True`` requires it, ``False`` runs this module's Python loop (the oracle), ``None``
        (default) compiles when numba is installed, the controller is a
        :class:`twin.controller.DobcController` (the DOBC, ``k-only``, ``lqr``; not PID or
        ADRC), the engine supports it, and the run has at least
        :data:`twin.fast.AUTO_MIN_STEPS` steps (shorter ones finish sooner in Python).
        ``trajectory.extras["path"]`` says which ran, ``["path_reason"]`` why.

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationError
        The state left ``divergence_limit`` or became non-finite; ``.trajectory`` holds the
        finite part recorded before.
    ConfigError
        ``fast=True`` but the compiled path cannot run this case (the message says why).
    """
    from twin import fast as compiled

    sim = scenario.simulation
    plant = make_plant(scenario.plant)
    if gains is None and controller is None:
        gains = resolve_gains(scenario.controller.gains, scenario.disturbance.name)
    choice = compiled.choose_path(scenario, engine=engine, controller=controller, fast=fast,
                                  n_eps=None if gains is None else gains.design_model.order)
    dist = realize_disturbance(scenario)
    if choice.compiled:
        if controller is not None:
            controller.reset()
        return compiled.run(scenario, plant=plant, gains=gains, disturbance=dist, engine=engine,
                            controller=controller, progress=progress, on_chunk=on_chunk,
                            chunk_size=max(1, int(chunk_size)), reason=choice.reason)
    if controller is None:
        co = dobc_coefficients(plant, gains, scenario.controller.observer, scenario.reference,
                               sim.control_period)
        controller = DobcController(co, gains.design_model.order, name=f"dobc:{gains.name}")
    else:
        controller.reset()
    own_engine = engine is None
    if engine is None:
        engine = make_engine(sim.engine, plant, sim.dt)
    try:
        traj = _loop(scenario, gains, plant.voltage_limit, engine, controller, dist, progress,
                     on_chunk, max(1, int(chunk_size)))
    finally:
        if own_engine:
            engine.close()
    traj.extras.update(path="python", path_reason=choice.reason)
    return traj


def realize_disturbance(scenario: Scenario):
    """σ2 of ``scenario`` on its physics grid k·dt, k = 0..n_steps (seeded by the scenario)."""
    sim = scenario.simulation
    t_grid = np.arange(sim.n_steps + 1) * sim.dt
    return realize(scenario.disturbance, t_grid, np.random.default_rng(sim.seed))


def divergence_error(k: int, dt: float, bound: float, x, partial) -> SimulationError:
    """The error of a run whose state ``x`` at step ``k`` left ``bound`` (or is non-finite)."""
    return SimulationError(
        f"simulation diverged at t = {k * dt:.6g} s: a state component left "
        f"simulation.divergence_limit = {bound:g} or became non-finite; "
        f"x = [{', '.join(f'{xi:.6g}' for xi in x)}]",
        time=k * dt, state=list(x), trajectory=partial,
    )


def _loop(scenario, gains, limit, engine, ctl, dist, progress, on_chunk, chunk_size):
    sim = scenario.simulation
    n_steps, dt = sim.n_steps, sim.dt
    c_steps, r_steps = sim.control_steps, sim.record_steps
    bound = sim.divergence_limit
    sig = dist.sigma.tolist()
    eps_true = dist.eps
    # One flat tuple of floats per sample (the layout of _columns), converted to arrays once
    # per chunk; the chunks already streamed are reused by _assemble.
    rec: list[tuple[float, ...]] = []
    chunks: list[dict[str, np.ndarray]] = []
    flatten = chain.from_iterable
    engine.reset(sim.x0)
    sample = ctl.sample
    step = engine.step
    state = engine.state
    every = max(1, n_steps // 100)
    u = 0.0
    sent = 0
    c_count = 0
    r_count = 0
    start = time.perf_counter()
    for k in range(n_steps + 1):
        if c_count == 0:
            x = state()
            u = sample(x)
            c_count = c_steps
        c_count -= 1
        v = u + sig[k]
        if v > limit:
            v = limit
        elif v < -limit:
            v = -limit
        if r_count == 0:
            if c_count != c_steps - 1:
                x = state()
            if not (abs(x[0]) < bound and abs(x[1]) < bound and abs(x[2]) < bound
                    and abs(x[3]) < bound and abs(x[4]) < bound):
                wall = time.perf_counter() - start
                partial = _assemble(rec, chunks, sent, eps_true, r_steps, scenario, gains,
                                    engine, ctl, wall)
                partial.extras.update(path="python")
                raise divergence_error(k, dt, bound, x, partial)
            rec.append((k * dt, *x, ctl.integral, u, v, sig[k], ctl.sigma_hat,
                        ctl.reference, *ctl.eps_hat, *flatten(ctl.aleph_hat)))
            r_count = r_steps
            if on_chunk is not None and len(rec) - sent >= chunk_size:
                chunks.append(_chunk(rec, eps_true, r_steps, scenario, ctl.n_eps, sent))
                on_chunk(chunks[-1])
                sent = len(rec)
        r_count -= 1
        if k < n_steps:
            step(v)
        if progress is not None and k % every == 0:
            progress(k / n_steps)
    wall = time.perf_counter() - start
    if on_chunk is not None and len(rec) > sent:
        chunks.append(_chunk(rec, eps_true, r_steps, scenario, ctl.n_eps, sent))
        on_chunk(chunks[-1])
        sent = len(rec)
    if progress is not None:
        progress(1.0)
    return _assemble(rec, chunks, sent, eps_true, r_steps, scenario, gains, engine, ctl, wall)


#: Leading fields of a record tuple: t, x (5), ∫e, u, applied, σ2, σ̂2, r; then ε̂ (n) and
#: ℵ̂ (n², row-major).
_FIXED = 12


def _columns(rec, eps_true, r_steps, scenario, n_obs, start: int = 0) -> dict[str, np.ndarray]:
    """Recorded samples ``start:`` as arrays (the layout of :meth:`Trajectory.arrays`).

    ``rec`` holds one flat tuple per sample (see :data:`_FIXED`); ``np.fromiter`` over the
    flattened tuples is about twice as fast as ``np.array`` of nested lists.
    """
    n = len(rec) - start
    width = _FIXED + n_obs + n_obs * n_obs
    data = np.fromiter(chain.from_iterable(rec[start:]), dtype=float,
                       count=n * width).reshape(n, width)
    return columns_from_array(data, eps_true, r_steps, scenario, n_obs, start)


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


def _chunk(rec, eps_true, r_steps, scenario, n_obs, start: int) -> dict[str, np.ndarray]:
    """:func:`_columns` as read-only arrays: what ``on_chunk`` gets and ``_assemble`` reuses."""
    cols = _columns(rec, eps_true, r_steps, scenario, n_obs, start)
    for a in cols.values():
        a.flags.writeable = False
    return cols


def _assemble(rec, chunks, sent, eps_true, r_steps, scenario, gains, engine, ctl,
              wall) -> Trajectory:
    """The Trajectory of all samples: the chunks already converted plus the rest of ``rec``."""
    rest = _columns(rec, eps_true, r_steps, scenario, ctl.n_eps, sent)
    # Concatenation copies: the Trajectory never shares memory with a chunk handed out.
    cols = rest if not chunks else {k: np.concatenate([*(c[k] for c in chunks), rest[k]])
                                    for k in rest}
    return Trajectory(**cols, scenario=scenario, gains=gains, engine=engine.name,
                      controller=ctl.name, wall_time=wall)
