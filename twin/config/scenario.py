"""Parameters of the twin: immutable, validated values, loadable from TOML.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access (shared ``paper/paper.md``), Table 1 and Sec. V; readings of its misprints follow
``paper/ERRATA.md`` (cited as "ERRATA n").

Everything here is a frozen dataclass validated in ``__post_init__``; variants are made with
:func:`dataclasses.replace`. Matrices are stored as tuples of tuples (hashable, comparable,
TOML-friendly); numerical modules turn them into arrays. SI units throughout.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from twin.errors import ConfigError, ParameterError

__all__ = [
    "DISTURBANCE_KINDS",
    "PAPER_PRESETS",
    "PLANT_VARIANTS",
    "CertificationParams",
    "ControllerParams",
    "DisturbanceParams",
    "ExogenousParams",
    "NoDisturbanceParams",
    "NoiseParams",
    "ObserverParams",
    "PlantParams",
    "ReferenceParams",
    "Scenario",
    "SimulationParams",
    "SineParams",
    "StepParams",
    "SynthesisParams",
    "TriangleParams",
    "available_scenarios",
    "default_disturbance",
    "load_scenario",
    "paper_exogenous",
    "scenario_from_mapping",
    "uniform_rod_com",
]

PLANT_VARIANTS = ("paper", "table1", "consistent")
#: Names of the exogenous-model presets of Sec. V (Model 1, 2, 3).
PAPER_PRESETS = ("ah", "itw", "wn")
DISTURBANCE_KINDS = (*PAPER_PRESETS, "exogenous", "none", "step", "sine", "triangle", "noise")
ACTIVATIONS = ("ah", "itw", "wn", "identity")
OBSERVER_VARIANTS = ("printed", "saturation-aware")
ALEPH_SIGNS = ("printed", "consistent")
ENGINES = ("reference", "mujoco", "dcmotor")


# ----------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------
def _finite(name: str, value: Any, unit: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{name} must be a number; got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be finite; got {value} {unit}".rstrip())
    return value


def _positive(name: str, value: Any, unit: str = "") -> float:
    value = _finite(name, value, unit)
    if value <= 0.0:
        raise ParameterError(f"{name} must be positive; got {value} {unit}".rstrip())
    return value


def _nonnegative(name: str, value: Any, unit: str = "") -> float:
    value = _finite(name, value, unit)
    if value < 0.0:
        raise ParameterError(f"{name} must be >= 0; got {value} {unit}".rstrip())
    return value


def _choice(name: str, value: Any, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ConfigError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return value


def _vector(name: str, value: Any, length: int | None = None) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ParameterError(f"{name} must be a list of numbers; got {value!r}")
    out = tuple(_finite(f"{name}[{i}]", v) for i, v in enumerate(value))
    if length is not None and len(out) != length:
        raise ParameterError(f"{name} must have {length} entries; got {len(out)}")
    return out


def _matrix(name: str, value: Any, shape: tuple[int | None, int | None] = (None, None)):
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or not value:
        raise ParameterError(f"{name} must be a non-empty list of rows; got {value!r}")
    rows = tuple(_vector(f"{name}[{i}]", row) for i, row in enumerate(value))
    n_rows, n_cols = shape
    if n_rows is not None and len(rows) != n_rows:
        raise ParameterError(f"{name} must have {n_rows} rows; got {len(rows)}")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise ParameterError(f"{name} must be rectangular; got row lengths {sorted(widths)}")
    if n_cols is not None and widths != {n_cols}:
        raise ParameterError(f"{name} must have {n_cols} columns; got {widths.pop()}")
    return rows


def _set(obj: Any, name: str, value: Any) -> None:
    """Normalise a field of a frozen dataclass in ``__post_init__`` (e.g. list -> tuple)."""
    object.__setattr__(obj, name, value)


def uniform_rod_com(mass: float, inertia_about_joint: float) -> float:
    """COM distance of a uniform slender rod pivoted at one end with the given inertia.

    For a rod of mass ``m`` and length ``l``, ``F = m l^2 / 3`` about its end and the COM is
    at ``l / 2``, so ``l_c = sqrt(3 F / m) / 2``. [m]
    """
    return 0.5 * math.sqrt(3.0 * inertia_about_joint / mass)


# ----------------------------------------------------------------------------------------
# plant
# ----------------------------------------------------------------------------------------
#: Link mass of the `consistent` plant: light enough for the motor to hold it. [kg]
CONSISTENT_LINK_MASS = 0.1


_PLANT_FLOAT_RULES = (
    ("spring_stiffness", _positive, "N·m/rad"),
    ("link_inertia", _positive, "kg·m²"),
    ("link_friction", _nonnegative, "N·m·s/rad"),
    ("rotor_inertia", _positive, "kg·m²"),
    ("flux_linkage", _positive, "Wb"),
    ("resistance", _positive, "Ω"),
    ("inductance", _positive, "H"),
    ("link_mass", _nonnegative, "kg"),
    ("link_com", _nonnegative, "m"),
    ("gravity_accel", _nonnegative, "m/s²"),
    ("reduction_ratio", _positive, ""),
    ("voltage_limit", _positive, "V"),
)


@dataclass(frozen=True, slots=True, kw_only=True)
class PlantParams:
    """Single-joint flexible manipulator with a surface-mounted PMSM, eq. (1)-(3), Table 1.

    Defaults are Table 1 (ERRATA 4 for the units printed wrongly there). Three variants:

    ``paper``
        The numeric A, B, C printed in Sec. V, used exactly as printed (not a mechanical
        system; ERRATA 5). Only ``link_mass``, ``link_com``, ``gravity_accel`` (for the
        gravity amplitude Mgl) and ``voltage_limit`` are read.
    ``table1``
        A, B, C derived from eq. (3) with these values. Table 1's link (M = 19.39 kg at
        l = 1.56 m) is inconsistent with F = 0.023 kg m^2 and too heavy for the motor
        (ERRATA 6); this variant keeps it as printed.
    ``consistent`` (default)
        Eq. (3) with Table 1's motor, spring, friction and link inertia F, but the link is a
        uniform slender rod of mass 0.1 kg whose inertia about the joint is F: length
        sqrt(3F/m) = 0.831 m, COM at 0.415 m, gravity torque amplitude m g l_c = 0.407 N m,
        half of the 0.81 N m the motor holds at |u| <= 1 V. Validation enforces the
        parallel-axis bound m l_c^2 <= F and that the motor can hold the link.

    Attributes
    ----------
    variant
        ``"paper"``, ``"table1"`` or ``"consistent"``.
    spring_stiffness
        Joint spring elasticity K. [N·m/rad]
    link_inertia
        Link moment of inertia about the joint F (Table 1 "I"). [kg·m²]
    link_friction
        Link viscous friction H (Table 1 "B"). [N·m·s/rad]
    rotor_inertia
        Motor rotor inertia J. [kg·m²]
    pole_pairs
        Number of pole pairs l_p. [-]
    flux_linkage
        Rotor flux linkage ψ. [Wb]
    resistance
        Stator resistance R_s. [Ω]
    inductance
        Stator inductance L_s. [H]
    link_mass
        Link and load mass M. [kg]
    link_com
        Distance l from the joint to the link's centre of mass. [m]
    gravity_accel
        Gravitational acceleration g. [m/s²]
    gravity
        Whether the gravity term h = -M g l sin(x1) acts.
    reduction_ratio
        Gear ratio r (Table 1: 1; other values are not modelled, eq. (1) has no r). [-]
    voltage_limit
        Saturation limit of the q-axis voltage; the paper's sat() clips to ±1. [V]
    """

    variant: str = "consistent"
    spring_stiffness: float = 1.15
    link_inertia: float = 2.3e-2
    link_friction: float = 4.7e-2
    rotor_inertia: float = 2.26e-2
    pole_pairs: int = 6
    flux_linkage: float = 8.1e-2
    resistance: float = 0.6
    inductance: float = 2.5e-4
    link_mass: float = CONSISTENT_LINK_MASS
    link_com: float = uniform_rod_com(CONSISTENT_LINK_MASS, 2.3e-2)
    gravity_accel: float = 9.8
    gravity: bool = True
    reduction_ratio: float = 1.0
    voltage_limit: float = 1.0

    def __post_init__(self) -> None:
        _choice("plant.variant", self.variant, PLANT_VARIANTS)
        for name, rule, unit in _PLANT_FLOAT_RULES:
            _set(self, name, rule(f"plant.{name}", getattr(self, name), unit))
        if isinstance(self.pole_pairs, bool) or not isinstance(self.pole_pairs, int):
            raise ParameterError(f"plant.pole_pairs must be an integer; got {self.pole_pairs!r}")
        if self.pole_pairs < 1:
            raise ParameterError(f"plant.pole_pairs must be >= 1; got {self.pole_pairs}")
        if not isinstance(self.gravity, bool):
            raise ParameterError(f"plant.gravity must be true or false; got {self.gravity!r}")
        ratio = self.reduction_ratio
        if ratio != 1.0:
            raise ParameterError(
                f"plant.reduction_ratio must equal 1 (eq. (1) has no gear ratio); got {ratio}"
            )
        if self.variant == "consistent":
            self._check_consistent()

    def _check_consistent(self) -> None:
        point_inertia = self.link_mass * self.link_com**2
        if point_inertia > self.link_inertia * (1.0 + 1e-12):
            raise ParameterError(
                "plant.link_mass·link_com² must be <= plant.link_inertia for the consistent "
                f"plant (parallel-axis theorem); got {point_inertia:.6g} > "
                f"{self.link_inertia:.6g} kg·m²"
            )
        if self.gravity and self.gravity_torque >= self.stall_torque:
            raise ParameterError(
                "plant gravity torque amplitude m·g·l must be < the stall torque "
                f"l_p·ψ·u_max/R_s for the consistent plant; got {self.gravity_torque:.4g} >= "
                f"{self.stall_torque:.4g} N·m"
            )

    @property
    def torque_constant(self) -> float:
        """Torque per q-axis ampere l_p·ψ (eq. (1), no 3/2 factor). [N·m/A]"""
        return self.pole_pairs * self.flux_linkage

    @property
    def gravity_torque(self) -> float:
        """Gravity torque amplitude M·g·l, zero when gravity is off. [N·m]"""
        return self.link_mass * self.gravity_accel * self.link_com if self.gravity else 0.0

    @property
    def stall_torque(self) -> float:
        """Largest steady motor torque under the voltage limit, l_p·ψ·u_max/R_s. [N·m]"""
        return self.torque_constant * self.voltage_limit / self.resistance

    @classmethod
    def table1(cls, **overrides: Any) -> PlantParams:
        """Table 1 exactly (M = 19.39 kg, l = 1.56 m), variant ``table1``."""
        base = {"variant": "table1", "link_mass": 19.39, "link_com": 1.56}
        return cls(**{**base, **overrides})

    @classmethod
    def paper(cls, **overrides: Any) -> PlantParams:
        """The printed Sec. V matrices; gravity amplitude from Table 1's M, l, g."""
        base = {"variant": "paper", "link_mass": 19.39, "link_com": 1.56}
        return cls(**{**base, **overrides})

    @classmethod
    def consistent(cls, **overrides: Any) -> PlantParams:
        """The project default: Table 1 with a 0.1 kg uniform-rod link of inertia F."""
        return cls(**overrides)

    @classmethod
    def for_variant(cls, variant: str, **overrides: Any) -> PlantParams:
        """Preset of the named variant with optional field overrides."""
        _choice("plant.variant", variant, PLANT_VARIANTS)
        return getattr(cls, variant)(**overrides)


