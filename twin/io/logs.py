"""Logs of measured data: the twin's CSV / Parquet format, a checking loader and a writer.

The format (docs/log-format.md) has one row per sample and named columns:

=============  ========  =========  ==========================================================
column         required  SI unit    meaning
=============  ========  =========  ==========================================================
``t``          yes       s          time of the sample, strictly increasing
``v``          yes       V          q-axis voltage applied to the motor
``q``          yes       rad        link angle
``q_m``        yes       rad        rotor angle
``i_q``        no        A          q-axis current
``q_dot``      no        rad/s      link velocity
``q_m_dot``    no        rad/s      rotor velocity
``u``          no        V          controller command (before saturation)
``sigma_ref``  no        V          a known injected disturbance σ2
=============  ========  =========  ==========================================================

Units are declared per column, in a ``# units: t=s, v=V, ...`` line above the CSV header, in the
Parquet schema metadata, and/or in a side-car JSON named after the file plus ``.json``
(``run.csv`` -> ``run.csv.json``); where two sources declare a unit they must agree. Every column
needs one. Besides the SI units a few edge units are converted on load (:data:`UNITS`: deg,
deg/s, rpm, ms, mV, mA). A ``voltage_limit`` [V] may be declared the same way.

:func:`read_log` checks the data and refuses, with one line naming the column, row and rule (a
:class:`twin.errors.ConfigError`): a missing required column, an unknown or repeated column, an
unknown or undeclared unit, a non-number, NaN/inf, duplicated or decreasing time, a gap in time
beyond ``gap_tolerance``, a voltage beyond the declared limit. Rows are counted from 1 (the first
data row). It resamples to a uniform dt only when asked (``resample=dt``), never silently.

CSV needs only numpy and the standard library; Parquet needs pyarrow (``twin[parquet]``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import ConfigError
from twin.io.files import atomic_path

__all__ = [
    "COLUMNS",
    "FORMAT",
    "OPTIONAL",
    "REQUIRED",
    "UNITS",
    "VERSION",
    "Log",
    "log_from_trajectory",
    "read_log",
    "resample_log",
    "sidecar_path",
    "write_log",
    "write_trajectory_log",
]

FORMAT = "twin-log"
VERSION = 1

#: Column -> (quantity, SI unit, meaning), in the order the writer uses.
COLUMNS: dict[str, tuple[str, str, str]] = {
    "t": ("time", "s", "time of the sample"),
    "v": ("voltage", "V", "q-axis voltage applied to the motor"),
    "q": ("angle", "rad", "link angle"),
    "q_m": ("angle", "rad", "rotor angle"),
    "i_q": ("current", "A", "q-axis current"),
    "q_dot": ("angular velocity", "rad/s", "link velocity"),
    "q_m_dot": ("angular velocity", "rad/s", "rotor velocity"),
    "u": ("voltage", "V", "controller command before saturation"),
    "sigma_ref": ("voltage", "V", "known injected disturbance σ2"),
}
REQUIRED = ("t", "v", "q", "q_m")
OPTIONAL = tuple(c for c in COLUMNS if c not in REQUIRED)

#: Quantity -> {unit: factor to SI}. The first unit of each is the SI one the writer uses.
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3},
    "voltage": {"V": 1.0, "mV": 1e-3},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "angular velocity": {"rad/s": 1.0, "deg/s": math.pi / 180.0, "rpm": math.pi / 30.0},
    "current": {"A": 1.0, "mA": 1e-3},
}

#: Keys of the side-car JSON and the Parquet metadata.
_META_KEYS = ("format", "version", "units", "voltage_limit", "dt", "source")
# A voltage at the limit may come back from a unit conversion (mV -> V) a few ulps above it;
# 1e-9 relative is far below any real excess and far above those ulps.
_LIMIT_SLACK = 1e-9


def sidecar_path(path: str | Path) -> Path:
    """The side-car JSON of a log: the file name plus ``.json`` (``run.csv.json``)."""
    path = Path(path)
    return path.with_name(path.name + ".json")


# ----------------------------------------------------------------------------------------
# the value
# ----------------------------------------------------------------------------------------
def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def _check_finite(where: str, name: str, a: np.ndarray) -> None:
    i = _first(~np.isfinite(a))
    if i is not None:
        raise ConfigError(f"{where}: column {name!r} row {i + 1} must be finite; "
                          f"got {float(a[i])!r} [{COLUMNS[name][1]}]")


def _check_time_order(where: str, t: np.ndarray) -> None:
    d = np.diff(t)
    i = _first(d <= 0.0)
    if i is None:
        return
    if d[i] == 0.0:
        raise ConfigError(f"{where}: column 't' row {i + 2} must not repeat the time of row "
                          f"{i + 1} (duplicated time); got {float(t[i + 1])!r} twice [s]")
    raise ConfigError(f"{where}: column 't' row {i + 2} must be later than row {i + 1} "
                      f"(non-monotonic time); got {float(t[i + 1])!r} after {float(t[i])!r} [s]")


@dataclass(frozen=True, slots=True, kw_only=True)
class Log:
    """A measured (or simulated) record in SI units; arrays shaped (n,), read-only.

    Attributes
    ----------
    t
        Time, strictly increasing. [s]
    v
        Applied q-axis voltage. [V]
    q, q_m
        Link and rotor angles. [rad]
    i_q
        q-axis current, if logged. [A]
    q_dot, q_m_dot
        Link and rotor velocities, if logged. [rad/s]
    u
        Controller command, if logged. [V]
    sigma_ref
        Known injected disturbance σ2, if logged. [V]
    voltage_limit
        Declared limit of |v|, if any. [V]
    dt
        Declared sample period, if any. [s]
    source
        Free description of what produced the log (JSON-serialisable).
    """

    t: np.ndarray
    v: np.ndarray
    q: np.ndarray
    q_m: np.ndarray
    i_q: np.ndarray | None = None
    q_dot: np.ndarray | None = None
    q_m_dot: np.ndarray | None = None
    u: np.ndarray | None = None
    sigma_ref: np.ndarray | None = None
    voltage_limit: float | None = None
    dt: float | None = None
    source: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = None
        for name in COLUMNS:
            a = getattr(self, name)
            if a is None:
                if name in REQUIRED:
                    raise ConfigError(f"log: column {name!r} must be present; got None")
                continue
            a = np.array(a, dtype=float)  # a copy: the Log owns its data
            if a.ndim != 1:
                raise ConfigError(f"log: column {name!r} must be 1-D; got shape {a.shape}")
            if n is None:
                n = a.size
            elif a.size != n:
                raise ConfigError(f"log: column {name!r} must have {n} rows (as 't'); "
                                  f"got {a.size}")
            _check_finite("log", name, a)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if n < 2:
            raise ConfigError(f"log must have at least 2 rows; got {n}")
        _check_time_order("log", self.t)
        for name in ("voltage_limit", "dt"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _positive_meta("log", name, value))

    @property
    def columns(self) -> tuple[str, ...]:
        """Names of the columns present, in the format's order."""
        return tuple(c for c in COLUMNS if getattr(self, c) is not None)

    def __len__(self) -> int:
        return int(self.t.size)

    def metadata(self) -> dict[str, Any]:
        """The side-car JSON content of this log (SI units)."""
        meta: dict[str, Any] = {"format": FORMAT, "version": VERSION,
                                "units": {c: COLUMNS[c][1] for c in self.columns}}
        if self.voltage_limit is not None:
            meta["voltage_limit"] = self.voltage_limit
        if self.dt is not None:
            meta["dt"] = self.dt
        meta["source"] = dict(self.source)
        return meta


