"""Magnitude bounds across a scenario's tables: no overflow from valid input.

Each value here is finite by its own table's validation, but 1e308 rad or V overflows the
loop's float arithmetic (the error e², the integral ∫e, σ2²) into inf, which then surfaced
after the run (summary.json cannot hold inf). A scenario is refused up front when

- |reference.y_d| >= :data:`MAGNITUDE_LIMIT` [rad], or
- |amplitude| + |offset| + 6·std of its disturbance >= :data:`MAGNITUDE_LIMIT` [V]
  (fields absent from the disturbance's kind count as 0; 6σ bounds Gaussian noise in
  practice).

A helper kept apart from the schema modules (they are being converted);
:class:`twin.config.scenario.Scenario` calls :func:`check_scenario_bounds` on construction.
Layer: config.
"""

from __future__ import annotations

from typing import Any

from twin.errors import ParameterError

__all__ = ["MAGNITUDE_LIMIT", "check_scenario_bounds"]

#: Largest |y_d| [rad] and disturbance peak [V] accepted: nine orders beyond any physical
#: value of this plant (25 rad, 1 V), and small enough that e², its time integrals over any
#: run the step cap allows and σ2² stay far below the float range (1e308).
MAGNITUDE_LIMIT = 1e9
#: Standard deviations of a Gaussian noise counted in its peak (6σ: exceeded with
#: probability ~2e-9 per sample).
NOISE_SIGMAS = 6.0


def check_scenario_bounds(scenario: Any) -> None:
    """Raise ParameterError when y_d or the disturbance's peak reaches MAGNITUDE_LIMIT."""
    y_d = scenario.reference.y_d
    if not abs(y_d) < MAGNITUDE_LIMIT:
        raise ParameterError(f"reference.y_d must be smaller in magnitude than "
                             f"{MAGNITUDE_LIMIT:g} rad; got {y_d:g} rad")
    d = scenario.disturbance
    peak = (abs(getattr(d, "amplitude", 0.0)) + abs(getattr(d, "offset", 0.0))
            + NOISE_SIGMAS * abs(getattr(d, "std", 0.0))
            + max((abs(v) for v in getattr(d, "value", ())), default=0.0))
    if not peak < MAGNITUDE_LIMIT:
        raise ParameterError(f"disturbance amplitude + offset + {NOISE_SIGMAS:g} std must be "
                             f"smaller than {MAGNITUDE_LIMIT:g} V; got {peak:g} V")
