"""Field rules of the configuration: the validators every parameter object uses.

Each rule checks one value and raises :class:`twin.errors.ParameterError` (a ``ValueError``)
with the one-line message ``"<field> must <rule>; got <value> [unit]"``. Layer: config; imports
only :mod:`twin.errors`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from twin.errors import ConfigError, ParameterError

__all__ = [
]


# ----------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------
def _finite(name: str, value: Any, unit: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{name} must be a number; got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be finite; got {value} {unit}".rstrip())
    return value


def _positive(name: str, value: Any, unit: str = "") -> float:
    value = _finite(name, value, unit)
    if value <= 0.0:
        raise ParameterError(f"{name} must be positive; got {value} {unit}".rstrip())
    return value


def _nonnegative(name: str, value: Any, unit: str = "") -> float:
    value = _finite(name, value, unit)
    if value < 0.0:
        raise ParameterError(f"{name} must be >= 0; got {value} {unit}".rstrip())
    return value


def _choice(name: str, value: Any, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ConfigError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return value


def _vector(name: str, value: Any, length: int | None = None) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ParameterError(f"{name} must be a list of numbers; got {value!r}")
    out = tuple(_finite(f"{name}[{i}]", v) for i, v in enumerate(value))
    if length is not None and len(out) != length:
        raise ParameterError(f"{name} must have {length} entries; got {len(out)}")
    return out


def _matrix(name: str, value: Any, shape: tuple[int | None, int | None] = (None, None)):
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or not value:
        raise ParameterError(f"{name} must be a non-empty list of rows; got {value!r}")
    rows = tuple(_vector(f"{name}[{i}]", row) for i, row in enumerate(value))
    n_rows, n_cols = shape
    if n_rows is not None and len(rows) != n_rows:
        raise ParameterError(f"{name} must have {n_rows} rows; got {len(rows)}")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise ParameterError(f"{name} must be rectangular; got row lengths {sorted(widths)}")
    if n_cols is not None and widths != {n_cols}:
        raise ParameterError(f"{name} must have {n_cols} columns; got {widths.pop()}")
    return rows


def _set(obj: Any, name: str, value: Any) -> None:
    """Normalise a field of a frozen dataclass in ``__post_init__`` (e.g. list -> tuple)."""
    object.__setattr__(obj, name, value)
