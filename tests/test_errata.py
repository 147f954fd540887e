"""Claims of docs/errata.md and docs/conventions.md that no other test measures.

Each test names the entry it backs (errata E9, E20, E22; the torque convention).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin.config import NoiseParams, PlantParams, SynthesisParams, load_scenario, paper_exogenous
from twin.control.gains import PAPER_V3
from twin.plant.disturbance import realize
from twin.plant.model import make_plant, state_derivative
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate

#: 100 s at 100 Hz: ~10 periods of the slowest preset (AH, ~0.11 Hz), 20 samples per period of
#: the fastest (ITW, ~2 Hz).
GRID = np.arange(0.0, 100.0 + 1e-9, 0.01)


def _sigma(p) -> np.ndarray:
    return realize(p, GRID, np.random.default_rng(0)).sigma


def _frequency(s: np.ndarray) -> float:
    """Mean frequency from upward zero crossings of σ2 (every preset oscillates about ~0). [Hz]"""
    up = np.flatnonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))
    return (up.size - 1) / (GRID[up[-1]] - GRID[up[0]])


def _window_rms(s: np.ndarray, start: float, stop: float) -> float:
    t = GRID
    m = (t >= start) & (t < stop)
    return float(np.sqrt(np.mean(s[m] ** 2)))


def _decay_rate(s: np.ndarray) -> float:
    """Exponential decay rate of σ2's envelope: slope of log RMS over ten 10 s windows. [1/s]"""
    starts = np.arange(0.0, 100.0, 10.0)
    rms = [_window_rms(s, a, a + 10.0) for a in starts]
    return -float(np.polyfit(starts, np.log(rms), 1)[0])


def _linearised(case: str, slope: float) -> complex:
    """Eigenvalue (upper half plane) of M1 + ℵ*·Ψ'(0) with Ψ'(0) = slope·I."""
    p = paper_exogenous(case)
    ev = np.linalg.eigvals(np.asarray(p.M1) + slope * np.asarray(p.aleph))
    return complex(ev[np.argmax(ev.imag)])


@pytest.mark.parametrize(("case", "slope", "freq_hz", "decay"), [
    ("ah", 1.0, 0.11, 0.15),   # Ψ = [tanh, arctan]: Ψ'(0) = 1
    ("wn", 0.2, 0.22, 0.13),   # Ψ = tanh(0.2 ε): Ψ'(0) = 0.2
])
def test_e9_ah_and_wn_are_decaying_oscillations_not_noise(case, slope, freq_hz, decay):
    s = _sigma(paper_exogenous(case))
    lin = _linearised(case, slope)
    # 5 %: the zero-crossing count resolves 1 period in ~10; the linearisation is exact only
    # once |ε| is small, which it is for most of the 100 s
    assert _frequency(s) == pytest.approx(abs(lin.imag) / (2 * np.pi), rel=0.05)
    assert _decay_rate(s) == pytest.approx(-lin.real, rel=0.05)
    # the numbers docs/errata.md states, to the digits it states them (±10 %)
    assert _frequency(s) == pytest.approx(freq_hz, rel=0.1)
    assert _decay_rate(s) == pytest.approx(decay, rel=0.1)
    # not stationary: the last 20 s carry < 1e-3 of the first 20 s's RMS (white noise: ~1)
    assert _window_rms(s, 80.0, 100.0) < 1e-3 * _window_rms(s, 0.0, 20.0)


def test_e9_negative_control_band_limited_noise_is_stationary():
    s = _sigma(NoiseParams(std=0.2, bandwidth_hz=5.0))
    # 20 %: a 20 s window of 5 Hz noise has ~200 independent samples, RMS spread ~5 %
    assert _window_rms(s, 80.0, 100.0) == pytest.approx(_window_rms(s, 0.0, 20.0), rel=0.2)
    assert _decay_rate(s) < 0.01


def test_e9_itw_is_a_sustained_lopsided_oscillation():
    s = _sigma(paper_exogenous("itw"))
    # 10 %: stated as "~2.0 Hz"
    assert _frequency(s) == pytest.approx(2.0, rel=0.1)
    # sustained: the RMS of 80-100 s is within 5 % of 20-40 s (a decay at even 0.01 1/s
    # would lose 45 % over 60 s)
    assert _window_rms(s, 80.0, 100.0) == pytest.approx(_window_rms(s, 20.0, 40.0), rel=0.05)
    tail = s[GRID >= 10.0]
    # lopsided: the constant -2.5 branch of Ψ pulls the mean well below zero
    assert np.mean(tail) == pytest.approx(-0.73, abs=0.05)
    assert np.min(tail) == pytest.approx(-2.9, abs=0.05)
    assert np.max(tail) == pytest.approx(1.6, abs=0.05)


