"""Disturbances σ2(t): the exogenous model (5) with the paper's presets, and plain signals.

Source: Zhou, Lin, Yi, IEEE Access, eq. (5) and Sec. V; the
presets' activations follow ``docs/errata.md``, errata E7-E9.

The disturbance is exogenous (it does not depend on the plant), so a run realises it once
on the physics time grid before the loop (:func:`realize`), with an accurate integrator,
and every engine sees the same samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.config import (
    CsvSignalParams,
    DisturbanceParams,
    ExogenousParams,
    NoDisturbanceParams,
    NoiseParams,
    PayloadParams,
    PlantParams,
    SineParams,
    StepParams,
    TriangleParams,
    disturbance_channel,
)
from twin.errors import SimulationError

__all__ = [
    "ACTIVATION_CODES",
    "DisturbanceTrace",
    "activation",
    "activation_scalar",
    "exogenous_derivative",
    "noise_sample_count",
    "realize",
    "simulate_exogenous",
]

#: Integer codes of the activations, shared with the compiled control path.
ACTIVATION_CODES = {"identity": 0, "ah": 1, "itw": 2, "wn": 3}

#: ITW activation, eq. (5) Model 2 as read in errata E8: slope of the logistic branch and the
#: constant of the negative branch.
ITW_SLOPE = 0.2
ITW_NEGATIVE = -2.5
#: WN activation tanh(0.2 ε_j).
WN_SLOPE = 0.2

# Tolerances of the exogenous-model integrator: the disturbance is an input to every engine
# and to the oracle tests, so it is computed far below the engines' own errors (~1e-6).
_RTOL = 1e-10
_ATOL = 1e-12


def activation_scalar(code: int, j: int, e: float) -> float:
    """Component ``j`` of the activation Ψ with integer ``code`` at the value ``e``.

    Implements the activations of Sec. V read as in errata E8 (component-wise on ε):
    AH Ψ = [tanh ε1, arctan ε2]; ITW Ψ_j = 1/(1 + e^{-0.2 ε_j}) for ε_j >= 0, -2.5 below;
    WN Ψ_j = tanh(0.2 ε_j); identity Ψ_j = ε_j. Plain float code (shared with the compiled path).
    """
    if code == 1:
        return math.tanh(e) if j == 0 else math.atan(e)
    if code == 2:
        if e >= 0.0:
            return 1.0 / (1.0 + math.exp(-ITW_SLOPE * e))
        return ITW_NEGATIVE
    if code == 3:
        return math.tanh(WN_SLOPE * e)
    return e


def activation(name: str, eps: np.ndarray) -> np.ndarray:
    """Ψ(ε) applied to the last axis of ``eps`` (vectorised version of :func:`activation_scalar`).

    Parameters
    ----------
    name
        ``"ah"``, ``"itw"``, ``"wn"`` or ``"identity"``.
    eps : ndarray, shape (..., n_ε)
    """
    eps = np.asarray(eps, dtype=float)
    if name == "ah":
        return np.stack([np.tanh(eps[..., 0]), np.arctan(eps[..., 1])], axis=-1)
    if name == "itw":
        return np.where(eps >= 0.0, 1.0 / (1.0 + np.exp(-ITW_SLOPE * eps)), ITW_NEGATIVE)
    if name == "wn":
        return np.tanh(WN_SLOPE * eps)
    if name == "identity":
        return eps.copy()
    raise ValueError(f"activation must be one of {', '.join(ACTIVATION_CODES)}; got {name!r}")


def exogenous_derivative(p: ExogenousParams, eps: np.ndarray) -> np.ndarray:
    """ε' = M1 ε + ℵ* Ψ(ε) of eq. (5)."""
    M1, aleph = np.asarray(p.M1), np.asarray(p.aleph)
    return M1 @ eps + aleph @ activation(p.activation, eps)  # eq. (5)


def _itw_branch_rhs(M1: np.ndarray, aleph: np.ndarray, positive: np.ndarray):
    """ε' of ITW with each component's branch of Ψ frozen (smooth on each branch)."""

    def rhs(_t, e):
        psi = np.where(positive, 1.0 / (1.0 + np.exp(-ITW_SLOPE * e)), ITW_NEGATIVE)
        return M1 @ e + aleph @ psi  # eq. (5) on one branch

    return rhs


