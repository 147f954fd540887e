"""Property-based: any scenario TOML gives a documented exit code, one line, nothing outside.

Hypothesis draws scenario files (``extends = "paper-ah"`` plus overrides of the schema's keys
with valid, boundary and hostile values; sometimes raw bytes) and runs ``twin simulate`` on
each in a fresh working folder. For every file:

- the exit code is 0, 2, 3 or 4 (never 1, an internal error);
- stderr holds no traceback;
- no file appears outside the output folder (the working folder holds the TOML and, at
  most, the output folder and nothing else);
- the output folder is absent (refused, exit 2 or 3) or one complete set (its files are
  exactly the list in ``.twin-outputs.json``).

Cheap by default (a few examples, runs capped at 2000 steps); ``-m slow`` runs many more.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import tempfile
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from twin.cli import main  # noqa: E402
from twin.io.outputs import MANIFEST  # noqa: E402

#: Step cap of every drawn run: a longer one is refused (exit 2) before it allocates; keeps an
#: example below a second of simulation.
MAX_STEPS = 2000
ALLOWED = {0, 2, 3, 4}

_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e-4, 1e-3, 0.01, 0.05, 1.0, 25.0, 1e9, 1e15, 1e308,
                     -1.0, -1e-4]),
    st.integers(min_value=-(2**70), max_value=2**70),
)
#: Values a user would write (repeated: one_of picks each branch alike, so most drawn files
#: reach the simulation rather than stopping at the first hostile value).
_plausible = st.floats(min_value=1e-3, max_value=50.0)
_values = st.one_of(_plausible, _plausible, _plausible, _plausible, _numbers, st.booleans(),
                    st.text(max_size=12), st.lists(_numbers, max_size=6))

#: (table, key) pairs of the schema (docs/scenario-schema.md), plus an unknown one.
KEYS = [
    ("", "name"), ("plant", "variant"), ("plant", "spring_stiffness"),
    ("plant", "link_inertia"), ("plant", "resistance"), ("plant", "inductance"),
    ("plant", "pole_pairs"), ("plant", "gravity"), ("plant", "voltage_limit"),
    ("plant", "link_mass"), ("reference", "y_d"), ("reference", "x2d"),
    ("reference", "ramp_rate"), ("simulation", "duration"), ("simulation", "dt"),
    ("simulation", "control_period"), ("simulation", "record_period"),
    ("simulation", "seed"), ("simulation", "divergence_limit"), ("simulation", "x0"),
    ("controller", "gains"), ("controller", "observer"), ("controller", "adaptation_rate"),
    ("disturbance", "kind"), ("disturbance", "amplitude"), ("disturbance", "frequency_hz"),
    ("disturbance", "std"), ("disturbance", "bandwidth_hz"), ("simulation", "no_such_key"),
]
_kinds = st.sampled_from(["ah", "itw", "wn", "none", "step", "sine", "triangle", "noise",
                          "exogenous", "bogus"])


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string for these characters
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


@st.composite
def scenario_files(draw) -> bytes:
    if draw(st.integers(0, 9)) == 0:  # one in ten: not TOML at all
        return draw(st.binary(max_size=64))
    chosen = draw(st.lists(st.sampled_from(KEYS), max_size=5, unique=True))
    tables: dict[str, dict[str, str]] = {}
    for table, key in chosen:
        value = draw(_kinds) if key == "kind" else draw(_values)
        tables.setdefault(table, {})[key] = _toml_value(value)
    # short runs unless the draw overrides them (then the step cap decides)
    sim = tables.setdefault("simulation", {})
    sim.setdefault("duration", "0.05")
    lines = ['extends = "paper-ah"', *(f"{k} = {v}" for k, v in tables.pop("", {}).items())]
    for table, items in tables.items():
        lines.append(f"[{table}]")
        lines.extend(f"{k} = {v}" for k, v in items.items())
    return ("\n".join(lines) + "\n").encode("utf-8")


def _check_one(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cfg = work / "s.toml"
        cfg.write_bytes(data)
        out = work / "out"
        err = io.StringIO()
        cwd = os.getcwd()
        os.chdir(work)
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = main(["simulate", "--config", str(cfg), "--out", str(out), "--no-plots",
                             "--quiet", "--no-fast", "--max-steps", str(MAX_STEPS)])
        finally:
            os.chdir(cwd)
        text = err.getvalue()
        hypothesis.event(f"exit {code}")  # the mix of outcomes: --hypothesis-show-statistics
        assert code in ALLOWED, (code, text, data)
        assert "Traceback" not in text, text
        assert text.count("\n") <= 2, text  # the error line (+ a "partial results" note)
        assert sorted(p.name for p in work.iterdir()) in (["s.toml"], ["out", "s.toml"]), \
            sorted(p.name for p in work.iterdir())
        if code in (2, 3):
            assert not out.exists()  # refused before any work: no folder at all
        if out.exists():
            listed = json.loads((out / MANIFEST).read_text())["files"]
            files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
            assert sorted([*listed, MANIFEST]) == files


_common = {"deadline": None, "derandomize": True, "database": None,
           "suppress_health_check": [HealthCheck.too_slow]}


@settings(max_examples=12, **_common)
@given(scenario_files())
def test_any_scenario_file_is_a_documented_outcome(data):
    _check_one(data)


@pytest.mark.slow
@settings(max_examples=100, **{**_common, "derandomize": False})
@given(scenario_files())
def test_any_scenario_file_is_a_documented_outcome_many(data):
    _check_one(data)
