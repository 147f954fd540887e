"""Replay: the twin beside a measured log — residuals, σ̂2, a consistency check, a drift alarm.

Source: Zhou, Lin, Yi, IEEE Access (plant (4), observer (9), adaptive law (17)); the passes
are :mod:`twin.sim.replay`, the sensor model :mod:`twin.plant.sensors`; docs/replay.md has
the statistics in full.

Given a log (:class:`twin.io.logs.Log`, uniform period T) and a scenario (the twin: its
plant, its ``[sensors]`` describing the drive that measured, its gains for the observer):

1. the **open-loop twin** runs on the logged v from the state at the first sample
   (:func:`initial_state`: the first row, a fit of the first rows for a log that starts in
   motion, or the state fitted in least squares through the twin's own open loop, whichever
   explains the first 0.2 s best) and predicts the measurement ŷ (the sensor model without
   noise);
2. per channel c present (q, q_m, i_q, q_dot, q_m_dot) the **residual** r_c = y_c - ŷ_c:
   max |r|, RMS, NRMSE = RMS / (max y_c - min y_c);
3. the **noise level** σ_c the residual of a perfect model would have (:func:`noise_levels`):
   Δ/√6 for an encoder of step Δ (the difference of two quantisation errors), the current
   sensor's std for i_q, αΔ/(T√3) for a velocity estimate (its error bound read as a uniform
   spread); never below
   :data:`NOISE_FLOOR`;
4. the **consistency statistic**: the normalised residual energy
   J = (1/|C|) Σ_{c∈C} mean(r_c²)/σ_c² over C = the position and current channels present.
   For a model that explains the log up to sensor noise, J <= 1 (≈ 1 from the current noise,
   below 1 from quantisation); the check passes when J <= :data:`CONSISTENCY_THRESHOLD` = 4
   (residual RMS within twice the noise level);
5. the **drift alarm**: the log cut into windows (``window`` seconds); the first window in
   which some channel of C has RMS(r_c) > 2σ_c (the same band) is named, with its channel;
6. the **observer** (9) fed the logged signals (realigned by the sensor latency) and the
   logged v: σ̂2 along the log, what the twin thinks acts on the joint that its model lacks
   *in the voltage channel*. With the shipped gains L acts on the i_q row only, so this σ̂2
   is the filtered residual of the electrical equation (3) — it sees R_s, L_s, ψ, a voltage
   or current offset, an injected σ2, but not a spring or inertia error (the logged
   velocities satisfy that row whatever the mechanics). A second pass feeds the twin's own
   i_q instead (``sigma_hat_twin_current``): its electrical row then carries kt (ω_m - ω̂_m),
   the back-EMF of the rotor-speed mismatch, so mechanical model error shows there.
Layer: studies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.config import Scenario
from twin.errors import ConfigError

__all__ = [
    "CHANNELS",
    "CONSISTENCY_THRESHOLD",
    "NOISE_FLOOR",
    "ReplayResult",
    "initial_state",
    "least_squares_start",
    "noise_levels",
    "replay",
    "start_candidates",
]

#: Log channels compared, with their index in x = [q, q̇, q_m, q̇_m, i_q] and unit.
CHANNELS = {"q": (0, "rad"), "q_dot": (1, "rad/s"), "q_m": (2, "rad"), "q_m_dot": (3, "rad/s"),
            "i_q": (4, "A")}
#: Channels of the consistency statistic and the drift alarm (the velocity estimates' noise
#: is filtered, hence correlated; they are reported, not tested).
CHECKED = ("q", "q_m", "i_q")
#: J above this fails the consistency check: residual RMS beyond twice the noise level.
CONSISTENCY_THRESHOLD = 4.0
#: A window's RMS(r_c) above BAND_SIGMAS·σ_c raises the drift alarm (√4: the same bar).
BAND_SIGMAS = 2.0
#: Smallest noise level per channel: what two double-precision models of the same plant on
#: different integrators still differ by (the reference and MuJoCo engines agree to ~3e-4 rad
#: over 60 s, twin crosscheck; 1e-4 rad keeps an ideal-sensor log strict but not degenerate).
NOISE_FLOOR = {"q": 1e-4, "q_m": 1e-4, "q_dot": 1e-3, "q_m_dot": 1e-3, "i_q": 1e-4}
#: Relative spread of the log's steps accepted as one uniform period (decimal periods are
#: not exact binary sums: t = k·1e-4 written with repr spreads by ~1e-12 relative).
_UNIFORM = 1e-6
#: Windows of the log's start the initial state is fitted over (:func:`start_candidates`):
#: long enough to average the encoders' steps (200-800 rows at 10 kHz), short against the
#: mechanics (resonance near 1.6 Hz); no one length suits every start (measured on cuts of a
#: paper-ah log: 20 ms was best on some, 40 ms on others), so each is a candidate. [s]
START_WINDOWS = (0.02, 0.04, 0.08)
#: Length of the log's start over which the candidates are compared (:func:`initial_state`). [s]
START_HORIZON = 0.2
#: Name of the start fitted through the twin's open loop (:func:`least_squares_start`).
LEAST_SQUARES = "least squares"
#: Most evaluations of the residuals that fit may take (scipy's ``max_nfev``; each
#: finite-difference Jacobian costs five open-loop runs more). Measured: 3-9 on drive logs.
LEAST_SQUARES_MAX_NFEV = 200


def noise_levels(scenario: Scenario, period: float) -> dict[str, float]:
    """σ_c of measured minus predicted for a perfect model (module docstring), per channel."""
    p = scenario.sensors
    out = dict(NOISE_FLOOR)
    if not p.enabled:
        return out
    alpha = -math.expm1(-2.0 * math.pi * p.velocity_cutoff_hz * period)
    for pos, vel, counts in (("q", "q_dot", p.link_counts), ("q_m", "q_m_dot", p.rotor_counts)):
        delta = p.resolution(counts)
        out[pos] = max(out[pos], delta / math.sqrt(6.0))
        # the estimate's error bound αΔ/T (docs/sensors.md) read as a uniform spread; the
        # errors of successive counts are correlated (a slow shaft changes count rarely), so
        # a white-noise model of them would overstate this by ~10x (measured 0.18 rad/s RMS)
        out[vel] = max(out[vel], alpha * delta / period / math.sqrt(3.0))
    out["i_q"] = max(out["i_q"], p.current_noise_std)
    return out


def _period(log) -> float:
    d = np.diff(log.t)
    T = float(log.dt) if log.dt is not None else float(np.median(d))
    spread = float(np.max(np.abs(d - T))) / T
    if spread > _UNIFORM:
        i = int(np.argmax(np.abs(d - T)))
        raise ConfigError(f"log: column 't' must have a uniform period for replay (every step "
                          f"within {_UNIFORM:g} of {T:.6g} s; resample with --resample DT); "
                          f"got a step of {d[i]:.6g} s after row {i + 1} [s]")
    return T


def _normalised_energy(residual: np.ndarray, level: float) -> float:
    """mean(r²) / σ²: one channel's term of the consistency statistic J (module docstring)."""
    return float(np.mean(residual**2)) / level**2


