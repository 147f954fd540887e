"""Calibration of the plant from logs: grey-box output-error identification with uncertainty.

Modules: :mod:`.parameters` (what is fitted, its scaling, the identifiable combinations, the
map to :class:`twin.config.PlantParams`), :mod:`.predictor` (the open-loop model on a log's
voltage, compiled when numba is there), :mod:`.initial` (the equation-error start),
:mod:`.fit` (:func:`calibrate`), :mod:`.uncertainty` (standard errors, correlations,
identifiability), :mod:`.validation` (held-out logs), :mod:`.excitation` (an identification
input and simulated logs) and :mod:`.outputs` (calibration.json, plant.toml, the report).
Part of the studies layer (6): imports config, plant, control, io and sim, never cli.
"""

from twin.studies.calibration.fit import CalibrationResult, LogData, calibrate, log_data

__all__ = ["CalibrationResult", "LogData", "calibrate", "log_data"]
