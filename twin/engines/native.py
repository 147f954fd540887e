"""Deprecated import path ``twin.engines.native``: use ``twin.plant.engines.native``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.plant.engines.native import (
    NativeBatch,
    NativeLayout,
    control_callback,
    native_layout,
    step,
    warning_names,
)

__all__ = [
    "NativeBatch",
    "NativeLayout",
    "control_callback",
    "native_layout",
    "step",
    "warning_names",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.plant.engines.native instead", DeprecationWarning, stacklevel=2)
