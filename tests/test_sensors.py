"""Sensor model: encoder quantisation, current noise, velocity estimate bound, latency, oracle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twin.errors import ConfigError
from twin.plant.sensors import (
    S_STAMP,
    SensorModel,
    SensorParams,
    build_measure,
    draw_current_noise,
    initial_state,
    measure,
    measure_coefficients,
    velocity_error_bound,
    velocity_lag,
)

T = 1e-4  # the paper's control period [s]
# The floating-point arithmetic of one sample (a product, a difference, a division by T) is
# exact to a few ulps of the velocity; 1e-9 rad/s is far below any bound tested (~0.1 rad/s)
# and far above those ulps (~1e-14 rad/s).
FP_SLACK = 1e-9


def _run(params, states, times=None, noise=None):
    """Measurements of a sequence of true states, plus the stamps, with the Python oracle."""
    co = measure_coefficients(params, T)
    st = initial_state(co)
    n = len(states)
    times = [k * T for k in range(n)] if times is None else times
    noise = [0.0] * n if noise is None else noise
    out, stamps = [], []
    for k in range(n):
        out.append(measure(states[k], times[k], st, noise[k], co))
        stamps.append(st[S_STAMP])
    return np.array(out), np.array(stamps)


def _sweep(n=20_000, lo=-3.0, hi=3.0):
    q = np.linspace(lo, hi, n)
    return [[a, 0.0, -0.7 * a, 0.0, 0.0] for a in q.tolist()], q


def test_sensors_are_off_by_default():
    assert SensorParams().enabled is False


@pytest.mark.parametrize("counts", [4096, 1000, 17])
@pytest.mark.parametrize("mode", ["floor", "round"])
def test_quantisation_steps_equal_two_pi_over_counts(counts, mode):
    p = SensorParams(enabled=True, link_counts=counts, rotor_counts=counts, quantisation=mode,
                     latency_periods=0)
    states, q = _sweep()
    y, _ = _run(p, states)
    delta = 2.0 * math.pi / counts
    for col, true in ((0, q), (2, -0.7 * q)):
        levels = np.unique(y[:, col])
        assert levels.size > 10  # the sweep crosses many counts
        # c·Δ for consecutive integers c: equal to Δ up to the rounding of the two products
        np.testing.assert_allclose(np.diff(levels), delta, rtol=0, atol=1e-12)
        err = y[:, col] - true
        if mode == "floor":
            assert np.all(err <= 1e-12)  # Δ floor(q/Δ) <= q ...
            assert np.all(err > -delta - 1e-12)  # ... < Δ floor(q/Δ) + Δ
        else:
            assert np.all(np.abs(err) <= 0.5 * delta + 1e-12)  # Δ floor(q/Δ + 1/2)


def test_floor_and_round_differ_by_half_a_count_on_average():
    states, q = _sweep(40_000)
    fl, _ = _run(SensorParams(enabled=True, quantisation="floor", latency_periods=0), states)
    rd, _ = _run(SensorParams(enabled=True, quantisation="round", latency_periods=0), states)
    delta = 2.0 * math.pi / 4096
    # uniform sweep over ~1000 counts: the mean floor error is -Δ/2 to within ~Δ/1000
    assert np.mean(fl[:, 0] - q) == pytest.approx(-0.5 * delta, abs=0.01 * delta)
    assert abs(np.mean(rd[:, 0] - q)) < 0.01 * delta


def test_zero_counts_is_an_ideal_position_sensor():
    p = SensorParams(enabled=True, link_counts=0, rotor_counts=0, latency_periods=0)
    states, q = _sweep(1000)
    y, _ = _run(p, states)
    assert np.array_equal(y[:, 0], q)
    assert np.array_equal(y[:, 2], -0.7 * q)


def test_current_noise_rms_and_offset_match_the_setting_over_a_long_run():
    # n = 100 000 samples: the RMS of n Gaussian draws has a relative standard error of
    # 1/sqrt(2n) = 0.22 %, so the 5 % acceptance band is ~22 standard errors wide (a false
    # failure has probability < 1e-100); the mean's standard error is std/sqrt(n) = 3.2e-5 A.
    n = 100_000
    p = SensorParams(enabled=True, current_noise_std=0.01, current_offset=0.02,
                     latency_periods=0)
    noise = draw_current_noise(p, n, np.random.default_rng(7))
    i_true = 0.5
    states = [[0.0, 0.0, 0.0, 0.0, i_true]] * n
    y, _ = _run(p, states, noise=noise.tolist())
    resid = y[:, 4] - i_true - p.current_offset
    rms = float(np.sqrt(np.mean(resid**2)))
    assert rms == pytest.approx(p.current_noise_std, rel=0.05)
    assert abs(np.mean(y[:, 4] - i_true) - p.current_offset) < 5 * 0.01 / math.sqrt(n)


def test_current_noise_is_reproducible_by_seed_and_differs_across_seeds():
    p = SensorParams(current_noise_std=0.01)
    a = draw_current_noise(p, 1000, np.random.default_rng(3))
    b = draw_current_noise(p, 1000, np.random.default_rng(3))
    c = draw_current_noise(p, 1000, np.random.default_rng(4))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)  # negative control


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_latency_is_exactly_n_control_periods(latency):
    rng = np.random.default_rng(11)
    n = 400
    q = np.cumsum(rng.normal(0.0, 0.01, n))  # a wandering link angle [rad]
    states = [[a, 0.0, 1.3 * a, 0.0, b] for a, b in zip(q, rng.normal(0, 1, n), strict=True)]
    noise = rng.normal(0, 0.01, n).tolist()
    base = dataclasses.replace(SensorParams(enabled=True), latency_periods=0)
    now, _ = _run(base, states, noise=noise)
    late, stamps = _run(dataclasses.replace(base, latency_periods=latency), states,
                        noise=noise)
    t = np.arange(n) * T
    assert np.array_equal(late[latency:], now[:n - latency])  # exactly L samples later
    assert np.array_equal(late[:latency], np.repeat(now[:1], latency, axis=0))  # first held
    np.testing.assert_array_equal(stamps[latency:], t[:n - latency])
    if latency:
        assert not np.array_equal(late, now)  # negative control: the delay is visible


@pytest.mark.parametrize("mode", ["floor", "round"])
@pytest.mark.parametrize(("w_link", "w_rotor"), [(2.7, -5.1), (0.31, 12.0)])
def test_velocity_estimate_stays_within_its_bound_on_a_ramp(mode, w_link, w_rotor):
    p = SensorParams(enabled=True, quantisation=mode, latency_periods=0)
    co = measure_coefficients(p, T)
    n = 20_000  # 2 s: many counts crossed at every speed tested
    t = np.arange(n) * T
    states = [[0.123 + w_link * s, w_link, -0.4 + w_rotor * s, w_rotor, 0.0] for s in t]
    y, _ = _run(p, states)
    b_link, b_rotor = velocity_error_bound(p, T)
    decay = (1.0 - co.alpha) ** np.arange(n)
    for col, w, b in ((1, w_link, b_link), (3, w_rotor, b_rotor)):
        err = np.abs(y[:, col] - w)
        bound = decay * abs(w) + b  # |ω̂_k - ω| <= (1-α)^k |ω| + αΔ/T
        assert np.all(err <= bound + FP_SLACK)
        # the bound is not vacuous: the steady error reaches a sizeable part of it
        assert err[n // 2:].max() > 0.25 * b


def test_velocity_bound_value_for_the_default_drive():
    # αΔ/T with α = 1 - exp(-2π·100 Hz·0.1 ms), Δ = 2π/4096: the number the report quotes
    b_link, _ = velocity_error_bound(SensorParams(), T)
    alpha = 1.0 - math.exp(-2.0 * math.pi * 100.0 * T)
    assert b_link == pytest.approx(alpha * 2.0 * math.pi / 4096 / T, rel=1e-12)


def test_velocity_estimate_lags_a_velocity_ramp_by_the_documented_time():
    p = SensorParams(enabled=True, link_counts=0, rotor_counts=0, latency_periods=0)
    co = measure_coefficients(p, T)
    acc = 3.0  # [rad/s²]
    n = 5000  # the transient (1-α)^k has decayed to < 1e-130 at the end
    t = np.arange(n) * T
    y, _ = _run(p, [[0.5 * acc * s * s, 0.0, 0.0, 0.0, 0.0] for s in t])
    lag = velocity_lag(p, T)
    assert lag == pytest.approx(T * (0.5 + (1 - co.alpha) / co.alpha))
    # ω̂_k = a (t_k - lag) in steady state; the residual is float rounding of q ~ 4 rad
    # differenced over 0.1 ms (~1e-12 rad / 1e-4 s = 1e-8 rad/s)
    np.testing.assert_allclose(y[n // 2:, 1], acc * (t[n // 2:] - lag), rtol=0, atol=1e-7)


def test_compiled_and_python_measurement_are_bit_identical():
    pytest.importorskip("numba", reason="the compiled measurement needs numba (twin[fast])")
    from twin.sim.kernels import jit

    compiled = build_measure(jit)
    rng = np.random.default_rng(5)
    n = 3000
    for p in (SensorParams(enabled=True, latency_periods=2, current_offset=0.003),
              SensorParams(enabled=True, quantisation="round", link_counts=1000,
                           rotor_counts=0, latency_periods=0, velocity_cutoff_hz=37.0)):
        co = measure_coefficients(p, T)
        noise = draw_current_noise(p, n, rng)
        start = np.array([25.0, 0.0, -24.0, 0.0, 0.1])  # far from 0: large counts
        xs = np.cumsum(rng.normal(0.0, 0.003, (n, 5)), axis=0) + start
        st_py, st_nb = initial_state(co), np.zeros(len(initial_state(co)))
        for k in range(n):
            a = measure(xs[k].tolist(), k * T, st_py, float(noise[k]), co)
            b = compiled(xs[k], k * T, st_nb, noise[k], co)
            assert a == tuple(b), f"sample {k}"
        assert st_py == st_nb.tolist()


def test_compiled_counts_match_python_bit_for_bit_at_signed_zero_and_edges():
    # the compiled count floors in floating point (np.floor + 0.0), the Python one through an
    # integer: the same bits, including +0.0 for q = -0.0 (np.floor alone keeps -0.0) and
    # for counts far beyond one turn
    pytest.importorskip("numba", reason="the compiled measurement needs numba (twin[fast])")
    from twin.sim.kernels import jit

    compiled = build_measure(jit)
    edges = [0.0, -0.0, 5e-324, -5e-324, 1e-17, -1e-17, math.tau / 4096, -math.tau / 4096,
             3.999999999, -3.999999999, 2.0**40, -(2.0**40) + 0.3]
    for p in (SensorParams(enabled=True, latency_periods=1),
              SensorParams(enabled=True, quantisation="round", latency_periods=0)):
        co = measure_coefficients(p, T)
        for q in edges:
            st_py, st_nb = initial_state(co), np.zeros(len(initial_state(co)))
            for k in range(3):
                x = [q, 0.0, 0.5 * q, 0.0, 0.0]
                a = measure(x, k * T, st_py, 0.0, co)
                b = compiled(np.array(x), k * T, st_nb, 0.0, co)
                assert np.array(a).tobytes() == np.array(b).tobytes(), f"q = {q!r}, sample {k}"
            assert np.array(st_py).tobytes() == st_nb.tobytes(), f"q = {q!r}"


def test_sensor_model_wrapper_matches_the_function_and_refuses_missing_noise():
    p = SensorParams(enabled=True)
    noise = draw_current_noise(p, 50, np.random.default_rng(1))
    states, _ = _sweep(50, 0.0, 0.2)
    direct, stamps = _run(p, states, noise=noise.tolist())
    model = SensorModel(p, T, noise)
    got = [model.sample(x, k * T) for k, x in enumerate(states)]
    assert np.array_equal(np.array(got), direct)
    assert model.stamp == stamps[-1]
    with pytest.raises(ValueError, match="at most the 50 noise values"):
        model.sample(states[0], 50 * T)
    model.reset()
    assert model.sample(states[0], 0.0) == tuple(direct[0])


@pytest.mark.parametrize(("field", "value", "message"), [
    ("enabled", "yes", "sensors.enabled must be true or false; got 'yes'"),
    ("link_counts", -1, "sensors.link_counts must be an integer >= 0; got -1 counts/rev"),
    ("rotor_counts", 4096.0, "sensors.rotor_counts must be an integer >= 0; got 4096.0"),
    ("quantisation", "nearest", "sensors.quantisation must be one of floor, round"),
    ("current_noise_std", -0.1, r"sensors.current_noise_std must be >= 0; got -0.1 A$"),
    ("current_offset", math.nan, r"sensors.current_offset must be finite; got nan A$"),
    ("velocity_cutoff_hz", 0.0, r"sensors.velocity_cutoff_hz must be positive; got 0.0 Hz$"),
    ("latency_periods", 1.5, "sensors.latency_periods must be an integer >= 0; got 1.5"),
])
def test_invalid_sensor_parameters_are_refused_with_one_line(field, value, message):
    with pytest.raises(ConfigError, match=message):
        SensorParams(**{field: value})



def test_sensor_noise_stream_is_apart_from_the_disturbance_stream():
    from twin.plant.sensors import noise_generator

    a = noise_generator(0).standard_normal(100)
    assert np.array_equal(a, noise_generator(0).standard_normal(100))
    assert not np.array_equal(a, np.random.default_rng(0).standard_normal(100))
    assert not np.array_equal(a, noise_generator(1).standard_normal(100))
