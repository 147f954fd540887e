"""Composite control law (10) and its coordinates; the saturation-aware observer input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import lqr_observer_gains

from twin.config import ObserverParams, PlantParams, ReferenceParams, paper_exogenous
from twin.control.controller import MEM_W, DobcController, dobc_coefficients, reference_value
from twin.control.gains import paper_gains
from twin.plant.model import make_plant

X0 = [2.0, -2.0, -3.0, 0.0, 0.0]


def _controller(gains, variant="saturation-aware", y_d=25.0, T=1e-4, ramp_rate=0.0):
    plant = make_plant(PlantParams())
    co = dobc_coefficients(plant, gains, ObserverParams(variant=variant),
                           ReferenceParams(y_d=y_d, ramp_rate=ramp_rate), T)
    return DobcController(co, gains.design_model.order)


def test_eq10_first_sample_is_K_chi_with_zero_estimate():
    g = paper_gains("ah")
    c = _controller(g)
    u = c.sample(X0)
    # ε̂(0) = 0 and ∫e(0) = 0, so u = K_P x0 (raw coordinates as printed)
    assert u == pytest.approx(float(np.dot(g.K_P, X0)), rel=1e-14)
    assert c.sigma_hat == 0.0


def test_error_coordinates_shift_by_K_chi_ref():
    g = lqr_observer_gains(PlantParams(), paper_exogenous("ah"))
    raw = dataclasses.replace(g, coordinates="raw")
    u_err = _controller(g).sample(X0)
    u_raw = _controller(raw).sample(X0)
    K = g.K
    assert u_raw - u_err == pytest.approx(K[0] * 25.0 + K[2] * 25.0, rel=1e-12)


def test_integral_state_is_the_trapezoid_of_the_error():
    g = paper_gains("ah")
    c = _controller(g, T=1e-3)
    c.sample(X0)
    x1 = [3.0, -2.0, -3.0, 0.0, 0.0]
    c.sample(x1)
    assert c.integral == pytest.approx(0.5e-3 * ((2.0 - 25.0) + (3.0 - 25.0)))


def test_saturation_aware_model_input_is_what_the_plant_receives():
    g = lqr_observer_gains(PlantParams(), paper_exogenous("ah"))
    aware, printed = _controller(g, "saturation-aware"), _controller(g, "printed")
    far = [-30.0, 0.0, -30.0, 0.0, 0.0]  # 55 rad short of y_d: u far beyond the 1 V limit
    u = aware.sample(far)
    printed.sample(far)
    assert abs(u) > 1.0
    assert aware.mem[MEM_W] == pytest.approx(np.clip(u, -1, 1))  # σ̂ = 0: w = sat(u)
    assert printed.mem[MEM_W] == pytest.approx(u)  # as printed: w = u


def test_reset_restores_the_initial_state():
    g = lqr_observer_gains(PlantParams(), paper_exogenous("ah"))
    c = _controller(g)
    first = c.sample(X0)
    for _ in range(10):
        c.sample([2.1, -1.9, -2.9, 0.1, 0.3])
    c.reset()
    assert c.sample(X0) == first


def test_reference_ramps_to_the_target_then_holds():
    assert reference_value(0.0, 2.0, 25.0, 1.0) == 2.0
    assert reference_value(10.0, 2.0, 25.0, 1.0) == pytest.approx(12.0)
    assert reference_value(30.0, 2.0, 25.0, 1.0) == 25.0
    assert reference_value(3.0, 5.0, -1.0, 1.0) == pytest.approx(2.0)  # downwards
    assert reference_value(0.0, 2.0, 25.0, 0.0) == 25.0  # rate 0: the printed step


def test_ramp_reference_starts_at_the_measured_angle_in_error_coordinates():
    g = lqr_observer_gains(PlantParams(), paper_exogenous("ah"))
    c = _controller(g, ramp_rate=1.0, T=1e-3)
    u0 = c.sample(X0)
    assert c.reference == X0[0]
    # at r = x1 (and x3 = -3 vs r = 2) only the x3, x2 terms act: u = K2 x2 + K3 (x3 - r)
    assert u0 == pytest.approx(g.K_P[1] * X0[1] + g.K_P[2] * (X0[2] - X0[0]), rel=1e-12)
    for _ in range(1000):
        c.sample(X0)
    assert c.reference == pytest.approx(X0[0] + 1.0)  # 1000 samples of 1 ms at 1 rad/s