def _positive_meta(where: str, name: str, value: Any) -> float:
    unit = "V" if name == "voltage_limit" else "s"
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{where}: {name} must be a positive number; got {value!r} [{unit}]")
    return float(value)


# ----------------------------------------------------------------------------------------
# reading
# ----------------------------------------------------------------------------------------
def _parse_units(where: str, text: str) -> dict[str, str]:
    units: dict[str, str] = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, unit = item.partition("=")
        if not sep:
            raise ConfigError(f"{where}: '# units:' entries must read column=unit; "
                              f"got {item!r}")
        units[name.strip()] = unit.strip()
    return units


def _read_csv(path: Path, where: str) -> tuple[list[str], np.ndarray, dict[str, Any]]:
    """Header names, the data (rows × columns) and the metadata of the ``#`` lines."""
    meta: dict[str, Any] = {}
    with open(path, encoding="utf-8", newline="") as f:
        header = None
        for line in f:
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                key, sep, value = s[1:].partition(":")
                key = key.strip()
                if sep and key == "units":
                    meta["units"] = _parse_units(where, value)
                elif sep and key in ("voltage_limit", "dt"):
                    try:
                        meta[key] = float(value.strip().split()[0])
                    except (ValueError, IndexError):
                        raise ConfigError(f"{where}: '# {key}:' must be a number; "
                                          f"got {value.strip()!r}") from None
                continue  # other comment lines are free text
            header = next(csv.reader([s]))
            break
        if header is None:
            raise ConfigError(f"{where}: the log must have a header row of column names; "
                              "got none")
        header = [h.strip() for h in header]
        body = f.read()
    data = None
    if body.strip():
        try:
            data = np.loadtxt(io.StringIO(body), delimiter=",", dtype=float, ndmin=2,
                              comments="#")
        except ValueError:
            data = None  # find the offending cell below, with its row and column
    if data is None or (data.size and data.shape[1] != len(header)):
        data = _parse_rows(body, header, where)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return header, data, meta


