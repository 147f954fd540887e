"""Deprecated import path ``twin.controller``: use ``twin.control.controller``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.control.controller import (
    MEM_E,
    MEM_H,
    MEM_K,
    MEM_R,
    MEM_R0,
    MEM_SIGMA_HAT,
    MEM_SIZE,
    MEM_STARTED,
    MEM_U,
    MEM_W,
    MEM_Z,
    Controller,
    DobcCoefficients,
    DobcController,
    build_dobc_sample,
    dobc_coefficients,
    dobc_sample,
    reference_value,
)

__all__ = [
    "MEM_E",
    "MEM_H",
    "MEM_K",
    "MEM_R",
    "MEM_R0",
    "MEM_SIGMA_HAT",
    "MEM_SIZE",
    "MEM_STARTED",
    "MEM_U",
    "MEM_W",
    "MEM_Z",
    "Controller",
    "DobcCoefficients",
    "DobcController",
    "build_dobc_sample",
    "dobc_coefficients",
    "dobc_sample",
    "reference_value",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.control.controller instead", DeprecationWarning, stacklevel=2)
