"""Baseline controllers: tuning rules, observers, and closed-loop behaviour."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import lqr_observer_gains, with_sim

from twin.config import load_scenario
from twin.control.baselines import (
    PID_CROSSOVER,
    AdrcController,
    PidController,
    make_controller,
    without_observer,
)
from twin.errors import ConfigError
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate


def test_pid_crossover_is_where_the_rigid_body_loop_gain_is_one():
    s = load_scenario("paper-ah")
    pid = PidController.tuned(s)
    p = s.plant
    inertia = p.link_inertia + p.rotor_inertia
    kt = p.torque_constant
    w = PID_CROSSOVER
    g = (kt / p.resistance) / (1j * w * (inertia * 1j * w + p.link_friction + kt**2 / p.resistance))
    assert abs(pid.kp * g) == pytest.approx(1.0, rel=1e-12)
    assert w < 0.25 * math.sqrt(p.spring_stiffness / p.link_inertia)  # below the anti-resonance


def test_adrc_observer_recovers_a_constant_input_disturbance():
    """On the rigid-body model with an unmodelled constant input, ẑ3/b0 converges to it."""
    s = load_scenario("paper-ah")
    adrc = AdrcController.tuned(s)
    b0, T = adrc.b0, adrc.period
    q, qd, d = 0.0, 0.0, 0.3  # a 0.3 V input disturbance on q̈ = b0 (u + d)
    for _ in range(round(5.0 / T)):
        u = adrc.sample([q, qd, 0.0, 0.0, 0.0])
        acc = b0 * (np.clip(u, -1, 1) + d)
        q, qd = q + T * qd, qd + T * acc
    # ESO poles at -6 (triple): after 5 s the estimate has converged to 1e-3 of d
    assert adrc.sigma_hat == pytest.approx(d, rel=1e-2)


def test_k_only_has_no_observer():
    s = with_sim(load_scenario("paper-ah"), duration=1.0)
    g = lqr_observer_gains(s.plant, s.disturbance)
    assert np.all(without_observer(g).L_matrix == 0.0)
    traj = simulate(s, gains=g, controller=make_controller("k-only", s, g))
    assert np.all(traj.sigma_hat == 0.0)
    assert traj.controller == "k-only"


def test_unknown_controller_is_a_config_error():
    s = load_scenario("paper-ah")
    with pytest.raises(ConfigError, match="controller must be one of"):
        make_controller("mpc", s, lqr_observer_gains(s.plant, s.disturbance))


@pytest.mark.parametrize("name", ["pid", "adrc"])
def test_baselines_track_the_decaying_ah_disturbance(name):
    s = with_sim(load_scenario("paper-ah"), duration=40.0)
    # the ramp, which these rule-of-thumb tunings were made for
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, kind="ramp"))
    g = lqr_observer_gains(s.plant, s.disturbance)
    # the rule-of-thumb tunings of the module (the fair ones are tuned on the planned move)
    ctl = make_controller(name, s, g, tuning="rule")
    m = summarize(simulate(s, gains=g, controller=ctl))
    assert m["tail_max_abs_error"] < 0.01 * 25.0  # the 1 % acceptance band of the DOBC
    assert m["max_abs_x2"] < 30.0