def _parse_rows(body: str, header: list[str], where: str) -> np.ndarray:
    rows = []
    for row in csv.reader(io.StringIO(body)):
        if not row or (len(row) == 1 and not row[0].strip()) or row[0].lstrip().startswith("#"):
            continue
        r = len(rows) + 1
        if len(row) != len(header):
            raise ConfigError(f"{where}: row {r} must have {len(header)} fields (one per "
                              f"header column); got {len(row)}")
        values = []
        for name, cell in zip(header, row, strict=True):
            try:
                values.append(float(cell))
            except ValueError:
                raise ConfigError(f"{where}: column {name!r} row {r} must be a number; "
                                  f"got {cell.strip()!r}") from None
        rows.append(values)
    return np.array(rows, dtype=float).reshape(len(rows), len(header))


def _import_pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ConfigError("Parquet logs must have pyarrow installed (pip install "
                          "'twin[parquet]'); got no pyarrow module") from None
    return pa, pq


def _read_parquet(path: Path, where: str) -> tuple[list[str], np.ndarray, dict[str, Any]]:
    pa, pq = _import_pyarrow()
    try:
        # one file, read whole: ParquetFile, not read_table, which imports pyarrow.dataset
        # and pandas (~0.8 s of a replay's 1 s of loading, measured on a 600 001-row log)
        with pq.ParquetFile(path) as f:
            table = f.read()
    except (OSError, pa.ArrowException) as e:
        raise ConfigError(f"{where}: the file must be a Parquet table; got {e}") from e
    header = list(table.column_names)
    cols = []
    for name in header:
        col = table.column(name)
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            raise ConfigError(f"{where}: column {name!r} must be numeric; got type {col.type}")
        if col.null_count:
            i = int(np.flatnonzero(np.asarray(col.is_null()))[0])
            raise ConfigError(f"{where}: column {name!r} row {i + 1} must be a number; "
                              "got null")
        cols.append(col.to_numpy().astype(float))
    data = np.column_stack(cols) if cols else np.zeros((0, 0))
    meta: dict[str, Any] = {}
    raw = (table.schema.metadata or {}).get(FORMAT.encode())
    if raw is not None:
        try:
            meta = json.loads(raw)
        except ValueError as e:
            raise ConfigError(f"{where}: the {FORMAT!r} schema metadata must be JSON; "
                              f"got {e}") from e
    return header, data, meta


def _read_sidecar(path: Path) -> dict[str, Any] | None:
    side = sidecar_path(path)
    if not side.exists():
        return None
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ConfigError(f"{side.name}: the side-car must be a JSON object; got {e}") from e
    if not isinstance(meta, dict):
        raise ConfigError(f"{side.name}: the side-car must be a JSON object; "
                          f"got {type(meta).__name__}")
    return meta


