"""Campaigns: many closed-loop runs over controllers × disturbances × parameter errors × engines.

Source: Zhou, Lin, Yi, IEEE Access (shared ``paper/paper.md``); the DOBC of eq. (9), (10),
(17) against the baselines of :mod:`twin.baselines`, under the paper's disturbances (5) and
unmodelled ones, with the plant parameters of Table 1 off by a relative error.

Three layers, as elsewhere in `twin`:

- values: :class:`CampaignSpec` (a validated campaign TOML, :func:`load_campaign`) expands
  into :class:`RunSpec` values (:func:`expand`), each with a stable :attr:`RunSpec.run_id`
  (a hash of everything that determines its result);
- a pure worker, :func:`execute_run`: one run -> one result row (a flat dict, :data:`COLUMNS`);
  a run that diverges is a row with ``status = "diverged"``, never a missing row;
- the orchestrator :func:`run_campaign`: runs the pending rows on an executor
  (:class:`LocalExecutor`, a process pool; :class:`DaskExecutor`, a Dask cluster), appends
  them to ``DIR/parts/`` one atomically written part file per batch, and merges them; a
  second call on the same ``DIR`` resumes: rows already in a part file are not run again.

Model error. A run's *controller* is designed for the nominal plant (the DOBC's coefficients
(9)/(10) from the nominal A*, B*, C*; PID and ADRC tuned on the nominal rigid-body model; LQR
solved on the nominal (7)); only the *simulated* plant carries the error
(true value = nominal·(1 + δ)). :func:`controller_for` builds the controller from
:attr:`RunSpec.design` (nominal) and :func:`execute_run` simulates :attr:`RunSpec.simulated`
(perturbed) with it, through ``simulate(..., controller=...)``. A perturbed ``consistent``
plant whose motor can no longer hold the link (m·g·l >= stall torque) is rejected by
:class:`twin.params.PlantParams`; the run is recorded with ``status = "rejected"``.

Dask is optional (the ``dask`` extra) and imported only by :class:`DaskExecutor`; pyarrow is
optional and only used to write ``results.parquet``.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import time
import tomllib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from twin.baselines import BASELINES, make_controller
from twin.controller import Controller
from twin.errors import ConfigError, ParameterError, SimulationError, TwinError
from twin.gains import Gains, gains_to_dict, resolve_gains
from twin.io import write_json, write_text, write_with
from twin.metrics import summarize
from twin.params import (
    ENGINES,
    DisturbanceParams,
    PlantParams,
    Scenario,
    SimulationParams,
    _disturbance_from,
    _Table,
    load_scenario,
)
from twin.simulate import simulate

__all__ = [
    "COLUMNS",
    "PERTURBABLE",
    "CampaignResult",
    "CampaignSpec",
    "DaskExecutor",
    "ErrorSet",
    "LocalExecutor",
    "ParameterErrors",
    "RunSpec",
    "available_campaigns",
    "controller_for",
    "error_sets",
    "execute_run",
    "expand",
    "load_campaign",
    "load_rows",
    "perturbed_plant",
    "render_summary",
    "run_campaign",
    "success_by_error",
    "summary_table",
    "write_results",
]

CAMPAIGN_FORMAT = "twin-campaign/1"
#: Version tag hashed into every run id: bump it when a change of `twin` changes results.
RUN_ID_FORMAT = "twin-run/1"
#: Hex digits of a run id (64 bits: a collision among a million runs has odds ~3e-8).
RUN_ID_LENGTH = 16

#: PlantParams fields a campaign may perturb, with the paper's symbols.
PERTURBABLE = {
    "spring_stiffness": "K",
    "link_inertia": "F",
    "rotor_inertia": "J",
    "resistance": "R_s",
    "inductance": "L_s",
    "flux_linkage": "ψ",
    "link_friction": "H",
}
#: Parameters perturbed when a campaign does not name them: the six of the issue.
DEFAULT_PERTURBED = ("spring_stiffness", "link_inertia", "rotor_inertia", "resistance",
                     "inductance", "flux_linkage")

#: Default success band: |y - y_d| over the last 20 % within 1 % of |y_d|, the acceptance
#: band the project's closed-loop tests and ``twin reproduce`` use.
DEFAULT_SUCCESS_BAND = 0.01
#: Default number of runs per part file (the granularity of resume).
DEFAULT_BATCH_SIZE = 8

STATUS_OK = "ok"
STATUS_DIVERGED = "diverged"
STATUS_REJECTED = "rejected"
STATUS_FAILED = "failed"

PARTS_DIR = "parts"
MANIFEST = "campaign.json"
#: One record per call of :func:`run_campaign` on a folder (runs executed, wall time).
SESSIONS = "sessions.json"

_CAMPAIGN_PACKAGE = "twin.campaigns"

#: Metrics copied from :func:`twin.metrics.summarize` into each row.
METRICS = (
    ("iae", "∫|e| dt [rad·s]"),
    ("ise", "∫e² dt [rad²·s]"),
    ("itae", "∫t|e| dt [rad·s²]"),
    ("settling_time", "2 % settling time [s]; empty if never"),
    ("overshoot", "beyond y_d in the direction of travel [rad]"),
    ("final_abs_error", "|e| at the end [rad]"),
    ("tail_max_abs_error", "max |e| over the last 20 % [rad]"),
    ("max_abs_x2", "max |x2| = |q̇| [rad/s]"),
    ("max_abs_u_applied", "max |sat(u + σ2)| [V]"),
    ("saturated_fraction", "fraction of samples at the voltage limit"),
    ("control_energy", "∫sat(u + σ2)² dt [V²·s]"),
    ("sigma_est_rms_error", "RMS(σ2 - σ̂2) [V] (σ̂2 = 0 without an observer)"),
    ("tail_sigma_est_rms_error", "RMS(σ2 - σ̂2) over the last 20 % [V]"),
)

#: Columns of a result row, in order: (name, type, meaning). ``wall_time_s`` is the only
#: column that is not a function of the run's inputs.
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("run_id", "str", "hash of the run's inputs"),
    ("index", "int", "position in the campaign's expansion order"),
    ("campaign", "str", "campaign name"),
    ("controller", "str", "one of twin.baselines.BASELINES"),
    ("disturbance", "str", "disturbance label of the campaign"),
    ("disturbance_class", "str", "its kind: ah, itw, wn, step, sine, triangle, noise, none"),
    ("engine", "str", "physics engine"),
    ("seed", "int", "simulation seed (noise realisation)"),
    ("error_set", "str", "label of the parameter errors"),
    *((f"error_{p}", "float", f"relative error δ of {s} (true = nominal·(1 + δ))")
      for p, s in PERTURBABLE.items()),
    ("error_max_abs", "float", "max |δ| over the parameters"),
    ("status", "str", "ok, diverged, rejected (invalid perturbed plant) or failed"),
    ("diverged", "bool", "the run left simulation.divergence_limit or became non-finite"),
    ("success", "bool", "ok, tail |e| within success_band·|y_d| and max |x2| <= x_2d"),
    ("error", "str", "message of a diverged, rejected or failed run"),
    *((name, "float", meaning) for name, meaning in METRICS),
    ("x2_ratio", "float", "max |x2| / x_2d"),
    ("y_d", "float", "target [rad]"),
    ("x2d", "float", "velocity bound x_2d [rad/s]"),
    ("duration_s", "float", "requested simulated time [s]"),
    ("simulated_s", "float", "simulated time reached [s]"),
    ("wall_time_s", "float", "wall-clock time of the run [s]"),
)
COLUMN_NAMES = tuple(c[0] for c in COLUMNS)
#: Columns that depend only on a run's inputs (what must agree between executors).
DETERMINISTIC_COLUMNS = tuple(c for c in COLUMN_NAMES if c != "wall_time_s")


# ----------------------------------------------------------------------------------------
# values
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class ErrorSet:
    """Relative errors of the simulated plant's parameters: true = nominal·(1 + δ).

    Attributes
    ----------
    label
        ``"nominal"``, ``"K+20%"`` (one parameter at one level) or ``"random-3"``.
    errors
        (parameter, δ) pairs; parameters are :data:`PERTURBABLE` names. [-]
    """

    label: str
    errors: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        for name, delta in self.errors:
            if name not in PERTURBABLE:
                raise ConfigError(f"parameter error must name one of {', '.join(PERTURBABLE)}; "
                                  f"got {name!r}")
            if not (math.isfinite(delta) and delta > -1.0):
                raise ConfigError(f"relative error of {name} must be finite and > -1; "
                                  f"got {delta}")

    @property
    def max_abs(self) -> float:
        """max |δ| over the parameters (0 for the nominal plant)."""
        return max((abs(d) for _, d in self.errors), default=0.0)

    def delta(self, name: str) -> float:
        """δ of parameter ``name`` (0 when it is not perturbed)."""
        return dict(self.errors).get(name, 0.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class ParameterErrors:
    """How a campaign perturbs the simulated plant.

    Attributes
    ----------
    parameters
        Perturbed :data:`PERTURBABLE` fields.
    nominal
        Include the unperturbed plant.
    levels
        One-at-a-time grid: each parameter alone at each relative level (e.g. -0.2, 0.2).
    random
        Number of seeded random draws, every parameter uniform in ±``magnitude`` at once.
    magnitude
        Half-width of the random draws. [-]
    """

    parameters: tuple[str, ...] = DEFAULT_PERTURBED
    nominal: bool = True
    levels: tuple[float, ...] = ()
    random: int = 0
    magnitude: float = 0.2

    def __post_init__(self) -> None:
        if not self.parameters:
            raise ConfigError("parameter_errors.parameters must name at least one parameter; "
                              "got []")
        for p in self.parameters:
            if p not in PERTURBABLE:
                raise ConfigError(f"parameter_errors.parameters must be among "
                                  f"{', '.join(PERTURBABLE)}; got {p!r}")
        if len(set(self.parameters)) != len(self.parameters):
            raise ConfigError(f"parameter_errors.parameters must not repeat a name; got "
                              f"{list(self.parameters)}")
        for lv in self.levels:
            if not (math.isfinite(lv) and lv > -1.0 and lv != 0.0):
                raise ConfigError(f"parameter_errors.levels must be finite, > -1 and nonzero; "
                                  f"got {lv}")
        if not (0.0 < self.magnitude < 1.0):
            raise ConfigError(f"parameter_errors.magnitude must be in (0, 1); "
                              f"got {self.magnitude}")
        if not (self.nominal or self.levels or self.random):
            raise ConfigError("parameter_errors must give at least one plant (nominal = true, "
                              "levels or random); got none")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class CampaignSpec:
    """A validated campaign: the axes of the grid and how the runs are sampled.

    Runs are the product errors × disturbances × controllers × engines × seeds (in that
    nesting order), optionally a seeded random subset of ``sample`` of them.

    Attributes
    ----------
    name, description
        Label and free text.
    base
        Scenario every run starts from (plant, reference, observer options, simulation).
    gains
        DOBC gains (``k-only`` drops their observer; ``lqr`` reads their design model).
    controllers
        Names from :data:`twin.baselines.BASELINES`.
    disturbances
        (label, class, params) triples; class is the kind (``ah``, ``sine``, ...).
    engines
        Engine names.
    seeds
        Simulation seeds (realisations of noise disturbances).
    errors
        Parameter errors of the simulated plant.
    seed
        Campaign seed: the random parameter draws and the subsample.
    sample
        Number of runs drawn at random from the product, or None for all of it.
    success_band
        Tail error bound as a fraction of |y_d| for a run to count as a success. [-]
    min_success_rate
        Acceptance: (controller, least success rate) pairs; below it the CLI exits 5.
    batch_size
        Runs per part file (resume granularity; does not change results or run ids).
    source
        Where the spec came from (for messages and the manifest).
    """

    name: str
    description: str = ""
    base: Scenario
    gains: Gains
    controllers: tuple[str, ...]
    disturbances: tuple[tuple[str, str, DisturbanceParams], ...]
    engines: tuple[str, ...] = ("reference",)
    seeds: tuple[int, ...] = (0,)
    errors: ParameterErrors = field(default_factory=ParameterErrors)
    seed: int = 0
    sample: int | None = None
    success_band: float = DEFAULT_SUCCESS_BAND
    min_success_rate: tuple[tuple[str, float], ...] = ()
    batch_size: int = DEFAULT_BATCH_SIZE
    source: str = "<spec>"

    def __post_init__(self) -> None:
        for c in self.controllers:
            if c not in BASELINES:
                raise ConfigError(f"controllers must be among {', '.join(BASELINES)}; got {c!r}")
        for e in self.engines:
            if e not in ENGINES:
                raise ConfigError(f"engines must be among {', '.join(ENGINES)}; got {e!r}")
        for axis in ("controllers", "disturbances", "engines", "seeds"):
            if not getattr(self, axis):
                raise ConfigError(f"{axis} must not be empty; got []")
        labels = [d[0] for d in self.disturbances]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"disturbances must have distinct labels; got {labels}")
        for axis in ("controllers", "engines", "seeds"):
            values = getattr(self, axis)
            if len(set(values)) != len(values):
                raise ConfigError(f"{axis} must not repeat a value; got {list(values)}")
        if not self.success_band > 0.0:
            raise ConfigError(f"success_band must be positive; got {self.success_band}")
        if self.sample is not None and self.sample < 1:
            raise ConfigError(f"sample must be >= 1; got {self.sample}")
        if self.batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1; got {self.batch_size}")
        for c, rate in self.min_success_rate:
            if c not in self.controllers:
                raise ConfigError(f"acceptance.min_success_rate must name a controller of the "
                                  f"campaign ({', '.join(self.controllers)}); got {c!r}")
            if not 0.0 <= rate <= 1.0:
                raise ConfigError(f"acceptance.min_success_rate.{c} must be in [0, 1]; "
                                  f"got {rate}")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class RunSpec:
    """One run of a campaign (picklable: it is what the executors ship to workers).

    Attributes
    ----------
    run_id
        Hash of the inputs (:func:`run_id`): equal ids, equal results.
    index
        Position in the campaign's expansion order.
    campaign
        Campaign name.
    controller, disturbance, disturbance_class, engine, seed
        The grid coordinates.
    error_set
        Parameter errors of the simulated plant.
    design
        Scenario of the nominal plant, with this run's disturbance, engine and seed: what the
        controller is designed for.
    plant
        The perturbed plant that is simulated, or None when it was rejected.
    rejection
        Why the perturbed plant is invalid, else None.
    gains
        DOBC gains of the campaign.
    success_band
        See :class:`CampaignSpec`.
    """

    run_id: str
    index: int
    campaign: str
    controller: str
    disturbance: str
    disturbance_class: str
    engine: str
    seed: int
    error_set: ErrorSet
    design: Scenario
    plant: PlantParams | None
    rejection: str | None = None
    gains: Gains
    success_band: float = DEFAULT_SUCCESS_BAND

    @property
    def simulated(self) -> Scenario:
        """The design scenario with the perturbed plant (what the engine integrates)."""
        if self.plant is None:
            raise ConfigError(f"run {self.run_id} has no valid plant: {self.rejection}")
        return dataclasses.replace(self.design, plant=self.plant)


# ----------------------------------------------------------------------------------------
# config
# ----------------------------------------------------------------------------------------
def available_campaigns() -> tuple[str, ...]:
    """Names of the campaigns shipped with the package (``twin/campaigns/*.toml``)."""
    root = resources.files(_CAMPAIGN_PACKAGE)
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))


def _read(source: str | Path) -> tuple[dict[str, Any], str, Path | None]:
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise ConfigError(f"campaign config must be readable; got {str(path)!r} "
                              f"({e.strerror})") from e
        label, base_dir = str(path), path.parent
    else:
        name = str(source)
        if name not in available_campaigns():
            raise ConfigError(f"campaign must be one of {', '.join(available_campaigns())} or "
                              f"a .toml file; got {name!r}")
        text = resources.files(_CAMPAIGN_PACKAGE).joinpath(f"{name}.toml").read_text("utf-8")
        label, base_dir = name, None
    try:
        return tomllib.loads(text), label, base_dir
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"campaign config {label} must be valid TOML; {e}") from e


def _relative(spec: str, suffix: str, base_dir: Path | None) -> str:
    """A file spec relative to the config file's folder (names of shipped items unchanged)."""
    if base_dir is not None and spec.endswith(suffix) and not Path(spec).is_absolute():
        return str(base_dir / spec)
    return spec


def _str(name: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{name} must be a non-empty string; got {value!r}")
    return value


def _int(name: str, value: Any, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigError(f"{name} must be an integer >= {least}; got {value!r}")
    return value


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number; got {value!r}")
    return float(value)


def _list(name: str, value: Any) -> list[Any]:
    if not isinstance(value, list):
        raise ConfigError(f"{name} must be a list; got {value!r}")
    return value


def _simulation_overrides(t: _Table, base: SimulationParams) -> SimulationParams:
    # engine and seed are axes of the campaign (engines, seeds), not overrides
    allowed = [f.name for f in dataclasses.fields(SimulationParams)
               if f.name not in ("engine", "seed")]
    changes = {n: t.optional(n) for n in allowed if n in t.data}
    t.finish()
    if "x0" in changes:
        changes["x0"] = tuple(_list("simulation.x0", changes["x0"]))
    return dataclasses.replace(base, **changes)


def _errors_from(t: _Table) -> ParameterErrors:
    out = ParameterErrors(
        parameters=tuple(_str("parameter_errors.parameters[]", p) for p in _list(
            "parameter_errors.parameters", t.optional("parameters", list(DEFAULT_PERTURBED)))),
        nominal=t.optional("nominal", True),
        levels=tuple(_number("parameter_errors.levels[]", v)
                     for v in _list("parameter_errors.levels", t.optional("levels", []))),
        random=_int("parameter_errors.random", t.optional("random", 0), 0),
        magnitude=_number("parameter_errors.magnitude", t.optional("magnitude", 0.2)),
    )
    if not isinstance(out.nominal, bool):
        raise ConfigError(f"parameter_errors.nominal must be true or false; got {out.nominal!r}")
    t.finish()
    return out


def load_campaign(source: str | Path, *, gains: str | None = None) -> CampaignSpec:
    """Load a campaign by shipped name (``robustness``) or from a TOML file.

    Fields (top level unless stated): ``name``; ``description``; ``scenario`` (shipped
    name or .toml path, relative to the config's folder); ``gains`` (a spec of
    :func:`twin.gains.resolve_gains` or a .json path; the ``gains`` argument overrides it);
    ``controllers``; ``engines`` [reference]; ``seeds`` [[0]]; ``seed`` [0]; ``sample``;
    ``success_band`` [0.01]; ``batch_size`` [8]; tables ``[simulation]`` (overrides of the
    base scenario's simulation, except engine and seed), ``[disturbances.<label>]`` (``kind``
    and that kind's fields, as in a scenario's ``[disturbance]``), ``[parameter_errors]``
    (``parameters``, ``nominal``, ``levels``, ``random``, ``magnitude``; absent: nominal
    plant only) and ``[acceptance.min_success_rate]`` (controller = least success rate).

    Raises
    ------
    ConfigError
        Unreadable or malformed file, unknown or missing field, invalid value (the message
        names the field).
    """
    data, label, base_dir = _read(source)
    top = _Table(data, "", label)
    name = _str("name", top.required("name"))
    description = top.optional("description", "")
    base = load_scenario(_relative(_str("scenario", top.required("scenario")), ".toml",
                                   base_dir))
    if gains is None:
        gains_spec = _relative(_str("gains", top.required("gains")), ".json", base_dir)
    else:  # the override replaces the file's gains, which need not be valid then
        top.optional("gains")
        gains_spec = gains
    resolved = resolve_gains(gains_spec, base.disturbance.name)
    controllers = tuple(_str("controllers[]", c) for c in _list(
        "controllers", top.required("controllers")))
    engines = tuple(_str("engines[]", e) for e in _list(
        "engines", top.optional("engines", ["reference"])))
    seeds = tuple(_int("seeds[]", s, 0) for s in _list("seeds", top.optional("seeds", [0])))
    seed = _int("seed", top.optional("seed", 0), 0)
    sample = top.optional("sample")
    sample = None if sample is None else _int("sample", sample, 1)
    success_band = _number("success_band", top.optional("success_band", DEFAULT_SUCCESS_BAND))
    batch_size = _int("batch_size", top.optional("batch_size", DEFAULT_BATCH_SIZE), 1)

    simulation = base.simulation
    if "simulation" in top.data:
        simulation = _simulation_overrides(top.table("simulation"), simulation)
    base = dataclasses.replace(base, simulation=simulation)

    dt = top.table("disturbances")
    disturbances = []
    for dlabel in dt.data:
        sub = _Table(dt.optional(dlabel), f"disturbances.{dlabel}", label)
        kind = sub.data.get("kind")
        params = _disturbance_from(sub)
        disturbances.append((dlabel, kind, dataclasses.replace(params, name=dlabel)))
    dt.finish()
    if not disturbances:
        raise ConfigError(f"disturbances must define at least one [disturbances.<label>] "
                          f"table; got none in {label}")

    errors = ParameterErrors(nominal=True)
    if "parameter_errors" in top.data:
        errors = _errors_from(top.table("parameter_errors"))

    min_success: list[tuple[str, float]] = []
    if "acceptance" in top.data:
        acc = top.table("acceptance")
        if "min_success_rate" in acc.data:
            rates = acc.table("min_success_rate")
            for c in rates.data:
                min_success.append((c, _number(f"acceptance.min_success_rate.{c}",
                                               rates.optional(c))))
            rates.finish()
        acc.finish()
    top.finish()
    spec = CampaignSpec(
        name=name, description=description, base=base, gains=resolved,
        controllers=controllers, disturbances=tuple(disturbances), engines=engines,
        seeds=seeds, errors=errors, seed=seed, sample=sample, success_band=success_band,
        min_success_rate=tuple(min_success), batch_size=batch_size, source=label,
    )
    expand(spec)  # validates what only the expansion can tell (e.g. two identical runs)
    return spec


# ----------------------------------------------------------------------------------------
# expansion
# ----------------------------------------------------------------------------------------
def error_sets(errors: ParameterErrors, rng: np.random.Generator) -> tuple[ErrorSet, ...]:
    """The plants of a campaign: nominal, the one-at-a-time levels, then the random draws.

    Random draw i perturbs every parameter at once, δ ~ U(-magnitude, magnitude), drawn
    from ``rng`` (one row of a (random, n_parameters) array, so the draws do not depend on
    the other axes of the campaign).
    """
    out = []
    if errors.nominal:
        out.append(ErrorSet(label="nominal"))
    for p in errors.parameters:
        for lv in errors.levels:
            out.append(ErrorSet(label=f"{PERTURBABLE[p]}{lv * 100:+g}%", errors=((p, lv),)))
    m = errors.magnitude
    draws = rng.uniform(-m, m, size=(errors.random, len(errors.parameters)))
    for i, row in enumerate(draws):
        out.append(ErrorSet(label=f"random-{i}", errors=tuple(
            zip(errors.parameters, row.tolist(), strict=True))))
    return tuple(out)


def perturbed_plant(nominal: PlantParams, errors: ErrorSet) -> PlantParams:
    """``nominal`` with each perturbed field multiplied by (1 + δ).

    Raises
    ------
    ParameterError
        The perturbed plant violates a rule of :class:`PlantParams` (e.g. the ``consistent``
        motor can no longer hold the link).
    """
    changes = {p: getattr(nominal, p) * (1.0 + d) for p, d in errors.errors}
    return dataclasses.replace(nominal, **changes)


def _canonical(value: Any) -> Any:
    """JSON-able, order-stable form of parameter values (floats by repr, tuples as lists)."""
    if dataclasses.is_dataclass(value):
        return {"type": type(value).__name__,
                **{f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    return value


def run_id(controller: str, design: Scenario, errors: ErrorSet, gains: Gains) -> str:
    """Stable hash of everything that determines a run's result.

    The controller name, the nominal design scenario (plant, disturbance, reference, observer
    options, simulation incl. engine and seed), the parameter errors (the simulated plant is
    a function of them and the nominal plant) and the numbers of the gains. Not hashed:
    labels (campaign, scenario, disturbance and gains names), batch size, executor.
    """
    g = gains_to_dict(gains)
    g.pop("name")
    g.pop("info")
    payload = {
        "format": RUN_ID_FORMAT,
        "controller": controller,
        # labels (scenario and disturbance names) do not change results
        "design": _canonical(dataclasses.replace(
            design, name="-", description="",
            disturbance=dataclasses.replace(design.disturbance, name="-"))),
        "errors": sorted([p, d] for p, d in errors.errors if d != 0.0),
        "gains": _canonical(g),
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:RUN_ID_LENGTH]


def expand(spec: CampaignSpec) -> tuple[RunSpec, ...]:
    """All runs of ``spec`` in campaign order (see :class:`CampaignSpec`).

    Raises
    ------
    ConfigError
        Two runs of the campaign have the same inputs (e.g. two identical disturbances).
    """
    errors_seq, sample_seq = np.random.SeedSequence(spec.seed).spawn(2)
    sets = error_sets(spec.errors, np.random.default_rng(errors_seq))
    base = spec.base
    runs: list[RunSpec] = []
    for es in sets:
        try:
            plant, rejection = perturbed_plant(base.plant, es), None
        except ParameterError as e:
            plant, rejection = None, f"perturbed plant rejected: {e}"
        for dlabel, dclass, dparams in spec.disturbances:
            for controller in spec.controllers:
                for engine in spec.engines:
                    for seed in spec.seeds:
                        design = dataclasses.replace(
                            base, disturbance=dparams,
                            simulation=dataclasses.replace(base.simulation, engine=engine,
                                                           seed=seed))
                        runs.append(RunSpec(
                            run_id=run_id(controller, design, es, spec.gains), index=0,
                            campaign=spec.name, controller=controller, disturbance=dlabel,
                            disturbance_class=dclass, engine=engine, seed=seed,
                            error_set=es, design=design, plant=plant, rejection=rejection,
                            gains=spec.gains, success_band=spec.success_band))
    if spec.sample is not None and spec.sample < len(runs):
        rng = np.random.default_rng(sample_seq)
        keep = np.sort(rng.choice(len(runs), size=spec.sample, replace=False))
        runs = [runs[i] for i in keep.tolist()]
    seen: dict[str, RunSpec] = {}
    for r in runs:
        if r.run_id in seen:
            o = seen[r.run_id]
            raise ConfigError(
                f"campaign runs must differ in their inputs; got two identical runs: "
                f"{o.controller}/{o.disturbance}/{o.error_set.label} and "
                f"{r.controller}/{r.disturbance}/{r.error_set.label}")
        seen[r.run_id] = r
    return tuple(dataclasses.replace(r, index=i) for i, r in enumerate(runs))


# ----------------------------------------------------------------------------------------
# one run
# ----------------------------------------------------------------------------------------
def controller_for(run: RunSpec) -> Controller:
    """The run's controller, designed for the NOMINAL plant (:attr:`RunSpec.design`)."""
    return make_controller(run.controller, run.design, run.gains)


def _finite_or_none(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _input_columns(run: RunSpec) -> dict[str, Any]:
    d = run.design
    row: dict[str, Any] = {
        "run_id": run.run_id, "index": run.index, "campaign": run.campaign,
        "controller": run.controller, "disturbance": run.disturbance,
        "disturbance_class": run.disturbance_class, "engine": run.engine, "seed": run.seed,
        "error_set": run.error_set.label,
    }
    for p in PERTURBABLE:
        row[f"error_{p}"] = run.error_set.delta(p)
    row["error_max_abs"] = run.error_set.max_abs
    row.update({"y_d": d.reference.y_d, "x2d": d.reference.x2d,
                "duration_s": d.simulation.duration})
    return row


def execute_run(run: RunSpec) -> dict[str, Any]:
    """Run one campaign run and return its result row (keys :data:`COLUMN_NAMES`).

    The controller is built by :func:`controller_for` (nominal plant) and the perturbed
    :attr:`RunSpec.simulated` scenario is simulated with it. A divergence is a row with
    ``status = "diverged"``; an invalid perturbed plant a row with ``status = "rejected"``;
    another `twin` error (e.g. an engine refusing the plant) ``status = "failed"``. Metrics
    of a run that did not finish are empty (None). Any other exception is a bug and
    propagates.
    """
    row = {name: None for name in COLUMN_NAMES}
    row.update(_input_columns(run))
    row.update(status=STATUS_OK, diverged=False, success=False, simulated_s=0.0,
               wall_time_s=0.0)
    if run.rejection is not None:
        row.update(status=STATUS_REJECTED, error=run.rejection)
        return row
    start = time.perf_counter()
    try:
        traj = simulate(run.simulated, gains=run.gains, controller=controller_for(run))
    except SimulationError as e:
        row.update(status=STATUS_DIVERGED, diverged=True, error=str(e),
                   simulated_s=float(e.time) if e.time is not None else None)
    except TwinError as e:
        row.update(status=STATUS_FAILED, error=f"{type(e).__name__}: {e}")
    else:
        m = summarize(traj)
        for name, _ in METRICS:
            row[name] = _finite_or_none(m[name])
        x2d = run.design.reference.x2d
        row["x2_ratio"] = m["max_abs_x2"] / x2d
        row["simulated_s"] = traj.duration
        band = run.success_band * abs(run.design.reference.y_d)
        row["success"] = bool(m["tail_max_abs_error"] <= band and m["max_abs_x2"] <= x2d)
    row["wall_time_s"] = time.perf_counter() - start
    return row


# ----------------------------------------------------------------------------------------
# executors
# ----------------------------------------------------------------------------------------
class LocalExecutor:
    """A process pool on this machine (``spawn`` workers; every core by default).

    With one worker the runs execute in this process, one after the other (no pool).

    Parameters
    ----------
    workers
        Number of worker processes; default ``os.cpu_count()``.
    """

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = int(workers) if workers else (os.cpu_count() or 1)
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1; got {workers}")

    @property
    def label(self) -> str:
        """What ran the campaign, for the summary."""
        return f"a local pool of {self.workers} processes" if self.workers > 1 else \
            "this process"

    def imap_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """Yield ``fn(item)`` for every item as each finishes (any order)."""
        if self.workers == 1 or len(items) <= 1:
            for item in items:
                yield fn(item)
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(items)),
                                   mp_context=multiprocessing.get_context("spawn"))
        try:
            futures = [pool.submit(fn, item) for item in items]
            for f in as_completed(futures):
                yield f.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _distributed():
    try:
        import distributed
    except ImportError as e:
        raise ConfigError("--executor dask needs the optional dask extra "
                          "(pip install 'twin[dask]'); got: dask.distributed is not "
                          "installed") from e
    return distributed


class DaskExecutor:
    """A Dask distributed cluster: the scheduler at ``address``, or a new LocalCluster.

    The workers must be able to import this version of `twin`. A LocalCluster gets
    ``workers`` single-threaded worker processes (the runs are pure Python, so threads would
    share one GIL) and no dashboard.

    Parameters
    ----------
    address
        Scheduler address (``tcp://host:8786``); None starts a LocalCluster.
    workers
        Worker processes of the LocalCluster; default ``os.cpu_count()``.
    """

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None):
        self.address = address
        self.workers = int(workers) if workers else (os.cpu_count() or 1)
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1; got {workers}")
        _distributed()  # fail early, with one line, when the extra is missing

    @property
    def label(self) -> str:
        """What ran the campaign, for the summary."""
        if self.address is not None:
            return f"the Dask cluster at {self.address}"
        return f"a Dask LocalCluster of {self.workers} workers"

    def imap_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """Yield ``fn(item)`` for every item as each finishes (any order)."""
        if not items:
            return
        distributed = _distributed()
        with contextlib.ExitStack() as stack:
            if self.address is None:
                cluster = stack.enter_context(distributed.LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    dashboard_address=None))
                client = stack.enter_context(distributed.Client(cluster))
            else:
                try:
                    client = stack.enter_context(distributed.Client(self.address))
                except OSError as e:
                    raise ConfigError(f"--address must be a reachable Dask scheduler; got "
                                      f"{self.address!r} ({e})") from e
            keys = [f"twin-run-{getattr(item, 'run_id', i)}" for i, item in enumerate(items)]
            futures = client.map(fn, list(items), key=keys, pure=False)
            try:
                for f in distributed.as_completed(futures):
                    yield f.result()
            finally:
                client.cancel(futures)


# ----------------------------------------------------------------------------------------
# orchestration: part files, resume, merge
# ----------------------------------------------------------------------------------------
def _spec_hash(runs: Sequence[RunSpec]) -> str:
    text = "\n".join(r.run_id for r in runs)
    return hashlib.sha256(text.encode("ascii")).hexdigest()[:RUN_ID_LENGTH]


def _check_manifest(out: Path, spec: CampaignSpec, runs: Sequence[RunSpec]) -> None:
    import twin

    h = _spec_hash(runs)
    path = out / MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"--out {out} must hold a readable {MANIFEST}; got {e}") from e
        if old.get("spec_hash") != h:
            raise ConfigError(
                f"--out {out} must hold this campaign to resume it; it holds campaign "
                f"{old.get('name')!r} with other runs (spec hash {old.get('spec_hash')} != "
                f"{h}): choose another --out")
        return
    write_json(path, {"format": CAMPAIGN_FORMAT, "name": spec.name, "source": spec.source,
                      "spec_hash": h, "n_runs": len(runs), "gains": spec.gains.name,
                      "twin_version": twin.__version__})


def _write_part(parts: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    ids = sorted(r["run_id"] for r in rows)
    name = "part-" + hashlib.sha256("\n".join(ids).encode("ascii")).hexdigest()[:16] + ".jsonl"
    text = "".join(json.dumps(dict(r), allow_nan=False) + "\n" for r in rows)
    return write_text(parts / name, text)


def load_rows(parts: Path) -> dict[str, dict[str, Any]]:
    """Rows of every part file in ``parts`` by run id (the first of duplicates wins).

    Raises
    ------
    TwinError
        A part file is not valid JSON lines (part files are written atomically, so this
        means it was edited or the disk is damaged).
    """
    rows: dict[str, dict[str, Any]] = {}
    if not parts.is_dir():
        return rows
    for path in sorted(parts.glob("part-*.jsonl")):
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            try:
                row = json.loads(line)
            except json.JSONDecodeError as e:
                raise TwinError(f"part file {path} line {n} must be JSON; {e}") from e
            rows.setdefault(row["run_id"], row)
    return rows


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class CampaignResult:
    """A finished campaign.

    Attributes
    ----------
    spec
        The campaign.
    rows
        One row per run, in campaign order.
    executed
        Runs executed in this call (the others were resumed from part files).
    wall_time
        Wall-clock time of this call. [s]
    executor
        What ran it (the executor's label).
    sessions
        Every call on this folder so far, this one last: dicts with ``executed`` (rows
        written), ``wall_time_s`` and ``executor``; interrupted calls included.
    """

    spec: CampaignSpec
    rows: tuple[dict[str, Any], ...]
    executed: int
    wall_time: float
    executor: str
    sessions: tuple[dict[str, Any], ...] = ()

    @property
    def total_wall_time(self) -> float:
        """Wall-clock time of all calls on the folder. [s]"""
        return sum(s["wall_time_s"] for s in self.sessions)


def _read_sessions(out: Path) -> list[dict[str, Any]]:
    path = out / SESSIONS
    try:
        return list(json.loads(path.read_text(encoding="utf-8")))
    except FileNotFoundError:
        return []
    except (OSError, json.JSONDecodeError, TypeError) as e:
        raise ConfigError(f"--out {out} must hold a readable {SESSIONS}; got {e}") from e


def run_campaign(spec: CampaignSpec, out: str | Path, *, executor=None,
                 progress: Callable[[float], None] | None = None,
                 on_batch: Callable[[Path], None] | None = None) -> CampaignResult:
    """Run (or resume) ``spec`` with results in ``out``.

    Rows already in ``out/parts/`` are not run again. Finished rows are appended in batches of
    ``spec.batch_size``, each batch one part file written atomically; rows finished when the
    call is interrupted (any exception, Ctrl-C) are written out before it propagates. The
    returned rows are read back from the part files.

    Parameters
    ----------
    executor
        :class:`LocalExecutor` (default) or :class:`DaskExecutor`.
    progress
        Called with the completed fraction after each run.
    on_batch
        Called with the path of each part file after it is written.

    Raises
    ------
    ConfigError
        ``out`` holds a different campaign.
    """
    out = Path(out)
    runs = expand(spec)
    executor = LocalExecutor() if executor is None else executor
    out.mkdir(parents=True, exist_ok=True)
    _check_manifest(out, spec, runs)
    parts = out / PARTS_DIR
    for stale in parts.glob(".*.part") if parts.is_dir() else ():
        stale.unlink()  # temporaries of a killed writer; never complete by construction
    done = load_rows(parts)
    pending = [r for r in runs if r.run_id not in done]
    total = len(runs)
    finished = total - len(pending)
    start = time.perf_counter()
    buffer: list[dict[str, Any]] = []
    if progress is not None:
        progress(finished / total)
    rows_iter = executor.imap_unordered(execute_run, pending)
    written = 0
    try:
        for row in rows_iter:
            buffer.append(row)
            finished += 1
            if progress is not None:
                progress(finished / total)
            if len(buffer) >= spec.batch_size:
                path = _write_part(parts, buffer)
                written += len(buffer)
                buffer = []
                if on_batch is not None:
                    on_batch(path)
    finally:
        with contextlib.suppress(AttributeError):
            rows_iter.close()  # stop the executor (cancel what has not started)
        if buffer:
            _write_part(parts, buffer)
            written += len(buffer)
        wall = time.perf_counter() - start
        sessions = [*_read_sessions(out), {"executed": written, "wall_time_s": wall,
                                           "executor": executor.label}]
        write_json(out / SESSIONS, sessions)
    by_id = load_rows(parts)
    missing = [r.run_id for r in runs if r.run_id not in by_id]
    if missing:  # pragma: no cover - the loop above returns only when every run finished
        raise TwinError(f"campaign must have a row for every run; {len(missing)} missing")
    rows = tuple(dict(by_id[r.run_id], index=r.index) for r in runs)
    return CampaignResult(spec=spec, rows=rows, executed=len(pending), wall_time=wall,
                          executor=executor.label, sessions=tuple(sessions))


# ----------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------
#: Medians reported in the summary: (column, header).
SUMMARY_METRICS = (
    ("iae", "IAE [rad·s]"),
    ("tail_max_abs_error", "tail max|e| [rad]"),
    ("settling_time", "settling [s]"),
    ("overshoot", "overshoot [rad]"),
    ("max_abs_x2", "max|x2| [rad/s]"),
    ("saturated_fraction", "saturated"),
    ("control_energy", "energy [V²·s]"),
    ("sigma_est_rms_error", "σ est. RMS err. [V]"),
    ("tail_sigma_est_rms_error", "tail σ est. RMS err. [V]"),
)


def _median(rows: Sequence[Mapping[str, Any]], column: str) -> float | None:
    """Median over finished runs; a settling time of None (never settled) counts as +inf."""
    values = [r[column] for r in rows if r["status"] == STATUS_OK]
    if column == "settling_time":
        values = [math.inf if v is None else v for v in values]
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def summary_table(rows: Sequence[Mapping[str, Any]], by: Sequence[str]) -> list[dict[str, Any]]:
    """Groups of ``rows`` by the columns ``by`` (first-appearance order) with counts and medians.

    Each entry: the group's values of ``by``, ``runs``, ``success`` (count), ``success_rate``,
    ``diverged``, ``rejected``, ``failed`` and the medians of :data:`SUMMARY_METRICS` over
    the group's finished runs.
    """
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[c] for c in by), []).append(r)
    table = []
    for key, group in groups.items():
        n = len(group)
        entry: dict[str, Any] = dict(zip(by, key, strict=True))
        entry.update(
            runs=n, success=sum(bool(r["success"]) for r in group),
            diverged=sum(r["status"] == STATUS_DIVERGED for r in group),
            rejected=sum(r["status"] == STATUS_REJECTED for r in group),
            failed=sum(r["status"] == STATUS_FAILED for r in group))
        entry["success_rate"] = entry["success"] / n
        for column, _ in SUMMARY_METRICS:
            entry[column] = _median(group, column)
        table.append(entry)
    return table


def success_by_error(rows: Sequence[Mapping[str, Any]], n_bins: int = 4
                     ) -> tuple[list[str], dict[str, list[tuple[int, int]]]]:
    """Success counts per controller against the parameter error max |δ|.

    Bins: the nominal plant (δ = 0), then the distinct nonzero values of max |δ| in
    increasing order split into at most ``n_bins`` groups of nearly equal size (a campaign
    has few distinct plants, so equal-width bins would mostly be empty). A bin is labelled
    by the range of max |δ| it holds.

    Returns
    -------
    labels
        Bin labels.
    counts
        ``counts[controller][bin] = (successes, runs)``.
    """
    values = sorted({r["error_max_abs"] for r in rows if r["error_max_abs"] > 0.0})
    groups = [g.tolist() for g in np.array_split(np.array(values), min(n_bins, len(values)))
              ] if values else []
    labels = ["nominal"]
    where = {0.0: 0}
    for i, g in enumerate(groups, 1):
        lo, hi = 100 * g[0], 100 * g[-1]
        labels.append(f"{lo:.3g} %" if lo == hi else f"{lo:.3g}-{hi:.3g} %")
        where.update(dict.fromkeys(g, i))
    counts: dict[str, list[list[int]]] = {}
    for r in rows:
        c = counts.setdefault(r["controller"], [[0, 0] for _ in labels])
        i = where[r["error_max_abs"]]
        c[i][0] += bool(r["success"])
        c[i][1] += 1
    return labels, {k: [(s, n) for s, n in v] for k, v in counts.items()}


def success_by_error_set(rows: Sequence[Mapping[str, Any]]
                         ) -> tuple[list[str], dict[str, list[tuple[int, int]]]]:
    """(successes, runs) per controller and parameter-error set, sets in first-seen order.

    Returns ``(sets, grid)`` with ``grid[controller][i]`` for ``sets[i]``: the view that
    traces a failure to the parameter that causes it (one-at-a-time levels).
    """
    sets = list(dict.fromkeys(r["error_set"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    grid = {c: [(sum(bool(r["success"]) for r in rows
                     if r["controller"] == c and r["error_set"] == e),
                 sum(r["controller"] == c and r["error_set"] == e for r in rows))
                for e in sets] for c in controllers}
    return sets, grid


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if math.isinf(v):
            return "never"
        return f"{v:.3g}"
    return str(v)


def _markdown(header: Sequence[str], body: Iterable[Sequence[Any]], *, keys: int = 1) -> str:
    """A markdown table; the first ``keys`` columns left-aligned, the others right-aligned."""

    def cell(v: Any) -> str:
        return _fmt(v).replace("|", "\\|")  # a bare | would end the cell

    lines = ["| " + " | ".join(cell(h) for h in header) + " |",
             "|" + "|".join("---" if i < keys else "---:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in body]
    return "\n".join(lines)


def render_summary(result: CampaignResult) -> str:
    """The campaign summary as markdown: counts, per controller × disturbance class, per
    controller, and success rate against the parameter error."""
    spec, rows = result.spec, result.rows
    status = {s: sum(r["status"] == s for r in rows)
              for s in (STATUS_OK, STATUS_DIVERGED, STATUS_REJECTED, STATUS_FAILED)}
    error_labels = list(dict.fromkeys(r["error_set"] for r in rows))
    cpu = sum(r["wall_time_s"] or 0.0 for r in rows)
    head = [
        f"# Campaign `{spec.name}`",
        "",
        *([spec.description, ""] if spec.description else []),
        f"- runs: {len(rows)} (ok {status[STATUS_OK]}, diverged {status[STATUS_DIVERGED]}, "
        f"rejected plants {status[STATUS_REJECTED]}, failed {status[STATUS_FAILED]}); "
        f"executed now {result.executed}, resumed {len(rows) - result.executed}",
        f"- controllers: {', '.join(spec.controllers)}; gains `{spec.gains.name}` "
        f"(designed for the nominal plant)",
        "- disturbances: " + ", ".join(f"{lab} ({cls})" for lab, cls, _ in spec.disturbances),
        f"- plants: {len(error_labels)} parameter-error sets ({', '.join(error_labels[:6])}"
        f"{', …' if len(error_labels) > 6 else ''}); perturbed: "
        + ", ".join(PERTURBABLE[p] for p in spec.errors.parameters),
        f"- engines: {', '.join(spec.engines)}; seeds: {', '.join(map(str, spec.seeds))}; "
        f"base scenario `{spec.base.name}`, {spec.base.simulation.duration:g} s runs",
        f"- success: finished, max |e| over the last 20 % <= {100 * spec.success_band:g} % "
        f"of |y_d| and max |x2| <= x_2d",
        f"- wall time: {result.wall_time:.1f} s for this call on {result.executor}"
        + (f"; {result.total_wall_time:.1f} s over all {len(result.sessions)} calls on this "
           f"folder" if len(result.sessions) > 1 else "")
        + f"; sum of the runs' own times {cpu:.1f} s",
        "",
        "Medians are over finished runs; a settling time of 'never' counts as +inf.",
        "",
    ]
    metric_headers = [h for _, h in SUMMARY_METRICS]

    def body(table, keys):
        for e in table:
            yield [*(e[k] for k in keys), e["runs"], f"{100 * e['success_rate']:.0f} %",
                   e["diverged"] + e["failed"], *(e[c] for c, _ in SUMMARY_METRICS)]

    by_class = summary_table(rows, ("controller", "disturbance_class"))
    by_ctl = summary_table(rows, ("controller",))
    labels, counts = success_by_error(rows)
    err_rows = [[c, *(f"{100 * s / n:.0f} % ({n})" if n else "–" for s, n in counts[c])]
                for c in counts]
    sets, grid = success_by_error_set(rows)
    set_rows = [[c, *(f"{100 * s / n:.0f} % ({n})" if n else "–" for s, n in cells)]
                for c, cells in grid.items()]
    return "\n".join([
        *head,
        "## Per controller × disturbance class",
        "",
        _markdown(["controller", "disturbance", "runs", "success", "diverged/failed",
                   *metric_headers], body(by_class, ("controller", "disturbance_class")),
                  keys=2),
        "",
        "## Per controller",
        "",
        _markdown(["controller", "runs", "success", "diverged/failed", *metric_headers],
                  body(by_ctl, ("controller",))),
        "",
        "## Success rate against the parameter error max |δ| (runs)",
        "",
        _markdown(["controller", *labels], err_rows),
        "",
        "## Success rate per parameter-error set (runs)",
        "",
        _markdown(["controller", *sets], set_rows),
        "",
    ])


def acceptance_failures(result: CampaignResult) -> list[str]:
    """Controllers whose success rate is below the campaign's ``min_success_rate``."""
    rates = {e["controller"]: e["success_rate"]
             for e in summary_table(result.rows, ("controller",))}
    return [f"{c} success rate {rates[c]:.3g} < {least:g}"
            for c, least in result.spec.min_success_rate if rates[c] < least]


def _csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMN_NAMES)
    for r in rows:
        w.writerow(["" if r.get(c) is None else repr(r[c]) if isinstance(r[c], float)
                    else str(r[c]).lower() if isinstance(r[c], bool) else r[c]
                    for c in COLUMN_NAMES])
    return buf.getvalue()


def _write_parquet(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path | None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    types = {"str": pa.string(), "int": pa.int64(), "float": pa.float64(), "bool": pa.bool_()}
    schema = pa.schema([(name, types[kind]) for name, kind, _ in COLUMNS])
    table = pa.Table.from_pylist([{c: r.get(c) for c in COLUMN_NAMES} for r in rows],
                                 schema=schema)
    return write_with(path, lambda p: pq.write_table(table, p))


def write_results(out: str | Path, result: CampaignResult) -> list[Path]:
    """Write ``results.csv``, ``results.parquet`` (when pyarrow is installed) and
    ``summary.md`` into ``out``, each atomically."""
    out = Path(out)
    written = [write_text(out / "results.csv", _csv_text(result.rows))]
    pq_path = _write_parquet(out / "results.parquet", result.rows)
    if pq_path is not None:
        written.append(pq_path)
    written.append(write_text(out / "summary.md", render_summary(result)))
    return written
