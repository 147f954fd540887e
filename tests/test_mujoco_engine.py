"""The MuJoCo engines against the analytic reference engine (the oracle), and their physics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from helpers import lqr_observer_gains

from twin.config import PlantParams, load_scenario, paper_exogenous
from twin.errors import ConfigError, PhysicsError
from twin.plant.engines import make_engine
from twin.plant.engines.mujoco import INTEGRATORS, MujocoEngine, d_axis_pi_gains
from twin.plant.model import make_plant
from twin.sim.simulate import simulate
from twin.studies.crosscheck import chirp_voltage, drive, rotor_acceleration, step_voltage

pytestmark = pytest.mark.mujoco

DT = 1e-4
X0 = (2.0, -2.0, -3.0, 0.0, 0.0)  # the default scenario's x0: a 5 rad spring preload
#: Acceptance of the MuJoCo engine at dt = 1e-4: max |Δq| [rad] and max |Δi_q| / max |i_q|.
ACCEPT_Q = 1e-3
ACCEPT_I = 0.01


def _open_loop(engine, volts, record_steps=10):
    _, x, _ = drive(engine, X0, volts, record_steps)
    return x


def _grid(duration, dt=DT):
    return np.arange(round(duration / dt) + 1) * dt


def _signals(duration, dt=DT):
    t = _grid(duration, dt)
    return {"chirp": chirp_voltage(t, 1.0, duration),
            "step": step_voltage(t, 1.0, 0.05 * duration)}


def _max_err(plant, engine_name, volts, dt=DT, record_steps=10, **options):
    ref = _open_loop(make_engine("reference", plant, dt), volts, record_steps)
    x = _open_loop(make_engine(engine_name, plant, dt, **options), volts, record_steps)
    return np.max(np.abs(x - ref), axis=0), ref


@pytest.fixture(scope="module")
def plant():
    return make_plant(PlantParams())


# ----------------------------------------------------------------------------------------
# acceptance: reference vs MuJoCo at dt = 1e-4
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("signal", ["chirp", "step"])
def test_open_loop_2s_mujoco_matches_reference_within_acceptance(plant, signal):
    volts = _signals(2.0)[signal]
    err, ref = _max_err(plant, "mujoco", volts)
    i_max = np.max(np.abs(ref[:, 4]))
    assert i_max > 5.0  # the run drives real current transients (back-EMF of the preload)
    assert err[0] <= ACCEPT_Q
    assert err[2] <= ACCEPT_Q
    assert err[4] <= ACCEPT_I * i_max
    # Tighter, with the reason: what remains is MuJoCo's implicit joint damping, which in
    # the semi-implicit Euler step acts at the end-of-kick velocity: a force error H·h·q̈/2,
    # i.e. a deflection of order H h max|q̈| / (2K) = 5e-4 rad at the default x0 (measured
    # 2.9e-4 rad; the current error is 0.01 % of max|i_q|).
    assert err[0] <= 5e-4
    assert err[4] <= 1e-3 * i_max


def test_closed_loop_10s_default_scenario_mujoco_matches_reference(plant):
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=10.0))
    gains = lqr_observer_gains(plant.params, paper_exogenous("ah"))
    ref = simulate(s, gains=gains, engine=make_engine("reference", plant, DT))
    muj = simulate(s, gains=gains, engine=make_engine("mujoco", plant, DT))
    i_max = np.max(np.abs(ref.x[:, 4]))
    dx = np.max(np.abs(muj.x - ref.x), axis=0)
    assert dx[0] <= ACCEPT_Q
    assert dx[4] <= ACCEPT_I * i_max
    # the controller sees the same states: u differs by 1e-4 of its range (it is linear in
    # the states; 1 % is the relative standard of i_q)
    assert np.max(np.abs(muj.u - ref.u)) <= ACCEPT_I * np.max(np.abs(ref.u))
    # same tighter bound as in open loop (the first seconds are saturated, so the same physics)
    assert dx[0] <= 5e-4


def test_rk4_matches_reference_to_second_order_terms(plant):
    """With RK4 (O(h⁴) mechanics) only the held mid-step rotor speed of the current is left.

    It is a linear extrapolation, O(h²): at the start-up current ramps (2.4e4 A/s) it misses
    q̇_m by ~q⃛_m h² ≈ 1e-3 rad/s, a current error of l_p ψ h/L_s · 1e-3 ≈ 2e-4 A per step
    (measured peak 3.9e-4 A, positions 1.7e-6 rad): bounds 1e-3 A and 1e-5 rad.
    """
    err, _ = _max_err(plant, "mujoco", _signals(2.0)["chirp"], integrator="rk4")
    assert err[0] <= 1e-5
    assert err[2] <= 1e-5
    assert err[4] <= 1e-3


def test_euler_error_is_first_order_only_because_of_joint_damping():
    """Halving dt halves the Euler error with link friction H, quarters it without.

    The staggered reading (module doc of twin.plant.engines.mujoco) makes Euler second order except
    for MuJoCo's implicit joint damping; ratios 2 and 4 are the orders, ±20 % for the
    higher-order terms of a 0.5 s run.
    """
    ratios = {}
    for H in (PlantParams().link_friction, 0.0):
        p = make_plant(PlantParams(link_friction=H))
        errs = []
        for dt in (DT, DT / 2):
            volts = np.repeat(_signals(0.5)["chirp"], round(DT / dt))[: round(0.5 / dt) + 1]
            err, _ = _max_err(p, "mujoco", volts, dt=dt, record_steps=round(1e-3 / dt))
            errs.append(err[0])
        ratios[H] = errs[0] / errs[1]
    assert 1.6 <= ratios[PlantParams().link_friction] <= 2.4
    assert 3.2 <= ratios[0.0] <= 4.8


def test_staggered_reading_reports_the_velocity_at_the_sample_time(plant):
    """MuJoCo's Euler velocity is v(t - h/2); the engine stores and reports accordingly."""
    engine = make_engine("mujoco", plant, DT)
    engine.reset(X0)
    assert engine.state() == pytest.approx(list(X0), abs=1e-15)
    # stored is v(-h/2) = v0 - (h/2) a0, with the link's a0 = (K (q_m - q) - H q̇ - M g l sin q)/F
    p = plant.params
    a0 = (p.spring_stiffness * (X0[2] - X0[0]) - p.link_friction * X0[1]
          - p.gravity_torque * math.sin(X0[0])) / p.link_inertia
    assert engine.data.qvel[0] == pytest.approx(X0[1] - 0.5 * DT * a0, rel=1e-12)
    ref = make_engine("reference", plant, DT)
    ref.reset(X0)
    for _ in range(10):
        engine.step(0.5)
        ref.step(0.5)
    v_ref = ref.state()[1]
    # the reported velocity is accurate to O(h²); the raw one is off by h |a| / 2 ≈ 0.012 rad/s
    assert abs(engine.state()[1] - v_ref) < 1e-4
    assert abs(float(engine.data.qvel[0]) - v_ref) > 0.01


