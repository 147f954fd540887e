"""Options of the observer (9), adaptive law (17), controller (10) and the reference.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access; readings of its misprints follow the project's ``docs/errata.md`` (cited as
"errata E<n>").

Layer: config.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from twin.config.schema import _choice, _finite, _nonnegative, _positive, _set
from twin.errors import ConfigError

__all__ = [
    "ALEPH_SIGNS",
    "OBSERVER_VARIANTS",
    "ControllerParams",
    "ObserverParams",
    "ReferenceParams",
]


OBSERVER_VARIANTS = ("printed", "saturation-aware")
ALEPH_SIGNS = ("printed", "consistent")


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
        predicts the input the plant actually receives (departure, errata E14).
    aleph_sign
        ``"printed"``: the term is -ℵ̂Ψ(ε̂) as in (9), so ℵ̂ estimates -ℵ*;
        ``"consistent"``: +ℵ̂Ψ(ε̂), the sign under which ℵ̃ = ℵ̂ - ℵ* of (13) is an error
        (errata E13).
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
