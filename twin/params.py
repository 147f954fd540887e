"""Deprecated import path ``twin.params``: use ``twin.config``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.config import (
    ACTIVATIONS,
    ALEPH_SIGNS,
    CBAR_COLUMNS,
    CONSISTENT_LINK_MASS,
    DISTURBANCE_KINDS,
    ENGINES,
    OBSERVER_VARIANTS,
    PAPER_PRESETS,
    PLANT_VARIANTS,
    SET_CONDITIONS,
    SOLVER_SCALINGS,
    SOLVERS,
    SYNTHESIS_MODES,
    CertificationParams,
    ControllerParams,
    DisturbanceParams,
    ExogenousParams,
    NoDisturbanceParams,
    NoiseParams,
    ObserverParams,
    PlantParams,
    ReferenceParams,
    Scenario,
    SimulationParams,
    SineParams,
    StepParams,
    SynthesisParams,
    TriangleParams,
    available_scenarios,
    default_disturbance,
    load_scenario,
    paper_exogenous,
    scenario_from_mapping,
    uniform_rod_com,
)

__all__ = [
    "ACTIVATIONS",
    "ALEPH_SIGNS",
    "CBAR_COLUMNS",
    "CONSISTENT_LINK_MASS",
    "DISTURBANCE_KINDS",
    "ENGINES",
    "OBSERVER_VARIANTS",
    "PAPER_PRESETS",
    "PLANT_VARIANTS",
    "SET_CONDITIONS",
    "SOLVERS",
    "SOLVER_SCALINGS",
    "SYNTHESIS_MODES",
    "CertificationParams",
    "ControllerParams",
    "DisturbanceParams",
    "ExogenousParams",
    "NoDisturbanceParams",
    "NoiseParams",
    "ObserverParams",
    "PlantParams",
    "ReferenceParams",
    "Scenario",
    "SimulationParams",
    "SineParams",
    "StepParams",
    "SynthesisParams",
    "TriangleParams",
    "available_scenarios",
    "default_disturbance",
    "load_scenario",
    "paper_exogenous",
    "scenario_from_mapping",
    "uniform_rod_com",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.config instead", DeprecationWarning, stacklevel=2)
