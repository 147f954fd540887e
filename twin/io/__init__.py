"""Input/output layer: atomic files, the Rerun recording and its sidecar, figures, progress.

Holds :mod:`twin.io.files` (atomic writes; its names are re-exported here, so
``from twin.io import write_json`` works), :mod:`twin.io.recording` (Rerun; the SDK is
imported lazily), :mod:`twin.io.viewer` (the recording's default layout, camera and 3-D
scene sizes), :mod:`twin.io.sidecar` (the recording process), :mod:`twin.io.figures`
(matplotlib), :mod:`twin.io.progress` (a terminal progress line) and :mod:`twin.io.logs`
(the twin-log format of measured data: CSV / Parquet, a checking loader, a writer).
Layer 4: it serves :mod:`twin.sim`, :mod:`twin.studies` and :mod:`twin.cli` and may import
:mod:`twin.config`, :mod:`twin.plant` and :mod:`twin.control`, never :mod:`twin.sim` or above
(recordings and figures read finished arrays, not the loop).
"""

from twin.io.files import (
    atomic_path,
    temporary_path,
    write_json,
    write_npz,
    write_text,
    write_with,
)

__all__ = ["atomic_path", "temporary_path", "write_json", "write_npz", "write_text", "write_with"]