def _check_meta(where: str, meta: Mapping[str, Any]) -> None:
    for key in meta:
        if key not in _META_KEYS:
            raise ConfigError(f"{where}: keys must be among {', '.join(_META_KEYS)}; "
                              f"got {key!r}")
    if "format" in meta and meta["format"] != FORMAT:
        raise ConfigError(f"{where}: format must be {FORMAT!r}; got {meta['format']!r}")
    if "version" in meta and meta["version"] != VERSION:
        raise ConfigError(f"{where}: version must be {VERSION}; got {meta['version']!r}")
    if "units" in meta and not isinstance(meta["units"], dict):
        raise ConfigError(f"{where}: units must be an object column -> unit; "
                          f"got {meta['units']!r}")
    if "source" in meta and not isinstance(meta["source"], dict):
        raise ConfigError(f"{where}: source must be an object; got {meta['source']!r}")


def _merge_meta(sources: list[tuple[str, Mapping[str, Any]]]) -> tuple[dict, dict, dict]:
    """Merge metadata sources -> (units, unit origin per column, other keys with origin)."""
    units: dict[str, str] = {}
    unit_from: dict[str, str] = {}
    other: dict[str, tuple[Any, str]] = {}
    for origin, meta in sources:
        for name, unit in meta.get("units", {}).items():
            if name in units and units[name] != unit:
                raise ConfigError(f"unit of column {name!r} must agree between "
                                  f"{unit_from[name]} and {origin}; got {units[name]!r} and "
                                  f"{unit!r}")
            units[name] = unit
            unit_from[name] = origin
        for key in ("voltage_limit", "dt", "source"):
            if key in meta:
                if key in other and other[key][0] != meta[key]:
                    raise ConfigError(f"{key} must agree between {other[key][1]} and {origin}; "
                                      f"got {other[key][0]!r} and {meta[key]!r}")
                other[key] = (meta[key], origin)
    return units, unit_from, other


def _column_factors(where: str, header: list[str], units: Mapping[str, str],
                    side_name: str) -> dict[str, float]:
    """Check the column names and their units; return each column's factor to SI."""
    seen: set[str] = set()
    for name in header:
        if name not in COLUMNS:
            raise ConfigError(f"{where}: column {name!r} must be one of {', '.join(COLUMNS)} "
                              f"(unknown column); got {name!r}")
        if name in seen:
            raise ConfigError(f"{where}: column {name!r} must appear once; got it twice")
        seen.add(name)
    for name in REQUIRED:
        if name not in seen:
            raise ConfigError(f"{where}: column {name!r} must be present (required: "
                              f"{', '.join(REQUIRED)}); got columns {', '.join(header)}")
    for name in units:
        if name not in COLUMNS:
            raise ConfigError(f"{where}: units must name known columns ({', '.join(COLUMNS)}); "
                              f"got {name!r}")
    factors = {}
    for name in header:
        quantity = COLUMNS[name][0]
        if name not in units:
            raise ConfigError(f"{where}: unit of column {name!r} must be declared (a '# units:' "
                              f"line, the Parquet metadata or {side_name}); got none")
        known = UNITS[quantity]
        if units[name] not in known:
            raise ConfigError(f"{where}: unit of column {name!r} must be one of "
                              f"{', '.join(known)} ({quantity}; unknown unit); "
                              f"got {units[name]!r}")
        factors[name] = known[units[name]]
    return factors


def _check_gaps(where: str, t: np.ndarray, dt_nominal: float, tolerance: float) -> None:
    d = np.diff(t)
    max_step = (1.0 + tolerance) * dt_nominal
    i = _first(d > max_step)
    if i is not None:
        raise ConfigError(f"{where}: column 't' row {i + 2} must follow row {i + 1} within "
                          f"(1 + gap_tolerance)·dt = {max_step:.6g} s (a gap); got a step of "
                          f"{d[i]:.6g} [s]")


def _check_voltage(where: str, v: np.ndarray, limit: float, origin: str) -> None:
    i = _first(np.abs(v) > limit * (1.0 + _LIMIT_SLACK))
    if i is not None:
        raise ConfigError(f"{where}: column 'v' row {i + 1} must satisfy |v| <= {limit:g} V "
                          f"(voltage_limit {origin}); got {float(v[i])!r} [V]")


