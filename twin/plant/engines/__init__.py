"""Engines: advance the plant by one physics step under a held, saturated voltage.

An engine owns the plant state x = [q, q̇, q_m, q̇_m, i_q] and knows nothing of the
controller or the disturbance; :mod:`twin.sim` runs the loop. Engines:

- ``reference`` (:class:`twin.plant.engines.reference.ReferenceEngine`): the analytic reference,
  exact for the linear part of (4) over each step, any plant variant;
- ``mujoco`` and ``dcmotor`` (:mod:`twin.plant.engines.mujoco`): MuJoCo holds the mechanics
  (physical variants only); imported lazily so ``import twin.plant`` never loads MuJoCo;
- :mod:`twin.plant.engines.native`: MuJoCo's native stepping for the compiled path.

Part of the plant layer (2): may import :mod:`twin.config` and :mod:`twin.plant`, nothing above.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

__all__ = ["Engine", "make_engine"]


class Engine(ABC):
    """Interface every engine implements.

    Attributes
    ----------
    name
        Engine name as given on the command line.
    dt
        Physics step. [s]
    """

    name: str = "engine"
    dt: float

    @abstractmethod
    def reset(self, x0: Sequence[float]) -> None:
        """Set the plant state to ``x0`` (5 floats) and the time to zero."""

    @abstractmethod
    def step(self, v: float) -> None:
        """Advance one physics step with the applied (saturated) voltage ``v`` held. [V]"""

    @abstractmethod
    def state(self) -> list[float]:
        """The current plant state as 5 Python floats."""

    def step_torque(self, v: float, link_torque: float, rotor_torque: float) -> None:
        """One step as :meth:`step`, with disturbance torques on the link and the rotor held.

        The torque channels of :data:`twin.config.CHANNELS` [N·m]; engines without them raise.
        """
        from twin.errors import ConfigError

        raise ConfigError(f"engine {self.name} must support torque disturbances for "
                          "disturbance.channel link_torque or rotor_torque; it does not")

    def change_plant(self, params) -> None:
        """Continue from the current state with the link of ``params`` (a payload, F and Mgl).

        ``params`` is a :class:`twin.config.PlantParams` that differs from the engine's in the
        link's mass properties only; engines without payloads raise.
        """
        from twin.errors import ConfigError

        raise ConfigError(f"engine {self.name} must support payload changes for "
                          "disturbance.kind payload; it does not")

    def close(self) -> None:  # noqa: B027 - optional hook, nothing to release by default
        """Release resources (callbacks, native handles)."""


def make_engine(name: str, plant, dt: float, **options) -> Engine:
    """Build the engine called ``name`` for ``plant`` with physics step ``dt``."""
    from twin.errors import ConfigError

    if name == "reference":
        from twin.plant.engines.reference import ReferenceEngine

        return ReferenceEngine(plant, dt, **options)
    if name in ("mujoco", "dcmotor"):
        from twin.plant.engines.mujoco import make_mujoco_engine

        return make_mujoco_engine(name, plant, dt, **options)
    raise ConfigError(f"engine must be one of reference, mujoco, dcmotor; got {name!r}")