def test_e20_blind_v3_condition_fails_for_every_case_and_every_varpi4():
    """2 tr M1 + n β + 2n sqrt(c a) < 0 is necessary for (16) when V3 B* = 0; c falls with ϖ4."""
    from twin.control import synthesis

    limits = {"ah": 4.64, "itw": 2.11, "wn": 3.95}  # docs/errata.md#e20, ϖ4 -> infinity
    for case, limit in limits.items():
        lhs = [synthesis.necessary_conditions(
            paper_exogenous(case), SynthesisParams.printed(varpi4=v4),
            np.asarray(PAPER_V3), 4000.0)["blind_v3"]["lhs"]
            for v4 in (1.0, 1e3, 1e12)]
        assert lhs[0] > lhs[1] >= lhs[2] > 0.0  # decreasing in ϖ4, never below 0
        assert lhs[2] == pytest.approx(limit, abs=0.01)  # stated to 3 digits


def _amplitude_invariant_rhs(p: PlantParams, v: float):
    """The same motor in the amplitude-invariant dq convention, written out by hand.

    State [q, q̇, q_m, q̇_m, i_q'] with τ = 1.5·n_p·ψ_f·i_q', L'·di_q'/dt = v - R'·i_q' -
    n_p·ψ_f·q̇_m, R' = 1.5·R_s, L' = 1.5·L_s, n_p = l_p, ψ_f = ψ (docs/conventions.md).
    """
    K, F, H, J = p.spring_stiffness, p.link_inertia, p.link_friction, p.rotor_inertia
    n_p, psi_f = p.pole_pairs, p.flux_linkage
    R_ai, L_ai = 1.5 * p.resistance, 1.5 * p.inductance

    def rhs(_t, s):
        q, w, qm, wm, i_ai = s
        torque = 1.5 * n_p * psi_f * i_ai
        return [w, (K * (qm - q) - H * w) / F, wm, (K * (q - qm) + torque) / J,
                (v - R_ai * i_ai - n_p * psi_f * wm) / L_ai]

    return rhs


def test_torque_convention_datasheet_mapping_gives_the_same_motion():
    p = PlantParams.table1(gravity=False)
    plant = make_plant(p)
    v, x0, span = 0.6, [0.3, 0.0, -0.2, 0.0, 0.0], (0.0, 1.0)
    tight = {"method": "DOP853", "rtol": 1e-11, "atol": 1e-12}
    twin_run = solve_ivp(lambda _t, x: state_derivative(plant, x, v), span, x0, **tight)
    ai_run = solve_ivp(_amplitude_invariant_rhs(p, v), span, x0, **tight)
    x_twin, x_ai = twin_run.y[:, -1], ai_run.y[:, -1]
    # 1e-8: both integrations are converged to ~1e-10; the models are algebraically equal
    np.testing.assert_allclose(x_twin[:4], x_ai[:4], rtol=0, atol=1e-8)
    assert x_twin[4] == pytest.approx(1.5 * x_ai[4], rel=1e-8)  # i_q(twin) = 1.5·i_q'
    # negative control: folding the 3/2 into ψ (R, L kept) scales the back-EMF too
    folded = dataclasses.replace(p, flux_linkage=1.5 * p.flux_linkage)
    folded_run = solve_ivp(lambda _t, x: state_derivative(make_plant(folded), x, v), span, x0,
                           **tight)
    assert np.max(np.abs(folded_run.y[:4, -1] - x_ai[:4])) > 1e-3


@pytest.mark.slow
def test_e22_a_step_reference_keeps_the_shipped_design_saturated():
    # E22's reading, as measured: the ramp against the printed step, no anti-windup (the
    # shipped default plans its move with conditional anti-windup, errata E24/E25)
    s = load_scenario("paper-ah")
    s = dataclasses.replace(
        s, reference=dataclasses.replace(s.reference, kind="ramp"),
        controller=dataclasses.replace(s.controller, anti_windup="none"))
    ramp = summarize(simulate(s))
    step = summarize(simulate(dataclasses.replace(
        s, reference=dataclasses.replace(s.reference, kind="step", ramp_rate=0.0))))
    band = 0.01 * s.reference.y_d  # the tracking criterion of the reproduction report
    assert ramp["tail_max_abs_error"] < band
    assert step["tail_max_abs_error"] > 10 * band  # measured 17.5 rad
    assert step["saturated_fraction"] > 0.95  # measured 0.999
