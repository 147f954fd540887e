"""The ``[sensors]`` table: what the drive measures (encoders, current sensor, latency).

A departure from the paper (Zhou, Lin, Yi, IEEE Access), whose controller reads the exact
state: **off by default** (``enabled = false``), so every scenario without the table, or with
``enabled = false``, runs bit for bit as before. The model itself (quantisation, velocity
estimate, noise, latency) is :mod:`twin.plant.sensors`; docs/sensors.md explains it.
Layer: config.
"""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from twin.config.schema import finite, nonnegative, positive, schema_dataclass, spec

__all__ = [
    "QUANTISATIONS",
    "SensorParams",
]

Quantisation = Literal["floor", "round"]
#: Encoder read-outs: ``floor`` (an edge counter; the default) or ``round`` (half up).
QUANTISATIONS: tuple[str, ...] = get_args(Quantisation)

_COUNTS = "an integer >= 0"


@schema_dataclass("sensors")
class SensorParams:
    """What the drive measures (:mod:`twin.plant.sensors`); off unless ``enabled``.

    The defaults other than ``enabled`` are a plain industrial drive: 4096-count encoders
    (12 bit), 10 mA current noise, one period of latency, a 100 Hz velocity filter.
    """

    enabled: Annotated[bool, spec(
        description="Whether the controller sees the measured signals (false: the exact "
                    "state, as printed).", toml="optional")] = False
    link_counts: Annotated[int, spec(
        description="Link encoder resolution N; 0 = an ideal position sensor.",
        unit="counts/rev", ge=0, rule=_COUNTS, toml="optional")] = 4096
    rotor_counts: Annotated[int, spec(
        description="Rotor encoder resolution N; 0 = an ideal position sensor.",
        unit="counts/rev", ge=0, rule=_COUNTS, toml="optional")] = 4096
    quantisation: Annotated[Quantisation, spec(
        description="floor: q_meas = Δ floor(q/Δ), an edge counter; round: round half up "
                    "(Δ = 2π/N).", toml="optional")] = "floor"
    current_noise_std: Annotated[float, nonnegative(
        "A", "Standard deviation of the Gaussian noise on the measured i_q (seeded by "
             "simulation.seed, a stream apart from the disturbance's).",
        toml="optional")] = 0.01
    current_offset: Annotated[float, finite(
        "A", "Constant offset of the measured i_q.", toml="optional")] = 0.0
    velocity_cutoff_hz: Annotated[float, positive(
        "Hz", "Cut-off f_c of the first-order low-pass on the finite-difference "
              "velocities.", toml="optional")] = 100.0
    latency_periods: Annotated[int, spec(
        description="Measurement latency L: the controller at t_k receives the sample of "
                    "t_k-L (0 = the same instant).", unit="control periods", ge=0,
        rule=_COUNTS, toml="optional")] = 1

    def resolution(self, counts: int) -> float:
        """Encoder step Δ = 2π/N [rad] (0 for an ideal sensor, N = 0)."""
        import math

        return 2.0 * math.pi / counts if counts else 0.0