# ----------------------------------------------------------------------------------------
# disturbances
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class ExogenousParams:
    """Exogenous disturbance model (5): ε' = M1 ε + ℵ* Ψ(ε), σ2 = M2 ε.

    Attributes
    ----------
    name
        Label (``"ah"``, ``"itw"``, ``"wn"`` for the paper's presets).
    M1
        Known coefficient matrix, n_ε × n_ε.
    M2
        Output row, length n_ε (σ2 is a scalar voltage). [V per unit ε]
    aleph
        Optimal weight ℵ*, n_ε × n_ε.
    activation
        Ψ applied component-wise (ERRATA 8): ``"ah"`` [tanh ε1, arctan ε2],
        ``"itw"`` 1/(1+e^{-0.2 ε_j}) for ε_j >= 0 and -2.5 below, ``"wn"`` tanh(0.2 ε_j),
        ``"identity"`` Ψ(ε) = ε.
    eps0
        Initial middle state ε(0), length n_ε.
    """

    name: str = "exogenous"
    M1: tuple[tuple[float, ...], ...]
    M2: tuple[float, ...]
    aleph: tuple[tuple[float, ...], ...]
    activation: str
    eps0: tuple[float, ...]

    kind = "exogenous"

    def __post_init__(self) -> None:
        n = len(_matrix("disturbance.M1", self.M1))
        _set(self, "M1", _matrix("disturbance.M1", self.M1, (n, n)))
        _set(self, "M2", _vector("disturbance.M2", self.M2, n))
        _set(self, "aleph", _matrix("disturbance.aleph", self.aleph, (n, n)))
        _set(self, "eps0", _vector("disturbance.eps0", self.eps0, n))
        _choice("disturbance.activation", self.activation, ACTIVATIONS)
        if self.activation == "ah" and n != 2:
            raise ParameterError(f"disturbance.activation 'ah' needs n_eps = 2; got {n}")

    @property
    def order(self) -> int:
        """Dimension n_ε of the middle state."""
        return len(self.M1)


