"""The configuration schema: one declaration per field, the error translation, the reference page.

Every scenario field is declared once, on its dataclass, as ``Annotated[type, spec(...)]``:
the type (``Literal`` for choices), the default, the rule (``gt``/``ge``/finite), the unit,
the description and the TOML switch (``toml="required"`` or ``"optional"``: whether a
scenario table must give the key). The classes are
pydantic v2 dataclasses (:func:`schema_dataclass`: frozen, slots, keyword-only, strict), so
:func:`dataclasses.replace`, :func:`dataclasses.fields` and pickling work as for the stdlib
ones; cross-field rules stay in ``__post_init__``.

Errors. pydantic's :class:`~pydantic.ValidationError` never leaves this package:
:func:`translate` turns its first error into the project's one-line message
``"<table>.<key> must <rule>; got <value> [unit]"`` as a :class:`ParameterError` (a
``ValueError``), or a :class:`ConfigError` for choices, missing and unknown keys.

Reference page. :func:`reference_page` renders every table, key, type, unit, default, rule
and description as Markdown (``docs/scenario-schema.md``, written by
``scripts/generate_schema_docs.py``; a test fails when the committed page is stale).
Layer: config; imports :mod:`twin.errors` and pydantic only.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Sequence
from typing import Annotated, Any, Literal

import annotated_types
from pydantic import AllowInfNan, ConfigDict, Field, Strict, ValidationError
from pydantic.dataclasses import dataclass as pydantic_dataclass
from pydantic.fields import FieldInfo

from twin.errors import ConfigError, ParameterError, TwinError

__all__ = [
    "STRICT",
    "Matrix",
    "Number",
    "Vector",
    "field_specs",
    "finite",
    "is_schema_class",
    "is_table",
    "nonnegative",
    "positive",
    "reference_page",
    "schema_dataclass",
    "spec",
    "table_of",
    "translate",
]

#: Strict validation (no bool/str for numbers, no str for bool, no list for a scalar) and no
#: unknown keyword. Tuples are the one lax spot (``Vector``/``Matrix``): TOML and JSON give
#: lists, so the outer container may be a list while its items stay strict numbers.
STRICT = ConfigDict(strict=True, extra="forbid", revalidate_instances="never")

#: A float item of a vector: strict and finite (an int is accepted and stored as a float; a
#: bool, a string, nan or inf is not).
Number = Annotated[float, Strict(), AllowInfNan(False)]
#: A tuple of numbers; a list is accepted and stored as a tuple.
Vector = Annotated[tuple[Number, ...], Strict(False)]
#: A tuple of row tuples; lists of lists are accepted.
Matrix = Annotated[tuple[Vector, ...], Strict(False)]

_TOML_SWITCHES = ("required", "optional", "absent", "flatten")


# ----------------------------------------------------------------------------------------
# field declarations
# ----------------------------------------------------------------------------------------
def spec(*, description: str, unit: str = "", toml: str | None = None, key: str | None = None,
         rule: str | None = None, preset: bool = False, path: bool = False,
         **constraints: Any) -> FieldInfo:
    """The declaration of one field (use as ``Annotated[type, spec(...)] = default``).

    Parameters
    ----------
    description
        One sentence for the reference page.
    unit
        SI unit, printed after the value in errors and on the reference page.
    toml
        ``"required"``: a scenario table must give the key; ``"optional"``: the default
        applies when it is absent; None (the default): optional when the field has a
        default, required when it has none; ``"absent"``: not a TOML key; ``"flatten"``: a nested
        parameter object whose keys sit in the same table (``controller.observer``).
    key
        TOML key when it differs from the field name (``controller.observer``).
    rule
        Replaces the generated rule phrase in errors and on the page (``"an integer >= 0"``).
    preset
        Disturbance fields a paper preset (ah/itw/wn) may override.
    path
        The value may be a file path (a value with a suffix or a folder separator): a
        relative one in a TOML file is resolved against that file's folder.
    constraints
        pydantic constraints (``gt``, ``ge``, ``allow_inf_nan``, ``min_length``).
    """
    if toml is not None and toml not in _TOML_SWITCHES:
        raise ValueError(f"toml must be one of {', '.join(_TOML_SWITCHES)}; got {toml!r}")
    extra = {"unit": unit, "toml": toml, "key": key, "rule": rule, "preset": preset,
             "path": path}
    return Field(description=description,
                 json_schema_extra={k: v for k, v in extra.items() if v not in (None, "", False)},
                 **constraints)


def positive(unit: str, description: str, **kw: Any) -> FieldInfo:
    """A finite number > 0."""
    return spec(description=description, unit=unit, gt=0.0, allow_inf_nan=False, **kw)


def nonnegative(unit: str, description: str, **kw: Any) -> FieldInfo:
    """A finite number >= 0."""
    return spec(description=description, unit=unit, ge=0.0, allow_inf_nan=False, **kw)


def finite(unit: str, description: str, **kw: Any) -> FieldInfo:
    """Any finite number."""
    return spec(description=description, unit=unit, allow_inf_nan=False, **kw)


def schema_dataclass(table: str) -> Callable[[type], type]:
    """Decorator: a frozen, slotted, keyword-only, strict pydantic dataclass of ``table``.

    ``table`` is the TOML path of the class's fields (``"plant"``, ``"controller"``; ``""``
    for the top level), used in messages. Construction errors are translated
    (:func:`translate`), so ``PlantParams(spring_stiffness=-1)`` raises ParameterError.
    """
    def wrap(cls: type) -> type:
        cls = pydantic_dataclass(frozen=True, slots=True, kw_only=True, config=STRICT)(cls)
        validated_init = cls.__init__

        @functools.wraps(validated_init)
        def init(self, *args: Any, **kwargs: Any) -> None:
            try:
                validated_init(self, *args, **kwargs)
            except ValidationError as e:
                raise translate(e, cls) from e

        cls.__init__ = init
        cls.__schema_table__ = table
        return cls
    return wrap


def is_schema_class(obj: Any) -> bool:
    """Whether ``obj`` is a class made by :func:`schema_dataclass`."""
    return isinstance(obj, type) and hasattr(obj, "__schema_table__")


def is_table(annotation: Any) -> bool:
    """Whether a field holds a TOML table: a schema class or a union of them."""
    if typing.get_origin(annotation) in (types.UnionType, typing.Union):
        return all(is_schema_class(a) for a in typing.get_args(annotation))
    return is_schema_class(annotation)


def table_of(cls: type) -> str:
    """The TOML path of ``cls``'s fields."""
    return cls.__schema_table__