def test_impulse_matched_current_beats_step_mean_and_end_of_step(plant):
    """The torque must carry the current's impulse over the integrator's velocity-update window.

    For the staggered Euler that window is [t_k - h/2, t_k + h/2]: the step mean applies it
    half a step late, the end-of-step current a full step late (like MuJoCo's dcmotor).
    """
    volts = _signals(0.5)["step"]
    err = {s: _max_err(plant, "mujoco", volts, current_sample=s)[0]
           for s in ("impulse", "mean", "end")}
    for i in (2, 3, 4):  # q_m, q̇_m, i_q: the rotor side, where the torque acts
        assert err["impulse"][i] < err["mean"][i] < err["end"][i]
    # RK4's window is the step itself: impulse and mean are the same rule
    rk4 = [MujocoEngine(plant, DT, integrator="rk4", current_sample=s) for s in ("impulse",
                                                                             "mean")]
    x = [_open_loop(e, volts) for e in rk4]
    np.testing.assert_array_equal(x[0], x[1])


@pytest.mark.parametrize("integrator", list(INTEGRATORS))
def test_current_advances_exactly_once_per_physics_step_under_every_integrator(integrator,
                                                                               plant):
    """No callback: RK4's four stages and mj_forward cannot advance the PMSM more than once."""
    engine = make_engine("mujoco", plant, DT, integrator=integrator)
    ref = make_engine("reference", plant, DT)
    p = plant.params
    tau = p.inductance / p.resistance
    for e in (engine, ref):
        e.reset([0.0] * 5)
        e.step(1.0)
    # from rest the first step is the bare exponential (the rotor speed stays ~1e-4 rad/s,
    # its back-EMF changes i by < 1e-7 A); four advances would give ~0.9 A, not 0.36 A
    assert engine.state()[4] == pytest.approx(
        1.0 / p.resistance * (1.0 - math.exp(-DT / tau)), abs=1e-7)
    for _ in range(3):
        engine.step(1.0)
        ref.step(1.0)
        # against the exact oracle: the held mid-step rotor speed is a linear extrapolation,
        # which at start-up (q̇_m ∝ t²) misses it by ~q⃛_m h² ≈ 7e-4 rad/s, i.e. l_p ψ h/L_s ·
        # 7e-4 ≈ 1.5e-4 A; 1e-3 A is still 300x below what a second advance would add (0.3 A)
        assert engine.state()[4] == pytest.approx(ref.state()[4], abs=1e-3)