def paper_exogenous(name: str, eps0: Sequence[float] | None = None) -> ExogenousParams:
    """The exogenous model of Sec. V, Model 1 (``ah``), 2 (``itw``) or 3 (``wn``).

    Values as printed; ITW's garbled print read as in ERRATA 9. ``eps0`` defaults to the
    printed initial value of each case.
    """
    _choice("disturbance.kind", name, PAPER_PRESETS)
    data = {
        "ah": (((-0.25, -1.3), (1.0, -0.01)), (-3.0, 2.0), ((-0.5, 0.5), (-0.004, 0.45)),
               (-0.2, 1.0)),
        "itw": (((-0.45, 8.0), (-10.0, 0.0)), (0.43, -2.0), ((-0.3, 5.0), (-0.04, 0.45)),
                (-0.2, 1.0)),
        "wn": (((0.25, 0.1), (-8.0, -0.5)), (5.0, -0.3), ((-0.5, 0.8), (3.0, 0.5)),
               (2.0, 1.0)),
    }[name]
    m1, m2, aleph, e0 = data
    return ExogenousParams(
        name=name, M1=m1, M2=m2, aleph=aleph, activation=name,
        eps0=tuple(float(v) for v in (e0 if eps0 is None else eps0)),
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class NoDisturbanceParams:
    """σ2 ≡ 0."""

    name: str = "none"
    kind = "none"


@dataclass(frozen=True, slots=True, kw_only=True)
class StepParams:
    """σ2(t) = amplitude for t >= start_time, else 0. [V]"""

    name: str = "step"
    amplitude: float
    start_time: float = 0.0
    kind = "step"

    def __post_init__(self) -> None:
        _set(self, "amplitude", _finite("disturbance.amplitude", self.amplitude, "V"))
        _set(self, "start_time", _nonnegative("disturbance.start_time", self.start_time, "s"))


@dataclass(frozen=True, slots=True, kw_only=True)
class SineParams:
    """σ2(t) = offset + amplitude·sin(2π f t + phase). [V]"""

    name: str = "sine"
    amplitude: float
    frequency_hz: float
    phase: float = 0.0
    offset: float = 0.0
    kind = "sine"

    def __post_init__(self) -> None:
        _set(self, "amplitude", _finite("disturbance.amplitude", self.amplitude, "V"))
        _set(self, "frequency_hz", _positive("disturbance.frequency_hz", self.frequency_hz, "Hz"))
        _set(self, "phase", _finite("disturbance.phase", self.phase, "rad"))
        _set(self, "offset", _finite("disturbance.offset", self.offset, "V"))


@dataclass(frozen=True, slots=True, kw_only=True)
class TriangleParams:
    """A literal symmetric triangle wave of peak ``amplitude`` around ``offset``. [V]"""

    name: str = "triangle"
    amplitude: float
    frequency_hz: float
    offset: float = 0.0
    kind = "triangle"

    def __post_init__(self) -> None:
        _set(self, "amplitude", _finite("disturbance.amplitude", self.amplitude, "V"))
        _set(self, "frequency_hz", _positive("disturbance.frequency_hz", self.frequency_hz, "Hz"))
        _set(self, "offset", _finite("disturbance.offset", self.offset, "V"))


@dataclass(frozen=True, slots=True, kw_only=True)
class NoiseParams:
    """Band-limited Gaussian white noise, seeded (the simulation's ``seed``).

    Attributes
    ----------
    std
        Standard deviation of σ2. [V]
    bandwidth_hz
        Cut-off of the fourth-order Butterworth filter shaping the noise. [Hz]
    offset
        Mean value. [V]
    """

    name: str = "noise"
    std: float
    bandwidth_hz: float
    offset: float = 0.0
    kind = "noise"

    def __post_init__(self) -> None:
        _set(self, "std", _nonnegative("disturbance.std", self.std, "V"))
        _set(self, "bandwidth_hz", _positive("disturbance.bandwidth_hz", self.bandwidth_hz, "Hz"))
        _set(self, "offset", _finite("disturbance.offset", self.offset, "V"))


DisturbanceParams = (
    ExogenousParams | NoDisturbanceParams | StepParams | SineParams | TriangleParams | NoiseParams
)

def default_disturbance(kind: str) -> DisturbanceParams:
    """A ready disturbance of the given kind, as the CLI's ``--disturbance`` uses it.

    Presets ``ah``/``itw``/``wn`` as printed; signals with documented magnitudes of the
    order of the voltage limit: step 0.5 V at 1 s, sine 0.5 V at 0.5 Hz, triangle 0.5 V at
    0.5 Hz, noise 0.2 V RMS band-limited to 5 Hz.
    """
    _choice("disturbance.kind", kind, DISTURBANCE_KINDS)
    if kind in PAPER_PRESETS:
        return paper_exogenous(kind)
    return {
        "none": lambda: NoDisturbanceParams(),
        "step": lambda: StepParams(amplitude=0.5, start_time=1.0),
        "sine": lambda: SineParams(amplitude=0.5, frequency_hz=0.5),
        "triangle": lambda: TriangleParams(amplitude=0.5, frequency_hz=0.5),
        "noise": lambda: NoiseParams(std=0.2, bandwidth_hz=5.0),
        "exogenous": lambda: paper_exogenous("ah"),
    }[kind]()


_SIGNAL_TYPES = {
    "none": NoDisturbanceParams,
    "step": StepParams,
    "sine": SineParams,
    "triangle": TriangleParams,
    "noise": NoiseParams,
}


# ----------------------------------------------------------------------------------------
# observer, controller, reference, simulation
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class ObserverParams:
    """Options of the disturbance observer (9) and adaptive law (17).

    Attributes
    ----------
    variant
        ``"printed"``: the observer's model input is u, as in (9).
        ``"saturation-aware"``: the model input is sat(u + σ̂2) - σ̂2, i.e. the observer
        predicts the input the plant actually receives (departure, ERRATA 14).
    aleph_sign
        ``"printed"``: the term is -ℵ̂Ψ(ε̂) as in (9), so ℵ̂ estimates -ℵ*;
        ``"consistent"``: +ℵ̂Ψ(ε̂), the sign under which ℵ̃ = ℵ̂ - ℵ* of (13) is an error
        (ERRATA 13).
    adaptation_rate
        ζ of (17). [-]
    adaptation_weight
        P2 of (17): ``"identity"``, or ``"gains"`` to use the P2 stored with synthesized
        gains (falls back to identity when the gains carry none).
    """

    variant: str = "saturation-aware"
    aleph_sign: str = "printed"
    adaptation_rate: float = 0.1
    adaptation_weight: str = "gains"

    def __post_init__(self) -> None:
        _choice("controller.observer", self.variant, OBSERVER_VARIANTS)
        _choice("controller.aleph_sign", self.aleph_sign, ALEPH_SIGNS)
        _set(self, "adaptation_rate",
             _nonnegative("controller.adaptation_rate", self.adaptation_rate))
        _choice("controller.adaptation_weight", self.adaptation_weight, ("identity", "gains"))


@dataclass(frozen=True, slots=True, kw_only=True)
class ControllerParams:
    """Which gains the composite controller (10) uses, and observer options.

    Attributes
    ----------
    gains
        ``"paper"`` (the gains printed for the scenario's preset), ``"paper-ah"``,
        ``"paper-itw"``, ``"paper-wn"``, ``"default"`` (the shipped synthesized gains for the
        preset), ``"default-ah"`` …, or a path to a gains JSON file.
    observer
        Observer options.
    """

    gains: str = "default"
    observer: ObserverParams = field(default_factory=ObserverParams)

    def __post_init__(self) -> None:
        if not isinstance(self.gains, str) or not self.gains:
            raise ConfigError(f"controller.gains must be a non-empty string; got {self.gains!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class ReferenceParams:
    """Tracking target y_d and angular-velocity bound x_2d (Sec. V: 25 and 30).

    Attributes
    ----------
    y_d
        Desired link angle. [rad]
    x2d
        Bound on |x2| = |q̇| the design should respect. [rad/s]
    ramp_rate
        0: the reference is the step y_d, as printed. > 0 (default 1): the controller tracks
        a ramp from the initial link angle to y_d at this rate (departure; it must stay below
        the no-load speed u_max/(l_p ψ) = 2.06 rad/s to be followable). [rad/s]
    """

    y_d: float = 25.0
    x2d: float = 30.0
    ramp_rate: float = 1.0

    def __post_init__(self) -> None:
        _set(self, "y_d", _finite("reference.y_d", self.y_d, "rad"))
        _set(self, "x2d", _positive("reference.x2d", self.x2d, "rad/s"))
        _set(self, "ramp_rate", _nonnegative("reference.ramp_rate", self.ramp_rate, "rad/s"))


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


# ----------------------------------------------------------------------------------------
# gain synthesis (twin.synthesis)
# ----------------------------------------------------------------------------------------
SYNTHESIS_MODES = ("paper-v3", "v3", "blmi")
#: Column of (16) weighted by ϖ1 (see :class:`SynthesisParams`).
CBAR_COLUMNS = ("paper", "none", "ramp")
SOLVER_SCALINGS = ("balance", "physical", "none")
#: Set conditions of Theorem 2 that can be imposed on the synthesis.
SET_CONDITIONS = ("29", "30", "ellipsoid", "rho0")
SOLVERS = ("CLARABEL", "SCS")


def _optional_positive(name: str, value: Any, unit: str = "") -> float | None:
    return None if value is None else _positive(name, value, unit)


@dataclass(frozen=True, slots=True, kw_only=True)
class CertificationParams:
    """Constants of the certification analysis of given gains (twin.synthesis.analyse).

    The analysis writes the closed loop of the recommended design (error coordinates about
    the ramp r(t), saturation-aware observer, ℵ̂ ≡ 0) with the polytopic model of both
    saturations (4 vertices) and asks, with P1, P2 free, for the smallest values of the set
    conditions of Theorem 2 on an invariant ellipsoid E = {ρᵀP*ρ <= 1}:
    V' <= -β V + c with c = w1 s_max² + w2 (Mgl)² + λ sup|Ψ|² <= β.

    Attributes
    ----------
    beta
        Decay rate β of the analysis; 0.5, the design's (16) decay. [1/s]
    ramp_rate_bound
        s_max, bound of the reference rate r' that enters as a bounded input; None: the
        scenario's ``reference.ramp_rate``. [rad/s]
    g2_scale
        G2 = g·M2 in G = [G1, G2]; 1 is the paper's G = [G1, M2] of (11).
    margin
        Strictness margin of the vertex LMIs, 1e-5: their entries reach 1e4 in the
        solver coordinates, so 1e-5 is 1000x Clarabel's 1e-8 tolerance at that scale.
    var_max
        Upper bound on P1, P2 (solver coordinates), 1e4: keeps the search set compact so an
        infeasible request ends ``optimal`` with t > 0 instead of drifting to
        ``optimal_inaccurate`` (measured in the prototype).
    """

    beta: float = 0.5
    ramp_rate_bound: float | None = None
    g2_scale: float = 1.0
    margin: float = 1e-5
    var_max: float = 1e4

    def __post_init__(self) -> None:
        _set(self, "beta", _positive("certification.beta", self.beta, "1/s"))
        if self.ramp_rate_bound is not None:
            _set(self, "ramp_rate_bound", _nonnegative(
                "certification.ramp_rate_bound", self.ramp_rate_bound, "rad/s"))
        _set(self, "g2_scale", _nonnegative("certification.g2_scale", self.g2_scale))
        _set(self, "margin", _positive("certification.margin", self.margin))
        _set(self, "var_max", _positive("certification.var_max", self.var_max))


@dataclass(frozen=True, slots=True, kw_only=True)
class SynthesisParams:
    """Every constant of LMI (16), (29), (30) and of the solve (ERRATA 17: the paper leaves
    most unspecified). Defaults are the working design of the synthesis report (§8);
    :meth:`printed` gives the faithful reading of the paper.

    Attributes
    ----------
    mode
        ``"blmi"`` (default): V3 free, (16) solved by the alternating scheme;
        ``"paper-v3"``: V3 fixed to the printed :data:`twin.gains.PAPER_V3` (Model 1's; used
        for every case, the paper prints no other); ``"v3"``: V3 fixed to :attr:`v3`.
    beta
        Decay rate β in Φ11 = sym(…) + β Q1 and Φ22 = sym(…) + β P2. Printed: 1 (the "+Q1",
        "+P2" of (16), ERRATA 19). Default 0.5: at β = 1 a necessary condition of (16) fails
        for WN for every V3 (twin.synthesis.necessary_conditions). [1/s]
    varpi
        (ϖ1, ϖ2, ϖ3). None: the printed values of the case (AH 0.8, 0.8, 0.8; ITW 1, 1, 1;
        WN 1, 1, 0.8); a non-preset disturbance model needs them given.
    varpi4
        ϖ4 of Φ22's ϖ4⁻² I, never printed. Default 1e3: the term is only a penalty and 1e3
        makes it negligible (needed for WN); the printed reading uses 1.
    pi_eps
        Π_ε = pi_eps·I of Assumption 1. None: the Lipschitz constant of the model's Ψ
        (ah 1, wn 0.2, itw 0.05 on its smooth branch only: ITW's Ψ jumps at 0, so
        Assumption 1 cannot hold there; identity 1).
    aleph_bar
        ℵ̄ = aleph_bar·I. None: ‖ℵ*‖₂², the bound of ℵ*ℵ*ᵀ that the proof uses.
    vertex_weights
        None (default): one LMI per saturation vertex (ϑ_i are unknown state-dependent
        weights, ERRATA 17). A pair (ϑ1, ϑ2): the literal "known constants" reading, one
        LMI with those weights.
    cbar
        Column weighted by ϖ1 in (16): ``"paper"`` = C̄ (input y_d, raw coordinates);
        ``"none"`` (error coordinates about a fixed y_d: C̄ y_d vanishes); ``"ramp"``
        (default) = -[1, 0, 1, 0, 0, 0]ᵀ, error coordinates about a reference ramping at
        rate s (x̃1' = x2 - s, x̃3' = x4 - s), input s. ``paper`` gives ``raw`` gains, the
        others ``error`` gains.
    structured_L
        V3 restricted to its 5th column (default True), the only one that enters the exact
        observer error dynamics (ERRATA 12); False: a full n_ε × 6 V3.
    v3
        V3 for mode ``v3`` (n_ε rows of 6), in physical units.
    lipschitz_lambda
        None (default, as printed): (16) has no Π term. A value λ1 adds the proof's
        (1/λ1²) ΠᵀΠ term (lost in (16)) as an extra block, with Π = Mgl·[1, 0, 0, 0, 0, 0]
        the Lipschitz row of h = -Mgl sin(x1).
    mu_K, mu_G
        Gain bounds [[μ, V], [Vᵀ, Q1]] >= 0 for V = V1, V2 in solver coordinates (with
        Q1 >= q_min I this bounds the solver-coordinate gain norms by sqrt(μ/q_min)).
        Default 100 each; None: no bound (the printed reading; the unbounded optimum has
        gains of 1e5-1e6).
    q_min, p_min
        Q1 >= q_min I and P2 >= p_min I. Default 1 and 0.1: normalise the scale of Q1 for
        the gain bounds and keep P2⁻¹ (hence L = P2⁻¹V3) bounded.
    margin
        Strictness margin of (16): LMI <= -margin·I; 1e-6 = 100x Clarabel's 1e-8
        tolerance (FACTS: strict LMIs need a margin above the solver tolerance).
    scaling
        Solver coordinates χ = T χ̄ (an exact congruence): ``"balance"`` (default, scipy
        ``matrix_balance`` of [A*, B*, C*]), ``"physical"`` (T = [5 rad, 25 rad/s, 5 rad,
        25 rad/s, 20 A, 20 rad·s]) or ``"none"``. FACTS: physical units can give
        inaccurate solves; the balanced scaling is the prototype's, measured to end
        ``optimal`` for every case.
    max_iter
        Alternating steps allowed in ``blmi`` mode (default 30).
    stall_tol
        ``blmi`` stops as stalled when t changes by less than stall_tol·max(1, |t|) over a
        step pair (default 1e-4).
    conditions
        Set conditions of Theorem 2 imposed on the synthesis, any of ``"29"`` (|y| <= y_bound
        on E; in error coordinates |y - r|), ``"30"`` (|x2| <= x_2d on E), ``"ellipsoid"``
        (E inside L(G), the validity condition of the polytopic model the paper never
        imposes, ERRATA 16) and ``"rho0"`` (ρ(0) in E). Default none: the report measured
        them infeasible together with (16) on the default plant.
    level
        π of E = {ρᵀP*ρ <= π} for the imposed conditions; fixed, so they stay LMIs
        (ERRATA 19). None: Theorem 2's ϖ1²ū² + ϖ2² + ϖ3² with κ := 0 (κ is infinite as
        printed), ū = y_d (cbar paper), s (ramp) or 0 (none).
    y_bound
        Bound of (29); None: the reference's y_d. [rad]
    g2_scale
        G2 = g·M2 in G = [G1, G2] of the ellipsoid condition; 1 (default) is the paper's.
    solver
        ``"CLARABEL"`` (default) or ``"SCS"``; only status ``optimal`` is accepted and every
        solution is re-verified with numpy.
    certification
        Constants of the certification analysis run on the result; None skips it.
    """

    mode: str = "blmi"
    beta: float = 0.5
    varpi: tuple[float, float, float] | None = None
    varpi4: float = 1e3
    pi_eps: float | None = None
    aleph_bar: float | None = None
    vertex_weights: tuple[float, float] | None = None
    cbar: str = "ramp"
    structured_L: bool = True
    v3: tuple[tuple[float, ...], ...] | None = None
    lipschitz_lambda: float | None = None
    mu_K: float | None = 100.0
    mu_G: float | None = 100.0
    q_min: float = 1.0
    p_min: float = 0.1
    margin: float = 1e-6
    scaling: str = "balance"
    max_iter: int = 30
    stall_tol: float = 1e-4
    conditions: tuple[str, ...] = ()
    level: float | None = None
    y_bound: float | None = None
    g2_scale: float = 1.0
    solver: str = "CLARABEL"
    certification: CertificationParams | None = field(default_factory=CertificationParams)

    def __post_init__(self) -> None:
        _choice("synthesis.mode", self.mode, SYNTHESIS_MODES)
        _set(self, "beta", _nonnegative("synthesis.beta", self.beta, "1/s"))
        if self.varpi is not None:
            varpi = _vector("synthesis.varpi", self.varpi, 3)
            for i, w in enumerate(varpi):
                _positive(f"synthesis.varpi[{i}]", w)
            _set(self, "varpi", varpi)
        _set(self, "varpi4", _positive("synthesis.varpi4", self.varpi4))
        _set(self, "pi_eps", None if self.pi_eps is None
             else _nonnegative("synthesis.pi_eps", self.pi_eps))
        _set(self, "aleph_bar", _optional_positive("synthesis.aleph_bar", self.aleph_bar))
        if self.vertex_weights is not None:
            w = _vector("synthesis.vertex_weights", self.vertex_weights, 2)
            if min(w) < 0.0 or abs(sum(w) - 1.0) > 1e-12:
                raise ParameterError(
                    f"synthesis.vertex_weights must be >= 0 and sum to 1; got {list(w)}")
            _set(self, "vertex_weights", w)
        _choice("synthesis.cbar", self.cbar, CBAR_COLUMNS)
        if not isinstance(self.structured_L, bool):
            raise ParameterError(
                f"synthesis.structured_L must be true or false; got {self.structured_L!r}")
        if self.v3 is not None:
            _set(self, "v3", _matrix("synthesis.v3", self.v3, (None, 6)))
        if self.mode == "v3" and self.v3 is None:
            raise ConfigError("synthesis.v3 must be given for mode 'v3'; it is missing")
        _set(self, "lipschitz_lambda",
             _optional_positive("synthesis.lipschitz_lambda", self.lipschitz_lambda))
        _set(self, "mu_K", _optional_positive("synthesis.mu_K", self.mu_K))
        _set(self, "mu_G", _optional_positive("synthesis.mu_G", self.mu_G))
        _set(self, "q_min", _positive("synthesis.q_min", self.q_min))
        _set(self, "p_min", _positive("synthesis.p_min", self.p_min))
        _set(self, "margin", _positive("synthesis.margin", self.margin))
        _choice("synthesis.scaling", self.scaling, SOLVER_SCALINGS)
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) \
                or self.max_iter < 1:
            raise ParameterError(
                f"synthesis.max_iter must be an integer >= 1; got {self.max_iter!r}")
        _set(self, "stall_tol", _positive("synthesis.stall_tol", self.stall_tol))
        if isinstance(self.conditions, str):
            raise ParameterError(
                f"synthesis.conditions must be a list of names; got {self.conditions!r}")
        conditions = tuple(self.conditions)
        for c in conditions:
            _choice("synthesis.conditions", c, SET_CONDITIONS)
        _set(self, "conditions", conditions)
        _set(self, "level", _optional_positive("synthesis.level", self.level))
        _set(self, "y_bound", _optional_positive("synthesis.y_bound", self.y_bound, "rad"))
        _set(self, "g2_scale", _nonnegative("synthesis.g2_scale", self.g2_scale))
        _choice("synthesis.solver", self.solver, SOLVERS)
        if self.certification is not None and not isinstance(self.certification,
                                                             CertificationParams):
            raise ConfigError("synthesis.certification must be CertificationParams or None; "
                              f"got {self.certification!r}")

    @classmethod
    def printed(cls, **overrides: Any) -> SynthesisParams:
        """The faithful reading of (16): V3 printed, β = 1, ϖ4 = 1, C̄ y_d column, no gain
        bounds (Q1, P2 only kept >= margin·I)."""
        base = {"mode": "paper-v3", "beta": 1.0, "varpi4": 1.0, "cbar": "paper",
                "structured_L": False, "mu_K": None, "mu_G": None, "q_min": 1e-6,
                "p_min": 1e-6}
        return cls(**{**base, **overrides})

    @property
    def coordinates(self) -> str:
        """Coordinates of the resulting gains: ``raw`` for cbar ``paper``, else ``error``."""
        return "raw" if self.cbar == "paper" else "error"

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (stored with synthesized gains)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SynthesisParams:
        """Inverse of :meth:`to_dict`; unknown keys raise ConfigError."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"synthesis parameters must be a mapping; got {data!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"synthesis.{unknown[0]} is not a known field")
        values = dict(data)
        cert = values.get("certification")
        if isinstance(cert, Mapping):
            values["certification"] = CertificationParams(**cert)
        for key in ("varpi", "vertex_weights", "conditions"):
            if isinstance(values.get(key), list):
                values[key] = tuple(values[key])
        return cls(**values)


# ----------------------------------------------------------------------------------------
# TOML
# ----------------------------------------------------------------------------------------
_SCENARIO_PACKAGE = "twin.scenarios"


def available_scenarios() -> tuple[str, ...]:
    """Names of the scenarios shipped with the package (``twin/scenarios/*.toml``)."""
    root = resources.files(_SCENARIO_PACKAGE)
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))


def _read_toml(source: str | Path) -> tuple[dict[str, Any], str]:
    """Return the parsed TOML of a scenario name or file path, and a label for messages."""
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise ConfigError(
                f"config file must be readable; got {str(path)!r} ({e.strerror})") from e
        label = str(path)
    else:
        name = str(source)
        if name not in available_scenarios():
            raise ConfigError(
                f"scenario must be one of {', '.join(available_scenarios())} or a .toml file; "
                f"got {name!r}"
            )
        text = resources.files(_SCENARIO_PACKAGE).joinpath(f"{name}.toml").read_text("utf-8")
        label = name
    try:
        return tomllib.loads(text), label
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config {label} must be valid TOML; {e}") from e


def load_scenario(source: str | Path = "paper-ah") -> Scenario:
    """Load a scenario by shipped name (``paper-ah``) or from a TOML file.

    A file may start from a shipped scenario with ``extends = "paper-itw"`` and override
    tables or fields; without ``extends`` every required field must be present.

    Raises
    ------
    ConfigError
        Unreadable or malformed file, unknown or missing field, invalid value.
    """
    data, label = _read_toml(source)
    seen = {label}
    while "extends" in data:
        base_name = data.pop("extends")
        if not isinstance(base_name, str) or base_name in seen:
            raise ConfigError(f"extends must name another scenario; got {base_name!r} in {label}")
        seen.add(base_name)
        base, _ = _read_toml(base_name)
        data = _merge(base, data)
    return scenario_from_mapping(data, label=label)


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


class _Table:
    """Reads one TOML table, naming missing and unknown keys in errors."""

    def __init__(self, data: Any, path: str, label: str):
        if not isinstance(data, Mapping):
            raise ConfigError(f"{path} must be a table; got {data!r} in {label}")
        self.data, self.path, self.label = dict(data), path, label
        self.used: set[str] = set()

    def required(self, key: str) -> Any:
        if key not in self.data:
            raise ConfigError(f"{self.path}.{key} must be given; it is missing in {self.label}")
        self.used.add(key)
        return self.data[key]

    def optional(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        return self.data.get(key, default)

    def table(self, key: str) -> _Table:
        return _Table(self.required(key), f"{self.path}.{key}".lstrip("."), self.label)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ConfigError(
                f"{self.path}.{unknown[0]}".lstrip(".")
                + f" is not a known field (in {self.label})"
            )


def _plant_from(t: _Table) -> PlantParams:
    variant = t.required("variant")
    _choice("plant.variant", variant, PLANT_VARIANTS)
    names = [f.name for f in dataclasses.fields(PlantParams) if f.name != "variant"]
    overrides = {n: t.optional(n) for n in names if n in t.data}
    t.finish()
    return PlantParams.for_variant(variant, **overrides)


def _disturbance_from(t: _Table) -> DisturbanceParams:
    kind = t.required("kind")
    _choice("disturbance.kind", kind, DISTURBANCE_KINDS)
    if kind in PAPER_PRESETS:
        base = paper_exogenous(kind)
        changes = {k: t.optional(k) for k in ("M1", "M2", "aleph", "eps0") if k in t.data}
        t.finish()
        return dataclasses.replace(base, **changes) if changes else base
    if kind == "exogenous":
        out = ExogenousParams(
            name=t.optional("name", "exogenous"),
            M1=t.required("M1"), M2=t.required("M2"), aleph=t.required("aleph"),
            activation=t.required("activation"), eps0=t.required("eps0"),
        )
        t.finish()
        return out
    cls = _SIGNAL_TYPES[kind]
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "name"}
    values = {}
    for name, f in fields.items():
        has_default = f.default is not dataclasses.MISSING
        if name in t.data or not has_default:
            values[name] = t.required(name)
    t.finish()
    return cls(**values)


def scenario_from_mapping(data: Mapping[str, Any], *, label: str = "<mapping>") -> Scenario:
    """Build a :class:`Scenario` from the parsed TOML mapping (see :func:`load_scenario`)."""
    top = _Table(data, "", label)
    name = top.required("name")
    description = top.optional("description", "")
    plant = _plant_from(top.table("plant"))
    disturbance = _disturbance_from(top.table("disturbance"))

    c = top.table("controller")
    observer = ObserverParams(
        variant=c.required("observer"),
        aleph_sign=c.required("aleph_sign"),
        adaptation_rate=c.required("adaptation_rate"),
        adaptation_weight=c.optional("adaptation_weight", "gains"),
    )
    controller = ControllerParams(gains=c.required("gains"), observer=observer)
    c.finish()

    r = top.table("reference")
    reference = ReferenceParams(y_d=r.required("y_d"), x2d=r.required("x2d"),
                                ramp_rate=r.required("ramp_rate"))
    r.finish()

    s = top.table("simulation")
    simulation = SimulationParams(
        duration=s.required("duration"),
        dt=s.required("dt"),
        control_period=s.required("control_period"),
        record_period=s.optional("record_period", 1e-3),
        engine=s.optional("engine", "reference"),
        seed=s.optional("seed", 0),
        divergence_limit=s.optional("divergence_limit", 1e6),
        x0=_vector("simulation.x0", s.required("x0"), 5),
    )
    s.finish()
    top.finish()
    return Scenario(
        name=name, description=description, plant=plant, disturbance=disturbance,
        controller=controller, reference=reference, simulation=simulation,
    )
