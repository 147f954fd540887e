"""Deprecated import path ``twin.disturbance``: use ``twin.plant.disturbance``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.plant.disturbance import (
    ACTIVATION_CODES,
    ITW_NEGATIVE,
    ITW_SLOPE,
    WN_SLOPE,
    DisturbanceTrace,
    activation,
    activation_scalar,
    exogenous_derivative,
    realize,
    simulate_exogenous,
)

__all__ = [
    "ACTIVATION_CODES",
    "ITW_NEGATIVE",
    "ITW_SLOPE",
    "WN_SLOPE",
    "DisturbanceTrace",
    "activation",
    "activation_scalar",
    "exogenous_derivative",
    "realize",
    "simulate_exogenous",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.plant.disturbance instead", DeprecationWarning, stacklevel=2)
