"""Deprecated import path ``twin.engines.reference``: use ``twin.plant.engines.reference``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.plant.engines.reference import (
    ReferenceEngine,
    ReferenceStepCoefficients,
    build_reference_step,
    reference_step,
    reference_step_coefficients,
)

__all__ = [
    "ReferenceEngine",
    "ReferenceStepCoefficients",
    "build_reference_step",
    "reference_step",
    "reference_step_coefficients",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.plant.engines.reference instead", DeprecationWarning, stacklevel=2)
