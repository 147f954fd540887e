"""Deprecated import path ``twin.gains``: use ``twin.control.gains``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.control.gains import (
    COORDINATES,
    GAINS_FORMAT,
    PAPER_V3,
    Gains,
    gains_from_dict,
    gains_to_dict,
    load_gains,
    paper_gains,
    resolve_gains,
)

__all__ = [
    "COORDINATES",
    "GAINS_FORMAT",
    "PAPER_V3",
    "Gains",
    "gains_from_dict",
    "gains_to_dict",
    "load_gains",
    "paper_gains",
    "resolve_gains",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.control.gains instead", DeprecationWarning, stacklevel=2)
