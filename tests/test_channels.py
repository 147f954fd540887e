"""Disturbance channels (voltage, link torque, rotor torque), CSV signals and the payload.

Claims: a torque on the link or the rotor enters the reference engine through its column of
(4) and reaches the analytic steady state; MuJoCo agrees with the reference engine on a
link-torque step and on a payload within the cross-check tolerance; the compiled paths are
bit-identical to the Python loop; the default DOBC rejects a 0.1 N·m link step and a 20 %
payload; the signal CSV loader refuses bad files with one line naming column, row and rule.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import load_npz

from twin.config import (
    CsvSignalParams,
    NoDisturbanceParams,
    PayloadParams,
    PlantParams,
    SineParams,
    StepParams,
    load_scenario,
    paper_exogenous,
)
from twin.config.loading import _Table, read_disturbance
from twin.errors import ConfigError, ParameterError
from twin.plant.disturbance import realize
from twin.plant.engines.reference import ReferenceEngine
from twin.plant.model import channel_column, make_plant, payload_params
from twin.sim import fast
from twin.sim.simulate import simulate

#: Cross-check tolerance of the MuJoCo engine on positions (twin.studies.crosscheck).
POSITION_TOLERANCE = 1e-3
needs_numba = pytest.mark.skipif(not fast.numba_available(), reason="numba not installed")


def _scenario(disturbance, duration: float, engine: str = "reference"):
    base = load_scenario("paper-ah")
    return dataclasses.replace(
        base, disturbance=disturbance,
        controller=dataclasses.replace(base.controller, gains="default-ah"),
        simulation=dataclasses.replace(base.simulation, duration=duration, engine=engine))


def _settle(engine, v: float, link: float, rotor: float, seconds: float) -> list[float]:
    engine.reset([0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(round(seconds / engine.dt)):
        engine.step_torque(v, link, rotor)
    return engine.state()


# ----------------------------------------------------------------------------------------
# the reference engine against the analytic steady state of eq. (3)
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(("link", "rotor"), [(0.1, 0.0), (0.0, 0.05), (-0.08, 0.03)])
def test_torque_channels_reach_the_analytic_steady_state(link, rotor):
    """At rest under v: i = v/R_s, M g l sin q = l_p ψ i + τ_r + τ_l and the spring carries
    q - q_m = (τ_l - M g l sin q)/K (the link torque over K plus the gravity share)."""
    p = PlantParams()
    v = 0.2
    engine = ReferenceEngine(make_plant(p), 1e-3)
    x = _settle(engine, v, link, rotor, 80.0)
    i = v / p.resistance
    q = math.asin((p.torque_constant * i + rotor + link) / p.gravity_torque)
    deflection = (link - p.gravity_torque * math.sin(q)) / p.spring_stiffness
    # 1e-6: the exact-ZOH step has the exact fixed point; 80 s is > 60 time constants of the
    # slowest mode (the link pendulum, damped by H/(2F) ~ 1 1/s), so the transient is gone
    assert x[0] == pytest.approx(q, abs=1e-6)
    assert x[0] - x[2] == pytest.approx(deflection, abs=1e-6)
    assert x[4] == pytest.approx(i, abs=1e-6)
    assert abs(x[1]) < 1e-6
    assert abs(x[3]) < 1e-6


def test_link_torque_enters_through_the_gravity_column_and_rotor_torque_through_1_over_J():
    p = PlantParams()
    plant = make_plant(p)
    assert channel_column(plant, "link_torque").tolist() == [0.0, 1.0 / p.link_inertia, 0.0,
                                                             0.0, 0.0]
    rotor = channel_column(plant, "rotor_torque")
    # 1e-12 relative: (l_p ψ / J) / (l_p ψ) is 1/J up to two roundings
    assert rotor[3] == pytest.approx(1.0 / p.rotor_inertia, rel=1e-12)
    assert np.count_nonzero(rotor) == 1


def test_voltage_channel_is_the_default_and_unchanged():
    t = np.linspace(0.0, 2.0, 201)
    rng = np.random.default_rng(0)
    tr = realize(paper_exogenous("ah"), t, rng)
    assert tr.channel == "voltage"
    assert tr.torque is None
    assert tr.payload is None
    step = realize(StepParams(amplitude=0.3, start_time=1.0, channel="link_torque"), t, rng)
    assert np.all(step.sigma == 0.0)  # nothing is added to u on a torque channel
    assert step.torque.tolist() == np.where(t >= 1.0, 0.3, 0.0).tolist()


# ----------------------------------------------------------------------------------------
# MuJoCo against the reference engine
# ----------------------------------------------------------------------------------------
@pytest.mark.mujoco
@needs_numba
@pytest.mark.parametrize("disturbance", [
    StepParams(amplitude=0.1, start_time=4.0, channel="link_torque"),
    SineParams(amplitude=0.05, frequency_hz=1.0, channel="rotor_torque"),
    PayloadParams(mass=0.02, start_time=4.0),
], ids=["link-step", "rotor-sine", "payload"])
def test_mujoco_agrees_with_reference_on_torque_channels_and_payload(disturbance):
    pytest.importorskip("mujoco")
    ref = simulate(_scenario(disturbance, 10.0), fast=True)
    muj = simulate(_scenario(disturbance, 10.0, "mujoco"), fast=True)
    assert muj.extras["path"] == "compiled"
    # the cross-check's acceptance on positions (twin.studies.crosscheck.POSITION_TOLERANCE)
    assert np.max(np.abs(ref.x[:, 0] - muj.x[:, 0])) <= POSITION_TOLERANCE
    assert np.max(np.abs(ref.x[:, 2] - muj.x[:, 2])) <= POSITION_TOLERANCE
    # and the disturbance acted: the run differs from the undisturbed one after 4 s
    calm = simulate(_scenario(NoDisturbanceParams(), 10.0), fast=True)
    assert np.max(np.abs(ref.x[:, 0] - calm.x[:, 0])) > 10 * POSITION_TOLERANCE


@pytest.mark.mujoco
def test_mujoco_payload_sets_the_link_inertia_and_gravity_torque():
    mujoco = pytest.importorskip("mujoco")
    from twin.plant.engines.mujoco import MujocoEngine

    p = PlantParams()
    loaded = payload_params(p, PayloadParams(mass=0.02))
    engine = MujocoEngine(make_plant(p), 1e-4)
    engine.reset([math.pi / 2, 0.0, math.pi / 2, 0.0, 0.0])
    engine.change_plant(loaded)
    m, d = engine.model, engine.data
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    link = m.joint("link_hinge").dofadr[0]
    # 1e-12: the encoding's split F = I_c + m c² is exact up to rounding
    assert full[link, link] == pytest.approx(p.link_inertia + 0.02 * (2 * p.link_com) ** 2,
                                             rel=1e-12)
    # at q = π/2 the bias force is the whole gravity torque (M l + m d) g
    assert d.qfrc_bias[link] == pytest.approx(loaded.gravity_torque, rel=1e-12)
    engine.reset([0.0] * 5)  # the reset restores the nominal link
    mujoco.mj_forward(m, d)
    mujoco.mj_fullM(m, d, full)
    assert full[link, link] == pytest.approx(p.link_inertia, rel=1e-12)


# ----------------------------------------------------------------------------------------
# compiled paths
# ----------------------------------------------------------------------------------------
@needs_numba
@pytest.mark.parametrize("disturbance", [
    StepParams(amplitude=0.1, start_time=0.3, channel="link_torque"),
    SineParams(amplitude=0.05, frequency_hz=2.0, channel="rotor_torque"),
    PayloadParams(mass=0.02, start_time=0.4),
], ids=["link-step", "rotor-sine", "payload"])
@pytest.mark.parametrize("engine", ["reference", pytest.param("mujoco", marks=pytest.mark.mujoco)])
def test_compiled_paths_match_the_python_loop_on_channels(disturbance, engine):
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    s = _scenario(disturbance, 1.0, engine)
    a = simulate(s, fast=False)
    b = simulate(s, fast=True)
    assert b.extras["path"] == "compiled"
    assert np.array_equal(a.x, b.x)  # same IEEE operations in the same order (twin.sim.fast)
    assert a.channel == b.channel != "voltage"


@needs_numba
def test_reference_batch_runs_channels_like_single_runs():
    cases = [_scenario(StepParams(amplitude=0.1, start_time=0.2, channel="link_torque"), 0.5),
             _scenario(PayloadParams(mass=0.02, start_time=0.25), 0.5),
             _scenario(paper_exogenous("ah"), 0.5)]
    batch = fast.simulate_batch(cases)
    for s, b in zip(cases, batch, strict=True):
        assert np.array_equal(simulate(s, fast=False).x, b.x)


# ----------------------------------------------------------------------------------------
# the DOBC against unmatched disturbances (60 s, as in Sec. V)
# ----------------------------------------------------------------------------------------
def _tracking(traj, after: float) -> dict[str, float]:
    e, t = traj.error, traj.t
    m = t >= after
    return {"peak": float(np.max(np.abs(e[m]))), "final": float(abs(e[-1])),
            "max_x2_after": float(np.max(np.abs(traj.x[m, 1])))}


def test_dobc_rejects_a_link_torque_step():
    """0.1 N·m on the link at 30 s: e peaks and returns within 1 % of y_d by 60 s."""
    s = _scenario(StepParams(amplitude=0.1, start_time=30.0, channel="link_torque"), 60.0)
    traj = simulate(s)
    r = _tracking(traj, 30.0)
    calm = _tracking(simulate(_scenario(NoDisturbanceParams(), 60.0)), 30.0)
    assert r["peak"] > 2 * calm["peak"]  # the step is felt
    # the acceptance band of the project (1 % of y_d, twin reproduce and the campaigns)
    assert r["final"] <= 0.01 * abs(s.reference.y_d)
    assert traj.channel == "link_torque"
    assert traj.disturbance_torque[-1] == 0.1


def test_dobc_holds_a_payload_of_20_percent_of_the_link():
    s0 = _scenario(NoDisturbanceParams(), 60.0)
    mass = 0.2 * s0.plant.link_mass
    s = _scenario(PayloadParams(mass=mass, start_time=30.0), 60.0)
    traj = simulate(s)
    r = _tracking(traj, 30.0)
    assert traj.channel == "payload"
    assert r["final"] <= 0.01 * abs(s.reference.y_d)  # 1 % of y_d, as above
    assert r["max_x2_after"] <= s.reference.x2d


# ----------------------------------------------------------------------------------------
# configuration: channels, payloads and CSV signals
# ----------------------------------------------------------------------------------------
def test_channel_must_be_a_known_one():
    with pytest.raises(ConfigError, match=r"disturbance\.channel must be one of voltage, "
                                          r"link_torque, rotor_torque; got 'link'"):
        StepParams(amplitude=0.1, channel="link")


def test_payload_is_refused_on_the_paper_plant():
    with pytest.raises(ConfigError, match="payload must be given a physical plant"):
        payload_params(PlantParams.paper(), PayloadParams(mass=0.02))


def test_payload_the_motor_cannot_hold_is_refused():
    with pytest.raises(ParameterError,
                       match=r"disturbance.mass must leave a plant .* stall torque"):
        payload_params(PlantParams(), PayloadParams(mass=1.0))


def test_payload_moves_inertia_and_first_moment_together():
    p = PlantParams()
    q = payload_params(p, PayloadParams(mass=0.02, distance=0.5))
    # 1e-15 relative: sums and products of a few doubles
    assert q.link_inertia == pytest.approx(p.link_inertia + 0.02 * 0.25, rel=1e-15)
    assert q.link_mass * q.link_com == pytest.approx(p.link_mass * p.link_com + 0.02 * 0.5,
                                                     rel=1e-15)


def _read(tmp_path, text: str, **keys):
    path = tmp_path / "signal.csv"
    path.write_text(text, encoding="utf-8")
    table = {"kind": "csv", "path": str(path), **keys}
    return read_disturbance(_Table(table, "disturbance", str(tmp_path / "s.toml")))


def test_csv_signal_is_interpolated_and_held_outside(tmp_path):
    p = _read(tmp_path, "# a comment\nt,value\n0,0\n1,2\n3,2\n", channel="link_torque")
    assert isinstance(p, CsvSignalParams)
    assert p.channel == "link_torque"
    tr = realize(p, np.array([0.0, 0.5, 2.0, 5.0]), np.random.default_rng(0))
    assert tr.torque.tolist() == [0.0, 1.0, 2.0, 2.0]


def test_csv_signal_path_is_relative_to_the_scenario_file(tmp_path):
    (tmp_path / "sig.csv").write_text("t,value\n0,0.1\n", encoding="utf-8")
    scenario = tmp_path / "s.toml"
    scenario.write_text('extends = "paper-ah"\n[controller]\ngains = "default-ah"\n'
                        '[disturbance]\nkind = "csv"\npath = "sig.csv"\n', encoding="utf-8")
    s = load_scenario(scenario)
    assert s.disturbance.value == (0.1,)


@pytest.mark.parametrize(("text", "message"), [
    ("t,value\n0,0\n0.2,1\n0.1,2\n",
     r"column 't' row 3 must be later than row 2 \(non-monotonic time\); got 0.1 after 0.2 "
     r"\[s\]"),
    ("t,value\n0,0\n0,1\n",
     r"column 't' row 2 must not repeat the time of row 1 \(duplicated time\); got 0.0 twice"),
    ("t,value\n0,0\n1,nan\n", r"column 'value' row 2 must be finite; got nan"),
    ("t,value\n0,0\n1,abc\n", r"column 'value' row 2 must be a number; got 'abc'"),
    ("t,value\n0,0\n1\n", r"row 2 must have 2 fields \(one per header column\); got 1"),
    ("time,value\n0,0\n", r"column 'time' must be one of t, value; it is not"),
    ("t\n0\n", r"column 'value' must be given; the header has t"),
    ("t,value\n", r"must have at least one data row; got none"),
    ("# only a comment\n", r"must have a header row of column names"),
])
def test_csv_signal_refusals_name_column_row_and_rule(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message):
        _read(tmp_path, text)


def test_csv_signal_missing_file_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match="signal file"):
        read_disturbance(_Table({"kind": "csv", "path": str(tmp_path / "nope.csv")},
                                "disturbance", "<test>"))


# ----------------------------------------------------------------------------------------
# command line
# ----------------------------------------------------------------------------------------
def test_cli_channel_option_moves_the_disturbance_and_writes_its_torque(tmp_path):
    import json

    from twin.cli import main

    assert main(["simulate", "--disturbance", "step", "--channel", "link_torque",
                 "--gains", "default-ah", "--duration", "1.5", "--quiet", "--out",
                 str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["disturbance_channel"] == "link_torque"
    data = load_npz(tmp_path / "trajectory.npz")
    assert np.all(data["sigma"] == 0.0)
    # the default step: 0.5 (now N·m) from 1 s on
    assert data["disturbance_torque"][-1] == 0.5
    assert (tmp_path / "disturbance.png").stat().st_size > 0


def test_cli_channel_of_a_payload_is_refused(tmp_path, capsys):
    from twin.cli import main

    assert main(["simulate", "--disturbance", "payload", "--channel", "link_torque",
                 "--quiet", "--no-plots", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["twin: error: --channel must be given a disturbance that has one; got "
                   "disturbance.kind 'payload'"]