def _floor_bias(sensors, counts: int, y: np.ndarray) -> float:
    """What to add to quantised positions ``y`` for the shaft's mean position: Δ/2 for a
    floor-quantising encoder once ``y`` passes two counts (it reads Δ/2 below a moving shaft
    on average), else 0."""
    if not sensors.enabled or sensors.quantisation != "floor":
        return 0.0
    delta = sensors.resolution(counts)
    return 0.5 * delta if delta and float(np.ptp(y)) >= 2.0 * delta else 0.0


def start_candidates(log, scenario: Scenario, period: float) -> dict[str, list[float]]:
    """Candidates for x̂_0 = x(t_0), the state at the first row's sample; :func:`initial_state`
    keeps the one that explains the log's start best.

    - ``"first row"``: the first row's positions, velocities (0 if not logged) and current
      (minus the sensor's declared offset; 0 if not logged) — right for a log that starts at
      rest, or that holds the exact state (``[sensors]`` off);
    - ``"fit <w> ms"`` for each window w of :data:`START_WINDOWS`: with a latency of L periods
      row k holds the sample of t_k-L, so x(t_0) is read from rows L..: a quadratic
      least-squares fit q(s) = a + b s + c s² of each quantised position over the window,
      s = (k - L) T, gives q(t_0) = a and q̇(t_0) = b (the drive's logged velocity estimates
      lag, carry ±αΔ/T of quantisation and are 0 at its first sample, so a log that starts in
      motion needs this). A floor-quantising encoder reads on average Δ/2 below a moving
      shaft: the fit adds Δ/2 when the window passes two counts or more. Exact positions
      (sensors off or ideal encoders) are the row's; a velocity of the exact state is the
      row's, any other velocity the fit's slope. The current is row L's (the electrical pole
      -R_s/L_s forgets an error in it within ~1 ms).

    ``period`` T [s]. Windows longer than the log are left out.
    """
    sensors = scenario.sensors
    offset = sensors.current_offset if sensors.enabled else 0.0

    def first(name: str) -> float:
        a = getattr(log, name)
        return 0.0 if a is None else float(a[0])

    i_q = first("i_q") - offset if log.i_q is not None else 0.0
    out = {"first row": [first("q"), first("q_dot"), first("q_m"), first("q_m_dot"), i_q]}
    lat = sensors.latency_periods if sensors.enabled else 0
    n = len(log)
    for window in START_WINDOWS:
        m = round(window / period)
        if m < 3 or lat + m > n:
            continue
        s = np.arange(m) * period
        x0 = [0.0] * 5
        for pos, vel, counts in (("q", "q_dot", sensors.link_counts),
                                 ("q_m", "q_m_dot", sensors.rotor_counts)):
            i, j = CHANNELS[pos][0], CHANNELS[vel][0]
            y = np.asarray(getattr(log, pos)[lat:lat + m], dtype=float)
            _, slope, value = np.polyfit(s, y, 2)
            delta = sensors.resolution(counts) if sensors.enabled else 0.0
            if delta:  # quantised positions: the fit's
                x0[i] = float(value + _floor_bias(sensors, counts, y))
            else:
                x0[i] = float(y[0])
            logged_vel = getattr(log, vel)
            exact = logged_vel is not None and not sensors.enabled
            x0[j] = float(logged_vel[lat]) if exact else float(slope)
        if log.i_q is not None:
            x0[4] = float(log.i_q[lat]) - offset
        out[f"fit {window * 1e3:g} ms"] = x0
    return out


