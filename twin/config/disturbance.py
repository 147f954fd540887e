"""Disturbance parameters: the exogenous model (5), its presets of Sec. V, plain signals.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access; readings of its misprints follow the project's ``docs/errata.md`` (cited as
"errata E<n>").

Matrices are stored as tuples of tuples (hashable, comparable, TOML-friendly); the plant layer
(:mod:`twin.plant.disturbance`) realises them. Layer: config.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Literal, get_args

from twin.config.schema import (
    Matrix,
    Vector,
    _choice,
    _matrix,
    _vector,
    finite,
    nonnegative,
    positive,
    schema_dataclass,
    spec,
)
from twin.errors import ConfigError, ParameterError

__all__ = [
    "ACTIVATIONS",
    "CHANNELS",
    "CHANNEL_UNITS",
    "DISTURBANCE_KINDS",
    "PAPER_PRESETS",
    "CsvSignalParams",
    "DisturbanceParams",
    "ExogenousParams",
    "NoDisturbanceParams",
    "NoiseParams",
    "PayloadParams",
    "SineParams",
    "StepParams",
    "TriangleParams",
    "default_disturbance",
    "disturbance_channel",
    "paper_exogenous",
]


#: Names of the exogenous-model presets of Sec. V (Model 1, 2, 3).
PAPER_PRESETS = ("ah", "itw", "wn")
DISTURBANCE_KINDS = (*PAPER_PRESETS, "exogenous", "none", "step", "sine", "triangle", "noise",
                     "csv", "payload")
Activation = Literal["ah", "itw", "wn", "identity"]
ACTIVATIONS: tuple[str, ...] = get_args(Activation)
#: Where a disturbance acts: ``voltage`` is the paper's σ2, added to u before the saturation
#: (matched); ``link_torque`` and ``rotor_torque`` are torques on the link or the rotor hinge
#: [N·m] (unmatched: they enter through the spring or beside the motor, not through v).
Channel = Literal["voltage", "link_torque", "rotor_torque"]
CHANNELS: tuple[str, ...] = get_args(Channel)
#: Unit of a disturbance value on each channel.
CHANNEL_UNITS = {"voltage": "V", "link_torque": "N·m", "rotor_torque": "N·m"}


def _channel_field():
    return spec(description="Where the disturbance acts: voltage (σ2 added to u before the "
                            "saturation, as in the paper), link_torque or rotor_torque (a "
                            "torque on that hinge, in N·m; values of this table are then N·m).",
                toml="optional", preset=True)


# ----------------------------------------------------------------------------------------
# disturbances
# ----------------------------------------------------------------------------------------
@schema_dataclass("disturbance")
class ExogenousParams:
    """Exogenous disturbance model (5): ε' = M1 ε + ℵ* Ψ(ε), σ2 = M2 ε.

    Fields are declared once below (``docs/scenario-schema.md`` is generated from them);
    the shapes (M1, ℵ* n_ε × n_ε; M2, ε(0) of length n_ε) are checked in ``__post_init__``.
    """

    name: Annotated[str, spec(
        description="Label (ah, itw, wn for the paper's presets).",
        toml="optional")] = "exogenous"
    M1: Annotated[Matrix, spec(description="Known coefficient matrix M1, n_ε × n_ε.",
                               preset=True)]
    M2: Annotated[Vector, spec(
        description="Output row M2, length n_ε (σ2 is a scalar voltage).",
        unit="V per unit ε", preset=True)]
    aleph: Annotated[Matrix, spec(description="Optimal weight ℵ*, n_ε × n_ε.", preset=True)]
    activation: Annotated[Activation, spec(
        description="Ψ applied component-wise (errata E8): ah [tanh ε1, arctan ε2]; itw "
                    "1/(1+e^{-0.2 ε_j}) for ε_j >= 0 and -2.5 below; wn tanh(0.2 ε_j); "
                    "identity Ψ(ε) = ε.")]
    eps0: Annotated[Vector, spec(description="Initial middle state ε(0), length n_ε.",
                                 preset=True)]
    channel: Annotated[Channel, _channel_field()] = "voltage"

    kind = "exogenous"

    def __post_init__(self) -> None:
        n = len(_matrix("disturbance.M1", self.M1))
        _matrix("disturbance.M1", self.M1, (n, n))
        _vector("disturbance.M2", self.M2, n)
        _matrix("disturbance.aleph", self.aleph, (n, n))
        _vector("disturbance.eps0", self.eps0, n)
        if self.activation == "ah" and n != 2:
            raise ParameterError(f"disturbance.activation 'ah' needs n_eps = 2; got {n}")

    @property
    def order(self) -> int:
        """Dimension n_ε of the middle state."""
        return len(self.M1)


def paper_exogenous(name: str, eps0: Sequence[float] | None = None) -> ExogenousParams:
    """The exogenous model of Sec. V, Model 1 (``ah``), 2 (``itw``) or 3 (``wn``).

    Values as printed; ITW's garbled print read as in errata E9. ``eps0`` defaults to the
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