# ----------------------------------------------------------------------------------------
# the dcmotor variant: an independent second opinion with a first-order error
# ----------------------------------------------------------------------------------------
def test_dcmotor_agrees_with_python_pmsm_within_its_first_order_error(plant):
    p = plant.params
    tau = p.inductance / p.resistance
    errs = []
    for dt in (DT, DT / 2):
        volts = np.repeat(_signals(1.0)["chirp"], round(DT / dt))[: round(1.0 / dt) + 1]
        r = round(1e-3 / dt)
        py = _open_loop(make_engine("mujoco", plant, dt), volts, r)
        dc = _open_loop(make_engine("dcmotor", plant, dt), volts, r)
        di = np.max(np.abs(dc[:, 4] - py[:, 4]))
        # documented bound (DcMotorEngine): back-EMF speed one step early, passed by the
        # current lag with DC gain l_p ψ / R_s; (1 + h/τ) for the next order
        bound = p.torque_constant * dt * np.max(np.abs(rotor_acceleration(plant, py))) / (
            p.resistance) * (1.0 + dt / tau)
        assert di <= bound
        assert di >= 0.5 * bound  # the error is that term, not something smaller by luck
        errs.append(np.max(np.abs(dc - py), axis=0))
    ratio = errs[0] / errs[1]
    # first order in every component: halving dt halves the difference (±20 %)
    assert np.all((ratio >= 1.6) & (ratio <= 2.4)), ratio
    # and at dt = 1e-4 it is within the acceptance tolerances of the reference comparison
    assert errs[0][0] <= ACCEPT_Q


# ----------------------------------------------------------------------------------------
# the full dq model of eq. (1): is the reduction i_d = 0 right?
# ----------------------------------------------------------------------------------------
def test_dq_model_keeps_i_d_negligible_and_matches_the_reduced_model(plant):
    volts = _signals(1.0)["step"]
    reduced = _open_loop(make_engine("mujoco", plant, DT), volts)
    dq_engine = make_engine("mujoco", plant, DT, electrical="dq")
    full = _open_loop(dq_engine, volts)
    i_max = np.max(np.abs(reduced[:, 4]))
    # i_d below 1 % of i_q (the i_q tolerance): the d-axis loop does its job
    assert dq_engine.max_abs_d_current <= ACCEPT_I * i_max
    d = np.max(np.abs(full - reduced), axis=0)
    # the q-axis sees i_d only through l_p q̇_m L_s i_d: a voltage below
    # l_p max|q̇_m| L_s max|i_d|, i.e. a current below that / R_s (DC gain of the lag)
    bound = (p := plant.params).pole_pairs * np.max(np.abs(reduced[:, 3])) * p.inductance * (
        dq_engine.max_abs_d_current) / p.resistance
    assert d[4] <= bound
    assert d[0] <= 1e-5  # 2 orders below the acceptance: the reduction changes nothing visible

    # negative control: without a working d-axis loop (1 rad/s bandwidth) i_d is ~10x larger,
    # near the open-loop value l_p q̇_m L_s i_q / R_s the coupling drives
    weak = make_engine("mujoco", plant, DT, electrical="dq", d_axis_bandwidth=1.0)
    _open_loop(weak, volts)
    assert weak.max_abs_d_current > 5.0 * dq_engine.max_abs_d_current


