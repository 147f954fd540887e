"""A resolved scenario written back as TOML (what ``twin scenario show`` prints).

Every key is written, defaults included, with its unit as a comment, in the layout the reader
of :mod:`twin.config.loading` takes: :func:`scenario_toml` followed by
:func:`twin.config.loading.scenario_from_mapping` gives back an equal :class:`Scenario`.
Layer: config.
"""

from __future__ import annotations

import json
import math
from typing import Any

from twin.config.disturbance import PAPER_PRESETS, ExogenousParams
from twin.config.scenario import Scenario
from twin.config.schema import field_specs, is_schema_class, is_table

__all__ = ["scenario_toml", "toml_value"]


def toml_value(v: Any) -> str:
    """A TOML literal of a schema value (string, bool, int, float, nested tuples)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, tuple | list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def _rows(obj: Any, *, only: set[str] | None = None) -> list[str]:
    rows = []
    for s in field_specs(type(obj)):
        if s.toml == "absent" or (only is not None and s.name not in only):
            continue
        value = getattr(obj, s.name)
        if s.toml == "flatten":
            rows += _rows(value)
        elif is_schema_class(s.annotation) or is_table(s.annotation):
            continue  # a table of its own
        else:
            unit = f"  # [{s.unit}]" if s.unit else ""
            rows.append(f"{s.key} = {toml_value(value)}{unit}")
    return rows


def _disturbance_rows(d: Any) -> list[str]:
    if isinstance(d, ExogenousParams) and d.name in PAPER_PRESETS and d.activation == d.name:
        # a preset: its kind and the values it may override (all of them, as resolved)
        return [f"kind = {toml_value(d.name)}",
                *_rows(d, only={s.name for s in field_specs(ExogenousParams) if s.preset})]
    return [f"kind = {toml_value(d.kind)}", *_rows(d)]


def scenario_toml(s: Scenario) -> str:
    """The TOML text of ``s`` with every key (the tables in the reader's order)."""
    out = _rows(s)
    for spec in field_specs(Scenario):
        value = getattr(s, spec.name)
        if spec.key == "disturbance":
            rows = _disturbance_rows(value)
        elif is_schema_class(type(value)):
            rows = _rows(value)
        else:
            continue
        out += ["", f"[{spec.key}]", *rows]
    return "\n".join(out) + "\n"