@schema_dataclass("disturbance")
class NoDisturbanceParams:
    """σ2 ≡ 0."""

    name: Annotated[str, spec(description="Label.", toml="absent")] = "none"
    kind = "none"


@schema_dataclass("disturbance")
class StepParams:
    """σ2(t) = amplitude for t >= start_time, else 0. [V]"""

    name: Annotated[str, spec(description="Label.", toml="absent")] = "step"
    amplitude: Annotated[float, finite("V", "Step height (N·m on a torque channel).")]
    start_time: Annotated[float, nonnegative("s", "Time the step starts.",
                                             toml="optional")] = 0.0
    channel: Annotated[Channel, _channel_field()] = "voltage"
    kind = "step"


@schema_dataclass("disturbance")
class SineParams:
    """σ2(t) = offset + amplitude·sin(2π f t + phase). [V]"""

    name: Annotated[str, spec(description="Label.", toml="absent")] = "sine"
    amplitude: Annotated[float, finite("V", "Amplitude of the sine (N·m on a torque channel).")]
    frequency_hz: Annotated[float, positive("Hz", "Frequency f.")]
    phase: Annotated[float, finite("rad", "Phase at t = 0.", toml="optional")] = 0.0
    offset: Annotated[float, finite("V", "Mean value.", toml="optional")] = 0.0
    channel: Annotated[Channel, _channel_field()] = "voltage"
    kind = "sine"


@schema_dataclass("disturbance")
class TriangleParams:
    """A literal symmetric triangle wave of peak ``amplitude`` around ``offset``. [V]"""

    name: Annotated[str, spec(description="Label.", toml="absent")] = "triangle"
    amplitude: Annotated[float, finite(
        "V", "Peak of the triangle around the offset (N·m on a torque channel).")]
    frequency_hz: Annotated[float, positive("Hz", "Frequency of the wave.")]
    offset: Annotated[float, finite("V", "Mean value.", toml="optional")] = 0.0
    channel: Annotated[Channel, _channel_field()] = "voltage"
    kind = "triangle"


@schema_dataclass("disturbance")
class NoiseParams:
    """Band-limited Gaussian white noise, seeded (the simulation's ``seed``)."""

    name: Annotated[str, spec(description="Label.", toml="absent")] = "noise"
    std: Annotated[float, nonnegative("V", "Standard deviation of σ2 (N·m on a torque channel).")]
    bandwidth_hz: Annotated[float, positive(
        "Hz", "Cut-off of the fourth-order Butterworth filter shaping the noise.")]
    offset: Annotated[float, finite("V", "Mean value.", toml="optional")] = 0.0
    channel: Annotated[Channel, _channel_field()] = "voltage"
    kind = "noise"


