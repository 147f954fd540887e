"""Deprecated import path ``twin.reproduce``: use ``twin.studies.reproduce``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.studies.reproduce import (
    DECAYED_SIGMA_RMS,
    ESTIMATION_ABSOLUTE,
    ESTIMATION_RATIO,
    ITW_INPUT_RANGE,
    NOT_CHECKABLE,
    NOT_REPRODUCED,
    PRINT_RTOL,
    REPRODUCED,
    STABLE_TOL,
    TRACKING_BAND,
    Claim,
    Reproduction,
    RunResult,
    RunSpec,
    gain_audit,
    model_audit,
    readme_section,
    render_html,
    render_markdown,
    reproduce,
    run_specs,
    simulation_audit,
)

__all__ = [
    "DECAYED_SIGMA_RMS",
    "ESTIMATION_ABSOLUTE",
    "ESTIMATION_RATIO",
    "ITW_INPUT_RANGE",
    "NOT_CHECKABLE",
    "NOT_REPRODUCED",
    "PRINT_RTOL",
    "REPRODUCED",
    "STABLE_TOL",
    "TRACKING_BAND",
    "Claim",
    "Reproduction",
    "RunResult",
    "RunSpec",
    "gain_audit",
    "model_audit",
    "readme_section",
    "render_html",
    "render_markdown",
    "reproduce",
    "run_specs",
    "simulation_audit",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.studies.reproduce instead", DeprecationWarning, stacklevel=2)