@dataclasses.dataclass(frozen=True, slots=True)
class FieldSpec:
    """What the schema says about one field (read from its declaration)."""

    name: str
    key: str
    annotation: Any
    default: Any
    required: bool
    toml: str
    unit: str
    rule: str | None
    preset: bool
    description: str
    constraints: tuple
    path: bool = False


def _extra(info: FieldInfo) -> dict[str, Any]:
    extra = info.json_schema_extra
    return extra if isinstance(extra, dict) else {}


@functools.cache
def field_specs(cls: type) -> tuple[FieldSpec, ...]:
    """The :class:`FieldSpec` of every field of a schema class, in declaration order."""
    out = []
    for name, info in cls.__pydantic_fields__.items():
        extra = _extra(info)
        if info.default_factory is not None:
            default = info.default_factory()
        else:
            default = dataclasses.MISSING if info.is_required() else info.default
        out.append(FieldSpec(
            name=name, key=extra.get("key") or name, annotation=info.annotation,
            default=default, required=info.is_required(),
            toml=extra.get("toml", "optional" if not info.is_required() else "required"),
            unit=extra.get("unit", ""), rule=extra.get("rule"), preset=extra.get("preset", False),
            description=info.description or "", constraints=tuple(info.metadata),
            path=extra.get("path", False)))
    return tuple(out)


def _spec_by_name(cls: type, name: Any) -> FieldSpec | None:
    for s in field_specs(cls):
        if s.name == name:
            return s
    return None


