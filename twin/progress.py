"""Deprecated import path ``twin.progress``: use ``twin.io.progress``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.io.progress import Progress

__all__ = [
    "Progress",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.io.progress instead", DeprecationWarning, stacklevel=2)
