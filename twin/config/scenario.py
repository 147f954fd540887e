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

from dataclasses import dataclass, field

from twin.config.control import ControllerParams, ReferenceParams
from twin.config.disturbance import DisturbanceParams, paper_exogenous
from twin.config.plant import PlantParams
from twin.config.schema import _choice, _positive, _set, _vector
from twin.errors import ConfigError, ParameterError

__all__ = [
    "ENGINES",
    "Scenario",
    "SimulationParams",
]

ENGINES = ("reference", "mujoco", "dcmotor")




@dataclass(frozen=True, slots=True, kw_only=True)
class SimulationParams:
    """Time grid, engine and initial state of a run.

    Attributes
    ----------
    duration
        Simulated time. [s]
    dt
        Physics step. [s]
    control_period
        Sample period of observer + controller (zero-order hold); an integer multiple of dt. [s]
    record_period
        Spacing of recorded samples; an integer multiple of dt. [s]
    engine
        ``"reference"``, ``"mujoco"`` or ``"dcmotor"``.
    seed
        Seed of the run's random generator (noise disturbances).
    divergence_limit
        A state component beyond this magnitude stops the run as diverged.
    x0
        Initial plant state [q, q̇, q_m, q̇_m, i_q]. [rad, rad/s, rad, rad/s, A]
    """

    duration: float = 60.0
    dt: float = 1e-4
    control_period: float = 1e-4
    record_period: float = 1e-3
    engine: str = "reference"
    seed: int = 0
    divergence_limit: float = 1e6
    x0: tuple[float, ...] = (2.0, -2.0, -3.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("duration", "dt", "control_period", "record_period"):
            _set(self, name, _positive(f"simulation.{name}", getattr(self, name), "s"))
        dt = self.dt
        _choice("simulation.engine", self.engine, ENGINES)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"simulation.seed must be an integer >= 0; got {self.seed!r}")
        _set(self, "divergence_limit",
             _positive("simulation.divergence_limit", self.divergence_limit))
        _set(self, "x0", _vector("simulation.x0", self.x0, 5))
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

    def _steps(self, name: str) -> int:
        period = getattr(self, name)
        ratio = period / self.dt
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


@dataclass(frozen=True, slots=True, kw_only=True)
class Scenario:
    """One closed-loop experiment: plant, disturbance, controller, reference, simulation."""

    name: str = "custom"
    description: str = ""
    plant: PlantParams = field(default_factory=PlantParams)
    disturbance: DisturbanceParams = field(default_factory=lambda: paper_exogenous("ah"))
    controller: ControllerParams = field(default_factory=ControllerParams)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"name must be a non-empty string; got {self.name!r}")