# ----------------------------------------------------------------------------------------
# error translation
# ----------------------------------------------------------------------------------------
def _number(value: Any, annotation: Any) -> str:
    """A number as the field holds it: floats after conversion (-1 -> -1.0), ints as ints."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return str(value) if _strip_annotated(annotation) is int else str(float(value))
    return repr(value)


def _strip_annotated(tp: Any) -> Any:
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def choices(annotation: Any) -> tuple[str, ...] | None:
    """The values of a ``Literal`` annotation (optionally wrapped in Annotated), else None."""
    tp = _strip_annotated(annotation)
    return typing.get_args(tp) if typing.get_origin(tp) is Literal else None


def _rule(s: FieldSpec | None, error_type: str, ctx: dict[str, Any], depth: int) -> str:
    """The rule phrase of one pydantic error type ("be positive", "be one of a, b")."""
    if s is not None and s.rule and depth == 0:
        return f"be {s.rule}"
    if error_type == "greater_than":
        return "be positive" if ctx.get("gt") == 0 else f"be > {ctx.get('gt')}"
    if error_type == "greater_than_equal":
        ge = ctx.get("ge")
        return f"be >= {int(ge) if float(ge).is_integer() else ge}"
    if error_type == "less_than":
        return f"be < {ctx.get('lt')}"
    if error_type == "less_than_equal":
        return f"be <= {ctx.get('le')}"
    if error_type == "finite_number":
        return "be finite"
    if error_type in ("float_type", "float_parsing"):
        return "be a number"
    if error_type in ("int_type", "int_from_float", "int_parsing"):
        return "be an integer"
    if error_type in ("bool_type", "bool_parsing"):
        return "be true or false"
    if error_type in ("string_type", "string_too_short"):
        non_empty = error_type == "string_too_short" or (s is not None and any(
            isinstance(c, annotated_types.MinLen) for c in s.constraints))
        return "be a non-empty string" if non_empty else "be a string"
    if error_type in ("tuple_type", "list_type"):
        inner = _strip_annotated(s.annotation) if s is not None else None
        is_matrix = s is not None and depth == 0 and _is_matrix(inner)
        return "be a non-empty list of rows" if is_matrix else "be a list of numbers"
    if error_type in ("dataclass_exact_type", "dataclass_type", "model_type"):
        return f"be a {ctx.get('class_name', 'table')}"
    return f"be valid ({error_type})"


def _is_matrix(tp: Any) -> bool:
    args = typing.get_args(tp)
    return typing.get_origin(tp) is tuple and bool(args) and \
        typing.get_origin(_strip_annotated(args[0])) is tuple


def _name(table: str, key: str, index: Sequence[Any]) -> str:
    head = f"{table}.{key}" if table and key else (table or key)
    return head + "".join(f"[{i}]" for i in index)


def translate(error: ValidationError, cls: type) -> TwinError:
    """The project's one-line error for the first error of ``error`` (raised by ``cls``).

    Errors of ``__post_init__`` (cross-field rules) are the project's own and pass through.
    """
    first = error.errors(include_url=False)[0]
    error_type, loc, value = first["type"], tuple(first["loc"]), first.get("input")
    ctx = first.get("ctx") or {}
    if error_type in ("value_error", "assertion_error") and isinstance(ctx.get("error"),
                                                                        TwinError):
        return ctx["error"]
    table = table_of(cls)
    field = loc[0] if loc else ""
    s = _spec_by_name(cls, field)
    key = s.key if s is not None else str(field)
    index = [i for i in loc[1:] if isinstance(i, int)]
    name = _name(table, key, index)
    if error_type in ("missing", "missing_keyword_only_argument", "missing_argument"):
        return ConfigError(f"{name} must be given; it is missing")
    if error_type in ("unexpected_keyword_argument", "extra_forbidden",
                      "unexpected_positional_argument"):
        return ConfigError(f"{name} is not a known field")
    if error_type == "literal_error" and s is not None and choices(s.annotation):
        return ConfigError(f"{name} must be one of {', '.join(choices(s.annotation))}; "
                           f"got {value!r}")
    if error_type in ("string_type", "string_too_short"):
        return ConfigError(f"{name} must {_rule(s, error_type, ctx, len(index))}; got {value!r}")
    numeric = error_type in ("greater_than", "greater_than_equal", "less_than",
                             "less_than_equal", "finite_number")
    # the unit follows a number that broke a rule, not a value of the wrong type
    unit = s.unit if s is not None and not index and numeric else ""
    got = _number(value, s.annotation if s is not None else float) if numeric else repr(value)
    text = f"{name} must {_rule(s, error_type, ctx, len(index))}; got {got} {unit}".rstrip()
    return ParameterError(text)


# ----------------------------------------------------------------------------------------
# the reference page
# ----------------------------------------------------------------------------------------
def type_name(annotation: Any) -> str:
    """A reader's name of a field type: number, integer, string, list of numbers, ..."""
    tp = _strip_annotated(annotation)
    if typing.get_origin(tp) is Literal:
        return "string"
    if tp is float:
        return "number"
    if tp is bool:
        return "boolean"
    if tp is int:
        return "integer"
    if tp is str:
        return "string"
    if _is_matrix(tp):
        return "list of lists of numbers"
    if typing.get_origin(tp) is tuple:
        return "list of numbers"
    if typing.get_origin(tp) in (types.UnionType, typing.Union):
        return " or ".join(type_name(a) for a in typing.get_args(tp))
    return getattr(tp, "__name__", str(tp))