def test_d_axis_pi_places_the_discrete_closed_loop_pole():
    p = PlantParams()
    wc = 2 * math.pi * 500
    kp, ki = d_axis_pi_gains(p, DT, wc)
    tau = p.inductance / p.resistance
    a = math.exp(-DT / tau)
    # exact ZOH plant i+ = a i + (1 - a)/R u; PI u = -kp i - ki z, z+ = z + h i
    Acl = np.array([[a - (1 - a) / p.resistance * kp, -(1 - a) / p.resistance * ki],
                    [DT, 1.0]])
    poles = np.sort(np.linalg.eigvals(Acl).real)
    # one pole cancels the plant pole a, the other sits at e^{-ω_c h}
    np.testing.assert_allclose(poles, np.sort([a, math.exp(-wc * DT)]), rtol=1e-9)
    # continuous limit: k_p -> L ω_c, k_i -> R ω_c
    kp0, ki0 = d_axis_pi_gains(p, 1e-9, wc)
    assert kp0 == pytest.approx(p.inductance * wc, rel=1e-5)
    assert ki0 == pytest.approx(p.resistance * wc, rel=1e-5)


# ----------------------------------------------------------------------------------------
# error paths
# ----------------------------------------------------------------------------------------
def test_mujoco_warning_becomes_physics_error(plant, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo's default handler appends to ./MUJOCO_LOG.TXT
    engine = make_engine("mujoco", plant, DT)
    engine.reset(X0)
    engine.step(1e12)  # absurd voltage -> control beyond MuJoCo's 1e10 limit: BADCTRL
    with pytest.raises(PhysicsError, match="BADCTRL"):
        engine.state()


def test_paper_plant_and_bad_options_are_refused():
    with pytest.raises(ConfigError, match=r"must be given a physical plant.*docs/errata.md#e5"):
        make_engine("mujoco", make_plant(PlantParams.paper()), DT)
    with pytest.raises(ConfigError, match="physical plant"):
        make_engine("dcmotor", make_plant(PlantParams.paper()), DT)
    plant = make_plant(PlantParams())
    with pytest.raises(ConfigError, match="options must be among"):
        make_engine("dcmotor", plant, DT, electrical="dq")
    with pytest.raises(ConfigError, match="current_sample must be one of"):
        make_engine("mujoco", plant, DT, current_sample="start")
    with pytest.raises(ConfigError, match="electrical must be one of"):
        make_engine("mujoco", plant, DT, electrical="abc")
    with pytest.raises(ConfigError, match="integrator must be one of"):
        make_engine("mujoco", plant, DT, integrator="discrete")


def test_dcmotor_under_rk4_stretches_the_electrical_time_constant():
    """The documented reason not to use the dcmotor engine with RK4 (DcMotorEngine doc)."""
    mujoco = pytest.importorskip("mujoco")
    from twin.plant.engines.mujoco import MOTOR_ACTUATOR, compile_model

    p = PlantParams(gravity=False)
    tau = p.inductance / p.resistance
    ratio = {}
    for integrator in ("euler", "rk4"):
        m = compile_model(make_plant(p), DT, integrator=integrator, actuator="dcmotor")
        d = mujoco.MjData(m)
        adr = m.actuator(MOTOR_ACTUATOR).actadr[0]
        d.act[adr] = 1.0  # free decay at v = 0 from rest: i(h) = e^{-h/τ} exactly
        mujoco.mj_step(m, d)
        ratio[integrator] = -DT / math.log(d.act[adr]) / tau
    # Euler: exact to round-off (the back-EMF of the ~1e-3 rad/s rotor speed is < 1e-9)
    assert ratio["euler"] == pytest.approx(1.0, abs=1e-6)
    # RK4: τ_eff/τ = 1.14, far outside anything the cross-check tolerances allow (1 %)
    assert ratio["rk4"] > 1.1
