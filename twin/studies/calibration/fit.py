"""Grey-box output-error calibration of the plant from logs: :func:`calibrate`.

Source: Zhou, Lin, Yi, IEEE Access, eq. (1)-(4) (the model of
:mod:`twin.studies.calibration.parameters`).

The plant is simulated open loop on each log's measured voltage (exact ZOH, the reference
engine's step, :mod:`.predictor`) and the parameters minimise

    Σ_logs Σ_k Σ_c ((y_c,k - ŷ_c,k(θ) - o_c) / σ_c)²,    c ∈ {q, q_m, i_q (where logged)},

with o_c a constant offset per channel (a nuisance parameter: encoder homing, the mean
-Δ/2 of a flooring encoder, a current-sensor offset) and σ_c the channel's residual RMS
(re-estimated after each stage, so that the weights are the inverse noise levels; see below).
scipy's ``least_squares`` (trust-region reflective) runs on the scaled vector of
:class:`.parameters.Scaling`; each Jacobian is one batch of forward-difference runs (one per
parameter, step :data:`FD_STEP` in z; the offsets' columns are exact).

Robust start (documented initialisation)
    1. the equation-error fit of :mod:`.initial` (linear least squares);
    2. a continuation over the horizon: the first :data:`FIRST_HORIZON` s of every log, then
       ×:data:`HORIZON_GROWTH` until the whole log, each stage starting from the last one's
       optimum (an output-error cost over a long horizon has local minima where the
       resonance's phase slips by whole periods; a short horizon has none nearby);
    3. if that fails (not converged, or the fit's NRMSE of q is above :data:`MAX_FIT_NRMSE`),
       the same from the start values, then from ``restarts`` random starts drawn with
       ``seed`` (each free parameter ×e^U, U ~ uniform(-0.4, 0.4)); the best converged fit
       wins. None converged: :class:`twin.errors.CalibrationError` (exit 3) with the reason.

BLAS runs on one thread during a calibration (threadpoolctl, when installed: ``twin[calibrate]``):
the matrices are tall and thin (N × p, p ~ 10), where OpenBLAS's threads cost more than they
give; measured on a loaded 2-core machine, a 3 s log took 17 s with its default threads and
6.4 s with one.

Initial states: x(0) from the first sample of each log (q, q_m, i_q; the velocities from
``q_dot``, ``q_m_dot`` if logged, else 0): an identification log should start at rest.
Layer: studies (6).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from twin.config import PlantParams
from twin.errors import CalibrationError, ConfigError
from twin.io.logs import Log
from twin.studies.calibration.initial import equation_error_start
from twin.studies.calibration.parameters import (
    FRICTION,
    PHYSICAL,
    ModelParams,
    Scaling,
    from_plant,
    make_scaling,
    to_plant,
)
from twin.studies.calibration.predictor import predict_batch
from twin.studies.calibration.uncertainty import N_BLOCKS, RSE_MAX, Uncertainty, uncertainty

__all__ = [
    "CHANNELS",
    "CalibrationResult",
    "LogData",
    "calibrate",
    "estimate_latency",
    "log_data",
    "nrmse",
]

CHANNELS = ("q", "q_m", "i_q")
#: Forward-difference step in z (ln θ for the physical parameters): the predictor is smooth to
#: round-off (1e-16), so the truncation error ~1e-6 dominates and is far below the noise.
FD_STEP = 1e-6
#: First horizon of the continuation. [s]
FIRST_HORIZON = 2.0
#: Growth of the horizon per stage.
HORIZON_GROWTH = 3.0
#: A fit whose NRMSE of q on its own logs is above this is a local minimum, not a fit.
MAX_FIT_NRMSE = 0.2
#: Time steps must be uniform to this fraction of dt (the ZOH step is one matrix).
DT_TOLERANCE = 1e-3


@dataclass(frozen=True, slots=True, kw_only=True)
class LogData:
    """A log ready for the predictor.

    Attributes
    ----------
    name
        Label (the file name).
    dt
        Sample period. [s]
    v : (n,)
        Applied voltage. [V]
    y : (n, 3)
        Measured q, q_m [rad], i_q [A] (NaN column when not logged).
    x0 : (5,)
        Initial state.
    latency
        Measurement latency in samples.
    """

    name: str
    dt: float
    t: np.ndarray
    v: np.ndarray
    y: np.ndarray
    x0: np.ndarray
    latency: int

    @property
    def has_current(self) -> bool:
        return bool(np.isfinite(self.y[0, 2]))

    def head(self, n: int) -> LogData:
        """The first ``n`` samples."""
        return LogData(name=self.name, dt=self.dt, t=self.t[:n], v=self.v[:n], y=self.y[:n],
                       x0=self.x0, latency=self.latency)


#: Largest latency :func:`estimate_latency` considers. [samples]
MAX_LATENCY = 5


def estimate_latency(v: np.ndarray, i_q: np.ndarray) -> int:
    """The measurement latency of a log from its voltage and current [samples].

    A voltage step at sample k moves the true current from sample k + 1 on (the ZOH step), so
    the measured one from k + 1 + L: L is the lag l - 1 of the largest |correlation| between
    the voltage increments Δv_k and the current increments Δi_k+l, l = 1..MAX_LATENCY + 1.
    The current's increments are dominated by its response to Δv within the electrical time
    constant (a few samples at 10 kHz), so the peak is sharp.
    """
    dv, di = np.diff(v), np.diff(i_q)
    n = dv.size
    best, lag = -1.0, 1
    for lg in range(1, MAX_LATENCY + 2):
        if lg >= n:
            break
        c = abs(float(dv[: n - lg] @ di[lg:]))
        if c > best:
            best, lag = c, lg
    return lag - 1


def log_data(log: Log, name: str, *, latency: int | None = None) -> LogData:
    """Check a :class:`Log` for calibration and prepare it.

    ``latency`` [samples] default: the log's ``source["sensors"]["latency_periods"]`` if the
    producer declared it, else :func:`estimate_latency` when i_q is logged, else 0.
    """
    d = np.diff(log.t)
    dt = float(np.median(d))
    dev = float(np.max(np.abs(d - dt)))
    if dev > DT_TOLERANCE * dt:
        raise ConfigError(f"{name}: time steps must be uniform within {DT_TOLERANCE:g}·dt for "
                          f"calibration (one exact ZOH step); got steps from {d.min():.6g} to "
                          f"{d.max():.6g} s (resample it: --resample DT)")
    if latency is None:
        sensors = log.source.get("sensors") if isinstance(log.source, dict) else None
        if isinstance(sensors, dict) and "latency_periods" in sensors:
            latency = sensors["latency_periods"]
        elif log.i_q is not None:
            latency = estimate_latency(log.v, log.i_q)
        else:
            latency = 0
    if isinstance(latency, bool) or not isinstance(latency, int) or latency < 0:
        raise ConfigError(f"{name}: latency must be an integer >= 0 [samples]; got {latency!r}")
    i = log.i_q if log.i_q is not None else np.full(len(log), np.nan)
    y = np.column_stack([log.q, log.q_m, i])
    x0 = np.array([log.q[0], 0.0 if log.q_dot is None else log.q_dot[0], log.q_m[0],
                   0.0 if log.q_m_dot is None else log.q_m_dot[0],
                   0.0 if log.i_q is None else log.i_q[0]])
    y.setflags(write=False)
    return LogData(name=name, dt=dt, t=np.asarray(log.t), v=np.asarray(log.v), y=y, x0=x0,
                   latency=int(latency))


def nrmse(y: np.ndarray, y_hat: np.ndarray) -> float:
    """||y - ŷ|| / ||y - mean(y)||; fit % = 100 (1 - NRMSE). [-]"""
    den = float(np.linalg.norm(y - y.mean()))
    return float(np.linalg.norm(y - y_hat)) / den if den > 0 else math.inf


@dataclass(frozen=True, slots=True, kw_only=True)
class CalibrationResult:
    """What :func:`calibrate` found.

    Attributes
    ----------
    start, initial, fitted
        Start values, the equation-error estimate, the optimum.
    plant
        ``start_plant`` with the fitted values (:func:`.parameters.to_plant`).
    free, fixed
        Names of the free and fixed parameters.
    values, std_errors
        Fitted value and standard error of each free parameter. [its unit]
    identified, reasons
        Per free parameter: identified or not, and why not.
    combinations
        Unidentified combinations (texts).
    correlation
        Correlation matrix of the free parameters (order of ``free``).
    offsets, offset_errors
        Channel offsets o_c and their standard errors. [rad, rad, A]
    sigma
        Channel weights σ_c (residual RMS). [rad, rad, A]
    cost
        ½ Σ r² at the optimum (weighted residuals).
    iterations
        Jacobian evaluations (trust-region iterations), summed over the stages.
    evaluations
        Residual evaluations, summed.
    stages
        Per stage: horizon, cost, iterations, status.
    nrmse
        Per log and channel, on the fitted data.
    singular_values, condition
        Of the scaled Jacobian of the physical parameters (:mod:`.uncertainty`).
    latency
        Per log, the measurement latency used. [samples]
    logs
        Names of the fitted logs.
    notes
        The initialisation's and the restarts' notes.
    wall_time
        Seconds. [s]
    uncertainty
        The full :class:`.uncertainty.Uncertainty` (z coordinates).
    """

    start: ModelParams
    initial: ModelParams
    fitted: ModelParams
    plant: PlantParams
    free: tuple[str, ...]
    fixed: tuple[str, ...]
    values: dict[str, float]
    std_errors: dict[str, float]
    identified: dict[str, bool]
    reasons: dict[str, str]
    combinations: tuple[str, ...]
    correlation: np.ndarray
    offsets: dict[str, float]
    offset_errors: dict[str, float]
    sigma: dict[str, float]
    cost: float
    iterations: int
    evaluations: int
    stages: tuple[dict[str, Any], ...]
    nrmse: dict[str, dict[str, float]]
    singular_values: np.ndarray
    condition: float
    latency: dict[str, int]
    logs: tuple[str, ...]
    notes: tuple[str, ...]
    wall_time: float
    uncertainty: Uncertainty = field(repr=False)


class _Problem:
    """Residuals and Jacobian over a set of logs (at a horizon), in z."""

    def __init__(self, logs: Sequence[LogData], scaling: Scaling, pole_pairs: int,
                 channels: Sequence[int], sigma: np.ndarray, offsets: bool,
                 progress: Callable[[str], None] | None, label: str, compiled: bool | None):
        self.logs, self.scaling, self.pole_pairs = logs, scaling, pole_pairs
        self.channels = list(channels)
        self.sigma = sigma
        self.n_phys = len(scaling.free)
        self.n_off = len(self.channels) if offsets else 0
        self.progress, self.label, self.compiled = progress, label, compiled
        self.iterations = 0
        self.evaluations = 0
        self._cache: tuple[bytes, list[np.ndarray]] | None = None
        # rows: per log, per used channel present in that log
        self.masks = [[c for c in self.channels if np.isfinite(d.y[0, c])] for d in logs]

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return z[: self.n_phys], z[self.n_phys:]

    def _predict(self, sets: list[ModelParams]) -> list[np.ndarray]:
        return [predict_batch(sets, pole_pairs=self.pole_pairs, dt=d.dt, v=d.v, x0=d.x0,
                              latency=d.latency, compiled=self.compiled) for d in self.logs]

    def _residual(self, preds: list[np.ndarray], b: int, zo: np.ndarray) -> np.ndarray:
        parts = []
        for d, P, used in zip(self.logs, preds, self.masks, strict=True):
            for c in used:
                o = zo[self.channels.index(c)] * self.sigma[c] if self.n_off else 0.0
                parts.append((d.y[:, c] - P[b, :, c] - o) / self.sigma[c])
        return np.concatenate(parts)

    def base(self, z: np.ndarray) -> list[np.ndarray]:
        key = np.asarray(z[: self.n_phys]).tobytes()
        if self._cache is None or self._cache[0] != key:
            zp, _ = self.split(z)
            self._cache = (key, self._predict([self.scaling.to_params(zp)]))
        return self._cache[1]

    def fun(self, z: np.ndarray) -> np.ndarray:
        self.evaluations += 1
        r = self._residual(self.base(z), 0, self.split(z)[1])
        if not np.all(np.isfinite(r)):
            return np.full(r.size, 1e6)  # a diverged trial: a huge cost, the step shrinks
        return r

    def jac(self, z: np.ndarray) -> np.ndarray:
        zp, zo = self.split(z)
        base = self._residual(self.base(z), 0, zo)
        J = np.empty((base.size, self.n_phys + self.n_off))
        if self.n_phys:
            sets = []
            for j in range(self.n_phys):
                zj = zp.copy()
                zj[j] += FD_STEP
                sets.append(self.scaling.to_params(zj))
            preds = self._predict(sets)
            for j in range(self.n_phys):
                J[:, j] = (self._residual(preds, j, zo) - base) / FD_STEP
        for k, c in enumerate(self.channels[: self.n_off]):
            J[:, self.n_phys + k] = -self._offset_column(c)  # r = (y - ŷ)/σ - z_o: exact
        J[~np.isfinite(J)] = 0.0
        self.iterations += 1
        if self.progress is not None:
            self.progress(f"{self.label} iteration {self.iterations}: cost "
                          f"{0.5 * float(base @ base):.6g}")
        return J

    def _offset_column(self, c: int) -> np.ndarray:
        parts = []
        for d, used in zip(self.logs, self.masks, strict=True):
            for cc in used:
                parts.append(np.full(d.v.size, 1.0 if cc == c else 0.0))
        return np.concatenate(parts)

    def blocks(self) -> np.ndarray:
        parts = []
        base = 0
        for d, used in zip(self.logs, self.masks, strict=True):
            b = base + (np.arange(d.v.size) * N_BLOCKS) // d.v.size
            parts.extend(b for _ in used)
            base += N_BLOCKS
        return np.concatenate(parts)

    def channel_rms(self, z: np.ndarray) -> np.ndarray:
        """Unweighted residual RMS per channel (NaN for unused ones)."""
        preds = self.base(z)
        zo = self.split(z)[1]
        out = np.full(3, np.nan)
        for c in self.channels:
            sq, n = 0.0, 0
            for d, P, used in zip(self.logs, preds, self.masks, strict=True):
                if c in used:
                    o = zo[self.channels.index(c)] * self.sigma[c] if self.n_off else 0.0
                    e = d.y[:, c] - P[0, :, c] - o
                    sq += float(e @ e)
                    n += e.size
            out[c] = math.sqrt(sq / n) if n else np.nan
        return out


def _horizons(duration: float) -> list[float]:
    h = [min(FIRST_HORIZON, duration)]
    while h[-1] < duration:
        h.append(min(h[-1] * HORIZON_GROWTH, duration))
    return h


def _one_blas_thread():
    """``threadpoolctl.threadpool_limits(1, "blas")`` if threadpoolctl is installed."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def calibrate(logs: Sequence[LogData], start_plant: PlantParams, **kwargs) -> CalibrationResult:
    """Fit the plant to the logs (module docstring); see :func:`_calibrate` for the arguments.

    Raises
    ------
    CalibrationError
        No start converged (exit 3); the message says why.
    """
    with _one_blas_thread():
        return _calibrate(logs, start_plant, **kwargs)


