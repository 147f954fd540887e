"""The documented start of a calibration: a linear least-squares (equation-error) fit.

The model of :mod:`twin.studies.calibration.parameters` is linear in its parameters once the
signals and their derivatives are known. Derivatives of quantised, noisy samples are useless
raw, so every signal goes through the same zero-phase low-pass filter first (a "state-variable
filter": 4th-order Butterworth, forward and backward) and the equations are written for the
filtered signals, which a linear filter leaves exact:

    v_f       = L_s i̇_f + R_s i_f + k_t q̇_m,f                     (q-axis, f_m then f_e)
    k_t i_f   = J q̈_m,f + K (q_m,f - q_f) + F_c,rotor [tanh(q̇_m/ω_ε)]_f (rotor, f_m)
    K (q_m,f - q_f) = F q̈_f + H q̇_f + M g l [sin q]_f + F_c,link [tanh(q̇/ω_ε)]_f  (link, f_m)

solved one after the other (k_t from the first feeds the second, K from the second the third),
each by ordinary least squares over the free parameters with the fixed ones moved to the left.
f_m = :data:`MECHANICAL_CUTOFF` keeps the mechanics (resonance near 1.6 Hz) and drops the
encoder steps, whose differences would otherwise be noise in the regressors and bias every
estimate towards zero (measured with 4096-count encoders: -35 % on k_t at 200 Hz, -41 % on F
at 20 Hz, all within 1.5 % at 10 Hz). The q-axis equation is solved at f_m for R_s and k_t,
then once more at f_e = :data:`ELECTRICAL_CUTOFF`, which keeps the current transients, for
L_s alone with R_s and k_t known (the encoder noise is then on the left-hand side, where it
biases nothing). An estimate that comes out non-positive, non-finite or outside the bounds
keeps the start value (reported in ``notes``). Without i_q only the link equation is used
(k_t and K at their start values). The output-error fit (:mod:`.fit`) starts from here.
Layer: studies (6).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.signal import butter, sosfiltfilt

from twin.studies.calibration.parameters import LOG_BOUND, ModelParams
from twin.studies.calibration.predictor import FRICTION_SMOOTHING

__all__ = ["ELECTRICAL_CUTOFF", "MECHANICAL_CUTOFF", "equation_error_start"]

#: Cut-off of the filter for the q-axis equation. [Hz]
ELECTRICAL_CUTOFF = 200.0
#: Cut-off of the filter for the mechanical equations. [Hz]
MECHANICAL_CUTOFF = 10.0


def _filt(x: np.ndarray, fc: float, dt: float) -> np.ndarray:
    nyq = 0.5 / dt
    if fc >= 0.9 * nyq:
        return x.copy()
    sos = butter(4, fc / nyq, output="sos")
    return sosfiltfilt(sos, x)


def _solve(columns: dict[str, np.ndarray], rhs: np.ndarray, free: set[str],
           known: dict[str, float]) -> dict[str, float]:
    """Least squares of Σ θ_j col_j = rhs over the free θ_j, the others at ``known``."""
    b = rhs.copy()
    names = []
    for name, col in columns.items():
        if name in free:
            names.append(name)
        else:
            b -= known[name] * col
    if not names:
        return {}
    A = np.column_stack([columns[n] for n in names])
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0.0] = 1.0
    sol, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    return {n: float(s / c) for n, s, c in zip(names, sol, scale, strict=True)}


def equation_error_start(logs: Sequence, start: ModelParams, free: Sequence[str], *,
                         pole_pairs: int) -> tuple[ModelParams, list[str]]:
    """Equation-error estimates of the free parameters (module docstring) and notes.

    Parameters
    ----------
    logs
        :class:`twin.studies.calibration.fit.LogData` (aligned for their latency here).
    start
        Start values (also the values of the fixed parameters).
    free
        Names of the free parameters.
    pole_pairs
        l_p (k_t = l_p ψ).
    """
    free_set = set(free)
    known = start._asdict()
    known["kt"] = pole_pairs * start.psi
    notes: list[str] = []
    stacks: dict[str, dict[str, list[np.ndarray]]] = {"e": {}, "h": {}, "r": {}, "l": {}}

    def add(eq: str, name: str, x: np.ndarray) -> None:
        stacks[eq].setdefault(name, []).append(x)

    has_current = all(d.has_current for d in logs)
    for d in logs:
        L = d.latency
        y = d.y[L:] if L else d.y  # y[k] = x(t_k-L): align with the voltage applied then
        v = d.v[: d.v.size - L] if L else d.v
        dt = d.dt
        trim = slice(int(0.5 / MECHANICAL_CUTOFF / dt), -int(0.5 / MECHANICAL_CUTOFF / dt) or None)
        q, qm = y[:, 0], y[:, 1]
        qm_e = _filt(qm, ELECTRICAL_CUTOFF, dt)
        qf, qmf = _filt(q, MECHANICAL_CUTOFF, dt), _filt(qm, MECHANICAL_CUTOFF, dt)
        if has_current:
            i = y[:, 2]
            for eq, fc, qm_f in (("e", MECHANICAL_CUTOFF, qmf), ("h", ELECTRICAL_CUTOFF, qm_e)):
                i_f = _filt(i, fc, dt)
                add(eq, "L_s", np.gradient(i_f, dt)[trim])
                add(eq, "R_s", i_f[trim])
                add(eq, "kt", np.gradient(qm_f, dt)[trim])
                add(eq, "rhs", _filt(v, fc, dt)[trim])
        qd, qmd = np.gradient(qf, dt), np.gradient(qmf, dt)
        if has_current:
            add("r", "J", np.gradient(qmd, dt)[trim])
            add("r", "K", (qmf - qf)[trim])
            add("r", "Fc_rotor", _filt(np.tanh(qmd / FRICTION_SMOOTHING), MECHANICAL_CUTOFF,
                                       dt)[trim])
            add("r", "current", _filt(y[:, 2], MECHANICAL_CUTOFF, dt)[trim])
        add("l", "F", np.gradient(qd, dt)[trim])
        add("l", "H", qd[trim])
        add("l", "mgl", _filt(np.sin(q), MECHANICAL_CUTOFF, dt)[trim])
        add("l", "Fc_link", _filt(np.tanh(qd / FRICTION_SMOOTHING), MECHANICAL_CUTOFF,
                                  dt)[trim])
        add("l", "deflection", (qmf - qf)[trim])

    cat = {eq: {k: np.concatenate(v) for k, v in cols.items()} for eq, cols in stacks.items()
           if cols}
    est: dict[str, float] = {}
    if has_current:
        e = cat["e"]
        kt_free = {"kt"} if "psi" in free_set else set()
        sol = _solve({"L_s": e["L_s"], "R_s": e["R_s"], "kt": e["kt"]}, e["rhs"],
                     (free_set & {"L_s", "R_s"}) | kt_free, known)
        if "kt" in sol:
            sol["psi"] = sol.pop("kt") / pole_pairs
        est.update(sol)
        kt = pole_pairs * _accept(est, "psi", start, notes)
        R = _accept(est, "R_s", start, notes)
        if "L_s" in free_set:  # again at the electrical cut-off, L_s alone
            h = cat["h"]
            est.update(_solve({"L_s": h["L_s"], "R_s": h["R_s"], "kt": h["kt"]}, h["rhs"],
                              {"L_s"}, {**known, "R_s": R, "kt": kt}))
        r = cat["r"]
        sol = _solve({"J": r["J"], "K": r["K"], "Fc_rotor": r["Fc_rotor"]}, kt * r["current"],
                     free_set & {"J", "K", "Fc_rotor"}, known)
        est.update(sol)
    else:
        notes.append("no i_q logged: only the link equation is used (k_t, K, J, R_s, L_s start "
                     "at their start values)")
    K = _accept(est, "K", start, notes)
    lk = cat["l"]
    sol = _solve({"F": lk["F"], "H": lk["H"], "mgl": lk["mgl"], "Fc_link": lk["Fc_link"]},
                 K * lk["deflection"], free_set & {"F", "H", "mgl", "Fc_link"}, known)
    est.update(sol)
    values = start._asdict()
    for name in free:
        values[name] = _accept(est, name, start, notes)
    return ModelParams(**values), notes


def _accept(est: dict[str, float], name: str, start: ModelParams, notes: list[str]) -> float:
    """The estimate of ``name`` if usable, else its start value (noted)."""
    s = getattr(start, name)
    if name not in est:
        return s
    x = est[name]
    if name.startswith("Fc_"):
        ok = math.isfinite(x)
        x = max(x, 0.0)
    else:
        ok = math.isfinite(x) and x > 0.0 and s / LOG_BOUND < x < s * LOG_BOUND
    if not ok:
        notes.append(f"equation-error estimate of {name} unusable ({est[name]:.4g}); "
                     "kept the start value")
        est.pop(name)
        return s
    return x
