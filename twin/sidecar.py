"""Deprecated import path ``twin.sidecar``: use ``twin.io.sidecar``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.io.sidecar import (
    EXIT_TIMEOUT,
    FINISH_TIMEOUT,
    FORK_UNSAFE_MODULES,
    MAX_BATCH_SAMPLES,
    PIPE_BYTES,
    PROCESS_NAME,
    SidecarRecorder,
    fork_unsafe_reason,
    sidecar_recording,
)

__all__ = [
    "EXIT_TIMEOUT",
    "FINISH_TIMEOUT",
    "FORK_UNSAFE_MODULES",
    "MAX_BATCH_SAMPLES",
    "PIPE_BYTES",
    "PROCESS_NAME",
    "SidecarRecorder",
    "fork_unsafe_reason",
    "sidecar_recording",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.io.sidecar instead", DeprecationWarning, stacklevel=2)