def _calibrate(logs: Sequence[LogData], start_plant: PlantParams, *,
              free: Sequence[str] | None = None, friction: Sequence[str] = (),
              offsets: bool = True, seed: int = 0, restarts: int = 2,
              max_iterations: int = 100, rse_max: float = RSE_MAX,
              progress: Callable[[str], None] | None = None,
              compiled: bool | None = None, start: ModelParams | None = None
              ) -> CalibrationResult:
    """The body of :func:`calibrate`.

    Parameters
    ----------
    logs
        Prepared logs (:func:`log_data`), fitted together.
    start_plant
        The start plant (physical variant); fixed parameters keep its values.
    free
        Free physical parameters (default: all of K, F, H, J, R_s, L_s, psi and mgl when
        gravity is on).
    friction
        ``"link"`` and/or ``"rotor"``: fit a Coulomb friction on that joint (start from the
        equation-error estimate).
    offsets
        Fit the channel offsets o_c.
    seed, restarts
        Random restarts after the documented ones fail (module docstring).
    max_iterations
        Trust-region iterations allowed per stage.
    rse_max
        Identifiability threshold (:mod:`.uncertainty`).
    progress
        Called with one line per iteration.
    compiled
        Use the numba predictor (default: when numba is installed).
    start
        Start values overriding ``start_plant``'s (e.g. the frictions).

    Raises
    ------
    CalibrationError
        No start converged (exit 3); the message says why.
    """
    t0 = time.perf_counter()
    if not logs:
        raise ConfigError("calibrate must have at least one log; got none")
    base = start if start is not None else from_plant(start_plant)
    if free is None:
        free = [n for n in PHYSICAL if n != "mgl" or base.mgl > 0.0]
    for j in friction:
        if j not in ("link", "rotor"):
            raise ConfigError(f"--friction must name link and/or rotor; got {j!r}")
    names = [*free, *(f"Fc_{j}" for j in ("link", "rotor") if j in friction)]
    scaling = make_scaling(base, names, start_plant.stall_torque)
    pole_pairs = start_plant.pole_pairs
    channels = [c for c in range(3) if any(np.isfinite(d.y[0, c]) for d in logs)]
    notes: list[str] = []
    initial, init_notes = equation_error_start(logs, base, names, pole_pairs=pole_pairs)
    notes += init_notes
    tau_ref = scaling.friction_ref
    # frictions start at their estimate, at least 1 % of tau_ref (off the bound)
    initial = initial._replace(**{n: max(getattr(initial, n), 0.01 * tau_ref)
                                  for n in names if n in FRICTION})
    starts: list[tuple[str, ModelParams]] = [("equation-error", initial), ("start", base)]
    rng = np.random.default_rng(seed)
    for k in range(restarts):
        u = rng.uniform(-0.4, 0.4, len(names))
        values = base._asdict()
        for n, uj in zip(names, u, strict=True):
            values[n] = values[n] * math.exp(uj) if n in PHYSICAL else tau_ref * math.exp(uj)
        starts.append((f"random {k + 1} (seed {seed})", ModelParams(**values)))

    duration = max(d.t[-1] - d.t[0] + d.dt for d in logs)  # the last stage: every log whole
    best = None
    failures = []
    for label, s in starts:
        try:
            attempt = _fit_from(logs, scaling, s, pole_pairs, channels, offsets,
                                max_iterations, duration, progress, label, compiled)
        except CalibrationError as e:
            failures.append(f"{label}: {e}")
            notes.append(f"start {label} failed: {e}")
            continue
        fit_q = max(attempt["nrmse"][d.name]["q"] for d in logs)
        if fit_q > MAX_FIT_NRMSE:
            failures.append(f"{label}: converged to a poor fit (NRMSE of q {fit_q:.3g} > "
                            f"{MAX_FIT_NRMSE:g}, a local minimum)")
            notes.append(failures[-1])
            continue
        best = attempt
        break
    if best is None:
        raise CalibrationError("calibration must converge from one of the starts; got: "
                               + "; ".join(failures), status="not converged")

    prob, z, sigma = best["problem"], best["z"], best["sigma"]
    J = prob.jac(z)
    r = prob.fun(z)
    fitted = scaling.to_params(z[: len(names)])
    rel_scale = [1.0 if n in PHYSICAL else max(abs(getattr(fitted, n)) / tau_ref, 1.0)
                 for n in names]
    unc = uncertainty(J, r, prob.blocks(), n_physical=len(names), names=names,
                      relative_scale=rel_scale, rse_max=rse_max)
    values = {n: float(getattr(fitted, n)) for n in names}
    se = {n: float(scaling.value_scale(n, values[n]) * unc.se[j]) for j, n in enumerate(names)}
    ch_names = [CHANNELS[c] for c in channels]
    off = {}
    off_se = {}
    if offsets:
        for k, c in enumerate(channels):
            off[CHANNELS[c]] = float(z[len(names) + k] * sigma[c])
            off_se[CHANNELS[c]] = float(unc.se[len(names) + k] * sigma[c])
    all_names = (*PHYSICAL, *FRICTION)
    return CalibrationResult(
        start=base, initial=initial, fitted=fitted, plant=to_plant(fitted, start_plant),
        free=tuple(names), fixed=tuple(n for n in all_names if n not in names),
        values=values, std_errors=se,
        identified={n: unc.identified[j] for j, n in enumerate(names)},
        reasons={n: unc.reasons[j] for j, n in enumerate(names)},
        combinations=unc.combinations, correlation=unc.correlation[: len(names), : len(names)],
        offsets=off, offset_errors=off_se,
        sigma={CHANNELS[c]: float(sigma[c]) for c in channels},
        cost=0.5 * float(r @ r), iterations=best["iterations"], evaluations=best["evaluations"],
        stages=tuple(best["stages"]), nrmse=best["nrmse"],
        singular_values=unc.singular_values, condition=unc.condition,
        latency={d.name: d.latency for d in logs}, logs=tuple(d.name for d in logs),
        notes=(*notes, f"channels fitted: {', '.join(ch_names)}"),
        wall_time=time.perf_counter() - t0, uncertainty=unc)


