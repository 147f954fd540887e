"""What a campaign is: its constants, result columns and the values it is made of.

Source: Zhou, Lin, Yi, IEEE Access; see :mod:`twin.studies.campaign`. :class:`CampaignSpec` (a
validated campaign), :class:`ParameterErrors` and :class:`ErrorSet` (relative parameter
errors), :class:`RunSpec` (one run, with its stable id), and :data:`COLUMNS` (a result row).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from twin.config import (
    CHANNELS,
    ENGINES,
    DisturbanceParams,
    PlantParams,
    ReferenceParams,
    Scenario,
)
from twin.control.baselines import BASELINES
from twin.control.gains import Gains
from twin.errors import ConfigError

__all__ = [
    "CAMPAIGN_FORMAT",
    "COLUMNS",
    "COLUMN_NAMES",
    "DEFAULT_BATCH_SIZE",
    "DEFAULT_PERTURBED",
    "DEFAULT_SUCCESS_BAND",
    "DETERMINISTIC_COLUMNS",
    "MANIFEST",
    "METRICS",
    "PARTS_DIR",
    "PERTURBABLE",
    "RUN_ID_FORMAT",
    "RUN_ID_LENGTH",
    "SESSIONS",
    "STATUS_DIVERGED",
    "STATUS_FAILED",
    "STATUS_OK",
    "STATUS_REJECTED",
    "CampaignSpec",
    "ErrorSet",
    "ParameterErrors",
    "RunSpec",
]

CAMPAIGN_FORMAT = "twin-campaign/1"
#: Version tag hashed into every run id: bump it when a change of `twin` changes results.
RUN_ID_FORMAT = "twin-run/2"  # 2: planned reference default, windup metrics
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


#: Metrics copied from :func:`twin.sim.metrics.summarize` into each row.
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
    ("tracking_rms_error", "RMS(y - r) to the tracked reference r [rad]"),
    ("tail_max_abs_tracking_error", "max |y - r| over the last 20 % [rad]"),
    ("amplitude_ratio", "sine reference: |Y|/|R| over the last 20 %; empty otherwise"),
    ("phase_lag", "sine reference: phase of y behind r over the last 20 % [rad]"),
    ("max_abs_u_command", "max |u| before saturation [V]"),
    ("max_abs_integral", "max |controller integral| [rad·s]"),
    ("max_abs_error_to_reference", "max |y - r| after the first 2 s [rad]"),
    ("min_time_bound", "minimum move time of the plant (planned reference) [s]"),
    ("settling_ratio", "settling_time / min_time_bound; empty if either is"),
)

#: Columns of a result row, in order: (name, type, meaning). ``wall_time_s`` is the only
#: column that is not a function of the run's inputs.
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("run_id", "str", "hash of the run's inputs"),
    ("index", "int", "position in the campaign's expansion order"),
    ("campaign", "str", "campaign name"),
    ("controller", "str", "one of twin.control.baselines.BASELINES"),
    ("disturbance", "str", "disturbance label of the campaign"),
    ("disturbance_class", "str", "its kind: ah, itw, wn, step, sine, triangle, noise, csv, "
                                 "payload, none"),
    ("disturbance_channel", "str", "where it acts: voltage, link_torque, rotor_torque, or "
                                   "payload (F and M g l)"),
    ("reference", "str", "reference label of the campaign (base: the scenario's)"),
    ("reference_kind", "str", "its kind: step, ramp, sine, trajectory, multi_step, ..."),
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
        Names from :data:`twin.control.baselines.BASELINES`.
    disturbances
        (label, class, params) triples; class is the kind (``ah``, ``sine``, ...).
    engines
        Engine names.
    seeds
        Simulation seeds (realisations of noise disturbances).
    channels
        Disturbance channels (:data:`twin.config.CHANNELS`) every disturbance is applied on;
        empty: each disturbance on its own ``channel``. Kinds without a channel (payload,
        none) run once.
    references
        (label, reference) pairs every run is repeated with; empty: the base scenario's
        reference only (label ``base``).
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
    channels: tuple[str, ...] = ()
    references: tuple[tuple[str, ReferenceParams], ...] = ()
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
        for c in self.channels:
            if c not in CHANNELS:
                raise ConfigError(f"channels must be among {', '.join(CHANNELS)}; got {c!r}")
        if len(set(self.channels)) != len(self.channels):
            raise ConfigError(f"channels must not repeat a value; got {list(self.channels)}")
        for axis in ("controllers", "disturbances", "engines", "seeds"):
            if not getattr(self, axis):
                raise ConfigError(f"{axis} must not be empty; got []")
        labels = [d[0] for d in self.disturbances]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"disturbances must have distinct labels; got {labels}")
        rlabels = [r[0] for r in self.references]
        if len(set(rlabels)) != len(rlabels):
            raise ConfigError(f"references must have distinct labels; got {rlabels}")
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
    channel
        Where the disturbance acts (``payload`` for a payload).
    reference, reference_kind
        Label of the reference axis (``base`` without one) and the reference's kind.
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
    channel: str = "voltage"
    reference: str = "base"
    reference_kind: str = "step"

    @property
    def simulated(self) -> Scenario:
        """The design scenario with the perturbed plant (what the engine integrates)."""
        if self.plant is None:
            raise ConfigError(f"run {self.run_id} has no valid plant: {self.rejection}")
        return dataclasses.replace(self.design, plant=self.plant)