def initial_state(log, scenario: Scenario, period: float, *, rco, mco,
                  fast: bool) -> tuple[list[float], str, dict[str, float]]:
    """x̂_0 for the open-loop twin: of :func:`start_candidates` and their refinement by
    :func:`least_squares_start`, the one whose open-loop run over the log's first
    :data:`START_HORIZON` has the least consistency statistic J (module docstring) there;
    returns it, its name and every candidate's J.

    ``rco``, ``mco`` the twin's step and sensor coefficients (``mco`` None without sensors),
    ``fast`` compiled passes. A velocity error δ shows as a position error δ·t, a count of
    Δ = 1.5e-3 rad within 0.2 s for δ ≈ 0.01 rad/s, which is what selects between them.
    Every candidate is judged by that same score, so the refinement is kept only where it
    explains the start better.
    """
    from twin.sim.replay import run_open_loop

    m = min(len(log), max(2, round(START_HORIZON / period)))
    levels = noise_levels(scenario, period)
    checked = [c for c in CHECKED if getattr(log, c) is not None]

    def score(x0) -> float:
        _, y_hat = run_open_loop(log.v[:m], x0, rco, mco, fast=fast)
        return float(np.mean([
            _normalised_energy(getattr(log, c)[:m] - y_hat[:, CHANNELS[c][0]], levels[c])
            for c in checked]))

    candidates = start_candidates(log, scenario, period)
    scores = {name: score(x0) for name, x0 in candidates.items()}
    best = min(scores, key=lambda k: (scores[k], k != "first row"))
    refined = least_squares_start(log, scenario, period, candidates[best], rco=rco, fast=fast)
    if refined is not None:
        candidates[LEAST_SQUARES], scores[LEAST_SQUARES] = refined, score(refined)
        best = min(scores, key=lambda k: (scores[k], k != "first row"))
    return candidates[best], best, scores


