"""Deprecated import path ``twin.fast``: use ``twin.sim.fast``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.sim.fast import (
    AUTO_MIN_STEPS,
    COMPILED_ENGINES,
    PathChoice,
    PreparedScenario,
    ReferenceBatch,
    choose_path,
    jit_seconds,
    mujoco_engine,
    numba_available,
    prepare_reference_batch,
    prepare_scenario,
    run,
    simulate_batch,
    warm_up,
)

__all__ = [
    "AUTO_MIN_STEPS",
    "COMPILED_ENGINES",
    "PathChoice",
    "PreparedScenario",
    "ReferenceBatch",
    "choose_path",
    "jit_seconds",
    "mujoco_engine",
    "numba_available",
    "prepare_reference_batch",
    "prepare_scenario",
    "run",
    "simulate_batch",
    "warm_up",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.sim.fast instead", DeprecationWarning, stacklevel=2)
