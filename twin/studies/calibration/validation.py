"""Validation of a calibration on logs it did not see: NRMSE and fit % per channel.

For each log and channel c, with ŷ the calibrated twin's open-loop prediction on the log's
voltage plus the fitted offset,

    NRMSE_c = ||y_c - ŷ_c|| / ||y_c - mean(y_c)||,    fit_c = 100 (1 - NRMSE_c) %

(the normalisation of MATLAB's ``compare``: 0 is perfect, 1 is no better than the mean).
A calibration is flagged as *good on its own data, bad on held-out data* when a held-out
channel's NRMSE exceeds both :data:`FLAG_RATIO` times and :data:`FLAG_MARGIN` more than the
worst NRMSE of that channel on the fitted logs: the model then fits its own logs (or their
noise) rather than the joint.
Layer: studies (6).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from twin.studies.calibration.fit import CHANNELS, CalibrationResult, LogData, nrmse
from twin.studies.calibration.predictor import predict_batch

__all__ = ["FLAG_MARGIN", "FLAG_RATIO", "Validation", "predict_log", "validate"]

#: A held-out NRMSE this many times the fitted one (and :data:`FLAG_MARGIN` above it) flags.
FLAG_RATIO = 2.0
#: ... and at least this much above it (2 points of fit %), so that tiny NRMSEs do not flag.
FLAG_MARGIN = 0.02


@dataclass(frozen=True, slots=True, kw_only=True)
class Validation:
    """Per held-out log: NRMSE and fit % per channel, and the flag.

    Attributes
    ----------
    nrmse, fit_percent
        log -> channel -> value.
    flagged
        True when some held-out channel is much worse than on the fitted logs.
    reasons
        The flagged channels, as texts.
    """

    nrmse: dict[str, dict[str, float]]
    fit_percent: dict[str, dict[str, float]]
    flagged: bool
    reasons: tuple[str, ...]


def predict_log(result: CalibrationResult, d: LogData, *, compiled: bool | None = None
                ) -> np.ndarray:
    """The calibrated twin's outputs on ``d`` (offsets added), shape (n, 3) [rad, rad, A]."""
    Y = predict_batch([result.fitted], pole_pairs=result.plant.pole_pairs, dt=d.dt, v=d.v,
                      x0=d.x0, latency=d.latency, compiled=compiled)[0]
    for c, name in enumerate(CHANNELS):
        Y[:, c] += result.offsets.get(name, 0.0)
    return Y


def validate(result: CalibrationResult, logs: Sequence[LogData], *,
             compiled: bool | None = None) -> Validation:
    """NRMSE and fit % of ``result`` on the held-out ``logs`` and the flag (module docstring)."""
    out: dict[str, dict[str, float]] = {}
    fit: dict[str, dict[str, float]] = {}
    reasons = []
    own = {c: max(v[c] for v in result.nrmse.values() if c in v)
           for c in CHANNELS if any(c in v for v in result.nrmse.values())}
    for d in logs:
        Y = predict_log(result, d, compiled=compiled)
        out[d.name], fit[d.name] = {}, {}
        for c, name in enumerate(CHANNELS):
            if name not in own or not np.isfinite(d.y[0, c]):
                continue
            e = nrmse(d.y[:, c], Y[:, c])
            out[d.name][name] = e
            fit[d.name][name] = 100.0 * (1.0 - e)
            if e > FLAG_RATIO * own[name] and e > own[name] + FLAG_MARGIN:
                reasons.append(f"{d.name}: NRMSE of {name} {e:.3g} against {own[name]:.3g} on "
                               "the fitted logs (good on its own data, bad on held-out data)")
    return Validation(nrmse=out, fit_percent=fit, flagged=bool(reasons), reasons=tuple(reasons))