def simulate_exogenous(p: ExogenousParams, t: np.ndarray) -> np.ndarray:
    """Integrate eq. (5) from ε(t[0]) = eps0 and sample ε on the grid ``t``.

    DOP853 with rtol 1e-10. The ITW activation is discontinuous at ε_j = 0: the integration
    is split at each crossing (located as an event) and restarted on the other branch, so no
    step straddles a jump. A crossing where the vector field points back on both sides
    (Filippov sliding) is not modelled and raises.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Increasing sample times. [s]

    Returns
    -------
    ndarray, shape (n, n_ε)
    """
    # imported here: scipy.integrate and scipy.signal take ~1 s to import, and every command
    # imports this module (the observer's activation) without integrating anything
    from scipy.integrate import solve_ivp

    t = np.asarray(t, dtype=float)
    M1, aleph = np.asarray(p.M1), np.asarray(p.aleph)
    eps0 = np.asarray(p.eps0, dtype=float)
    out = np.empty((t.size, eps0.size))
    if p.activation != "itw":
        sol = solve_ivp(lambda _t, e: exogenous_derivative(p, e), (t[0], t[-1]), eps0,
                        method="DOP853", rtol=_RTOL, atol=_ATOL, dense_output=True)
        if not sol.success:
            raise SimulationError(f"disturbance model integration failed: {sol.message}")
        out[:] = sol.sol(t).T
        return out

    t_now, e_now = t[0], eps0.copy()
    positive = e_now >= 0.0
    i_now = 0
    while i_now < t.size:
        rhs = _itw_branch_rhs(M1, aleph, positive)
        events = []
        for j in range(eps0.size):
            def crossing(_t, e, j=j):
                return e[j]
            crossing.terminal = True
            crossing.direction = -1.0 if positive[j] else 1.0
            events.append(crossing)
        sol = solve_ivp(rhs, (t_now, t[-1]), e_now, method="DOP853", rtol=_RTOL, atol=_ATOL,
                        dense_output=True, events=events)
        if not sol.success:
            raise SimulationError(f"disturbance model integration failed: {sol.message}")
        hit = [j for j, te in enumerate(sol.t_events) if te.size]
        t_end = sol.t_events[hit[0]][0] if hit else t[-1]
        i_end = t.size if not hit else int(np.searchsorted(t, t_end, side="left"))
        if i_end > i_now:
            out[i_now:i_end] = sol.sol(t[i_now:i_end]).T
        i_now = i_end
        if not hit:
            break
        j = hit[0]
        t_now, e_now = t_end, sol.y_events[j][0].copy()
        e_now[j] = 0.0
        positive = positive.copy()
        positive[j] = not positive[j]
        slope = _itw_branch_rhs(M1, aleph, positive)(t_now, e_now)[j]
        leaving = slope < 0.0 if not positive[j] else slope >= 0.0
        if not leaving:
            raise SimulationError(
                f"disturbance ε_{j + 1} slides on the ITW switching surface ε_{j + 1} = 0 at "
                f"t = {t_now:.6g} s (Filippov sliding); this model is not supported"
            )
    return out


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class DisturbanceTrace:
    """A disturbance realised on a time grid.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times. [s]
    sigma : ndarray, shape (n,)
        σ2(t). [V]
    eps : ndarray, shape (n, n_ε)
        Middle state ε(t) of the exogenous model (n_ε = 0 for plain signals).
    channel
        Where the signal acts (:data:`twin.config.CHANNELS`): ``voltage`` (σ2 above) or a
        torque channel, whose samples are in ``torque`` (``sigma`` is then zero).
    torque : ndarray, shape (n,)
        The torque disturbance τ_d(t) on ``channel``; zeros on the voltage channel. [N·m]
    payload : PlantParams or None
        The plant parameters once the payload is on (:func:`twin.plant.model.payload_params`),
        or None without a payload.
    payload_step
        First grid index k with t_k >= the payload's start time (the engine switches to
        ``payload`` before step k); -1 without a payload.
    """

    t: np.ndarray
    sigma: np.ndarray
    eps: np.ndarray
    channel: str = "voltage"
    torque: np.ndarray | None = None
    payload: PlantParams | None = None
    payload_step: int = -1

    @property
    def torque_samples(self) -> np.ndarray:
        """``torque``, or zeros when none was realised. [N·m]"""
        return self.torque if self.torque is not None else np.zeros(self.t.size)


#: Samples of the noise generator per cut-off period, and of its discarded warm-up.
NOISE_SAMPLES_PER_PERIOD = 20.0
NOISE_WARMUP_PERIODS = 20.0


def noise_sample_count(p: NoiseParams, span: float) -> tuple[float, float]:
    """(sample rate fs [Hz], number of samples) :func:`_noise` draws for ``span`` seconds.

    A float count, so that a cap can be checked before any array exists (1e308 s is inf).
    """
    fs = NOISE_SAMPLES_PER_PERIOD * p.bandwidth_hz
    warmup = math.ceil(NOISE_WARMUP_PERIODS * NOISE_SAMPLES_PER_PERIOD)
    return fs, warmup + span * fs + 2.0


