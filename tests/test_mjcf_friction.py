"""Coulomb + viscous friction on both hinges of the MuJoCo model (off by default)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twin.config import PlantParams, load_scenario
from twin.errors import ConfigError
from twin.plant.model import make_plant

mujoco = pytest.importorskip("mujoco")
pytestmark = pytest.mark.mujoco

from twin.plant.engines.mujoco import LINK_JOINT, ROTOR_JOINT, MujocoEngine  # noqa: E402

FRICTION = {"link_coulomb_friction": 0.03, "rotor_coulomb_friction": 0.02,
            "rotor_friction": 0.004}


def _engine(gravity: bool = True, **friction) -> MujocoEngine:
    return MujocoEngine(make_plant(PlantParams(gravity=gravity, **friction)), 1e-4)


def test_mjcf_friction_equals_the_params_and_is_zero_by_default():
    m = _engine(**FRICTION).model
    assert m.joint(LINK_JOINT).frictionloss[0] == FRICTION["link_coulomb_friction"]
    assert m.joint(ROTOR_JOINT).frictionloss[0] == FRICTION["rotor_coulomb_friction"]
    assert m.dof_damping[m.joint(ROTOR_JOINT).dofadr[0]] == FRICTION["rotor_friction"]
    assert m.dof_damping[m.joint(LINK_JOINT).dofadr[0]] == PlantParams().link_friction
    default = _engine().model
    assert default.dof_frictionloss.tolist() == [0.0, 0.0]
    assert default.dof_damping[default.joint(ROTOR_JOINT).dofadr[0]] == 0.0


def test_rotor_viscous_friction_is_a_passive_torque_proportional_to_speed():
    eng = _engine(rotor_friction=FRICTION["rotor_friction"])
    m, d = eng.model, eng.data
    mujoco.mj_resetData(m, d)
    dof = m.joint(ROTOR_JOINT).dofadr[0]
    d.qvel[dof] = 2.0  # spring at rest (q = q_m = 0): the passive torque is damping only
    mujoco.mj_forward(m, d)
    # exact: MuJoCo's joint damping is -b q̇ in qfrc_passive
    assert d.qfrc_passive[dof] == pytest.approx(-FRICTION["rotor_friction"] * 2.0, rel=1e-12)


def _rotor_travel(rotor_coulomb: float, torque: float, seconds: float) -> float:
    """Rotor angle after ``seconds`` from rest under a steady motor torque (gravity off)."""
    p = PlantParams(gravity=False, rotor_coulomb_friction=rotor_coulomb)
    eng = MujocoEngine(make_plant(p), 1e-4)
    v = torque / p.torque_constant * p.resistance  # steady i_q = v/R_s at rest
    eng.reset([0.0, 0.0, 0.0, 0.0, v / p.resistance])
    for _ in range(round(seconds / 1e-4)):
        eng.step(v)
    return eng.state()[2]


def test_coulomb_friction_holds_the_rotor_below_breakaway_and_slows_it_above():
    f = FRICTION["rotor_coulomb_friction"]
    held = _rotor_travel(f, 0.5 * f, 0.5)
    free = _rotor_travel(0.0, 0.5 * f, 0.5)
    # MuJoCo's dry friction is a soft constraint, so a held rotor creeps: measured 4.5e-4
    # rad/s at half the breakaway torque (default solref); 1e-3 rad/s bounds that creep, and
    # the frictionless rotor travels over ten times as far (it is stopped by the spring only)
    assert abs(held) / 0.5 < 1e-3
    assert abs(free) > 10 * abs(held)
    # above breakaway the sliding friction is exactly f_c against the motion: the rotor
    # moves as a frictionless one under τ - f_c (back-EMF and spring act alike on both).
    # Measured equal to 5e-16 relative; 1e-9 leaves room for a different BLAS sum order
    tau, t = 3.0 * f, 0.05
    assert _rotor_travel(f, tau, t) == pytest.approx(_rotor_travel(0.0, tau - f, t), rel=1e-9)
    assert _rotor_travel(f, tau, t) < 0.8 * _rotor_travel(0.0, tau, t)  # friction matters


def test_the_reference_engine_refuses_friction_it_cannot_model():
    sc = load_scenario("paper-ah")
    sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, rotor_friction=0.004),
                             simulation=dataclasses.replace(sc.simulation, duration=0.01))
    from twin.sim.simulate import simulate

    with pytest.raises(ConfigError, match=r"^plant.rotor_friction must be 0 on the reference "
                                          r"engine \(eq. \(3\) has no such friction"):
        simulate(sc)


def test_friction_is_read_from_the_plant_table_and_runs_compiled_like_python(tmp_path):
    cfg = tmp_path / "f.toml"
    cfg.write_text('extends = "paper-ah"\n[plant]\nvariant = "consistent"\n'
                   + "".join(f"{k} = {v}\n" for k, v in FRICTION.items())
                   + '[simulation]\nengine = "mujoco"\nduration = 0.3\n', encoding="utf-8")
    sc = load_scenario(cfg)
    assert sc.plant.unmodelled_friction == FRICTION
    pytest.importorskip("numba")
    from twin.sim.simulate import simulate

    a, b = simulate(sc, fast=True), simulate(sc, fast=False)
    np.testing.assert_array_equal(a.x, b.x)  # the same compiled MuJoCo model on both paths
    frictionless = simulate(dataclasses.replace(sc, plant=PlantParams()), fast=True)
    assert not np.array_equal(a.x, frictionless.x)
