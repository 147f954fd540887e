"""Sensor model of the drive: encoders, a q-axis current sensor, velocity estimates, latency.

Source: the plant and the sampled controller of Zhou, Lin, Yi, "Anti-Disturbance Tracking
Control for a Class of PMSM Driven-Based Flexible Manipulator Systems With Input Saturation and
Angular Velocity Constraint", IEEE Access. The paper's controller reads the exact state
x = [q, q̇, q_m, q̇_m, i_q]; this module is what a drive measures instead. It is a departure
from the paper that is **off by default** (:attr:`SensorParams.enabled` is false): with it off
nothing here runs and the paper's runs stay bit-identical. :class:`SensorParams` (the
``[sensors]`` table of a scenario) is declared in :mod:`twin.config.sensors` and re-exported
here.

At each control sample t_k = k·T the drive measures (:func:`build_measure`)

- positions from two incremental encoders with N counts/rev (resolution Δ = 2π/N [rad]).
  A counter register holds the number of edges passed, so the reading is

      q_meas = Δ·floor(q/Δ)                                    (``quantisation = "floor"``)

  which is what an incremental-encoder counter does and the default; ``"round"`` gives
  Δ·floor(q/Δ + 1/2) (round half up; e.g. an interpolating encoder read-out). N = 0 means an
  ideal position sensor (q_meas = q). The count is multi-turn, referenced to q = 0 (homed).
- velocities the way a drive estimates them from the counts: the finite difference over the
  control period, d_k = (q_meas,k - q_meas,k-1)/T, through a first-order low-pass of cut-off
  f_c (``velocity_cutoff_hz``) discretised exactly for a held input,

      ω̂_k = ω̂_k-1 + α (d_k - ω̂_k-1),    α = 1 - exp(-2π f_c T).

  The first sample has no previous count: d_0 = 0 and ω̂_0 = 0 (a drive starts its estimate
  at rest).
- the q-axis current i_meas = i_q + offset + n_k with n_k ~ N(0, std²), drawn beforehand from
  an ``np.random.Generator``, one number per control sample (:func:`draw_current_noise`), so a
  compiled run and a Python run see the same numbers.
- a latency of L whole control periods: the controller at t_k receives the measurement taken
  at t_k-L (before L samples exist, the first measurement).

Error bound of the velocity estimate on a ramp q(t) = q0 + ω t (tested; docs/sensors.md).
With e_k = q_meas,k - q_k, e_k ∈ (-Δ, 0] (floor) or [-Δ/2, Δ/2] (round), and
d_k - ω = (e_k - e_k-1)/T. Unrolling the filter and summing by parts,

    ω̂_k - ω = (1-α)^k (ω̂_0 - ω) + (α/T) [e_k - Σ_j w_j e_j],   w_j >= 0, Σ_j w_j = 1,

and e_k minus a convex combination of errors in an interval of length Δ lies within ±Δ, so

    |ω̂_k - ω| <= (1-α)^k |ω| + α Δ / T                                  (ω̂_0 = 0).

The quantisation part αΔ/T holds for both modes; :func:`velocity_error_bound` returns it.
On a velocity ramp (constant acceleration a) the estimate also lags: the finite difference is
centred half a period back and the filter lags (1-α)/α periods, a steady error of
a·T·(1/2 + (1-α)/α) (also tested, with ideal encoders).

Like :mod:`twin.control.controller` and :mod:`twin.plant.engines.reference`, the measurement
step is written once in a restricted style (indexing, ``range`` loops, float arithmetic) and
built either as plain Python on lists (the oracle) or compiled
(``build_measure(twin.sim.kernels.jit)``).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from twin.config.sensors import QUANTISATIONS, SensorParams
from twin.errors import ParameterError

__all__ = [
    "NOISE_STREAM",
    "QUANTISATIONS",
    "MeasureCoefficients",
    "SensorModel",
    "SensorParams",
    "build_measure",
    "draw_current_noise",
    "initial_state",
    "measure",
    "measure_coefficients",
    "noise_generator",
    "state_size",
    "velocity_error_bound",
    "velocity_lag",
]

_MODE_IDEAL, _MODE_FLOOR, _MODE_ROUND = 0, 1, 2


def _integer(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return value


def _number(name: str, value: Any, unit: str, *, positive: bool = False,
            nonnegative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{name} must be a number; got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be finite; got {value} [{unit}]")
    if positive and value <= 0.0:
        raise ParameterError(f"{name} must be positive; got {value} [{unit}]")
    if nonnegative and value < 0.0:
        raise ParameterError(f"{name} must be >= 0; got {value} [{unit}]")
    return value


class MeasureCoefficients(NamedTuple):
    """Constants of :func:`measure` (:func:`measure_coefficients`).

    Attributes
    ----------
    link_per_rad, rotor_per_rad
        Counts per radian N/2π (1 for an ideal sensor). [1/rad]
    link_step, rotor_step
        Radians per count Δ = 2π/N (1 for an ideal sensor: the "count" is then q). [rad]
    link_mode, rotor_mode
        0 ideal, 1 floor, 2 round half up.
    current_offset
        Offset of the measured i_q. [A]
    period
        Control period T. [s]
    alpha
        Low-pass coefficient α = 1 - exp(-2π f_c T).
    latency
        Latency L. [control periods]
    """

    link_per_rad: float
    link_step: float
    link_mode: int
    rotor_per_rad: float
    rotor_step: float
    rotor_mode: int
    current_offset: float
    period: float
    alpha: float
    latency: int


def measure_coefficients(p: SensorParams, control_period: float) -> MeasureCoefficients:
    """The constants of :func:`measure` for sensors ``p`` sampled every ``control_period`` [s]."""
    T = _number("simulation.control_period", control_period, "s", positive=True)
    mode = _MODE_FLOOR if p.quantisation == "floor" else _MODE_ROUND

    def encoder(counts: int) -> tuple[float, float, int]:
        if counts == 0:
            return 1.0, 1.0, _MODE_IDEAL
        return counts / (2.0 * math.pi), 2.0 * math.pi / counts, mode

    link, rotor = encoder(p.link_counts), encoder(p.rotor_counts)
    alpha = -math.expm1(-2.0 * math.pi * p.velocity_cutoff_hz * T)  # exact ZOH first-order lag
    return MeasureCoefficients(*link, *rotor, current_offset=p.current_offset, period=T,
                               alpha=alpha, latency=p.latency_periods)


def velocity_error_bound(p: SensorParams, control_period: float) -> tuple[float, float]:
    """Quantisation part α Δ / T of the velocity-error bound on a ramp (link, rotor). [rad/s]

    After the start transient (1-α)^k |ω| has decayed, |ω̂_k - ω| <= α Δ / T on a position
    ramp q = q0 + ω t (module docstring). 0 for an ideal encoder.
    """
    co = measure_coefficients(p, control_period)
    res = (p.resolution(p.link_counts), p.resolution(p.rotor_counts))
    return co.alpha * res[0] / co.period, co.alpha * res[1] / co.period


def velocity_lag(p: SensorParams, control_period: float) -> float:
    """Steady lag of the velocity estimate behind a velocity ramp, T (1/2 + (1-α)/α). [s]"""
    co = measure_coefficients(p, control_period)
    return co.period * (0.5 + (1.0 - co.alpha) / co.alpha)


# state layout of measure(): flags and filter memory, then the delay line
S_STARTED = 0  # 1 after the first sample
S_K = 1  # samples taken
S_LINK_COUNT = 2  # count at the previous sample (q itself for an ideal sensor)
S_ROTOR_COUNT = 3
S_LINK_VEL = 4  # filter states ω̂ [rad/s]
S_ROTOR_VEL = 5
S_STAMP = 6  # time at which the returned measurement was taken [s]
S_HEAD = 7  # delay-line slot written last
S_LINE = 8  # delay line: L + 1 slots of [t, q, q̇, q_m, q̇_m, i_q]
SLOT = 6


def state_size(latency: int) -> int:
    """Length of the state of :func:`measure` for a latency of ``latency`` periods."""
    return S_LINE + SLOT * (latency + 1)


def initial_state(co: MeasureCoefficients) -> list[float]:
    """The state before the first sample (zeros; a list for the Python oracle)."""
    return [0.0] * state_size(co.latency)


def _float_floor(v: float) -> float:
    return float(math.floor(v))


def _compiled_floor(v):
    return np.floor(v) + 0.0  # see build_measure


def build_measure(jit=None):
    """Return ``measure(x, t_k, state, noise_k, co) -> (q, q̇, q_m, q̇_m, i_q)``, optionally jitted.

    One control sample of the sensors (module docstring): ``x`` the true state (5) at time
    ``t_k`` [s], ``state`` the mutable memory (:func:`state_size`, zeros at the start),
    ``noise_k`` the pre-drawn current noise of this sample [A], ``co`` a
    :class:`MeasureCoefficients`. Returns the measurement taken ``co.latency`` samples ago
    [rad, rad/s, rad, rad/s, A]; ``state[S_STAMP]`` is the time it was taken.
    """

    # floor as a float. Python: math.floor (an exact int), then float. Compiled: np.floor,
    # one rounding instruction, where numba's math.floor returns an int64 and the round trip
    # through it costs two conversions a count. The same value below 2^63 (counts live below
    # 2^53), with the + 0.0 giving the +0.0 that the integer round trip makes of -0.0.
    floor = _float_floor if jit is None else jit(_compiled_floor)
    # a / b: compiled, np.true_divide, the same IEEE quotient without the ZeroDivisionError
    # test numba puts before every `/` (T > 0 is checked by measure_coefficients)
    divide = operator.truediv if jit is None else np.true_divide

    def encoder_count(q, per_rad, mode):
        # the encoder's count, as a float (an exact integer below 2^53)
        if mode == _MODE_FLOOR:
            return floor(q * per_rad)  # q_meas = Δ floor(q/Δ), an edge counter
        if mode == _MODE_ROUND:
            return floor(q * per_rad + 0.5)  # round half up
        return q  # ideal sensor: the "count" is q, one count per radian

    def keep(state, o, t_k, q_link, w_link, q_rotor, w_rotor, i_meas):
        # write one delay-line slot (at offset o) of [t, q, q̇, q_m, q̇_m, i_q]
        state[o] = t_k
        state[o + 1] = q_link
        state[o + 2] = w_link
        state[o + 3] = q_rotor
        state[o + 4] = w_rotor
        state[o + 5] = i_meas

    count = encoder_count if jit is None else jit(encoder_count)
    keep = keep if jit is None else jit(keep)

    def measure(x, t_k, state, noise_k, co):
        c_link = count(x[0], co.link_per_rad, co.link_mode)
        c_rotor = count(x[2], co.rotor_per_rad, co.rotor_mode)
        first = state[S_K] == 0.0  # (S_STARTED is set exactly when S_K leaves 0)
        if first:
            state[S_STARTED] = 1.0
            state[S_LINK_COUNT] = c_link  # no previous count: d_0 = 0, ω̂_0 = 0
            state[S_ROTOR_COUNT] = c_rotor
        a = co.alpha
        # finite difference of the counts over the control period, then the low-pass
        d_link = divide((c_link - state[S_LINK_COUNT]) * co.link_step, co.period)
        d_rotor = divide((c_rotor - state[S_ROTOR_COUNT]) * co.rotor_step, co.period)
        w_link = state[S_LINK_VEL] + a * (d_link - state[S_LINK_VEL])
        w_rotor = state[S_ROTOR_VEL] + a * (d_rotor - state[S_ROTOR_VEL])
        state[S_LINK_COUNT] = c_link
        state[S_ROTOR_COUNT] = c_rotor
        state[S_LINK_VEL] = w_link
        state[S_ROTOR_VEL] = w_rotor
        q_link = c_link * co.link_step
        q_rotor = c_rotor * co.rotor_step
        i_meas = x[4] + co.current_offset + noise_k
        state[S_K] += 1.0
        if co.latency == 0:  # no delay line to go through: this sample is the measurement
            keep(state, S_LINE, t_k, q_link, w_link, q_rotor, w_rotor, i_meas)
            state[S_STAMP] = t_k
            return (q_link, w_link, q_rotor, w_rotor, i_meas)
        # delay line of L + 1 slots: write this sample, read the one taken L samples ago
        # (head and read indices wrapped by comparison: an integer modulo costs more than the
        # rest; both are provably >= 0, so the compiled build drops numba's negative-index
        # wraparound on the twelve slot accesses)
        n_slots = co.latency + 1
        if first:  # the first sample fills every slot
            for s in range(n_slots):
                keep(state, S_LINE + SLOT * s, t_k, q_link, w_link, q_rotor, w_rotor, i_meas)
            head = co.latency
            read = 0  # the slot after the head, wrapped
        else:
            head = int(state[S_HEAD]) + 1
            if not 0 < head < n_slots:  # wrap (the head read back is in [0, L], so head > 0)
                head = 0
            keep(state, S_LINE + SLOT * head, t_k, q_link, w_link, q_rotor, w_rotor, i_meas)
            read = head + 1
            if read == n_slots:
                read = 0
        state[S_HEAD] = float(head)
        o = S_LINE + SLOT * read
        state[S_STAMP] = state[o]
        return (state[o + 1], state[o + 2], state[o + 3], state[o + 4], state[o + 5])

    return measure if jit is None else jit(measure)


#: The plain-Python measurement (the oracle of every compiled path).
measure = build_measure()


#: Second word of the sensor noise's seed, [seed, NOISE_STREAM]: a stream apart from the
#: disturbance's (``default_rng(seed)``), so turning sensors on leaves σ2 unchanged.
NOISE_STREAM = 12


def noise_generator(seed: int) -> np.random.Generator:
    """The generator of a run's sensor noise for the simulation ``seed``."""
    return np.random.default_rng([_integer("simulation.seed", seed, 0), NOISE_STREAM])


