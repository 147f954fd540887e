"""Disturbances: the exogenous model (5) against its ODE, presets, plain signals."""

from __future__ import annotations

import numpy as np
import pytest

from twin.config import (
    NoiseParams,
    SineParams,
    StepParams,
    TriangleParams,
    paper_exogenous,
)
from twin.plant.disturbance import activation, activation_scalar, exogenous_derivative, realize


def _rk4(p, t_end, h):
    e = np.array(p.eps0, float)
    for _ in range(round(t_end / h)):
        k1 = exogenous_derivative(p, e)
        k2 = exogenous_derivative(p, e + h / 2 * k1)
        k3 = exogenous_derivative(p, e + h / 2 * k2)
        k4 = exogenous_derivative(p, e + h * k3)
        e = e + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return e


@pytest.mark.parametrize("case", ["ah", "wn"])
def test_smooth_presets_match_an_independent_rk4(case):
    p = paper_exogenous(case)
    t = np.linspace(0, 5, 11)
    eps = realize(p, t, np.random.default_rng(0)).eps
    # RK4 at h = 1e-3 has error ~1e-12 on these slow (|λ| < 3) smooth models
    np.testing.assert_allclose(eps[-1], _rk4(p, 5.0, 1e-3), atol=1e-8)


def test_itw_with_switching_is_the_limit_of_fixed_step_solutions():
    """ITW's Ψ jumps at ε_j = 0; fixed-step RK4 is only first order across the jumps.

    Its error against the event-split solution must shrink in proportion to h (ratio ~4 for
    h / 4), which shows the two converge to the same trajectory.
    """
    p = paper_exogenous("itw")
    t = np.linspace(0, 2, 3)
    eps = realize(p, t, np.random.default_rng(0)).eps[-1]
    err_coarse = np.max(np.abs(_rk4(p, 2.0, 2e-4) - eps))
    err_fine = np.max(np.abs(_rk4(p, 2.0, 5e-5) - eps))
    assert err_fine < 5e-4  # ~8 crossings in 2 s, each O(h·|jump of ε'|) with jumps ~1
    assert 2.5 < err_coarse / err_fine < 6.0  # first-order convergence (4 expected)


def test_sampled_states_satisfy_eq5_away_from_switches():
    p = paper_exogenous("ah")
    h = 1e-4
    t = np.arange(0, 2, h)
    eps = realize(p, t, np.random.default_rng(0)).eps
    deriv = np.gradient(eps, h, axis=0)[5:-5]
    rhs = np.array([exogenous_derivative(p, e) for e in eps[5:-5]])
    np.testing.assert_allclose(deriv, rhs, atol=1e-6)  # central differences: O(h²) ≈ 1e-8·|ε'''|


def test_presets_sigma_starts_at_the_printed_value():
    # σ2(0) = M2 ε0: AH -3·(-0.2) + 2·1 = 2.6; ITW 0.43·(-0.2) - 2 = -2.086; WN 5·2 - 0.3 = 9.7
    for case, sigma0 in (("ah", 2.6), ("itw", -2.086), ("wn", 9.7)):
        tr = realize(paper_exogenous(case), np.array([0.0, 0.1]), np.random.default_rng(0))
        assert tr.sigma[0] == pytest.approx(sigma0)


def test_activations_hand_values():
    assert activation("ah", np.array([1.0, 1.0])) == pytest.approx([np.tanh(1), np.pi / 4])
    assert activation("itw", np.array([0.0, -1e-9])) == pytest.approx([0.5, -2.5])
    assert activation("wn", np.array([5.0, 0.0])) == pytest.approx([np.tanh(1.0), 0.0])
    for code, name in ((1, "ah"), (2, "itw"), (3, "wn"), (0, "identity")):
        e = np.array([0.7, -1.3])
        assert [activation_scalar(code, j, e[j]) for j in range(2)] == pytest.approx(
            activation(name, e))


def test_plain_signals():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    rng = np.random.default_rng(0)
    assert realize(StepParams(amplitude=0.5, start_time=1.0), t, rng).sigma.tolist() == [
        0, 0, 0.5, 0.5, 0.5]
    sine = realize(SineParams(amplitude=2.0, frequency_hz=0.5), t, rng).sigma
    np.testing.assert_allclose(sine, 2 * np.sin(np.pi * t), atol=1e-12)
    tri = realize(TriangleParams(amplitude=1.0, frequency_hz=0.5), t, rng).sigma
    # period 2 s: 0 -> peak at 0.5 s -> 0 at 1 s -> trough at 1.5 s (a literal triangle)
    np.testing.assert_allclose(tri, [0, 1, 0, -1, 0], atol=1e-12)
    mid = realize(TriangleParams(amplitude=1.0, frequency_hz=0.5), np.array([0.25]), rng).sigma
    assert mid[0] == pytest.approx(0.5)  # linear between the corners


def test_noise_is_seeded_band_limited_and_scaled():
    p = NoiseParams(std=0.3, bandwidth_hz=5.0)
    t = np.arange(0, 200, 1e-3)
    a = realize(p, t, np.random.default_rng(1)).sigma
    b = realize(p, t, np.random.default_rng(1)).sigma
    c = realize(p, t, np.random.default_rng(2)).sigma
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)  # negative control: another seed is another realisation
    # 200 s at 5 Hz bandwidth ≈ 2000 independent samples: std estimate within ~5 %
    assert np.std(a) == pytest.approx(0.3, rel=0.08)
    spectrum = np.abs(np.fft.rfft(a)) ** 2
    f = np.fft.rfftfreq(a.size, 1e-3)
    assert spectrum[f > 20].sum() < 1e-3 * spectrum.sum()  # 4th-order roll-off: ~-48 dB at 4x
