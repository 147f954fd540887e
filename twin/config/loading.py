"""Scenario TOML: shipped scenarios, ``extends``, and the reader of every table.

A scenario file names its tables ``plant``, ``disturbance``, ``controller``, ``reference`` and
``simulation``; unknown keys and missing required keys are one-line :class:`ConfigError`s.
Layer: config.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from twin.config.control import ControllerParams, ObserverParams, ReferenceParams
from twin.config.disturbance import (
    _SIGNAL_TYPES,
    DISTURBANCE_KINDS,
    PAPER_PRESETS,
    DisturbanceParams,
    ExogenousParams,
    paper_exogenous,
)
from twin.config.plant import PLANT_VARIANTS, PlantParams
from twin.config.scenario import Scenario, SimulationParams
from twin.config.schema import _choice, _vector
from twin.errors import ConfigError

__all__ = [
    "available_scenarios",
    "load_scenario",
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


def _read_toml(source: str | Path) -> tuple[dict[str, Any], str]:
    """Return the parsed TOML of a scenario name or file path, and a label for messages."""
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise ConfigError(
                f"config file must be readable; got {str(path)!r} ({e.strerror})") from e
        label = str(path)
    else:
        name = str(source)
        if name not in available_scenarios():
            raise ConfigError(
                f"scenario must be one of {', '.join(available_scenarios())} or a .toml file; "
                f"got {name!r}"
            )
        text = resources.files(_SCENARIO_PACKAGE).joinpath(f"{name}.toml").read_text("utf-8")
        label = name
    try:
        return tomllib.loads(text), label
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config {label} must be valid TOML; {e}") from e


def load_scenario(source: str | Path = "paper-ah") -> Scenario:
    """Load a scenario by shipped name (``paper-ah``) or from a TOML file.

    A file may start from a shipped scenario with ``extends = "paper-itw"`` and override
    tables or fields; without ``extends`` every required field must be present.

    Raises
    ------
    ConfigError
        Unreadable or malformed file, unknown or missing field, invalid value.
    """
    data, label = _read_toml(source)
    seen = {label}
    while "extends" in data:
        base_name = data.pop("extends")
        if not isinstance(base_name, str) or base_name in seen:
            raise ConfigError(f"extends must name another scenario; got {base_name!r} in {label}")
        seen.add(base_name)
        base, _ = _read_toml(base_name)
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
    """Reads one TOML table, naming missing and unknown keys in errors."""

    def __init__(self, data: Any, path: str, label: str):
        if not isinstance(data, Mapping):
            raise ConfigError(f"{path} must be a table; got {data!r} in {label}")
        self.data, self.path, self.label = dict(data), path, label
        self.used: set[str] = set()

    def required(self, key: str) -> Any:
        if key not in self.data:
            raise ConfigError(f"{self.path}.{key} must be given; it is missing in {self.label}")
        self.used.add(key)
        return self.data[key]

    def optional(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        return self.data.get(key, default)

    def table(self, key: str) -> _Table:
        return _Table(self.required(key), f"{self.path}.{key}".lstrip("."), self.label)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ConfigError(
                f"{self.path}.{unknown[0]}".lstrip(".")
                + f" is not a known field (in {self.label})"
            )


def _plant_from(t: _Table) -> PlantParams:
    variant = t.required("variant")
    _choice("plant.variant", variant, PLANT_VARIANTS)
    names = [f.name for f in dataclasses.fields(PlantParams) if f.name != "variant"]
    overrides = {n: t.optional(n) for n in names if n in t.data}
    t.finish()
    return PlantParams.for_variant(variant, **overrides)


def _disturbance_from(t: _Table) -> DisturbanceParams:
    kind = t.required("kind")
    _choice("disturbance.kind", kind, DISTURBANCE_KINDS)
    if kind in PAPER_PRESETS:
        base = paper_exogenous(kind)
        changes = {k: t.optional(k) for k in ("M1", "M2", "aleph", "eps0") if k in t.data}
        t.finish()
        return dataclasses.replace(base, **changes) if changes else base
    if kind == "exogenous":
        out = ExogenousParams(
            name=t.optional("name", "exogenous"),
            M1=t.required("M1"), M2=t.required("M2"), aleph=t.required("aleph"),
            activation=t.required("activation"), eps0=t.required("eps0"),
        )
        t.finish()
        return out
    cls = _SIGNAL_TYPES[kind]
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "name"}
    values = {}
    for name, f in fields.items():
        has_default = f.default is not dataclasses.MISSING
        if name in t.data or not has_default:
            values[name] = t.required(name)
    t.finish()
    return cls(**values)


def scenario_from_mapping(data: Mapping[str, Any], *, label: str = "<mapping>") -> Scenario:
    """Build a :class:`Scenario` from the parsed TOML mapping (see :func:`load_scenario`)."""
    top = _Table(data, "", label)
    name = top.required("name")
    description = top.optional("description", "")
    plant = _plant_from(top.table("plant"))
    disturbance = _disturbance_from(top.table("disturbance"))

    c = top.table("controller")
    observer = ObserverParams(
        variant=c.required("observer"),
        aleph_sign=c.required("aleph_sign"),
        adaptation_rate=c.required("adaptation_rate"),
        adaptation_weight=c.optional("adaptation_weight", "gains"),
    )
    controller = ControllerParams(gains=c.required("gains"), observer=observer)
    c.finish()

    r = top.table("reference")
    reference = ReferenceParams(y_d=r.required("y_d"), x2d=r.required("x2d"),
                                ramp_rate=r.required("ramp_rate"))
    r.finish()

    s = top.table("simulation")
    simulation = SimulationParams(
        duration=s.required("duration"),
        dt=s.required("dt"),
        control_period=s.required("control_period"),
        record_period=s.optional("record_period", 1e-3),
        engine=s.optional("engine", "reference"),
        seed=s.optional("seed", 0),
        divergence_limit=s.optional("divergence_limit", 1e6),
        x0=_vector("simulation.x0", s.required("x0"), 5),
    )
    s.finish()
    top.finish()
    return Scenario(
        name=name, description=description, plant=plant, disturbance=disturbance,
        controller=controller, reference=reference, simulation=simulation,
    )
