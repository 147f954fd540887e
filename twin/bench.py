"""Deprecated import path ``twin.bench``: use ``twin.studies.bench``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.studies.bench import (
    ACCEPT_BATCH_MSTEPS,
    ACCEPT_MUJOCO_RATIO,
    BenchConfig,
    format_report,
    run_bench,
)

__all__ = [
    "ACCEPT_BATCH_MSTEPS",
    "ACCEPT_MUJOCO_RATIO",
    "BenchConfig",
    "format_report",
    "run_bench",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.studies.bench instead", DeprecationWarning, stacklevel=2)