def least_squares_start(log, scenario: Scenario, period: float, guess, *, rco,
                        fast: bool) -> list[float] | None:
    """x̂_0 fitted through the twin's own open loop: the state at the first sample whose
    open-loop run best explains the log's first :data:`START_HORIZON`, in least squares
    (scipy's ``least_squares`` from ``guess``); None where the log is too short or the fit
    fails.

    The residuals are those of J's channels (q, q_m, i_q, as logged), each over its noise
    level, against the twin's *unquantised* state: with a latency of L periods row k + L
    holds the sample of t_k; a floor-quantising encoder reads Δ/2 below the shaft on average
    once it moves (added back, :func:`_floor_bias`, as in :func:`start_candidates`); the
    current sensor's declared offset is taken off. The open loop is the reference engine's
    exact-ZOH step of the plant (4) on the logged v. The model is nearly linear in x̂_0 over
    0.2 s: the fit takes 3-9 of scipy's iterations, 24-60 open-loop runs of the horizon with
    the finite-difference Jacobians (measured: ~0.02 s compiled, 0.4-0.8 s on the Python
    path).

    A log shorter than twice the horizon gets no such fit (None): most of the rows J then
    scores would be the rows the five numbers were fitted to, and a wrong plant could pass
    (a 30 % stiffer spring did, on logs of 20-200 rows).

    This is what a start in strong acceleration needs: paper-ah as shipped releases a 5 rad
    spring deflection at t = 0, and a parabola through the first 20 ms of encoder counts
    missed the velocities by 0.04-0.16 rad/s (J 91 over a 10 s log at 10 kHz); this fit
    finds them within 1e-3 rad/s (J 0.35).
    """
    from scipy.optimize import least_squares

    from twin.sim.replay import run_open_loop

    sensors = scenario.sensors
    lat = sensors.latency_periods if sensors.enabled else 0
    m = round(START_HORIZON / period)
    checked = [c for c in CHECKED if getattr(log, c) is not None]
    if m < 3 or len(log) < lat + 2 * m or not checked:
        return None
    levels = noise_levels(scenario, period)
    rows = {c: np.asarray(getattr(log, c)[lat:lat + m], dtype=float) for c in checked}
    shift = {"i_q": -sensors.current_offset if sensors.enabled else 0.0}
    for pos, counts in (("q", sensors.link_counts), ("q_m", sensors.rotor_counts)):
        if pos in rows:
            shift[pos] = _floor_bias(sensors, counts, rows[pos])
    targets = [(CHANNELS[c][0], (rows[c] + shift[c]) / levels[c], levels[c]) for c in checked]
    v = log.v[:m]

    def residuals(x0: np.ndarray) -> np.ndarray:
        x_hat, _ = run_open_loop(v, x0, rco, None, fast=fast)
        return np.concatenate([y - x_hat[:, i] / level for i, y, level in targets])

    try:
        fit = least_squares(residuals, np.asarray(guess, dtype=float), x_scale="jac",
                            max_nfev=LEAST_SQUARES_MAX_NFEV)
    except (ValueError, OverflowError):  # not finite at the guess (a diverging open loop)
        return None
    if not np.all(np.isfinite(fit.x)):
        return None
    return [float(a) for a in fit.x]


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ReplayResult:
    """What :func:`replay` found; arrays shaped (n,) or (n, 5).

    Attributes
    ----------
    t
        Log time. [s]
    measured
        Logged [q, q̇, q_m, q̇_m, i_q] (NaN columns where not logged).
    predicted
        The twin's predicted measurement ŷ (open loop).
    state
        The open-loop twin's state x̂.
    sigma_hat
        σ̂2 of the observer (9) fed the log. [V]
    sigma_hat_twin_current
        σ̂2 of the same observer fed the log but the twin's i_q (module docstring). [V]
    v
        Logged voltage. [V]
    channels
        Per channel present: max_abs, rms, nrmse, noise_level, normalised_energy.
    statistic, threshold, consistent
        J, its bar and J <= bar (module docstring).
    alarm
        The first window out of band (start, end [s], channel, rms, band), or None.
    windows
        Per window: start, end and each checked channel's RMS / σ_c.
    info
        Period, rows, what fed the observer, timing.
    """

    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    state: np.ndarray
    sigma_hat: np.ndarray
    sigma_hat_twin_current: np.ndarray
    v: np.ndarray
    channels: dict[str, dict[str, float]]
    statistic: float
    threshold: float
    consistent: bool
    alarm: dict[str, Any] | None
    windows: list[dict[str, Any]]
    info: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The content of ``replay.json``."""
        def stats(s: np.ndarray) -> dict[str, float]:
            half = s[s.size // 2:]
            return {"max_abs": float(np.max(np.abs(s))), "rms": float(np.sqrt(np.mean(s**2))),
                    "rms_second_half": float(np.sqrt(np.mean(half**2))),
                    "mean_second_half": float(np.mean(half))}

        return {
            "format": "twin-replay", "version": 1,
            "channels": self.channels,
            "consistency": {
                "statistic": "normalised residual energy J = mean over channels "
                             f"{', '.join(c for c in CHECKED if c in self.channels)} of "
                             "mean(r²)/σ²",
                "value": self.statistic, "threshold": self.threshold,
                "consistent": self.consistent},
            "drift_alarm": self.alarm,
            "band": f"RMS(r) <= {BAND_SIGMAS:g}·σ per window",
            "sigma_hat": stats(self.sigma_hat),
            "sigma_hat_twin_current": stats(self.sigma_hat_twin_current),
            "windows": self.windows,
            **self.info,
        }


def replay(log, scenario: Scenario, *, gains=None, window: float = 1.0,
           fast: bool | None = None) -> ReplayResult:
    """Run the twin of ``scenario`` beside ``log`` (module docstring).

    Parameters
    ----------
    log
        A :class:`twin.io.logs.Log` at a uniform period.
    scenario
        The twin: plant (the analytic model; friction only MuJoCo models is refused), sensors
        (how the log was measured), gains and observer options (for (9)).
    gains
        Default: the scenario's, re-verified on its plant.
    window
        Length of the drift alarm's windows. [s]
    fast
        Compiled passes (numba); default when installed.

    Raises
    ------
    ConfigError
        Non-uniform log period, a window that is not positive, a plant the model cannot hold.
    """
    import time

    from twin.control.controller import dobc_coefficients
    from twin.control.gains import resolve_gains
    from twin.plant.engines.reference import reference_step_coefficients
    from twin.plant.model import make_plant
    from twin.plant.sensors import measure_coefficients
    from twin.sim.fast import numba_available
    from twin.sim.replay import run_log_observer, run_open_loop

    if isinstance(window, bool) or not isinstance(window, int | float) \
            or not math.isfinite(window) or window <= 0:
        raise ConfigError(f"window must be a positive number; got {window!r} [s]")
    if fast is None:
        fast = numba_available()
    T = _period(log)
    plant = make_plant(scenario.plant)
    rco = reference_step_coefficients(plant, T)
    sensors = scenario.sensors
    mco = measure_coefficients(sensors, T) if sensors.enabled else None
    start = time.perf_counter()
    x0, start_name, start_scores = initial_state(log, scenario, T, rco=rco, mco=mco, fast=fast)
    state, predicted = run_open_loop(log.v, x0, rco, mco, fast=fast)
    t_open = time.perf_counter() - start
    n = len(log)
    measured = np.full((n, 5), np.nan)
    present = [c for c in CHANNELS if getattr(log, c) is not None]
    for c in present:
        measured[:, CHANNELS[c][0]] = getattr(log, c)
    # the observer: logged signals realigned by the latency (row k holds the sample of
    # t_{k-L}); channels not logged come from the open-loop twin
    lat = sensors.latency_periods if sensors.enabled else 0
    y_obs = np.where(np.isnan(measured), state, measured)
    if sensors.enabled and log.i_q is not None:
        y_obs[:, 4] = measured[:, 4] - sensors.current_offset
    if lat:
        y_obs = np.vstack([y_obs[lat:], np.repeat(y_obs[-1:], lat, axis=0)])
    if gains is None:
        # the observer runs open loop here: no closed-loop certificate (16) is needed, only
        # stable observer error dynamics, checked below
        gains = resolve_gains(scenario.controller.gains, scenario.disturbance.name)
    co = dobc_coefficients(plant, gains, scenario.controller.observer, scenario.reference, T)
    _check_observer(co, gains)
    start = time.perf_counter()
    # and, in the same pass, the observer fed the twin's own current: its i_q row then holds
    # the back-EMF of the rotor-speed mismatch, kt (ω_m - ω̂_m), so mechanical model error
    # shows in σ̂2 too
    sigma_hat, sigma_twin = run_log_observer(log.v, y_obs, state[:, 4], co,
                                             gains.design_model.order, fast=fast)
    t_obs = time.perf_counter() - start
    levels = noise_levels(scenario, T)
    channels: dict[str, dict[str, float]] = {}
    residual = measured - predicted
    for c in present:
        i = CHANNELS[c][0]
        r = residual[:, i]
        y = measured[:, i]
        rms = float(np.sqrt(np.mean(r**2)))
        span = float(np.max(y) - np.min(y))
        channels[c] = {"unit": CHANNELS[c][1], "max_abs": float(np.max(np.abs(r))), "rms": rms,
                       "nrmse": rms / span if span > 0 else math.inf,
                       "noise_level": levels[c],
                       "normalised_energy": _normalised_energy(r, levels[c])}
    checked = [c for c in CHECKED if c in channels]
    J = float(np.mean([channels[c]["normalised_energy"] for c in checked]))
    windows, alarm = _windows(log.t, residual, checked, levels, window)
    info = {"rows": n, "period": T, "duration": float(log.t[-1] - log.t[0]),
            "initial_state": x0, "initial_state_from": start_name,
            "initial_state_scores": start_scores, "sensors": sensors.enabled,
            "latency_periods": lat,
            "observer_inputs": {c: ("log" if c in present else "twin") for c in CHANNELS},
            "path": "compiled" if fast else "python",
            "wall_open_loop_s": t_open, "wall_observer_s": t_obs,
            "window": float(window), "plant": scenario.plant.variant,
            "gains": gains.name, "source": dict(log.source)}
    return ReplayResult(t=log.t, measured=measured, predicted=predicted, state=state,
                        sigma_hat=sigma_hat, sigma_hat_twin_current=sigma_twin, v=log.v,
                        channels=channels, statistic=J,
                        threshold=CONSISTENCY_THRESHOLD,
                        consistent=bool(J <= CONSISTENCY_THRESHOLD),
                        alarm=alarm, windows=windows, info=info)


def _check_observer(co, gains) -> None:
    """The observer's error dynamics ε̂' = (M1 + L B* M2) ε̂ must be stable on this plant."""
    eig = np.linalg.eigvals(np.asarray(co.Fo, dtype=float))
    if eig.size and float(np.max(eig.real)) >= 0.0:
        raise ConfigError(f"gains {gains.name!r} must give a stable observer (9) on the twin's "
                          "plant (eigenvalues of M1 + L B* M2 in the left half-plane); got "
                          f"max real part {float(np.max(eig.real)):.4g} [1/s]")


def _windows(t, residual, checked, levels, window) -> tuple[list[dict[str, Any]], dict | None]:
    edges = np.arange(t[0], t[-1] + window, window)
    idx = np.searchsorted(t, edges)
    out: list[dict[str, Any]] = []
    alarm = None
    for a, b, t0 in zip(idx[:-1], idx[1:], edges[:-1], strict=True):
        if b <= a:
            continue
        row: dict[str, Any] = {"start": float(t0), "end": float(min(t0 + window, t[-1]))}
        for c in checked:
            i = CHANNELS[c][0]
            rms = float(np.sqrt(np.mean(residual[a:b, i] ** 2)))
            row[c] = rms / levels[c]
            if alarm is None and rms > BAND_SIGMAS * levels[c]:
                alarm = {"start": row["start"], "end": row["end"], "channel": c, "rms": rms,
                         "band": BAND_SIGMAS * levels[c], "unit": CHANNELS[c][1]}
        out.append(row)
    return out, alarm
