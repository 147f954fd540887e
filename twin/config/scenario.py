"""The scenario: one closed-loop experiment (plant, disturbance, controller, reference, run).

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access, Sec. V; readings of its misprints follow the project's ``docs/errata.md`` (cited as
"errata E<n>").

:class:`SimulationParams` (time grid, engine, initial state) and :class:`Scenario`, the value
the loop receives. Frozen dataclasses validated in ``__post_init__``; variants via
:func:`dataclasses.replace`. Layer: config.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Literal, get_args

from twin.config.bounds import check_scenario_bounds
from twin.config.control import ControllerParams, ReferenceParams
from twin.config.disturbance import DisturbanceParams, paper_exogenous
from twin.config.plant import PlantParams
from twin.config.schema import Vector, positive, schema_dataclass, spec
from twin.config.sensors import SensorParams
from twin.errors import ParameterError

__all__ = [
    "ENGINES",
    "Scenario",
    "SimulationParams",
]

EngineName = Literal["reference", "mujoco", "dcmotor"]
ENGINES: tuple[str, ...] = get_args(EngineName)


@schema_dataclass("simulation")
class SimulationParams:
    """Time grid, engine and initial state of a run (fields declared once below)."""

    duration: Annotated[float, positive("s", "Simulated time.")] = 60.0
    dt: Annotated[float, positive("s", "Physics step.")] = 1e-4
    control_period: Annotated[float, positive(
        "s", "Sample period of observer + controller (zero-order hold); an integer multiple "
             "of dt.")] = 1e-4
    record_period: Annotated[float, positive(
        "s", "Spacing of recorded samples; an integer multiple of dt.", toml="optional")] = 1e-3
    engine: Annotated[EngineName, spec(description="Physics engine.", toml="optional")] = \
        "reference"
    seed: Annotated[int, spec(description="Seed of the run's random generator (noise "
                                          "disturbances).", ge=0, rule="an integer >= 0",
                              toml="optional")] = 0
    divergence_limit: Annotated[float, positive(
        "", "A state component beyond this magnitude stops the run as diverged.",
        toml="optional")] = 1e6
    x0: Annotated[Vector, spec(
        description="Initial plant state [q, q̇, q_m, q̇_m, i_q] (5 entries).",
        unit="rad, rad/s, rad, rad/s, A")] = (2.0, -2.0, -3.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if len(self.x0) != 5:
            raise ParameterError(f"simulation.x0 must have 5 entries; got {len(self.x0)}")
        dt = self.dt
        if dt > self.control_period * (1.0 + 1e-9):
            raise ParameterError(
                "simulation.dt must be <= simulation.control_period; got "
                f"dt = {dt:g} s > control_period = {self.control_period:g} s"
            )
        for name in ("control_period", "record_period"):
            self._steps(name)
        if dt > self.duration:
            raise ParameterError(
                f"simulation.dt must be <= simulation.duration; got {dt:g} > {self.duration:g} s"
            )
        if not self.duration / dt < 1e15:  # also inf: n_steps would raise OverflowError
            raise ParameterError(f"simulation.duration must be at most 1e15 simulation.dt; got "
                                 f"{self.duration:g} s / {dt:g} s = {self.duration / dt:.6g}")

    def _steps(self, name: str) -> int:
        period = getattr(self, name)
        ratio = period / self.dt
        if not ratio < 1e15:  # also inf (1e308 s / 1e-4 s): round() would raise OverflowError
            raise ParameterError(f"simulation.{name} must be at most 1e15 simulation.dt; got "
                                 f"{period:g} s / {self.dt:g} s = {ratio:.6g}")
        steps = round(ratio)
        # 1e-6 relative: periods typed in decimal (1e-3 / 1e-4) are not exact binary ratios.
        if steps < 1 or abs(ratio - steps) > 1e-6 * ratio:
            raise ParameterError(
                f"simulation.{name} must be an integer multiple of simulation.dt; got "
                f"{period:g} s / {self.dt:g} s = {ratio:.6g}"
            )
        return steps

    @property
    def control_steps(self) -> int:
        """Physics steps per control sample."""
        return self._steps("control_period")

    @property
    def record_steps(self) -> int:
        """Physics steps per recorded sample."""
        return self._steps("record_period")

    @property
    def n_steps(self) -> int:
        """Number of physics steps in the run."""
        return round(self.duration / self.dt)


@schema_dataclass("")
class Scenario:
    """One closed-loop experiment: plant, disturbance, controller, reference, simulation."""

    name: Annotated[str, spec(description="Scenario name (output folders use it).",
                              min_length=1, toml="required")] = "custom"
    description: Annotated[str, spec(description="Free text.", toml="optional")] = ""
    plant: Annotated[PlantParams, spec(description="The [plant] table.")] = \
        dataclasses.field(default_factory=PlantParams)
    disturbance: Annotated[DisturbanceParams, spec(description="The [disturbance] table.",
                                                   toml="required")] = \
        dataclasses.field(default_factory=lambda: paper_exogenous("ah"))
    controller: Annotated[ControllerParams, spec(description="The [controller] table.")] = \
        dataclasses.field(default_factory=ControllerParams)
    reference: Annotated[ReferenceParams, spec(description="The [reference] table.")] = \
        dataclasses.field(default_factory=ReferenceParams)
    simulation: Annotated[SimulationParams, spec(description="The [simulation] table.")] = \
        dataclasses.field(default_factory=SimulationParams)
    sensors: Annotated[SensorParams, spec(
        description="The [sensors] table (optional; off by default).", toml="optional")] = \
        dataclasses.field(default_factory=SensorParams)

    def __post_init__(self) -> None:
        check_scenario_bounds(self)  # no overflow from a huge y_d or amplitude downstream
