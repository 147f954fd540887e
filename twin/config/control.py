"""Options of the observer (9), adaptive law (17), controller (10) and the reference.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access; readings of its misprints follow the project's ``docs/errata.md`` (cited as
"errata E<n>").

Layer: config.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Literal, get_args

from twin.config.schema import (
    Vector,
    finite,
    nonnegative,
    positive,
    schema_dataclass,
    spec,
)
from twin.errors import ParameterError

__all__ = [
    "ALEPH_SIGNS",
    "ANTI_WINDUP",
    "OBSERVER_VARIANTS",
    "REFERENCE_KINDS",
    "STEP_TRANSITIONS",
    "ControllerParams",
    "ObserverParams",
    "ReferenceParams",
]

ObserverVariant = Literal["printed", "saturation-aware"]
AlephSign = Literal["printed", "consistent"]
AntiWindup = Literal["none", "conditional", "back-calculation"]
ReferenceKind = Literal["step", "ramp", "planned", "sine", "trajectory", "multi_step"]
ReferenceFeedforward = Literal["none", "model"]
StepTransition = Literal["ramp", "jump"]
OBSERVER_VARIANTS: tuple[str, ...] = get_args(ObserverVariant)
ALEPH_SIGNS: tuple[str, ...] = get_args(AlephSign)
REFERENCE_KINDS: tuple[str, ...] = get_args(ReferenceKind)
ANTI_WINDUP: tuple[str, ...] = get_args(AntiWindup)
STEP_TRANSITIONS: tuple[str, ...] = get_args(StepTransition)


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
                    "preset), default-ah …, or a path to a gains JSON file (relative to "
                    "the scenario file's folder).",
        min_length=1, path=True)] = "default"
    observer: Annotated[ObserverParams, spec(
        description="Observer options (keys of the same table).",
        toml="flatten")] = dataclasses.field(default_factory=ObserverParams)
    anti_windup: Annotated[AntiWindup, spec(
        description="none: the controller integrates e = y - r as printed; conditional: it "
                    "skips an increment of its integral that would push a saturated command "
                    "(u + σ̂2 beyond the voltage limit) further; back-calculation: it bleeds "
                    "the saturation excess back into its integral with time constant "
                    "tracking_time (departures, errata E25). The observer keeps the pure ∫e. "
                    "Default conditional (the shipped scenarios'); none is the printed law.",
        toml="optional")] = "conditional"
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
                    "(departure, errata E24; docs/planning.md); sine: the ramp to y_d + offset "
                    "plus amplitude·sin(2π f t); trajectory: r (and ṙ, r̈) from the CSV at "
                    "path; multi_step: the ramp to y_d, then set_points[i] from step_times[i] "
                    "on, reached as step_transition says (docs/references.md). Default "
                    "planned (the shipped scenarios'); "
                    "step is the printed case.",
        toml="optional")] = "planned"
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
    amplitude: Annotated[float, finite("rad", "sine: amplitude A of the sine.",
                                       toml="optional")] = 0.5
    frequency_hz: Annotated[float, positive("Hz", "sine: frequency f.", toml="optional")] = 0.1
    offset: Annotated[float, finite("rad", "sine: added to y_d for the centre of the sine.",
                                    toml="optional")] = 0.0
    path: Annotated[str, spec(description="trajectory: CSV of columns t, r and optionally "
                                          "r_dot, r_ddot (relative to the scenario file).",
                              toml="optional")] = ""
    trajectory_t: Annotated[Vector, spec(description="trajectory: sample times (read from "
                                                     "path).", unit="s", toml="absent")] = ()
    trajectory_r: Annotated[Vector, spec(description="trajectory: r (read from path).",
                                         unit="rad", toml="absent")] = ()
    trajectory_r_dot: Annotated[Vector, spec(description="trajectory: ṙ if the file has it.",
                                             unit="rad/s", toml="absent")] = ()
    trajectory_r_ddot: Annotated[Vector, spec(description="trajectory: r̈ if the file has it.",
                                              unit="rad/s²", toml="absent")] = ()
    set_points: Annotated[Vector, spec(description="multi_step: the set points, in order.",
                                       unit="rad", toml="optional")] = ()
    step_times: Annotated[Vector, spec(description="multi_step: when each set point starts, "
                                                   "strictly increasing.", unit="s",
                                       toml="optional")] = ()
    step_transition: Annotated[StepTransition, spec(
        description="multi_step: how r reaches each set point from its step time on. ramp: "
                    "at ramp_rate, as the ramp to y_d (ṙ = ±ramp_rate while moving; "
                    "ramp_rate 0 gives jumps); jump: r jumps to it, ṙ = 0 (the earlier "
                    "behaviour). Departure of the twin's own reference, not of the paper "
                    "(docs/references.md#set-point-changes).",
        toml="optional")] = "ramp"
    feedforward: Annotated[ReferenceFeedforward, spec(
        description="none: the feedback tracks x_ref = [r, 0, r, 0, 0] (as step and ramp); "
                    "model: x_ref and a feedforward voltage from r, ṙ, r̈ through the nominal "
                    "plant's quasi-static inverse (departure; error-coordinate gains).",
        toml="optional")] = "none"

    def __post_init__(self) -> None:
        if self.kind == "sine":
            peak = self.ramp_rate + abs(self.amplitude) * 2.0 * math.pi * self.frequency_hz
            if not peak <= self.x2d:
                raise ParameterError(
                    f"reference.amplitude·2π·frequency_hz + ramp_rate must be <= reference.x2d "
                    f"(the sine's peak speed |ṙ|); got {peak:.6g} > {self.x2d:g} rad/s")
        if self.kind == "multi_step":
            n, m = len(self.set_points), len(self.step_times)
            if n < 1 or n != m:
                raise ParameterError(f"reference.set_points and reference.step_times must have "
                                     f"the same length >= 1 for multi_step; got {n} and {m}")
            for i, t in enumerate(self.step_times):
                if t < 0.0 or (i and not t > self.step_times[i - 1]):
                    raise ParameterError(
                        f"reference.step_times must be >= 0 and strictly increasing; got "
                        f"entry {i + 1} = {t!r} after {self.step_times[i - 1] if i else 0.0!r} "
                        f"[s]")
        if self.kind == "trajectory":
            self._check_trajectory()

    def _check_trajectory(self) -> None:
        t, r = self.trajectory_t, self.trajectory_r
        where = self.path or "reference"
        if len(t) < 1 or len(r) != len(t):
            raise ParameterError(f"reference.kind trajectory must be given samples (a path "
                                 f"to a CSV of t, r); got {len(t)} times and {len(r)} values")
        for name, col in (("r_dot", self.trajectory_r_dot),
                          ("r_ddot", self.trajectory_r_ddot)):
            if col and len(col) != len(t):
                raise ParameterError(f"{where}: column {name!r} must have one value per row; "
                                     f"got {len(col)} for {len(t)} rows")
        for i in range(1, len(t)):
            if not t[i] > t[i - 1]:
                raise ParameterError(f"{where}: column 't' row {i + 1} must be later than row "
                                     f"{i}; got {t[i]!r} after {t[i - 1]!r} [s]")
        given = bool(self.trajectory_r_dot)
        speeds = self.trajectory_r_dot if given else tuple(_slopes(t, r))
        column = "r_dot" if given else "r"
        what = "" if given else " (its slope from the row before)"
        for i, v in enumerate(speeds):
            if not abs(v) <= self.x2d:
                raise ParameterError(
                    f"{where}: column {column!r} row {i + 1 if given else i + 2}{what} must "
                    f"be within ±reference.x2d = {self.x2d:g} rad/s (the velocity bound); got "
                    f"{v:.6g} [rad/s]")


def _slopes(t, r):
    """Slope of r between consecutive samples (the speed a piecewise-linear r asks). [rad/s]"""
    for i in range(1, len(t)):
        yield (r[i] - r[i - 1]) / (t[i] - t[i - 1])
