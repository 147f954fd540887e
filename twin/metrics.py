"""Deprecated import path ``twin.metrics``: use ``twin.sim.metrics``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.sim.metrics import (
    SAT_TOL,
    SETTLING_BAND,
    TAIL_FRACTION,
    saturated_mask,
    settling_time,
    summarize,
)

__all__ = [
    "SAT_TOL",
    "SETTLING_BAND",
    "TAIL_FRACTION",
    "saturated_mask",
    "settling_time",
    "summarize",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.sim.metrics instead", DeprecationWarning, stacklevel=2)