def draw_current_noise(p: SensorParams, n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """Current-sensor noise n_k ~ N(0, std²) for ``n_samples`` control samples, shape (n,). [A]

    Always draws ``n_samples`` standard normals (also for std = 0), so what follows in the
    generator's stream does not depend on the setting.
    """
    n = _integer("n_samples", n_samples, 0)
    return p.current_noise_std * rng.standard_normal(n)


class SensorModel:
    """Thin stateful wrapper around :func:`measure` for the Python loop.

    Parameters
    ----------
    params
        The sensors.
    control_period
        T. [s]
    noise
        Pre-drawn current noise, one per control sample (:func:`draw_current_noise`). [A]
    """

    def __init__(self, params: SensorParams, control_period: float, noise: Sequence[float]):
        self.params = params
        #: Constants of :func:`measure` (shared with the compiled path).
        self.coefficients = measure_coefficients(params, control_period)
        self._noise = [float(v) for v in noise]
        self.reset()

    def reset(self) -> None:
        """Forget every sample (the state before the first one)."""
        self._state = initial_state(self.coefficients)
        self._k = 0

    def sample(self, x: Sequence[float], t_k: float) -> tuple[float, ...]:
        """Measure the true state ``x`` at ``t_k`` [s]; returns [q, q̇, q_m, q̇_m, i_q]."""
        if self._k >= len(self._noise):
            raise ValueError(f"sensor samples must be at most the {len(self._noise)} noise "
                             f"values drawn; got sample {self._k + 1}")
        y = measure(x, t_k, self._state, self._noise[self._k], self.coefficients)
        self._k += 1
        return y

    @property
    def stamp(self) -> float:
        """Time at which the last returned measurement was taken. [s]"""
        return self._state[S_STAMP]
