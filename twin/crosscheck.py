"""Deprecated import path ``twin.crosscheck``: use ``twin.studies.crosscheck``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.studies.crosscheck import (
    CASES,
    CHANNEL_LABELS,
    CHANNELS,
    CHIRP_BAND,
    ENGINES,
    FIRST_ORDER_RATIO,
    PAIRS,
    POSITION_TOLERANCE,
    REGULATION_OFFSET,
    RELATIVE_TOLERANCE,
    STEP_START_FRACTION,
    CrosscheckResult,
    Run,
    chirp_voltage,
    compare,
    crosscheck,
    difference_series,
    drive,
    mechanical_frequency,
    overlay_series,
    rotor_acceleration,
    step_voltage,
    tolerances,
)

__all__ = [
    "CASES",
    "CHANNELS",
    "CHANNEL_LABELS",
    "CHIRP_BAND",
    "ENGINES",
    "FIRST_ORDER_RATIO",
    "PAIRS",
    "POSITION_TOLERANCE",
    "REGULATION_OFFSET",
    "RELATIVE_TOLERANCE",
    "STEP_START_FRACTION",
    "CrosscheckResult",
    "Run",
    "chirp_voltage",
    "compare",
    "crosscheck",
    "difference_series",
    "drive",
    "mechanical_frequency",
    "overlay_series",
    "rotor_acceleration",
    "step_voltage",
    "tolerances",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.studies.crosscheck instead", DeprecationWarning, stacklevel=2)
