"""Magnitude bounds across a scenario's tables (issue 16, item 6): no overflow from valid input.

Each value here is finite by its own table's validation, but 1e308 rad or V overflows the
loop's float arithmetic (the error e², the integral ∫e, σ2²) into inf, which then surfaces
after the run (summary.json cannot hold inf). A target or a disturbance beyond the
divergence limit cannot be tracked or rejected anyway: the run would stop as diverged. So a
scenario is refused up front when

- |reference.y_d| >= simulation.divergence_limit [rad], or
- |amplitude| + |offset| + 6·std of its disturbance >= simulation.divergence_limit [V]
  (fields absent from the disturbance's kind count as 0; 6σ bounds Gaussian noise in
  practice).

A frozen-dataclass helper kept apart from the schema modules (they are being converted);
:class:`twin.config.scenario.Scenario` calls :func:`check_scenario_bounds` on construction.
Layer: config.
"""

from __future__ import annotations

from typing import Any

from twin.errors import ParameterError

__all__ = ["check_scenario_bounds"]

#: Standard deviations of a Gaussian noise counted in its peak bound (6σ: exceeded with
#: probability ~2e-9 per sample).
NOISE_SIGMAS = 6.0


def check_scenario_bounds(scenario: Any) -> None:
    """Raise ParameterError when y_d or the disturbance's peak reaches the divergence limit."""
    limit = scenario.simulation.divergence_limit
    y_d = scenario.reference.y_d
    if not abs(y_d) < limit:
        raise ParameterError(f"reference.y_d must be smaller in magnitude than "
                             f"simulation.divergence_limit = {limit:g}; got {y_d:g} rad")
    d = scenario.disturbance
    peak = (abs(getattr(d, "amplitude", 0.0)) + abs(getattr(d, "offset", 0.0))
            + NOISE_SIGMAS * abs(getattr(d, "std", 0.0)))
    if not peak < limit:
        raise ParameterError(f"disturbance amplitude + offset + {NOISE_SIGMAS:g} std must be "
                             f"smaller than simulation.divergence_limit = {limit:g}; got "
                             f"{peak:g} V")