def rule_text(s: FieldSpec) -> str:
    """The rule of a field as the page shows it."""
    if s.rule:
        return s.rule
    values = choices(s.annotation)
    if values:
        return "one of " + ", ".join(f"`{v}`" for v in values)
    if typing.get_origin(_strip_annotated(s.annotation)) is tuple:
        return "finite entries"
    parts = []
    for c in s.constraints:
        if isinstance(c, annotated_types.Gt):
            parts.append("> 0" if c.gt == 0 else f"> {c.gt}")
        elif isinstance(c, annotated_types.Ge):
            parts.append(f">= {int(c.ge) if float(c.ge).is_integer() else c.ge}")
        elif isinstance(c, annotated_types.MinLen):
            parts.append("non-empty")
    if any(getattr(c, "allow_inf_nan", None) is False for c in s.constraints):
        parts.insert(0, "finite")
    return ", ".join(parts) or "-"


def default_text(s: FieldSpec) -> str:
    """The default as TOML would write it, or ``-`` for none."""
    if s.default is dataclasses.MISSING:
        return "-"
    if is_schema_class(type(s.default)):
        return "(table)"
    return "`" + _toml_value(s.default) + "`"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table_rows(cls: type, *, only: Callable[[FieldSpec], bool] | None = None,
               toml: str | None = None, default: str | None = None) -> list[str]:
    """Markdown rows ``| key | type | unit | default | rule | TOML | description |``.

    Flattened parameter objects contribute their rows; nested tables do not (they have their
    own section). ``toml`` and ``default`` replace those columns (a preset's overrides are
    optional and default to the preset's values).
    """
    rows = []
    for s in field_specs(cls):
        if s.toml == "flatten":
            rows += table_rows(s.annotation)
            continue
        if s.toml == "absent" or is_table(s.annotation):
            continue
        if only is not None and not only(s):
            continue
        rows.append("| " + " | ".join(_cell(x) for x in (
            f"`{s.key}`", type_name(s.annotation), s.unit or "-", default or default_text(s),
            rule_text(s), toml or s.toml, s.description)) + " |")
    return rows


HEADER = ("| key | type | unit | default | rule | TOML | description |\n"
          "|---|---|---|---|---|---|---|")

