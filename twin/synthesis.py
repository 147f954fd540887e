"""Deprecated import path ``twin.synthesis``: use ``twin.control.synthesis``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.control.synthesis import (
    ACCEPTED_STATUS,
    CLAIM,
    ProblemData,
    analyse,
    check,
    fixed_gains_lmi16,
    gain_report,
    lmi16_matrix,
    necessary_conditions,
    problem_data,
    synthesize,
    verify,
)
from twin.control.synthesis.analysis import ANALYSIS_QUESTIONS, psi_squared_bound
from twin.control.synthesis.lmi import set_condition_constraints
from twin.control.synthesis.problem import (
    ANALYSIS_SCALINGS,
    ANALYSIS_VERTICES,
    D_ROW,
    LIPSCHITZ,
    N_ROW,
    PSI_SQUARED_SUP,
    RAMP_COLUMN,
    SET_TOLERANCE,
    SOLVER_TOLERANCE,
    T_FLOOR_MARGINS,
    T_PHYSICAL,
    V3_REGULARISATION,
    VERTICES_16,
    initial_state,
    solver_scaling,
)

__all__ = [
    "ACCEPTED_STATUS",
    "ANALYSIS_QUESTIONS",
    "ANALYSIS_SCALINGS",
    "ANALYSIS_VERTICES",
    "CLAIM",
    "D_ROW",
    "LIPSCHITZ",
    "N_ROW",
    "PSI_SQUARED_SUP",
    "RAMP_COLUMN",
    "SET_TOLERANCE",
    "SOLVER_TOLERANCE",
    "T_FLOOR_MARGINS",
    "T_PHYSICAL",
    "V3_REGULARISATION",
    "VERTICES_16",
    "ProblemData",
    "analyse",
    "check",
    "fixed_gains_lmi16",
    "gain_report",
    "initial_state",
    "lmi16_matrix",
    "necessary_conditions",
    "problem_data",
    "psi_squared_bound",
    "set_condition_constraints",
    "solver_scaling",
    "synthesize",
    "verify",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.control.synthesis instead", DeprecationWarning, stacklevel=2)
