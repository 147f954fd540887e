"""Deprecated import path ``twin.observer``: use ``twin.control.observer``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.control.observer import build_observer_step, observer_error_rhs, observer_step

__all__ = [
    "build_observer_step",
    "observer_error_rhs",
    "observer_step",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.control.observer instead", DeprecationWarning, stacklevel=2)
