"""Deprecated import path ``twin.recording``: use ``twin.io.recording``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.io.recording import (
    APP_ID,
    CONNECT_TIMEOUT,
    DEFAULT_ADDRESS,
    FLUSH_TIMEOUT,
    MODES,
    RRD_NAME,
    SIGNALS,
    TIMELINE,
    ChunkSink,
    Recorder,
    RecordingTarget,
    Signal,
    check_target,
    default_blueprint,
    live_recording,
    new_recording_id,
    open_recording,
    save_trajectory,
)

__all__ = [
    "APP_ID",
    "CONNECT_TIMEOUT",
    "DEFAULT_ADDRESS",
    "FLUSH_TIMEOUT",
    "MODES",
    "RRD_NAME",
    "SIGNALS",
    "TIMELINE",
    "ChunkSink",
    "Recorder",
    "RecordingTarget",
    "Signal",
    "check_target",
    "default_blueprint",
    "live_recording",
    "new_recording_id",
    "open_recording",
    "save_trajectory",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.io.recording instead", DeprecationWarning, stacklevel=2)
