"""Deprecated import path ``twin.plotting``: use ``twin.io.figures``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.io.figures import (
    CAMPAIGN_BOX_METRICS,
    FIGURES,
    campaign_box_figure,
    disturbance_figure,
    figure_set,
    input_figure,
    output_figure,
    overlay_figure,
    states_figure,
    success_grid_figure,
    success_rate_figure,
    weights_figure,
)

__all__ = [
    "CAMPAIGN_BOX_METRICS",
    "FIGURES",
    "campaign_box_figure",
    "disturbance_figure",
    "figure_set",
    "input_figure",
    "output_figure",
    "overlay_figure",
    "states_figure",
    "success_grid_figure",
    "success_rate_figure",
    "weights_figure",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.io.figures instead", DeprecationWarning, stacklevel=2)
