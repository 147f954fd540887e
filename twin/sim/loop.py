"""The Python closed loop: engine + disturbance + sampled controller -> Trajectory. No I/O.

Source: Zhou, Lin, Yi, IEEE Access: plant (4), disturbance (5), observer (9), controller (10),
adaptive law (17). This is the oracle every compiled path is tested against.

Timing (zero-order hold everywhere): at physics step k (t_k = k·dt) the controller samples
when k is a multiple of the control period, the plant receives v_k = sat(u + σ2(t_k)) held
over [t_k, t_k + dt), and every ``record_period`` the state and signals at t_k are recorded.
A disturbance on a torque channel τ_d(t_k) is held over the same step beside v_k (σ2 is
then 0); a payload changes the engine's link before the first step with t_k >= its time.
"""

from __future__ import annotations

import time
from itertools import chain

import numpy as np

from twin.errors import PhysicsError
from twin.sim.trajectory import _FIXED, Trajectory, columns_from_array, divergence_error

__all__ = [
    "run_loop",
]


def run_loop(scenario, gains, limit, engine, ctl, dist, progress, on_chunk, chunk_size,
             sensor=None):
    """Run the closed loop; ``sensor`` (a :class:`twin.plant.sensors.SensorModel`) or None.

    With a sensor the controller samples ``sensor.sample(x, t_k)`` instead of the true state
    ``x`` and the Trajectory records it in ``measured``.
    """
    sim = scenario.simulation
    n_steps, dt = sim.n_steps, sim.dt
    c_steps, r_steps = sim.control_steps, sim.record_steps
    bound = sim.divergence_limit
    sig = dist.sigma.tolist()
    eps_true = dist.eps
    # torque channels and the payload (twin.plant.disturbance.DisturbanceTrace): the engine
    # gets the torque of step k held over the step, and the payload's plant before step k_p
    torque = None if dist.channel == "voltage" else dist.torque_samples.tolist()
    on_link = dist.channel == "link_torque"
    k_payload = dist.payload_step if dist.payload is not None else -1
    step_torque = engine.step_torque
    # One flat tuple of floats per sample (the layout of _columns), converted to arrays once
    # per chunk; the chunks already streamed are reused by _assemble.
    rec: list[tuple[float, ...]] = []
    # with sensors on: the measurement the controller saw, one tuple per record
    measured: list[tuple[float, ...]] | None = None if sensor is None else []
    measure = None if sensor is None else sensor.sample
    y = None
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
    try:
        for k in range(n_steps + 1):
            if c_count == 0:
                x = state()
                if measure is None:
                    u = sample(x)
                else:
                    # Departs from (9), (10) and (17) as printed (they read the exact state): with
                    # sensors on the controller sees only what the drive measures
                    y = measure(x, k * dt)
                    u = sample(y)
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
                                        engine, ctl, wall, measured)
                    partial.extras.update(path="python")
                    raise divergence_error(k, dt, bound, x, partial)
                rec.append((k * dt, *x, ctl.integral, u, v, sig[k], ctl.sigma_hat,
                            ctl.reference, *ctl.eps_hat, *flatten(ctl.aleph_hat)))
                if measured is not None:
                    measured.append(y)
                r_count = r_steps
                if on_chunk is not None and len(rec) - sent >= chunk_size:
                    chunks.append(_chunk(rec, eps_true, r_steps, scenario, ctl.n_eps, sent))
                    on_chunk(chunks[-1])
                    sent = len(rec)
            r_count -= 1
            if k < n_steps:
                if k == k_payload:
                    engine.change_plant(dist.payload)
                if torque is None:
                    step(v)
                elif on_link:
                    step_torque(v, torque[k], 0.0)
                else:
                    step_torque(v, 0.0, torque[k])
            if progress is not None and k % every == 0:
                progress(k / n_steps)
    except PhysicsError as e:
        # MuJoCo warned (in state()): the rows recorded before are the run's partial outputs,
        # as for a divergence (the compiled path replays here for the same time and rows)
        if e.trajectory is None:
            e.trajectory = _assemble(rec, chunks, sent, eps_true, r_steps, scenario, gains,
                                     engine, ctl, time.perf_counter() - start, measured)
            e.trajectory.extras.update(path="python")
        raise
    wall = time.perf_counter() - start
    if on_chunk is not None and len(rec) > sent:
        chunks.append(_chunk(rec, eps_true, r_steps, scenario, ctl.n_eps, sent))
        on_chunk(chunks[-1])
        sent = len(rec)
    if progress is not None:
        progress(1.0)
    return _assemble(rec, chunks, sent, eps_true, r_steps, scenario, gains, engine, ctl, wall,
                     measured)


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


def _chunk(rec, eps_true, r_steps, scenario, n_obs, start: int) -> dict[str, np.ndarray]:
    """:func:`_columns` as read-only arrays: what ``on_chunk`` gets and ``_assemble`` reuses."""
    cols = _columns(rec, eps_true, r_steps, scenario, n_obs, start)
    for a in cols.values():
        a.flags.writeable = False
    return cols


def _assemble(rec, chunks, sent, eps_true, r_steps, scenario, gains, engine, ctl,
              wall, measured=None) -> Trajectory:
    """The Trajectory of all samples: the chunks already converted plus the rest of ``rec``."""
    rest = _columns(rec, eps_true, r_steps, scenario, ctl.n_eps, sent)
    # Concatenation copies: the Trajectory never shares memory with a chunk handed out.
    cols = rest if not chunks else {k: np.concatenate([*(c[k] for c in chunks), rest[k]])
                                    for k in rest}
    meas = None if measured is None else np.array(measured, dtype=float).reshape(-1, 5)
    return Trajectory(**cols, scenario=scenario, gains=gains, engine=engine.name,
                      controller=ctl.name, wall_time=wall, measured=meas)
