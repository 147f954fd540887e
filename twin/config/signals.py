"""User signal files: a CSV of named columns read into checked tuples of floats.

Used by the ``csv`` disturbance (columns ``t, value``) and the ``trajectory`` reference
(``t, r`` and optionally ``r_dot, r_ddot``). The checks and their messages follow the log
loader's (:mod:`twin.io.logs`, which this layer may not import): one line naming the file, the
column, the row and the rule, e.g.

    signal.csv: column 't' row 4 must be later than row 3 (non-monotonic time); got 0.2 after
    0.3 [s]

Comment lines start with ``#``; the first other line is the header of column names. The
file is read whole through :func:`twin.config.limits.read_config_text` (a regular UTF-8 file
of at most :data:`SIGNAL_BYTES`). Layer: config.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

from twin.config.limits import read_config_text
from twin.errors import ConfigError

__all__ = ["SIGNAL_BYTES", "read_signal_csv", "resolve_relative"]

#: Largest signal file read: 32 MiB holds ~1e6 rows of two columns, a 1 kHz signal for
#: 15 minutes, far beyond any run of this plant.
SIGNAL_BYTES = 32 << 20


def resolve_relative(path: str, label: str) -> Path:
    """``path`` relative to the folder of the config file ``label`` (if that is a file)."""
    p = Path(path)
    if p.is_absolute():
        return p
    base = Path(label)
    if base.suffix == ".toml" and base.parent != Path(""):
        return base.parent / p
    return p


def read_signal_csv(path: str | Path, *, required: Sequence[str],
                    optional: Sequence[str] = (), units: dict[str, str] | None = None,
                    ) -> dict[str, tuple[float, ...]]:
    """The columns of a signal CSV, checked; keys are the columns present.

    Parameters
    ----------
    path
        The file.
    required, optional
        Column names that must / may appear in the header (any order; no others).
    units
        Unit of each column for messages ([s] for ``t``).

    Raises
    ------
    ConfigError
        Unreadable file; missing, unknown or repeated column; a row of the wrong width; a
        cell that is not a number or not finite; time not strictly increasing; no rows.
    """
    where = str(path)
    units = {"t": "s", **(units or {})}
    text = read_config_text(Path(path), label="signal file", max_bytes=SIGNAL_BYTES)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(f"{where}: the signal file must have a header row of column names "
                          f"({', '.join(required)}); got none")
    header = [h.strip() for h in next(csv.reader([lines[0]]))]
    for name in header:
        if name not in (*required, *optional):
            raise ConfigError(f"{where}: column {name!r} must be one of "
                              f"{', '.join((*required, *optional))}; it is not")
        if header.count(name) > 1:
            raise ConfigError(f"{where}: column {name!r} must appear once; got it "
                              f"{header.count(name)} times")
    for name in required:
        if name not in header:
            raise ConfigError(f"{where}: column {name!r} must be given; the header has "
                              f"{', '.join(header)}")
    columns: dict[str, list[float]] = {name: [] for name in header}
    for r, row in enumerate(csv.reader(io.StringIO("\n".join(lines[1:]))), start=1):
        if len(row) != len(header):
            raise ConfigError(f"{where}: row {r} must have {len(header)} fields (one per "
                              f"header column); got {len(row)}")
        for name, cell in zip(header, row, strict=True):
            try:
                v = float(cell)
            except ValueError:
                raise ConfigError(f"{where}: column {name!r} row {r} must be a number; "
                                  f"got {cell.strip()!r}") from None
            if not math.isfinite(v):
                raise ConfigError(f"{where}: column {name!r} row {r} must be finite; "
                                  f"got {v!r} [{units.get(name, '-')}]")
            columns[name].append(v)
    t = columns.get("t", [])
    if not t:
        raise ConfigError(f"{where}: the signal file must have at least one data row; got none")
    for i in range(1, len(t)):
        if t[i] == t[i - 1]:
            raise ConfigError(f"{where}: column 't' row {i + 1} must not repeat the time of row "
                              f"{i} (duplicated time); got {t[i]!r} twice [s]")
        if t[i] < t[i - 1]:
            raise ConfigError(f"{where}: column 't' row {i + 1} must be later than row {i} "
                              f"(non-monotonic time); got {t[i]!r} after {t[i - 1]!r} [s]")
    return {name: tuple(v) for name, v in columns.items()}
