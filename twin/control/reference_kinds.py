"""References users track: a sine, a trajectory from a file, a list of set points.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access, eq. (6) and (10). The paper tracks the constant y_d; these kinds are departures
(documented in ``docs/references.md``), built like the step and the ramp of
:mod:`twin.control.reference` as a :class:`~twin.control.reference.SampledReference` at the
control samples t_j = j·T before the run:

``sine``
    r = c(t) + A sin(2π f t), c the ramp from x1(0) to y_d + offset at ``ramp_rate`` (the
    step when it is 0); ṙ = ċ + A ω cos ωt, r̈ = -A ω² sin ωt (analytic).
``trajectory``
    r (and ṙ, r̈ when the file has them) interpolated linearly at t_j from the CSV samples;
    missing derivatives are the numerical gradient of the samples. Before the first sample
    the first r is held, from the last one on the last r (ṙ = r̈ = 0 there).
``multi_step``
    The ramp to y_d, then ``set_points[i]`` from ``step_times[i]`` on, reached as
    ``step_transition`` says. ``ramp`` (default): from the first control sample at or after
    ``step_times[i]`` r moves from its value there to the set point at ``ramp_rate``, like the
    ramp to y_d (ṙ = ±ramp_rate while moving, 0 once there; r̈ = 0, its impulses at the
    corners are not sampled; a step that comes before the last move ended starts from where
    r is; ``ramp_rate`` 0 gives jumps). ``jump``: r jumps to the set point (ṙ = r̈ = 0 from the
    first step on; a jump has no finite derivative), as before the option existed. Why the
    ramp is the default (the integral has to relearn the holding voltage of each set point,
    and a jump saturates the input, where conditional anti-windup discards the integration
    that was heading the right way): ``docs/references.md#set-point-changes``.

Feedforward (``reference.feedforward``)
    ``none``: the feedback of (10) tracks x_ref = [r, 0, r, 0, 0] with no feedforward, as the
    ramp does. ``model``: the quasi-static inverse of the nominal plant (3) along r, ṙ, r̈,

        τ = F r̈ + H ṙ + M g l sin r,   q_m* = r + τ/K,   i* = (τ + J r̈)/(l_p ψ),
        x_ref = [r, ṙ, q_m*, ṙ, i*],   v_ff = R_s i* + l_p ψ ṙ,

    which neglects r⃛ and r⁗ (the spring's and the inductance's dynamics along the path):
    exact at rest and for slow references, where it removes the lag the integral action
    would otherwise leave. It acts through the error coordinates of the gains (χ̄_ref); gains
    in ``raw`` coordinates ignore x_ref and would only see v_ff, so use error-coordinate
    gains (the shipped ``default-*`` are).

Layer 3 (control).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from twin.config import ReferenceParams
from twin.control.reference import ReferenceContext, SampledReference, ramp_reference
from twin.errors import ConfigError

__all__ = [
    "BUILDERS",
    "model_feedforward",
    "multi_step_reference",
    "sine_reference",
    "trajectory_reference",
]


def _extend(a: np.ndarray, n: int) -> np.ndarray:
    """``a`` with its last value held up to length ``n`` (or cut to it)."""
    if a.shape[0] >= n:
        return a[:n].copy()
    return np.concatenate([a, np.full(n - a.shape[0], a[-1])])


def model_feedforward(plant, r: np.ndarray, r_dot: np.ndarray,
                      r_ddot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x_ref (n, 5) and v_ff (n,) of the quasi-static inverse of eq. (3) (module docstring).

    Raises
    ------
    ConfigError
        The ``paper`` plant: its printed matrices are not a mechanical system to invert
        (errata E5).
    """
    if not plant.physical:
        raise ConfigError("reference.feedforward model must be given a physical plant (table1 "
                          "or consistent); got plant 'paper', whose printed matrices have no "
                          "mechanical inverse (docs/errata.md#e5)")
    p = plant.params
    tau = p.link_inertia * r_ddot + p.link_friction * r_dot \
        + plant.gravity_torque * np.sin(r)  # eq. (3), link row, along q = r
    current = (tau + p.rotor_inertia * r_ddot) / p.torque_constant  # rotor row, q_m ≈ r
    state = np.column_stack([r, r_dot, r + tau / p.spring_stiffness, r_dot, current])
    return state, p.resistance * current + p.torque_constant * r_dot  # eq. (3), row 5


def _sampled(kind: str, params: ReferenceParams, ctx: ReferenceContext, r: np.ndarray,
             r_dot: np.ndarray, r_ddot: np.ndarray, info: dict) -> SampledReference:
    n = r.shape[0]
    if params.feedforward == "model":
        # Departs from (10) as printed: x_ref and v_ff of the plant's inverse along r (the
        # paper tracks a constant and has no feedforward)
        state, ff = model_feedforward(ctx.plant, r, r_dot, r_ddot)
    else:
        state, ff = np.zeros((n, 5)), np.zeros(n)
        state[:, 0] = r
        state[:, 2] = r
    return SampledReference(kind=kind, period=ctx.period, r=r, r_dot=r_dot, r_ddot=r_ddot,
                            state=state, feedforward=ff,
                            info={**info, "feedforward": params.feedforward})


