"""Scenario TOML: shipped scenarios, ``extends``, and one generic reader for every table.

A scenario file names its tables ``plant``, ``disturbance``, ``controller``, ``reference`` and
``simulation``, and optionally ``sensors``. The reader is generic over the schema dataclasses
(:mod:`twin.config.schema`):
a table becomes the class of its field, keys are the fields' TOML keys, and each field's
``toml`` switch says whether the key must be given. The disturbance table is dispatched on
``kind`` (a paper preset ah/itw/wn with optional overrides of M1, M2, aleph, eps0; a general
``exogenous`` model; or a plain signal). Missing and unknown keys are one-line
:class:`ConfigError`s naming the key and the file. Layer: config.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from twin.config.control import ReferenceParams
from twin.config.disturbance import (
    DISTURBANCE_KINDS,
    PAPER_PRESETS,
    SIGNAL_TYPES,
    CsvSignalParams,
    DisturbanceParams,
    ExogenousParams,
    paper_exogenous,
)
from twin.config.limits import DEFAULT_LIMITS, read_config_text
from twin.config.plant import PlantParams
from twin.config.scenario import Scenario
from twin.config.schema import _choice, field_specs, is_schema_class
from twin.config.signals import read_signal_csv, resolve_relative
from twin.errors import ConfigError

__all__ = [
    "available_scenarios",
    "load_scenario",
    "read_disturbance",
    "read_reference_over",
    "read_table",
    "scenario_from_mapping",
]


# ----------------------------------------------------------------------------------------
# TOML
# ----------------------------------------------------------------------------------------
_SCENARIO_PACKAGE = "twin.config.scenarios"


def available_scenarios() -> tuple[str, ...]:
    """Names of the scenarios shipped with the package (``twin/config/scenarios/*.toml``)."""
    root = resources.files(_SCENARIO_PACKAGE)
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))


def _read_toml(source: str | Path,
               max_bytes: int = DEFAULT_LIMITS.config_bytes) -> tuple[dict[str, Any], str]:
    """Return the parsed TOML of a scenario name or file path, and a label for messages.

    A file's relative paths (``extends`` and the schema's path fields) are resolved against
    its folder (:func:`_resolve_paths`).
    """
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        # a regular file of at most max_bytes, UTF-8 (no FIFO, /dev/zero or a 48 MB file)
        text = read_config_text(path, label="config file", max_bytes=max_bytes)
        label = str(path)
        data = _parse(text, label)
        _resolve_paths(data, path.parent)
        return data, label
    else:
        name = str(source)
        if name not in available_scenarios():
            raise ConfigError(
                f"scenario must be one of {', '.join(available_scenarios())} or a .toml file; "
                f"got {name!r}"
            )
        text = resources.files(_SCENARIO_PACKAGE).joinpath(f"{name}.toml").read_text("utf-8")
        label = name
    return _parse(text, label), label


def _parse(text: str, label: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config {label} must be valid TOML; {e}") from e
    except RecursionError as e:  # tomllib recurses per nesting level (> ~3000 overflows)
        raise ConfigError(f"config {label} must nest tables and arrays at most a few "
                          "hundred levels deep; got deeper nesting") from e


def _looks_like_path(value: str) -> bool:
    """A value with a suffix or a folder separator (``gains.json``, ``runs/g``), not a keyword."""
    return bool(Path(value).suffix) or "/" in value or "\\" in value


def _path_keys(cls: type = Scenario, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """TOML key paths of the schema's path fields (``("controller", "gains")``)."""
    out = []
    for s in field_specs(cls):
        if s.toml == "flatten":
            out += _path_keys(s.annotation, prefix)
        elif is_schema_class(s.annotation):
            out += _path_keys(s.annotation, (*prefix, s.key))
        elif s.path:
            out.append((*prefix, s.key))
    return out


def _resolve_paths(data: dict[str, Any], folder: Path) -> None:
    """Make the relative paths of a file's mapping absolute against ``folder``, in place."""
    extends = data.get("extends")
    if isinstance(extends, str) and _looks_like_path(extends) \
            and not Path(extends).is_absolute():
        data["extends"] = str(folder / extends)
    for keys in _path_keys():
        table = data
        for k in keys[:-1]:
            table = table.get(k) if isinstance(table, Mapping) else None
        value = table.get(keys[-1]) if isinstance(table, Mapping) else None
        if isinstance(value, str) and _looks_like_path(value) and not Path(value).is_absolute():
            table[keys[-1]] = str(folder / value)


def load_scenario(source: str | Path = "paper-ah", *,
                  max_bytes: int = DEFAULT_LIMITS.config_bytes) -> Scenario:
    """Load a scenario by shipped name (``paper-ah``) or from a TOML file.

    A file may start from a shipped scenario with ``extends = "paper-itw"`` (or another
    file) and override tables or fields; without ``extends`` the keys not given take their
    defaults (``docs/scenario-schema.md``; only ``name`` and ``[disturbance] kind`` are
    required). Relative paths in a file (``extends``, ``controller.gains``) are resolved
    against the file's folder, not the working directory.

    Raises
    ------
    ConfigError
        Unreadable or malformed file, not a regular file, larger than ``max_bytes``
        (:class:`twin.config.limits.Limits`), unknown or missing field, invalid value.
    """
    data, label = _read_toml(source, max_bytes)
    seen = {label}
    while "extends" in data:
        base_name = data.pop("extends")
        if not isinstance(base_name, str) or base_name in seen:
            raise ConfigError(f"extends must name another scenario; got {base_name!r} in {label}")
        seen.add(base_name)
        base, _ = _read_toml(base_name, max_bytes)
        data = _merge(base, data)
    return scenario_from_mapping(data, label=label)


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


class _Table:
    """Reads one TOML table, naming missing and unknown keys in errors.

    ``known`` holds the keys the table may have (set by the schema reader); an unknown key
    is reported with the closest of them (:func:`difflib.get_close_matches`), and a missing
    required key whose misspelling is present is reported as that unknown key.
    """

    def __init__(self, data: Any, path: str, label: str):
        if not isinstance(data, Mapping):
            raise ConfigError(f"{path} must be a table; got {data!r} in {label}")
        self.data, self.path, self.label = dict(data), path, label
        self.used: set[str] = set()
        self.known: set[str] = set()

    def key(self, key: str) -> str:
        """The dotted name of ``key`` in this table (for messages)."""
        return f"{self.path}.{key}".lstrip(".")

    def _closest(self, key: str, among: set[str]) -> str | None:
        # 0.6: difflib's default ratio; "sping_stiffness" -> "spring_stiffness" is 0.97,
        # unrelated keys of the schema stay below it
        close = difflib.get_close_matches(key, sorted(among), n=1, cutoff=0.6)
        return close[0] if close else None

    def _unknown_error(self, key: str, closest: str | None = None) -> ConfigError:
        if closest is None:
            closest = self._closest(key, (self.known | self.used) - {key})
        hint = f"; did you mean {self.key(closest)}?" if closest else ""
        return ConfigError(f"{self.key(key)} is not a known field (in {self.label}){hint}")

    def required(self, key: str) -> Any:
        if key not in self.data:
            strangers = set(self.data) - self.known - self.used
            typo = self._closest(key, strangers)
            if typo is not None:  # a misspelt required key: name the key that is there
                raise self._unknown_error(typo, key)
            raise ConfigError(f"{self.key(key)} must be given; it is missing in {self.label}")
        self.used.add(key)
        return self.data[key]

    def optional(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        return self.data.get(key, default)

    def table(self, key: str) -> _Table:
        return _Table(self.required(key), self.key(key), self.label)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise self._unknown_error(unknown[0])


def _toml_keys(cls: type) -> set[str]:
    """Every TOML key of ``cls``'s table (flattened parameter objects included)."""
    keys: set[str] = set()
    for s in field_specs(cls):
        if s.toml == "flatten":
            keys |= _toml_keys(s.annotation)
        elif s.toml != "absent":
            keys.add(s.key)
    return keys


def _values(cls: type, t: _Table, *, only: Any = None) -> dict[str, Any]:
    """Keyword arguments of ``cls`` read from ``t`` by the fields' TOML switches.

    ``only`` limits the keys that may be read (a preset's overrides); every other field is
    left to its default. An optional table that is absent takes its default too.
    """
    t.known |= _toml_keys(cls) if only is None else set(only) | {"kind"}
    values: dict[str, Any] = {}
    for s in field_specs(cls):
        if s.toml == "absent" or (only is not None and s.name not in only):
            continue
        if s.toml == "flatten":
            values[s.name] = _construct(s.annotation, _values(s.annotation, t))
        elif is_schema_class(s.annotation) or s.annotation == DisturbanceParams:
            if s.key not in t.data and s.toml == "optional":
                t.used.add(s.key)
                continue  # the field's default (a whole default table)
            sub = t.table(s.key)
            values[s.name] = (read_disturbance(sub) if s.annotation == DisturbanceParams
                              else read_table(s.annotation, sub))
        elif s.toml == "required" and only is None:
            values[s.name] = t.required(s.key)
        elif s.key in t.data:
            values[s.name] = t.optional(s.key)
    return values


def _construct(cls: type, values: dict[str, Any]) -> Any:
    if cls is PlantParams:  # the preset of the variant, with the given fields over it
        variant = values.pop("variant", next(f.default for f in field_specs(PlantParams)
                                               if f.name == "variant"))
        return PlantParams.for_variant(variant, **values)
    return cls(**values)


def read_table(cls: type, t: _Table) -> Any:
    """An instance of the schema class ``cls`` from table ``t`` (all its keys checked)."""
    values = _values(cls, t)
    t.finish()
    if cls is ReferenceParams and values.get("kind") == "trajectory":
        values.update(_read_trajectory(values.get("path", ""), t))
    return _construct(cls, values)


def _read_trajectory(path: Any, t: _Table) -> dict[str, tuple[float, ...]]:
    """``reference.kind = "trajectory"``: the samples of the CSV at ``path`` (t, r, ṙ, r̈)."""
    if not isinstance(path, str) or not path:
        raise ConfigError(f"{t.key('path')} must name the trajectory CSV for kind "
                          f"trajectory; got {path!r}")
    cols = read_signal_csv(resolve_relative(path, t.label), required=("t", "r"),
                           optional=("r_dot", "r_ddot"),
                           units={"r": "rad", "r_dot": "rad/s", "r_ddot": "rad/s²"})
    return {f"trajectory_{name}": cols[name] for name in ("t", "r", "r_dot", "r_ddot")
            if name in cols}


def read_disturbance(t: _Table) -> DisturbanceParams:
    """The ``[disturbance]`` table, dispatched on ``kind``."""
    kind = t.required("kind")
    _choice("disturbance.kind", kind, DISTURBANCE_KINDS)
    if kind in PAPER_PRESETS:
        base = paper_exogenous(kind)
        overrides = {s.name for s in field_specs(ExogenousParams) if s.preset}
        changes = _values(ExogenousParams, t, only=overrides)
        t.finish()
        return dataclasses.replace(base, **changes) if changes else base
    cls = ExogenousParams if kind == "exogenous" else SIGNAL_TYPES[kind]
    if kind == "csv":
        return _read_csv_signal(t)
    return read_table(cls, t)


def _read_csv_signal(t: _Table) -> CsvSignalParams:
    """``kind = "csv"``: the file named by ``path`` (relative to the config file) is read now."""
    values = _values(CsvSignalParams, t)
    t.finish()
    path = values["path"]
    if not isinstance(path, str) or not path:
        raise ConfigError(f"{t.key('path')} must be a non-empty string; got {path!r}")
    cols = read_signal_csv(resolve_relative(path, t.label), required=("t", "value"),
                           units={"value": "V or N·m"})
    return CsvSignalParams(**values, t=cols["t"], value=cols["value"])


def read_reference_over(base: Any, t: _Table) -> Any:
    """A ``[reference]``-like table read over ``base`` (a ReferenceParams): keys not given
    keep ``base``'s values (a campaign's ``[references.<label>]``)."""
    cls = type(base)
    given = dict(t.data)
    for s in field_specs(cls):
        if s.toml != "absent" and s.key not in given:
            given[s.key] = getattr(base, s.name)
    merged = _Table(given, t.path, t.label)
    return read_table(cls, merged)


def scenario_from_mapping(data: Mapping[str, Any], *, label: str = "<mapping>") -> Scenario:
    """Build a :class:`Scenario` from the parsed TOML mapping (see :func:`load_scenario`)."""
    return read_table(Scenario, _Table(data, "", label))
