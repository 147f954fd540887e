"""Error hierarchy of `twin`.

Every error a user can provoke derives from :class:`TwinError`. Messages follow the shape
``"<name> must <rule>; got <value> [unit]"`` so that the CLI can print them as one line.
"""

from __future__ import annotations

__all__ = [
    "CalibrationError",
    "ConfigError",
    "ParameterError",
    "PhysicsError",
    "PlanningError",
    "RecordingError",
    "SimulationError",
    "SynthesisError",
    "TwinError",
]


class TwinError(Exception):
    """Base class of every error raised on purpose by `twin`."""

    #: Exit code the CLI uses for this kind of error (documented in README).
    exit_code = 1


class ConfigError(TwinError, ValueError):
    """A configuration file or command-line value is malformed, missing or unknown."""

    exit_code = 2


class ParameterError(ConfigError):
    """A physical or numerical parameter violates its rule (sign, finiteness, range)."""

    exit_code = 2


class SynthesisError(TwinError):
    """Gain synthesis failed: infeasible LMI, inaccurate solve, or failed re-verification.

    Parameters
    ----------
    message
        One-line description.
    status
        Solver status string (e.g. ``"infeasible"``, ``"optimal_inaccurate"``) or the name of
        the verification check that failed.
    margin
        The measured margin of the failed check, when there is one (negative = violated).
    """

    exit_code = 3

    def __init__(self, message: str, *, status: str = "", margin: float | None = None):
        super().__init__(message)
        self.status = status
        self.margin = margin


class PlanningError(TwinError):
    """A planned move could not be computed: no feasible horizon, an inaccurate solve, or a
    sequential convex program that did not converge.

    Parameters
    ----------
    message
        One-line description.
    status
        Solver status string (e.g. ``"infeasible"``, ``"optimal_inaccurate"``) or the name of
        the step that failed (``"horizon"``, ``"scp"``).
    """

    exit_code = 3

    def __init__(self, message: str, *, status: str = ""):
        super().__init__(message)
        self.status = status


class SimulationError(TwinError, RuntimeError):
    """A simulation could not continue (divergence, non-finite state).

    Attributes
    ----------
    time
        Simulation time at which the run stopped. [s]
    state
        The offending state, when there is one.
    trajectory
        The finite part of the trajectory recorded before the stop, or ``None``.
    """

    exit_code = 4

    def __init__(self, message: str, *, time: float | None = None, state=None, trajectory=None):
        super().__init__(message)
        self.time = time
        self.state = state
        self.trajectory = trajectory


class PhysicsError(SimulationError):
    """The physics engine reported a problem (e.g. a MuJoCo warning)."""

    exit_code = 4


class RecordingError(TwinError, RuntimeError):
    """A Rerun recording could not be completed (its process failed, died or did not finish).

    The run itself may have succeeded; the recording file is then absent, never truncated.
    """

    exit_code = 6


class CalibrationError(TwinError):
    """A calibration did not converge: no start reached a fit (iterations exhausted, or a
    poor local minimum).

    Parameters
    ----------
    message
        One-line description with the reason.
    status
        ``"not converged"``.
    """

    exit_code = 3

    def __init__(self, message: str, *, status: str = ""):
        super().__init__(message)
        self.status = status