def sine_reference(params: ReferenceParams, ctx: ReferenceContext) -> SampledReference:
    """``kind = "sine"``: the ramp to y_d + offset plus A sin(2π f t), every control sample."""
    n = ctx.n_samples
    T = ctx.period
    centre = ramp_reference(ctx.x0[0], params.y_d + params.offset, params.ramp_rate, T, n)
    t = np.arange(n, dtype=float) * T
    w = 2.0 * math.pi * params.frequency_hz
    a = params.amplitude
    r = _extend(centre.r, n) + a * np.sin(w * t)
    r_dot = _extend(centre.r_dot, n) + a * w * np.cos(w * t)
    r_ddot = -a * w * w * np.sin(w * t)
    return _sampled("sine", params, ctx, r, r_dot, r_ddot,
                    {"amplitude": a, "frequency_hz": params.frequency_hz,
                     "centre": params.y_d + params.offset})


def _gradient(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.gradient(y, t) if y.shape[0] > 1 else np.zeros_like(y)


def trajectory_reference(params: ReferenceParams, ctx: ReferenceContext) -> SampledReference:
    """``kind = "trajectory"``: the CSV samples interpolated at t_j = j·T (module docstring)."""
    ts = np.asarray(params.trajectory_t, dtype=float)
    rs = np.asarray(params.trajectory_r, dtype=float)
    ds = (np.asarray(params.trajectory_r_dot, dtype=float) if params.trajectory_r_dot
          else _gradient(rs, ts))
    dds = (np.asarray(params.trajectory_r_ddot, dtype=float) if params.trajectory_r_ddot
           else _gradient(ds, ts))
    T = ctx.period
    # rows up to the first sample at or after the file's last time (held afterwards)
    n = min(ctx.n_samples, max(1, math.ceil(ts[-1] / T) + 1))
    t = np.arange(n, dtype=float) * T
    r = np.interp(t, ts, rs)
    moving = (t >= ts[0]) & (t < ts[-1])
    r_dot = np.where(moving, np.interp(t, ts, ds), 0.0)
    r_ddot = np.where(moving, np.interp(t, ts, dds), 0.0)
    return _sampled("trajectory", params, ctx, r, r_dot, r_ddot,
                    {"path": params.path, "samples": int(ts.size),
                     "end_time": float(ts[-1])})


def multi_step_reference(params: ReferenceParams, ctx: ReferenceContext) -> SampledReference:
    """``kind = "multi_step"``: the ramp to y_d, then each set point from its time on.

    Reached by a ramp at ``ramp_rate`` or a jump, as ``step_transition`` says (module
    docstring).
    """
    T = ctx.period
    rate = float(params.ramp_rate)
    base = ramp_reference(ctx.x0[0], params.y_d, rate, T, ctx.n_samples)
    times = np.asarray(params.step_times, dtype=float)
    ramped = params.step_transition == "ramp" and rate > 0.0
    last = math.ceil(times[-1] / T) + 1
    if ramped:
        # room for the longest move between any two of the values r can take
        values = [float(ctx.x0[0]), params.y_d, *params.set_points]
        last += math.ceil((max(values) - min(values)) / (rate * T)) + 2
    n = min(ctx.n_samples, max(base.n_samples, last))
    t = np.arange(n, dtype=float) * T
    r = _extend(base.r, n)
    r_dot = _extend(base.r_dot, n)
    for when, value in zip(params.step_times, params.set_points, strict=True):
        if not ramped:
            r[t >= when] = value
            continue
        # Departs from the jump (the earlier multi_step): the set point is approached at
        # ramp_rate from where r is at the first sample at or after `when`, as the ramp to y_d
        j = int(np.searchsorted(t, when, side="left"))
        start = float(r[j]) if j < n else 0.0
        distance = value - start
        travelled = rate * (np.arange(n - j, dtype=float) * T)
        done = travelled >= abs(distance)
        r[j:] = np.where(done, value, start + np.copysign(travelled, distance))
        r_dot[j:] = np.where(done, 0.0, math.copysign(rate, distance))
    if not ramped:
        r_dot[t >= times[0]] = 0.0
    return _sampled("multi_step", params, ctx, r, r_dot, np.zeros(n),
                    {"set_points": list(params.set_points),
                     "step_times": list(params.step_times),
                     "step_transition": params.step_transition})


#: Builders of :data:`twin.control.reference.REFERENCE_BUILDERS` defined here.
BUILDERS: dict[str, Callable[[ReferenceParams, ReferenceContext], SampledReference]] = {
    "sine": sine_reference,
    "trajectory": trajectory_reference,
    "multi_step": multi_step_reference,
}
