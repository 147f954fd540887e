"""Configuration layer: the scenario schema and its loading.

Holds the frozen, validated parameter objects the physics code receives (plant, disturbance,
observer, controller, reference, simulation, scenario, synthesis and certification
parameters). The scenario objects are declared once in :mod:`twin.config.schema`'s terms
(pydantic v2 dataclasses: type, default, rule, unit, description and TOML switch per field),
read from TOML by one generic reader with ``extends`` (:mod:`twin.config.loading`); the
reference page ``docs/scenario-schema.md`` is generated from the same declarations. Shipped
scenarios: ``twin/config/scenarios/*.toml``. This package re-exports the public names of its
modules (``from twin.config import load_scenario, PlantParams``). Layer 1: it may import only
:mod:`twin.errors`, the standard library and pydantic (nothing numerical lives here).
"""

from twin.config.control import (
    ALEPH_SIGNS,
    ANTI_WINDUP,
    OBSERVER_VARIANTS,
    REFERENCE_KINDS,
    STEP_TRANSITIONS,
    ControllerParams,
    ObserverParams,
    ReferenceParams,
)
from twin.config.disturbance import (
    ACTIVATIONS,
    CHANNEL_UNITS,
    CHANNELS,
    DISTURBANCE_KINDS,
    PAPER_PRESETS,
    CsvSignalParams,
    DisturbanceParams,
    ExogenousParams,
    NoDisturbanceParams,
    NoiseParams,
    PayloadParams,
    SineParams,
    StepParams,
    TriangleParams,
    default_disturbance,
    disturbance_channel,
    paper_exogenous,
)
from twin.config.loading import available_scenarios, load_scenario, scenario_from_mapping
from twin.config.plant import CONSISTENT_LINK_MASS, PLANT_VARIANTS, PlantParams, uniform_rod_com
from twin.config.scenario import ENGINES, Scenario, SimulationParams
from twin.config.sensors import QUANTISATIONS, SensorParams
from twin.config.synthesis import (
    CBAR_COLUMNS,
    ROBUST_PARAMETERS,
    SET_CONDITIONS,
    SOLVER_SCALINGS,
    SOLVERS,
    SYNTHESIS_MODES,
    CertificationParams,
    RobustBox,
    SynthesisParams,
)

__all__ = [
    "ACTIVATIONS",
    "ALEPH_SIGNS",
    "ANTI_WINDUP",
    "CBAR_COLUMNS",
    "CHANNELS",
    "CHANNEL_UNITS",
    "CONSISTENT_LINK_MASS",
    "DISTURBANCE_KINDS",
    "ENGINES",
    "OBSERVER_VARIANTS",
    "PAPER_PRESETS",
    "PLANT_VARIANTS",
    "QUANTISATIONS",
    "REFERENCE_KINDS",
    "ROBUST_PARAMETERS",
    "SET_CONDITIONS",
    "SOLVERS",
    "SOLVER_SCALINGS",
    "STEP_TRANSITIONS",
    "SYNTHESIS_MODES",
    "CertificationParams",
    "ControllerParams",
    "CsvSignalParams",
    "DisturbanceParams",
    "ExogenousParams",
    "NoDisturbanceParams",
    "NoiseParams",
    "ObserverParams",
    "PayloadParams",
    "PlantParams",
    "ReferenceParams",
    "RobustBox",
    "Scenario",
    "SensorParams",
    "SimulationParams",
    "SineParams",
    "StepParams",
    "SynthesisParams",
    "TriangleParams",
    "available_scenarios",
    "default_disturbance",
    "disturbance_channel",
    "load_scenario",
    "paper_exogenous",
    "scenario_from_mapping",
    "uniform_rod_com",
]