def _read_table(path: Path) -> tuple[list[str], np.ndarray, list[tuple[str, Mapping]]]:
    """Header, data and the metadata sources (origin, mapping) of a log file."""
    where = path.name
    if not path.is_file():
        raise ConfigError(f"log {str(path)!r} must be an existing file; got none")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        header, data, inline = _read_csv(path, where)
        origin = f"the '# ' header lines of {where}"
    elif suffix == ".parquet":
        header, data, inline = _read_parquet(path, where)
        origin = f"the Parquet metadata of {where}"
    else:
        raise ConfigError(f"log {where!r} must end in .csv or .parquet; got {suffix or 'none'!r}")
    _check_meta(origin, inline)
    sources = [(origin, inline)]
    side = _read_sidecar(path)
    if side is not None:
        _check_meta(sidecar_path(path).name, side)
        sources.append((sidecar_path(path).name, side))
    return header, data, sources


def read_log(path: str | Path, *, voltage_limit: float | None = None,
             gap_tolerance: float = 0.5, resample: float | None = None) -> Log:
    """Load and check a CSV or Parquet log (module docstring); values come back in SI units.

    Parameters
    ----------
    path
        ``*.csv`` or ``*.parquet``; its side-car ``<name>.json`` is read when present.
    voltage_limit
        A limit of |v| to enforce besides the one the log declares (e.g. the plant's). [V]
    gap_tolerance
        A step in time longer than (1 + gap_tolerance)·dt is refused as a gap; dt is the
        declared ``dt``, else the median step.
    resample
        Resample to this uniform period [s] (t0, t0 + dt, ... <= t_end): ``v`` and ``u``
        (held commands) by zero-order hold, the other columns linearly. No anti-alias filter.

    Raises
    ------
    ConfigError
        One line naming the column, row and rule (module docstring).
    """
    tol = gap_tolerance
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not math.isfinite(tol) \
            or tol < 0:
        raise ConfigError(f"gap_tolerance must be a finite number >= 0; got {tol!r}")
    if voltage_limit is not None:
        voltage_limit = _positive_meta("read_log", "voltage_limit", voltage_limit)
    path = Path(path)
    where = path.name
    header, data, sources = _read_table(path)
    units, _, other = _merge_meta(sources)
    factors = _column_factors(where, header, units, sidecar_path(path).name)
    if data.shape[0] < 2:
        raise ConfigError(f"{where}: the log must have at least 2 rows; got {data.shape[0]}")
    cols = {}
    for j, name in enumerate(header):
        _check_finite(where, name, data[:, j])
        cols[name] = data[:, j] * factors[name] if factors[name] != 1.0 else data[:, j]
    _check_time_order(where, cols["t"])
    dt, dt_origin = other.get("dt", (None, ""))
    if dt is not None:
        dt = _positive_meta(dt_origin, "dt", dt)
    _check_gaps(where, cols["t"], dt if dt is not None else float(np.median(np.diff(cols["t"]))),
                tol)
    declared, limit_origin = other.get("voltage_limit", (None, ""))
    if declared is not None:
        declared = _positive_meta(limit_origin, "voltage_limit", declared)
        _check_voltage(where, cols["v"], declared, f"declared in {limit_origin}")
    if voltage_limit is not None:
        _check_voltage(where, cols["v"], voltage_limit, "given to the loader")
    source = dict(other.get("source", ({}, ""))[0])
    log = Log(**cols, voltage_limit=declared, dt=dt, source=source)
    return log if resample is None else resample_log(log, resample)


def resample_log(log: Log, dt: float) -> Log:
    """``log`` on the uniform grid t0, t0 + dt, ... <= t_end (see :func:`read_log`)."""
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) \
            or dt <= 0:
        raise ConfigError(f"resample must be a positive period; got {dt!r} [s]")
    t = log.t
    n = math.floor(float(t[-1] - t[0]) / dt * (1.0 + 1e-12)) + 1  # 1e-12: t_end on the grid
    if n < 2:
        raise ConfigError(f"resample must be at most the log's duration {t[-1] - t[0]:g} s; "
                          f"got {dt:g} [s]")
    grid = t[0] + dt * np.arange(n)
    grid[-1] = min(grid[-1], t[-1])
    held = np.searchsorted(t, grid, side="right") - 1
    cols = {}
    for name in log.columns:
        a = getattr(log, name)
        if name == "t":
            cols[name] = grid
        elif name in ("v", "u"):
            cols[name] = a[held]  # held commands: zero-order hold
        else:
            cols[name] = np.interp(grid, t, a)
    source = dict(log.source)
    source["resampled"] = {"from_dt": float(np.median(np.diff(t))), "to_dt": float(dt)}
    return Log(**cols, voltage_limit=log.voltage_limit, dt=float(dt), source=source)


