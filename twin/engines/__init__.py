"""Deprecated import path ``twin.engines``: use ``twin.plant.engines``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.plant.engines import Engine, make_engine

__all__ = [
    "Engine",
    "make_engine",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.plant.engines instead", DeprecationWarning, stacklevel=2)
