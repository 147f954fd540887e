"""Deprecated import path ``twin.model``: use ``twin.plant.model``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.plant.model import (
    N_STATE,
    STATE_NAMES,
    ExtendedSystem,
    Plant,
    StepMatrices,
    derived_matrices,
    extended_system,
    make_plant,
    paper_matrices,
    saturate,
    state_derivative,
    step_matrices,
)

__all__ = [
    "N_STATE",
    "STATE_NAMES",
    "ExtendedSystem",
    "Plant",
    "StepMatrices",
    "derived_matrices",
    "extended_system",
    "make_plant",
    "paper_matrices",
    "saturate",
    "state_derivative",
    "step_matrices",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.plant.model instead", DeprecationWarning, stacklevel=2)
