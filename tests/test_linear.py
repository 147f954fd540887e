"""twin.linear: the plant, (7) and the sampled DOBC loop as python-control systems."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

control = pytest.importorskip("control", reason="python-control (extra twin[control]) missing")

from twin import linear  # noqa: E402
from twin.cli import main  # noqa: E402
from twin.config import PlantParams, default_disturbance, load_scenario  # noqa: E402
from twin.control.integrity import load_checked_gains  # noqa: E402
from twin.control.synthesis.verification import gain_report  # noqa: E402
from twin.plant.engines import make_engine  # noqa: E402
from twin.plant.model import extended_system, make_plant  # noqa: E402
from twin.sim.simulate import simulate  # noqa: E402

VARIANTS = ("paper", "table1", "consistent")


@pytest.fixture(scope="module")
def case():
    s = load_scenario("paper-ah")
    g = load_checked_gains(s.controller.gains, disturbance=s.disturbance.name, plant=s.plant)
    return s, g


def _no_gravity(s):
    return dataclasses.replace(s, plant=dataclasses.replace(s.plant, gravity=False))


@pytest.mark.parametrize("variant", VARIANTS)
def test_plant_matrices_are_eq4_with_gravity_linearised_about_the_angle(variant):
    params = PlantParams.for_variant(variant)
    plant = make_plant(params)
    angle = 0.7
    sys = linear.plant_system(params, angle=angle)
    expected_A = np.array(plant.A)
    # ∂/∂x1 of C h(x), h = -M g l sin x1, at x1 = angle
    expected_A[:, 0] += np.array(plant.C) * (-params.gravity_torque * math.cos(angle))
    np.testing.assert_array_equal(sys.A, expected_A)
    np.testing.assert_array_equal(sys.B[:, 0], plant.B)
    np.testing.assert_array_equal(sys.C[0], plant.D)
    assert sys.state_labels == ["q", "q_dot", "q_m", "q_m_dot", "i_q"]
    assert sys.input_labels == ["v"]
    assert sys.output_labels == ["q"]
    assert all(name in linear.UNITS for name in sys.state_labels)
    if params.gravity_torque > 0.0:  # the linearisation changed A: the angle matters
        assert not np.array_equal(linear.plant_system(params, angle=0.0).A, sys.A)


def test_extended_system_is_eq7():
    params = PlantParams()
    ext = extended_system(make_plant(dataclasses.replace(params, gravity=False)))
    sys = linear.extended(dataclasses.replace(params, gravity=False))
    np.testing.assert_array_equal(sys.A, ext.A)
    np.testing.assert_array_equal(sys.B[:, 0], ext.B)
    np.testing.assert_array_equal(sys.B[:, 1], ext.Cbar)  # C̄ y_d of (7)
    assert sys.state_labels[-1] == "int_e"
    assert sys.input_labels == ["v", "y_d"]


def test_closed_loop_poles_tend_to_the_synthesis_eigenvalues(case):
    """Separation: eig = eig(A* + B*K) ∪ eig(M1 + L B* M2), reached as T -> 0."""
    s, g = case
    s = _no_gravity(s)  # gain_report's eigenvalues are those of (7) without the h term
    rep = gain_report(g, s.plant)
    expected = np.array([complex(*v) for v in rep["eig_AK"] + rep["eig_observer"]])
    T = 1e-6
    fine = dataclasses.replace(s, simulation=dataclasses.replace(
        s.simulation, dt=T, control_period=T, record_period=T, duration=0.01))
    cl = linear.closed_loop(fine, g)
    assert cl.dt == T
    assert cl.nstates == 6 + g.design_model.order
    got = np.log(np.linalg.eigvals(cl.A).astype(complex)) / T
    for lam in expected:
        nearest = got[np.argmin(np.abs(got - lam))]
        # 0.5 %: the observer is forward Euler, so the poles converge as O(T |λ|); measured
        # 0.15 % for the -254 1/s pole at T = 1 µs (1.5 % at 10 µs, 20 % at 100 µs)
        assert abs(nearest - lam) <= 5e-3 * abs(lam), (lam, nearest)


def test_closed_loop_matches_the_python_loop_in_the_small_signal_regime(case):
    """The discrete system is the sampled controller exactly: gravity off, no saturation."""
    s, g = case
    s = dataclasses.replace(
        _no_gravity(s), disturbance=default_disturbance("none"),
        # a step r, explicitly: the system's input is r of (10); the planned default's state
        # reference and feedforward are not inputs of it (twin.linear.closed_loop)
        reference=dataclasses.replace(s.reference, kind="step", y_d=0.02),
        simulation=dataclasses.replace(s.simulation, duration=2.0, x0=(0.0,) * 5,
                                       record_period=1e-4))
    traj = simulate(s, gains=g, fast=False)
    assert np.abs(traj.applied).max() < s.plant.voltage_limit  # linear regime indeed
    cl = linear.closed_loop(s, g)
    n = traj.t.size
    r = control.forced_response(cl, T=traj.t, U=np.vstack([np.full(n, 0.02), np.zeros(n)]),
                                X0=np.zeros(cl.nstates))
    # 1e-10: both are the same recursion in a different order of floating-point operations
    # over 20 000 samples (measured 5e-15 rad, 1e-14 V)
    np.testing.assert_allclose(r.outputs[0], traj.x[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.outputs[2], traj.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.states[5], traj.integral, rtol=0, atol=1e-10)
    assert np.abs(traj.x[:, 0]).max() > 0.01  # it moved: the comparison is not of zeros


def test_forced_response_of_the_linear_plant_matches_the_reference_engine():
    params = dataclasses.replace(PlantParams(), gravity=False)
    dt, n = 1e-4, 10001
    t = np.arange(n) * dt

    def v(tt):
        return 0.5 * np.sin(2 * np.pi * 2.0 * tt) + 0.3 * np.sin(2 * np.pi * 7.0 * tt)

    x0 = [0.1, 0.0, 0.1, 0.0, 0.0]
    engine = make_engine("reference", make_plant(params), dt)
    engine.reset(x0)
    X = np.zeros((n, 5))
    for k in range(n):
        X[k] = engine.state()
        engine.step(float(v((k + 0.5) * dt)))  # held midpoint value over each step
    sys = linear.plant_system(params)
    cont = control.forced_response(sys, T=t, U=v(t), X0=x0)
    scale = np.abs(X).max(axis=0)
    # 1e-3 of each state's range: python-control interpolates the input linearly, the engine
    # holds the midpoint value, an O(dt²·v'') difference (measured 1e-4 on i_q, 3e-7 on q)
    assert np.all(np.abs(cont.states.T - X).max(axis=0) <= 1e-3 * scale)
    disc = control.forced_response(control.sample_system(sys, dt, "zoh"), T=t,
                                   U=v(t + 0.5 * dt), X0=x0)
    # 1e-11 of the range: both are the exact ZOH recursion (measured 1e-14)
    assert np.all(np.abs(disc.states.T - X).max(axis=0) <= 1e-11 * scale)


def test_gain_margin_brackets_the_closed_loop_stability(case):
    """Scaling the loop by the upper gain margin puts a closed-loop pole on the unit circle."""
    s, g = case
    lg = linear.loop_gain(s, g)
    m = linear.loop_margins(lg)
    k = m["gain_margin_upper"]
    assert k is not None
    assert k > 1.0
    A = lg.A
    b, c = lg.B[:, 0], -lg.C[0]  # u = c s; the loop closes v = k u

    def radius(f):
        return np.abs(np.linalg.eigvals(A + f * np.outer(b, c))).max()

    # 1 %: the margin is found on a 400-per-decade grid refined by Brent's method; the
    # crossing of the unit circle is 1e-3 wide at worst there
    assert radius(0.99 * k) < 1.0 < radius(1.01 * k)
    assert radius(1.0) < 1.0  # the nominal loop is stable
    assert m["phase_margin_deg"] is not None
    assert m["phase_margin_deg"] > 0.0


def test_cli_linearize_writes_json_and_bode_plots(tmp_path, capsys):
    out = tmp_path / "lin"
    assert main(["linearize", "--out", str(out), "--angle", "0.3", "--quiet"]) == 0
    data = json.loads((out / "linear.json").read_text())
    assert data["format"] == "twin-linear/1"
    assert data["angle_rad"] == 0.3
    assert data["closed_loop"]["stable"] is True
    assert all(0.0 < p["abs_z"] < 1.0 for p in data["closed_loop"]["poles"])
    assert {"damping", "natural_frequency_rad_s"} <= set(data["closed_loop"]["poles"][0])
    assert data["units"]["v"] == "V"
    for name in ("bode-plant.png", "bode-loop.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_linearize_rejects_a_non_finite_angle(tmp_path, capsys):
    assert main(["linearize", "--out", str(tmp_path / "x"), "--angle", "nan"]) == 2
    err = capsys.readouterr().err
    assert "--angle must be finite" in err
    assert err.count("\n") == 1
    assert not (tmp_path / "x").exists()