@schema_dataclass("disturbance")
class CsvSignalParams:
    """A user signal d(t) from a CSV file of columns t [s], value, linearly interpolated.

    Before the first and after the last row the signal holds the first and the last value.
    The loader (:func:`twin.config.signals.read_signal_csv`) checks the file (header ``t,
    value``, numbers, finite, strictly increasing time) and stores the samples here, so the
    scenario value (and a campaign's run id) carries the data, not only the path.
    """

    name: Annotated[str, spec(description="Label.", toml="absent")] = "csv"
    path: Annotated[str, spec(description="CSV file of columns t, value (relative to the "
                                          "scenario file's folder).", min_length=1)]
    channel: Annotated[Channel, _channel_field()] = "voltage"
    t: Annotated[Vector, spec(description="Sample times, strictly increasing (read from the "
                                          "file).", unit="s", toml="absent")] = ()
    value: Annotated[Vector, spec(description="Signal values (read from the file).",
                                  unit="V or N·m", toml="absent")] = ()
    kind = "csv"

    def __post_init__(self) -> None:
        if len(self.t) != len(self.value) or len(self.t) < 1:
            raise ParameterError(f"disturbance.t and disturbance.value must have the same "
                                 f"length >= 1; got {len(self.t)} and {len(self.value)}")
        for i in range(1, len(self.t)):
            if not self.t[i] > self.t[i - 1]:
                raise ParameterError(f"disturbance.t must increase strictly; got row {i + 1} "
                                     f"t = {self.t[i]!r} after {self.t[i - 1]!r} [s]")


@schema_dataclass("disturbance")
class PayloadParams:
    """A point mass picked up at the link tip at ``start_time``: F and M g l change together.

    From t >= start_time the link carries an extra point mass m at distance d from the joint:
    F -> F + m d², M l -> M l + m d (the gravity torque (M l + m d) g), everything else kept
    (:func:`twin.plant.model.payload_params`). The controller keeps its nominal model, so the
    payload is a disturbance it must reject. Not for the ``paper`` plant (its printed
    matrices have no F to change).
    """

    name: Annotated[str, spec(description="Label.", toml="absent")] = "payload"
    mass: Annotated[float, positive("kg", "Mass m of the payload.")]
    start_time: Annotated[float, nonnegative("s", "Time the payload is picked up.",
                                             toml="optional")] = 0.0
    distance: Annotated[float, nonnegative(
        "m", "Distance d of the point mass from the joint; 0 means the tip of the uniform rod "
             "the plant's COM describes, 2·link_com.", toml="optional")] = 0.0
    kind = "payload"


DisturbanceParams = (
    ExogenousParams | NoDisturbanceParams | StepParams | SineParams | TriangleParams | NoiseParams
    | CsvSignalParams | PayloadParams
)

def default_disturbance(kind: str) -> DisturbanceParams:
    """A ready disturbance of the given kind, as the CLI's ``--disturbance`` uses it.

    Presets ``ah``/``itw``/``wn`` as printed; signals with documented magnitudes of the
    order of the voltage limit: step 0.5 V at 1 s, sine 0.5 V at 0.5 Hz, triangle 0.5 V at
    0.5 Hz, noise 0.2 V RMS band-limited to 5 Hz; payload 0.02 kg (20 % of the consistent
    link) at the tip from 1 s. ``csv`` needs a file and is refused here.
    """
    _choice("disturbance.kind", kind, DISTURBANCE_KINDS)
    if kind in PAPER_PRESETS:
        return paper_exogenous(kind)
    if kind == "csv":
        raise ConfigError("disturbance.kind csv must be given in a scenario file, with its "
                          "path; got it without a file")
    return {
        "none": lambda: NoDisturbanceParams(),
        "step": lambda: StepParams(amplitude=0.5, start_time=1.0),
        "sine": lambda: SineParams(amplitude=0.5, frequency_hz=0.5),
        "triangle": lambda: TriangleParams(amplitude=0.5, frequency_hz=0.5),
        "noise": lambda: NoiseParams(std=0.2, bandwidth_hz=5.0),
        "exogenous": lambda: paper_exogenous("ah"),
        "payload": lambda: PayloadParams(mass=0.02, start_time=1.0),
    }[kind]()


#: The plain signals by ``kind`` (the TOML reader dispatches on it).
SIGNAL_TYPES = {cls.kind: cls for cls in (NoDisturbanceParams, StepParams, SineParams,
                                         TriangleParams, NoiseParams, CsvSignalParams,
                                         PayloadParams)}


def disturbance_channel(p: DisturbanceParams) -> str:
    """The channel a disturbance acts on (``voltage`` for kinds without one, e.g. payload)."""
    return getattr(p, "channel", "voltage")
