"""Physical limits of a scenario: its minimum-time bound with and without gravity.

Serves ``twin limits``: :func:`limits` computes :func:`twin.control.planning.min_time` for
the scenario's plant, initial state, target and limits (|v| <= the plant's voltage limit,
|x2| <= x_2d), once without gravity and once with it when the plant has gravity. A
gravity SCP that does not converge is reported (``gravity_error``), not raised: the bound
without gravity still stands.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from twin.config import Scenario
from twin.errors import PlanningError
from twin.plant.model import make_plant

if TYPE_CHECKING:
    from twin.control.planning import MinTimeResult

__all__ = ["DEFAULT_PLAN_DT", "LimitsReport", "limits"]

#: Planning step of ``twin limits``: the bound moves by 0.01 s between 10 ms and 20 ms on the
#: default move, and 20 ms solves in about a second. [s]
DEFAULT_PLAN_DT = 0.02


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class LimitsReport:
    """The minimum-time bound of one scenario.

    Attributes
    ----------
    scenario
        Scenario name.
    without_gravity
        The bound of the plant with gravity switched off.
    with_gravity
        The bound with gravity (SCP), or None (plant without gravity, or the SCP failed).
    gravity_error
        The PlanningError message when the SCP failed, else None.
    """

    scenario: str
    without_gravity: MinTimeResult
    with_gravity: MinTimeResult | None
    gravity_error: str | None

    @property
    def bound(self) -> MinTimeResult:
        """The bound of the plant as configured (with gravity when it has it and it converged)."""
        return self.with_gravity if self.with_gravity is not None else self.without_gravity

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (``limits.json``)."""
        def one(b: MinTimeResult | None) -> dict[str, Any] | None:
            if b is None:
                return None
            return {
                "time": b.time, "n_steps": b.n_steps, "dt": b.dt, "gravity": b.gravity,
                "v_max": b.v_max, "x2_max": b.x2_max, "solves": len(b.statuses),
                "solve_time_max": max(b.solve_times), "solve_time_total": sum(b.solve_times),
                "scp_iterations": b.iterations, "scp_change": b.scp_change,
                "verification_error": b.verification_error,
                "verification_path_error": b.verification_path_error,
                "wall_time": b.wall_time,
            }

        return {
            "scenario": self.scenario,
            "min_time_bound": self.bound.time,
            "min_time_bound_gravity": self.bound.gravity,
            "without_gravity": one(self.without_gravity),
            "with_gravity": one(self.with_gravity),
            "gravity_error": self.gravity_error,
        }


def limits(scenario: Scenario, *, dt: float = DEFAULT_PLAN_DT) -> LimitsReport:
    """The minimum-time bound of ``scenario`` with and without gravity (module docstring)."""
    from twin.control.planning import min_time  # cvxpy: loaded only when a bound is asked

    plant = make_plant(scenario.plant)
    x0, ref = list(scenario.simulation.x0), scenario.reference
    args = {"v_max": plant.voltage_limit, "x2_max": ref.x2d, "dt": dt}
    flat = min_time(plant, x0, ref.y_d, gravity=False, **args)
    with_gravity, error = None, None
    if plant.gravity_torque > 0.0:
        try:
            with_gravity = min_time(plant, x0, ref.y_d, gravity=True, **args)
        except PlanningError as e:
            error = str(e)
    return LimitsReport(scenario=scenario.name, without_gravity=flat, with_gravity=with_gravity,
                        gravity_error=error)