def _noise(p: NoiseParams, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Gaussian white noise through a 4th-order Butterworth low-pass, scaled to ``p.std``.

    Generated at 20 samples per cut-off period (independent of the physics step), started
    at its stationary state by a discarded warm-up, and linearly interpolated onto ``t``.
    """
    from scipy.signal import butter, sosfilt  # imported here: see simulate_exogenous

    fs = NOISE_SAMPLES_PER_PERIOD * p.bandwidth_hz
    sos = butter(4, p.bandwidth_hz, fs=fs, output="sos")
    warmup = math.ceil(NOISE_WARMUP_PERIODS * fs / p.bandwidth_hz)
    n = warmup + math.ceil((t[-1] - t[0]) * fs) + 2
    impulse = np.zeros(warmup)
    impulse[0] = 1.0
    gain = math.sqrt(float(np.sum(sosfilt(sos, impulse) ** 2)))
    y = sosfilt(sos, rng.standard_normal(n))[warmup:] * (p.std / gain)
    grid = t[0] + np.arange(y.size) / fs
    return p.offset + np.interp(t, grid, y)


def realize(p: DisturbanceParams, t: np.ndarray, rng: np.random.Generator,
            plant: PlantParams | None = None) -> DisturbanceTrace:
    """Sample the disturbance ``p`` on the grid ``t``.

    Parameters
    ----------
    p
        Disturbance parameters.
    t : ndarray, shape (n,)
        Increasing sample times, usually the physics grid k·dt. [s]
    rng
        Random generator (used only by the noise disturbance).
    plant
        The nominal plant (needed only by the payload, which changes it).

    The signal goes to ``sigma`` [V] on the voltage channel and to ``torque`` [N·m] on a
    torque channel (``sigma`` is then zero, so the loops add nothing to u).
    """
    t = np.asarray(t, dtype=float)
    trace = _realize_signal(p, t, rng, plant)
    channel = disturbance_channel(p)
    if channel == "voltage":
        return trace
    # C-contiguous float64: the compiled path reads it by address
    return DisturbanceTrace(t=t, sigma=np.zeros(t.size), eps=trace.eps, channel=channel,
                            torque=np.ascontiguousarray(trace.sigma, dtype=float))


def _realize_signal(p: DisturbanceParams, t: np.ndarray, rng: np.random.Generator,
                    plant: PlantParams | None) -> DisturbanceTrace:
    """The signal of ``p`` in ``sigma`` whatever its channel (see :func:`realize`)."""
    empty = np.zeros((t.size, 0))
    if isinstance(p, ExogenousParams):
        eps = simulate_exogenous(p, t)
        sigma = eps @ np.asarray(p.M2)  # eq. (5): σ2 = M2 ε
        return DisturbanceTrace(t=t, sigma=sigma, eps=eps)
    if isinstance(p, PayloadParams):
        from twin.plant.model import payload_params

        if plant is None:
            raise ValueError("realize must be given the plant for a payload disturbance")
        k = int(np.searchsorted(t, p.start_time, side="left"))  # first t_k >= start_time
        return DisturbanceTrace(t=t, sigma=np.zeros(t.size), eps=empty,
                                payload=payload_params(plant, p),
                                payload_step=k if k < t.size else -1)
    if isinstance(p, CsvSignalParams):
        # linear between the rows, the first / last value held outside them
        sigma = np.interp(t, np.asarray(p.t), np.asarray(p.value))
        return DisturbanceTrace(t=t, sigma=sigma, eps=empty)
    if isinstance(p, NoDisturbanceParams):
        sigma = np.zeros(t.size)
    elif isinstance(p, StepParams):
        sigma = np.where(t >= p.start_time, p.amplitude, 0.0)
    elif isinstance(p, SineParams):
        sigma = p.offset + p.amplitude * np.sin(2.0 * np.pi * p.frequency_hz * t + p.phase)
    elif isinstance(p, TriangleParams):
        # (2/π)·arcsin(sin(·)) is the unit triangle wave, rising through 0 at t = 0.
        sigma = p.offset + p.amplitude * (2.0 / np.pi) * np.arcsin(
            np.sin(2.0 * np.pi * p.frequency_hz * t))
    elif isinstance(p, NoiseParams):
        sigma = _noise(p, t, rng)
    else:  # pragma: no cover - the params union is closed
        raise TypeError(f"unknown disturbance parameters {type(p).__name__}")
    return DisturbanceTrace(t=t, sigma=sigma, eps=empty)