_INTRO = """# Scenario schema (generated)

Generated by `scripts/generate_schema_docs.py` from the field declarations in `twin/config/`
(`twin.config.schema.reference_page`); do not edit by hand — a test fails when this page and
the schema differ.

A scenario is a TOML file with the top-level keys below and the tables `[plant]`,
`[disturbance]`, `[controller]`, `[reference]` and `[simulation]`, and optionally
`[sensors]` (off when absent). `extends = "<name>"` starts
from a shipped scenario (`paper-ah`, `paper-itw`, `paper-wn`) or another file and overrides
tables or keys. Column *TOML*: `required` keys must be given (unless inherited through
`extends`), `optional` keys take the default. Only `name` and the `[disturbance]` table (its
`kind`, and a plain signal's magnitudes) are required: a minimal file is

```toml
name = "mine"
[disturbance]
kind = "itw"
```

and a table left out takes its defaults. Relative paths in a file (`extends`,
`controller.gains`) are resolved against the file's folder. Units are SI. A bad value is
reported on one line as `<table>.<key> must <rule>; got <value> [unit]` (exit code 2); an
unknown key as `<table>.<key> is not a known field (in <file>); did you mean <table>.<key>?`
with the closest known key. `twin scenario show NAME|FILE.toml` prints a scenario with every
key resolved (defaults filled in), as TOML that loads back to the same scenario.
"""


def reference_page() -> str:
    """The Markdown reference of every scenario table and key (``docs/scenario-schema.md``)."""
    from twin.config.control import ControllerParams, ReferenceParams
    from twin.config.disturbance import DISTURBANCE_KINDS, SIGNAL_TYPES, ExogenousParams
    from twin.config.plant import PlantParams
    from twin.config.scenario import Scenario, SimulationParams
    from twin.config.sensors import SensorParams

    def section(title: str, intro: str, rows: Sequence[str]) -> list[str]:
        return [f"## {title}", "", intro, "", HEADER, *rows, ""]

    kinds = ", ".join(f"`{k}`" for k in DISTURBANCE_KINDS)
    kind_row = ("| `kind` | string | - | - | one of " + kinds + " | required | Which "
                "disturbance: a paper preset, a general exogenous model (5), or a signal. |")
    out = [_INTRO]
    out += section("Top level", "Keys outside any table.", table_rows(Scenario))
    out += section("[plant]", "Physical parameters, eq. (1)-(3) and Table 1. Keys not given "
                   "take the values of the chosen `variant` (the defaults shown are those of "
                   "`consistent`; `table1` and `paper` use M = 19.39 kg, l = 1.56 m).",
                   table_rows(PlantParams))
    out += section("[disturbance]: kind = ah, itw, wn", "The exogenous models of Sec. V as "
                   "printed (errata E9 for itw); these keys may override the preset.",
                   [kind_row, *table_rows(ExogenousParams, only=lambda s: s.preset,
                                          toml="optional", default="the preset's")])
    out += section("[disturbance]: kind = exogenous", "A general exogenous model (5): "
                   "ε' = M1 ε + ℵ* Ψ(ε), σ2 = M2 ε.", [kind_row, *table_rows(ExogenousParams)])
    for kind, cls in SIGNAL_TYPES.items():
        doc = (cls.__doc__ or "").strip().splitlines()[0]
        out += section(f"[disturbance]: kind = {kind}", doc, [kind_row, *table_rows(cls)])
    out += section("[controller]", "Gains of the controller (10) and the options of the "
                   "observer (9) and adaptive law (17).", table_rows(ControllerParams))
    out += section("[reference]", "Tracking target and velocity bound (Sec. V).",
                   table_rows(ReferenceParams))
    out += section("[simulation]", "Time grid, engine and initial state; periods must be "
                   "integer multiples of `dt`.", table_rows(SimulationParams))
    out += section("[sensors]", "What the controller sees (optional table; every key "
                   "optional): encoders, a current sensor, velocity estimates, latency. "
                   "Off by default: without the table, or with `enabled = false`, the "
                   "controller reads the exact state as printed (docs/sensors.md).",
                   table_rows(SensorParams))
    return "\n".join(out).rstrip("\n") + "\n"


# ----------------------------------------------------------------------------------------
# validators of rules a field type does not express (shapes across fields, presets)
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