def _fit_from(logs, scaling, s, pole_pairs, channels, offsets, max_iterations, duration,
              progress, label, compiled) -> dict[str, Any]:
    """The continuation of the module docstring from the parameter set ``s``."""
    z_phys = np.array(scaling.to_z(s))
    lo, hi = scaling.bounds()
    z_phys = np.clip(z_phys, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
    spread = np.ones(3)
    for c in channels:
        spread[c] = float(np.std(np.concatenate([d.y[:, c] for d in logs
                                                 if np.isfinite(d.y[0, c])])))
    sigma = np.where(np.isfinite(spread) & (spread > 0), 0.01 * spread, 1.0)
    n_off = len(channels) if offsets else 0
    z = np.concatenate([z_phys, np.zeros(n_off)])
    lo_all = np.concatenate([lo, np.full(n_off, -np.inf)])
    hi_all = np.concatenate([hi, np.full(n_off, np.inf)])
    stages = []
    iterations = evaluations = 0
    horizons = _horizons(duration)
    prob = None
    final_passes = 0
    h_index = 0
    while h_index < len(horizons):
        h = horizons[h_index]
        sub = [d.head(min(d.v.size, round(h / d.dt))) for d in logs]
        tag = f"calibrate [{label}] stage {len(stages) + 1} ({h:g} s)"
        prob = _Problem(sub, scaling, pole_pairs, channels, sigma.copy(), offsets, progress,
                        tag, compiled)
        res = least_squares(prob.fun, z, jac=prob.jac, bounds=(lo_all, hi_all), method="trf",
                            x_scale=1.0, ftol=1e-10, xtol=1e-10, gtol=1e-10,
                            max_nfev=max_iterations)
        iterations += prob.iterations
        evaluations += prob.evaluations
        stages.append({"start": label, "horizon_s": float(h), "cost": float(res.cost),
                       "iterations": prob.iterations, "evaluations": prob.evaluations,
                       "status": int(res.status), "message": str(res.message)})
        if res.status <= 0:
            raise CalibrationError(f"stage {len(stages)} ({h:g} s of log) did not converge "
                                   f"in {max_iterations} evaluations ({res.message})",
                                   status="not converged")
        z = res.x
        # re-weight: σ_c = residual RMS (weights = inverse noise level); the offsets in z
        # are in units of σ_c, so rescale them with it
        rms = prob.channel_rms(z)
        new = sigma.copy()
        for c in channels:
            new[c] = max(rms[c], 1e-12 * max(spread[c], 1e-300))
        if n_off:
            z = z.copy()
            for k, c in enumerate(channels):
                z[len(scaling.free) + k] *= sigma[c] / new[c]
        change = max(abs(math.log(new[c] / sigma[c])) for c in channels)
        sigma = new
        if h_index == len(horizons) - 1:
            final_passes += 1
            if change > math.log(1.1) and final_passes < 4:
                continue  # the weights moved: refit the whole horizon with the new ones
        h_index += 1
    prob = _Problem(logs, scaling, pole_pairs, channels, sigma, offsets, progress,
                    f"calibrate [{label}] final", compiled)
    fit = {}
    preds = prob.base(z)
    zo = prob.split(z)[1]
    for d, P, used in zip(logs, preds, prob.masks, strict=True):
        fit[d.name] = {}
        for c in used:
            o = zo[channels.index(c)] * sigma[c] if n_off else 0.0
            fit[d.name][CHANNELS[c]] = nrmse(d.y[:, c], P[0, :, c] + o)
    return {"problem": prob, "z": z, "sigma": sigma, "stages": stages,
            "iterations": iterations, "evaluations": evaluations, "nrmse": fit}
