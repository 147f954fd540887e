"""Deprecated import path ``twin.baselines``: use ``twin.control.baselines``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.control.baselines import (
    ADRC_CONTROL_BANDWIDTH,
    ADRC_OBSERVER_BANDWIDTH,
    BASELINES,
    LQR_Q,
    LQR_R,
    OBSERVER_POLES,
    PID_CROSSOVER,
    PID_DERIVATIVE_TIME,
    PID_INTEGRAL_TIME,
    AdrcController,
    PidController,
    lqr_gains,
    lqr_observer_gains,
    make_controller,
    without_observer,
)

__all__ = [
    "ADRC_CONTROL_BANDWIDTH",
    "ADRC_OBSERVER_BANDWIDTH",
    "BASELINES",
    "LQR_Q",
    "LQR_R",
    "OBSERVER_POLES",
    "PID_CROSSOVER",
    "PID_DERIVATIVE_TIME",
    "PID_INTEGRAL_TIME",
    "AdrcController",
    "PidController",
    "lqr_gains",
    "lqr_observer_gains",
    "make_controller",
    "without_observer",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.control.baselines instead", DeprecationWarning, stacklevel=2)
