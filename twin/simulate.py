"""Deprecated import path ``twin.simulate``: use ``twin.sim.simulate``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.sim.simulate import simulate
from twin.sim.trajectory import (
    ChunkFn,
    ProgressFn,
    Trajectory,
    columns_from_array,
    divergence_error,
    realize_disturbance,
)

__all__ = [
    "ChunkFn",
    "ProgressFn",
    "Trajectory",
    "columns_from_array",
    "divergence_error",
    "realize_disturbance",
    "simulate",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.sim.simulate instead", DeprecationWarning, stacklevel=2)
