"""Compiled closed loops of the PID and ADRC baselines on the reference engine (numba).

Source: Zhou, Lin, Yi, IEEE Access (plant (4) of the reference engine); the controllers are
:class:`twin.control.baselines.PidController` and :class:`~twin.control.baselines.AdrcController`.

The DOBC family (DOBC, k-only, LQR) has its compiled loop in :mod:`twin.sim.kernels`; the PID
and ADRC baselines ran only in the Python loop (:func:`twin.sim.loop.run_loop`), which is what
made a campaign with them ~10x slower than its kernels. This module is the same loop as
:func:`~twin.sim.loop.run_loop` for those two controllers, step for step and operation for
operation, so that its records are bit-identical to the Python loop's (tests compare them).
Every constant that Python computes with ``**`` is computed once in Python and passed in
(numba expands an integer power into multiplications, which can round differently).

:func:`simulate_baselines` runs many such scenarios in one compiled call. It runs only what it
reproduces exactly — :func:`supported` says which runs those are; everything else stays on
the Python loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from twin.config import Scenario
from twin.control.baselines import AdrcController, PidController
from twin.control.reference import REF_FF, REF_R, REF_R_DDOT, REF_R_DOT
from twin.errors import SimulationError
from twin.plant.engines.reference import ReferenceStepCoefficients, reference_step_coefficients
from twin.plant.model import make_plant
from twin.sim.trajectory import (
    Trajectory,
    columns_from_array,
    divergence_error,
    with_disturbance_channel,
    with_reference_info,
)

__all__ = ["simulate_baselines", "supported"]

KIND_PID = 1
KIND_ADRC = 2
#: Controller constants per scenario (see :func:`_params`): kind, gains, the reference's
#: rate flag (ṙ, r̈ and feedforward used), limit, period and the powers Python computes.
N_PARAMS = 10
#: Loop constants per scenario: n_steps, control steps, record steps, dt, limit, bound.
N_LOOP = 6
#: Columns of a record row: t, x (5), ∫e, u, v, σ2, σ̂2, r (the Python loop's, n_ε = 0).
ROW = 12


def supported(scenario: Scenario, controller: Any) -> str | None:
    """None if :func:`simulate_baselines` reproduces this run exactly; otherwise why not."""
    from twin.sim.fast import numba_available

    if not numba_available():
        return "numba is not installed"
    if type(controller) not in (PidController, AdrcController):
        return f"controller {getattr(controller, 'name', '?')!r} is not the PID or ADRC baseline"
    if scenario.simulation.engine != "reference":
        return f"engine {scenario.simulation.engine} (only the reference engine is compiled)"
    # Features of the scenario this loop does not model keep the run on the Python loop.
    sensors = getattr(scenario, "sensors", None)
    if sensors is not None and getattr(sensors, "enabled", False):
        return "sensors are on"
    if getattr(scenario.disturbance, "kind", None) == "payload":
        return "a payload disturbance (the plant changes during the run)"
    channel = getattr(scenario.disturbance, "channel", "voltage")
    if channel != "voltage":
        return f"disturbance.channel = {channel!r}"
    return None


def _params(ctl: PidController | AdrcController) -> list[float]:
    if type(ctl) is PidController:
        return [KIND_PID, ctl.kp, ctl.ki, ctl.kd, ctl._rate_ref, 0.0, ctl.limit,
                ctl.period, ctl.tracking_time, 0.0]
    wc, wo = ctl.wc, ctl.wo
    # wc**2 and wo**3 as Python computes them in AdrcController.sample
    return [KIND_ADRC, ctl.b0, wc, wo, ctl._rate_ref, 0.0, ctl.limit, ctl.period,
            wc**2, wo**3]


def _build(jit):
    from twin.plant.engines.reference import build_reference_step

    step = build_reference_step(jit)

    @jit
    def sat(w, limit):
        if w > limit:
            return limit
        if w < -limit:
            return -limit
        return w

    @jit
    def run_one(p, lp, x, sig, rtab, rco, rec, out):
        n_steps, c_steps, r_steps = int(lp[0]), int(lp[1]), int(lp[2])
        dt, limit, bound = lp[3], lp[4], lp[5]
        kind = int(p[0])
        # controller state: PID (z, start, r, aw) / ADRC (z1, z2, z3, start, r, u)
        z = 0.0
        aw = 0.0
        z1 = 0.0
        z2 = 0.0
        z3 = 0.0
        uprev = 0.0
        r = math.nan
        rows = rtab.shape[0]
        rate = p[4] != 0.0
        kc = 0
        u = 0.0
        c_count = 0
        r_count = 0
        count = 0
        for k in range(n_steps + 1):
            if c_count == 0:
                if kind == 1:
                    kp, ki, kd = p[1], p[2], p[3]
                    period = p[7]
                    if kc > 0:
                        z += period * aw
                    row = rtab[min(kc, rows - 1)]
                    r = row[REF_R]
                    kc += 1
                    e = x[0] - r
                    u = -(kp * e + ki * z + kd * x[1])
                    if rate:
                        u += kd * row[REF_R_DOT] + row[REF_FF]
                    windup = 0.0
                    if ki != 0.0:
                        windup = (sat(u, p[6]) - u) / (ki * p[8])
                    aw = e - windup
                else:
                    b0, wc, wo, period = p[1], p[2], p[3], p[7]
                    if kc == 0:
                        z1, z2 = x[0], x[1]
                    else:
                        err = x[0] - z1
                        n1 = z1 + period * (z2 + 3.0 * wo * err)
                        n2 = z2 + period * (z3 + b0 * sat(uprev, p[6]) + 3.0 * wo * wo * err)
                        n3 = z3 + period * p[9] * err
                        z1, z2, z3 = n1, n2, n3
                    row = rtab[min(kc, rows - 1)]
                    r = row[REF_R]
                    kc += 1
                    if rate:
                        u = (p[8] * (r - z1) + 2.0 * wc * (row[REF_R_DOT] - z2)
                             + row[REF_R_DDOT] - z3) / b0
                    else:
                        u = (p[8] * (r - z1) - 2.0 * wc * z2 - z3) / b0
                    uprev = u
                c_count = c_steps
            c_count -= 1
            v = u + sig[k]
            if v > limit:
                v = limit
            elif v < -limit:
                v = -limit
            if r_count == 0:
                if not (abs(x[0]) < bound and abs(x[1]) < bound and abs(x[2]) < bound
                        and abs(x[3]) < bound and abs(x[4]) < bound):
                    out[0] = 2.0
                    out[1] = k
                    out[2] = count
                    return
                row = rec[count]
                row[0] = k * dt
                for i in range(5):
                    row[1 + i] = x[i]
                row[6] = z if kind == 1 else 0.0
                row[7] = u
                row[8] = v
                row[9] = sig[k]
                row[10] = 0.0 if kind == 1 else z3 / p[1]
                row[11] = r
                count += 1
                r_count = r_steps
            r_count -= 1
            if k < n_steps:
                step(x, v, rco)
        out[0] = 1.0
        out[1] = n_steps + 1
        out[2] = count

    return run_one


_KERNEL = None


def _kernel():
    global _KERNEL
    if _KERNEL is None:
        from twin.sim.kernels import jit

        _KERNEL = _build(jit)
    return _KERNEL


def simulate_baselines(scenarios: Sequence[Scenario], controllers: Sequence[Any],
                       disturbances: Sequence[Any], gains: Sequence[Any] | None = None
                       ) -> list:
    """Run each scenario with its PID/ADRC controller (compiled); Trajectory or error.

    Each result is what ``simulate(scenario, controller=ctl, disturbance=dist)`` returns on
    the Python loop, bit for bit (``extras["path"]`` is ``"compiled"``); a divergence is the
    same :class:`twin.errors.SimulationError` in the result's place. Every run must be
    :func:`supported`.
    """
    kernel = _kernel()
    results: list = []
    gains = [None] * len(scenarios) if gains is None else list(gains)
    for scenario, ctl, dist, g in zip(scenarios, controllers, disturbances, gains, strict=True):
        why = supported(scenario, ctl)
        if why is not None:
            raise ValueError(f"simulate_baselines must be given supported runs; {why}")
        sim = scenario.simulation
        plant = make_plant(scenario.plant)
        lists = reference_step_coefficients(plant, sim.dt)  # the engine's own numbers
        co = ReferenceStepCoefficients(np.array(lists.Phi, dtype=float),
                                       np.array(lists.Gamma_B, dtype=float),
                                       np.array(lists.Gamma_C, dtype=float),
                                       float(lists.gravity_torque), float(lists.half_dt))
        p = np.array(_params(ctl), dtype=float)
        lp = np.array([sim.n_steps, sim.control_steps, sim.record_steps, sim.dt,
                       float(plant.voltage_limit), sim.divergence_limit])
        x = np.array([float(v) for v in sim.x0])
        rec = np.zeros((sim.n_steps // sim.record_steps + 1, ROW))
        out = np.zeros(3)
        sig = np.ascontiguousarray(dist.sigma, dtype=float)
        rtab = np.ascontiguousarray(ctl.reference_samples.table(), dtype=float)
        t0 = time.perf_counter()
        kernel(p, lp, x, sig, rtab, co, rec, out)
        wall = time.perf_counter() - t0
        count = int(out[2])
        cols = columns_from_array(rec[:count], dist.eps, sim.record_steps, scenario, 0)
        traj = Trajectory(**cols, scenario=scenario, gains=g, engine="reference",
                          controller=ctl.name, wall_time=wall,
                          extras={"path": "compiled",
                                  "path_reason": "twin.sim.baseline_kernels"})
        if out[0] == 2.0:
            err: SimulationError = divergence_error(int(out[1]), sim.dt, sim.divergence_limit,
                                                    x.tolist(), traj)
            results.append(err)
        else:  # what simulate() adds to a finished run
            results.append(with_reference_info(with_disturbance_channel(traj, dist), None,
                                               ctl, plant))
    return results
