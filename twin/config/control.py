"""Options of the observer (9), adaptive law (17), controller (10) and the reference.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access; readings of its misprints follow the project's ``docs/errata.md`` (cited as
"errata E<n>").

Layer: config.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Literal, get_args

from twin.config.schema import finite, nonnegative, positive, schema_dataclass, spec

__all__ = [
    "ALEPH_SIGNS",
    "ANTI_WINDUP",
    "OBSERVER_VARIANTS",
    "REFERENCE_KINDS",
    "ControllerParams",
    "ObserverParams",
    "ReferenceParams",
]

ObserverVariant = Literal["printed", "saturation-aware"]
AlephSign = Literal["printed", "consistent"]
AntiWindup = Literal["none", "conditional", "back-calculation"]
ReferenceKind = Literal["step", "ramp", "planned"]
OBSERVER_VARIANTS: tuple[str, ...] = get_args(ObserverVariant)
ALEPH_SIGNS: tuple[str, ...] = get_args(AlephSign)
REFERENCE_KINDS: tuple[str, ...] = get_args(ReferenceKind)
ANTI_WINDUP: tuple[str, ...] = get_args(AntiWindup)


# ----------------------------------------------------------------------------------------
# observer, controller, reference
# ----------------------------------------------------------------------------------------
@schema_dataclass("controller")
class ObserverParams:
    """Options of the disturbance observer (9) and adaptive law (17).

    Read from the ``[controller]`` table of a scenario (the variant under the key
    ``observer``); fields are declared once below.
    """

    variant: Annotated[ObserverVariant, spec(
        key="observer",
        description="printed: the observer's model input is u, as in (9); saturation-aware: "
                    "the model input is sat(u + σ̂2) - σ̂2, i.e. the observer predicts the "
                    "input the plant actually receives (departure, errata E14).")] = \
        "saturation-aware"
    aleph_sign: Annotated[AlephSign, spec(
        description="printed: the term is -ℵ̂Ψ(ε̂) as in (9), so ℵ̂ estimates -ℵ*; consistent: "
                    "+ℵ̂Ψ(ε̂), the sign under which ℵ̃ = ℵ̂ - ℵ* of (13) is an error "
                    "(errata E13).")] = "printed"
    adaptation_rate: Annotated[float, nonnegative("", "ζ of the adaptive law (17).")] = 0.1
    adaptation_weight: Annotated[Literal["identity", "gains"], spec(
        description="P2 of (17): identity, or gains to use the P2 stored with synthesized "
                    "gains (identity when the gains carry none).",
        toml="optional")] = "gains"


@schema_dataclass("controller")
class ControllerParams:
    """Which gains the composite controller (10) uses, and observer options."""

    gains: Annotated[str, spec(
        description="paper (the gains printed for the scenario's preset), paper-ah, "
                    "paper-itw, paper-wn, default (the shipped synthesized gains for the "
                    "preset), default-ah …, or a path to a gains JSON file.",
        min_length=1)] = "default"
    observer: Annotated[ObserverParams, spec(
        description="Observer options (keys of the same table).",
        toml="flatten")] = dataclasses.field(default_factory=ObserverParams)
    anti_windup: Annotated[AntiWindup, spec(
        description="none: the controller integrates e = y - r as printed; conditional: it "
                    "skips an increment of its integral that would push a saturated command "
                    "(u + σ̂2 beyond the voltage limit) further; back-calculation: it bleeds "
                    "the saturation excess back into its integral with time constant "
                    "tracking_time (departures, errata E25). The observer keeps the pure ∫e.",
        toml="optional")] = "none"
    tracking_time: Annotated[float, positive(
        "s", "back-calculation: tracking time constant T_t of the anti-windup.",
        toml="optional")] = 0.05


@schema_dataclass("reference")
class ReferenceParams:
    """Tracking target y_d, velocity bound x_2d (Sec. V: 25 and 30) and the reference kind.

    The controller tracks a reference sampled before the run
    (:func:`twin.control.reference.sample_reference`).
    """

    y_d: Annotated[float, finite("rad", "Desired link angle.")] = 25.0
    x2d: Annotated[float, positive("rad/s", "Bound on |x2| = |q̇| the design should respect.")] \
        = 30.0
    ramp_rate: Annotated[float, nonnegative(
        "rad/s", "0: the reference is the step y_d, as printed; > 0: the controller tracks a "
                 "ramp from the initial link angle to y_d at this rate (departure; it must "
                 "stay below the no-load speed u_max/(l_p ψ) = 2.06 rad/s).")] = 1.0
    kind: Annotated[ReferenceKind, spec(
        description="step: r = y_d from t = 0, as printed in (6); ramp: r ramps from the "
                    "initial link angle to y_d at ramp_rate (departure, errata E22; ramp_rate "
                    "0 is the step); planned: a smooth move inside margined limits, tracked "
                    "with its state as the feedback reference and its voltage as feedforward "
                    "(departure, errata E24; docs/planning.md).", toml="optional")] = "ramp"
    voltage_margin: Annotated[float, spec(
        description="planned: fraction of the voltage limit the planned move may use (the "
                    "rest is the feedback's authority).", gt=0.0, le=1.0,
        allow_inf_nan=False, rule="in (0, 1]", toml="optional")] = 0.9
    velocity_margin: Annotated[float, spec(
        description="planned: fraction of x2d the planned link speed may reach.", gt=0.0,
        le=1.0, allow_inf_nan=False, rule="in (0, 1]", toml="optional")] = 1.0
    horizon_factor: Annotated[float, spec(
        description="planned: duration of the move over the minimum-time bound under the "
                    "full limits (>= 1; the margins need room).", ge=1.0, allow_inf_nan=False,
        rule=">= 1", toml="optional")] = 1.2
    planning_dt: Annotated[float, positive(
        "s", "planned: step of the planning grid (the voltage is held over each); an integer "
             "multiple of simulation.control_period.", toml="optional")] = 0.05