# ----------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------
def _csv_text(log: Log) -> str:
    names = log.columns
    lines = [f"# {FORMAT} {VERSION}",
             "# units: " + ", ".join(f"{c}={COLUMNS[c][1]}" for c in names)]
    if log.voltage_limit is not None:
        lines.append(f"# voltage_limit: {log.voltage_limit!r}")
    if log.dt is not None:
        lines.append(f"# dt: {log.dt!r}")
    lines.append(",".join(names))
    data = np.column_stack([getattr(log, c) for c in names]).tolist()
    lines.extend(",".join(map(repr, row)) for row in data)  # repr: exact round trip
    return "\n".join(lines) + "\n"


def write_log(path: str | Path, log: Log) -> Path:
    """Write ``log`` as ``*.csv`` or ``*.parquet`` plus its side-car JSON, atomically and as
    one set (both written under temporary names, then renamed one after the other).

    Values in SI units; the CSV carries its units in a ``# units:`` line too and the Parquet
    file in its schema metadata, so either file reads back alone.
    """
    import contextlib

    path = Path(path)
    suffix = path.suffix.lower()
    meta = log.metadata()
    if suffix not in (".csv", ".parquet"):
        raise ConfigError(f"log path must end in .csv or .parquet; got {path.name!r}")
    side_text = json.dumps(meta, indent=2, allow_nan=False) + "\n"
    # one set: both files are complete under temporary names before either is renamed
    with contextlib.ExitStack() as stack:
        side_tmp = stack.enter_context(atomic_path(sidecar_path(path)))
        tmp = stack.enter_context(atomic_path(path))  # renamed first (stack order)
        if suffix == ".csv":
            tmp.write_text(_csv_text(log), encoding="utf-8")
        else:
            pa, pq = _import_pyarrow()
            table = pa.table({c: getattr(log, c) for c in log.columns})
            table = table.replace_schema_metadata({FORMAT: json.dumps(meta, allow_nan=False)})
            pq.write_table(table, tmp)
        side_tmp.write_text(side_text, encoding="utf-8")
    return path


def _measured_state(traj) -> tuple[np.ndarray, bool]:
    measured = getattr(traj, "measured", None)
    if measured is None:
        measured = getattr(traj, "extras", {}).get("measured")
    if measured is not None:
        return np.asarray(measured, dtype=float), True
    return np.asarray(traj.x, dtype=float), False


def log_from_trajectory(traj) -> Log:
    """The log of a :class:`twin.sim.trajectory.Trajectory` (the signals the controller saw).

    ``q``, ``q_dot``, ``q_m``, ``q_m_dot``, ``i_q`` are the measured signals when the run had
    sensors on (``traj.measured``, shape (n, 5); or ``traj.extras["measured"]``), the true
    state otherwise; ``v`` is the applied voltage sat(u + σ2), ``u`` the command, ``sigma_ref``
    σ2. ``source["signals"]`` says ``"measured"`` or ``"true"``.
    """
    x, measured = _measured_state(traj)
    sc = traj.scenario
    source = {"producer": "twin", "scenario": sc.name, "engine": traj.engine,
              "controller": traj.controller, "seed": sc.simulation.seed,
              "signals": "measured" if measured else "true"}
    return Log(t=traj.t, v=traj.applied, q=x[:, 0], q_m=x[:, 2], i_q=x[:, 4], q_dot=x[:, 1],
               q_m_dot=x[:, 3], u=traj.u, sigma_ref=traj.sigma,
               voltage_limit=sc.plant.voltage_limit, dt=sc.simulation.record_period,
               source=source)


def write_trajectory_log(path: str | Path, traj) -> Path:
    """Write the log of a trajectory (:func:`log_from_trajectory`) to ``path``."""
    return write_log(path, log_from_trajectory(traj))

