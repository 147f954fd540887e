"""Performance metrics of a recorded run (pure numpy).

Integrals (IAE, ISE, ITAE) use the trapezoidal rule on the recorded samples; "tail" metrics
are over the last ``TAIL_FRACTION`` of the run, the window the acceptance criteria use.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["METRIC_UNITS", "REFERENCE_GRACE", "SETTLING_BAND", "TAIL_FRACTION",
           "saturated_mask", "settling_time", "sine_response", "summarize",
           "tracking_metrics"]

#: Settling band, fraction of |y_d| (the 2 % criterion).
SETTLING_BAND = 0.02
#: Fraction of the run at its end used for steady-state ("tail") metrics.
TAIL_FRACTION = 0.2
#: ``max_abs_error_to_reference`` ignores the first seconds of a run: x0 is off the
#: reference (the printed x0 has q̇ = -2 rad/s and a 5 rad spring deflection) and the
#: feedback needs that long to pull the state onto it. [s]
REFERENCE_GRACE = 2.0
#: |applied| >= limit·(1 - SAT_TOL) counts as saturated: the clip returns the limit exactly,
#: so a relative 1e-9 only absorbs round-off of limits read from text.
SAT_TOL = 1e-9

#: Unit of each metric of :func:`summarize` ("" for fractions).
METRIC_UNITS = {
    "final_abs_error": "rad", "max_abs_x2": "rad/s", "max_abs_u_applied": "V",
    "saturated_fraction": "", "settling_time": "s", "iae": "rad·s", "ise": "rad²·s",
    "itae": "rad·s²", "overshoot": "rad", "sigma_est_rms_error": "V",
    "control_energy": "V²·s", "tail_max_abs_error": "rad", "tail_sigma_rms": "V",
    "tail_sigma_est_rms_error": "V", "tail_saturated_fraction": "",
}


def saturated_mask(applied: np.ndarray, limit: float) -> np.ndarray:
    """Samples at which the applied voltage is at the saturation limit."""
    return np.abs(applied) >= limit * (1.0 - SAT_TOL)


def settling_time(t: np.ndarray, error: np.ndarray, band: float) -> float | None:
    """First time after which |error| stays within ``band``; None if it ends outside. [s]"""
    outside = np.abs(error) > band
    if outside[-1]:
        return None
    if not outside.any():
        return float(t[0])
    last = int(np.nonzero(outside)[0][-1])
    return float(t[min(last + 1, t.size - 1)])


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else math.nan


def _tail(t: np.ndarray) -> np.ndarray:
    return t >= t[0] + (1.0 - TAIL_FRACTION) * (t[-1] - t[0])


def tracking_metrics(t: np.ndarray, y: np.ndarray, r: np.ndarray) -> dict[str, float]:
    """Errors to the reference r(t) the controller tracks (not to y_d). [rad]

    Keys: ``tracking_rms_error`` (RMS of y - r over the run), ``tail_tracking_rms_error`` and
    ``tail_max_abs_tracking_error`` (over the last :data:`TAIL_FRACTION`). For a step r = y_d
    these are the errors to y_d; for a ramp, a sine, a trajectory or steps they measure how
    well the moving reference is followed.
    """
    e = y - r
    tail = _tail(t)
    return {"tracking_rms_error": _rms(e), "tail_tracking_rms_error": _rms(e[tail]),
            "tail_max_abs_tracking_error": float(np.max(np.abs(e[tail])))}


def sine_response(t: np.ndarray, y: np.ndarray, r: np.ndarray,
                  frequency_hz: float) -> dict[str, float]:
    """Amplitude ratio |Y|/|R| and phase lag of y behind a sinusoidal r, over the tail.

    Both signals are fitted over the last :data:`TAIL_FRACTION` of the run by least squares to
    c0 + c1 t + a sin(ω t) + b cos(ω t), ω = 2π f (the linear term absorbs an offset and a
    ramp under the sine); the phasor of each is a + j b. Keys ``amplitude_ratio`` [-] and
    ``phase_lag`` [rad] (arg R - arg Y wrapped to (-π, π]; positive: y lags r).
    """
    tail = _tail(t)
    tt = t[tail]
    w = 2.0 * math.pi * frequency_hz
    basis = np.column_stack([np.ones_like(tt), tt - tt[0], np.sin(w * tt), np.cos(w * tt)])
    (_, _, ay, by), *_ = np.linalg.lstsq(basis, y[tail], rcond=None)
    (_, _, ar, br), *_ = np.linalg.lstsq(basis, r[tail], rcond=None)
    Y, R = complex(ay, by), complex(ar, br)
    if abs(R) == 0.0:
        return {"amplitude_ratio": math.nan, "phase_lag": math.nan}
    lag = math.atan2((R / Y).imag, (R / Y).real) if abs(Y) > 0.0 else math.nan
    return {"amplitude_ratio": abs(Y) / abs(R), "phase_lag": lag}


def summarize(traj, *, limit: float | None = None,
              min_time_bound: float | None = None) -> dict[str, Any]:
    """Metrics of a :class:`twin.sim.trajectory.Trajectory` as a JSON-able dict.

    Windup and limits: ``max_abs_u_command`` [V] (max |u| before saturation),
    ``max_abs_integral`` [rad·s] (the controller's integral), ``max_abs_error_to_reference``
    [rad] (max |y - r| after the first :data:`REFERENCE_GRACE` s), ``min_time_bound`` [s]
    (the plant's minimum move time: ``min_time_bound`` if given, else the one the run's
    planned reference carries in ``traj.extras["reference"]``, else None) and
    ``settling_ratio`` = settling_time / min_time_bound (None when either is unknown).

    Keys: ``final_abs_error`` [rad], ``max_abs_x2`` [rad/s], ``max_abs_u_applied`` [V],
    ``saturated_fraction``, ``settling_time`` [s] (2 % band, None if never), ``iae``,
    ``ise``, ``itae``, ``overshoot`` [rad] (beyond y_d in the direction of travel),
    ``sigma_est_rms_error`` [V] (whole run), ``control_energy`` [V²·s] (∫u_applied²),
    and tail metrics over the last 20 %: ``tail_max_abs_error``, ``tail_sigma_rms``,
    ``tail_sigma_est_rms_error``, ``tail_saturated_fraction``; the errors to the tracked
    reference r of :func:`tracking_metrics`; for a sine reference the ``amplitude_ratio``
    and ``phase_lag`` [rad] of :func:`sine_response` (None otherwise); ``reference_kind`` and
    ``disturbance_channel`` (where the disturbance acted: voltage, link_torque,
    rotor_torque or payload).
    """
    t = traj.t
    e = traj.error
    if limit is None:
        limit = traj.scenario.plant.voltage_limit
    y_d = float(traj.y_d[0])
    x0 = float(traj.x[0, 0])
    direction = math.copysign(1.0, y_d - x0) if y_d != x0 else 1.0
    tail = t >= t[0] + (1.0 - TAIL_FRACTION) * (t[-1] - t[0])
    sat = saturated_mask(traj.applied, limit)
    est_err = traj.sigma - traj.sigma_hat
    band = SETTLING_BAND * abs(y_d) if y_d != 0 else SETTLING_BAND
    settle = settling_time(t, e, band)
    if min_time_bound is None:
        min_time_bound = getattr(traj, "extras", {}).get("reference", {}).get("min_time_bound")
    late = t >= t[0] + REFERENCE_GRACE
    # a record without the tracked reference (a duck-typed trajectory) has no such error
    r = getattr(traj, "reference", None)
    to_ref = traj.x[late, 0] - r[late] if r is not None else np.zeros(0)
    return {
        "max_abs_u_command": float(np.max(np.abs(traj.u))),
        "max_abs_integral": float(np.max(np.abs(traj.integral)))
        if getattr(traj, "integral", None) is not None else None,
        "max_abs_error_to_reference": float(np.max(np.abs(to_ref))) if to_ref.size else None,
        "min_time_bound": None if min_time_bound is None else float(min_time_bound),
        "settling_ratio": (None if settle is None or not min_time_bound
                           else settle / float(min_time_bound)),
        "final_abs_error": float(abs(e[-1])),
        "max_abs_x2": float(np.max(np.abs(traj.x[:, 1]))),
        "max_abs_u_applied": float(np.max(np.abs(traj.applied))),
        "saturated_fraction": float(np.mean(sat)),
        "settling_time": settle,
        "iae": float(np.trapezoid(np.abs(e), t)),
        "ise": float(np.trapezoid(e**2, t)),
        "itae": float(np.trapezoid((t - t[0]) * np.abs(e), t)),
        "overshoot": float(max(0.0, np.max(direction * e))),
        "sigma_est_rms_error": _rms(est_err),
        "control_energy": float(np.trapezoid(traj.applied**2, t)),
        "tail_max_abs_error": float(np.max(np.abs(e[tail]))),
        "tail_sigma_rms": _rms(traj.sigma[tail]),
        "tail_sigma_est_rms_error": _rms(est_err[tail]),
        "tail_saturated_fraction": float(np.mean(sat[tail])),
        # the tracked r (y_d for a record without one), y = x1
        **tracking_metrics(t, traj.x[:, 0], getattr(traj, "reference", traj.y_d)),
        **_sine_metrics(traj),
        "reference_kind": getattr(_reference_params(traj), "kind", "ramp"),
        "disturbance_channel": getattr(traj, "channel", "voltage"),
    }


def _reference_params(traj):
    """The run's ``[reference]`` parameters, or None for a record without a scenario."""
    return getattr(getattr(traj, "scenario", None), "reference", None)


def _sine_metrics(traj) -> dict[str, float | None]:
    """:func:`sine_response` for a sinusoidal reference; None for the other kinds."""
    ref = _reference_params(traj)
    if getattr(ref, "kind", None) != "sine" or traj.t.size < 4:
        return {"amplitude_ratio": None, "phase_lag": None}
    return sine_response(traj.t, traj.x[:, 0], traj.reference, ref.frequency_hz)
