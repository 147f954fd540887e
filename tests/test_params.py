"""Parameters: Table 1 values, validation rules, TOML scenarios."""

from __future__ import annotations

import dataclasses
import math

import pytest

from twin.config import (
    PlantParams,
    SimulationParams,
    available_scenarios,
    load_scenario,
    paper_exogenous,
    uniform_rod_com,
)
from twin.errors import ConfigError, ParameterError


def test_table1_values_with_units():
    p = PlantParams.table1()
    assert (p.spring_stiffness, p.link_inertia, p.link_friction, p.rotor_inertia) == (
        1.15, 2.3e-2, 4.7e-2, 2.26e-2)
    assert (p.pole_pairs, p.flux_linkage, p.resistance, p.inductance) == (6, 8.1e-2, 0.6, 2.5e-4)
    assert (p.link_mass, p.link_com, p.gravity_accel) == (19.39, 1.56, 9.8)
    # errata E6: Mgl = 296.4 N·m, stall torque lp·ψ/R_s = 0.81 N·m
    assert p.gravity_torque == pytest.approx(19.39 * 9.8 * 1.56)
    assert p.stall_torque == pytest.approx(6 * 0.081 / 0.6)


def test_consistent_link_is_a_uniform_rod_of_inertia_F():
    p = PlantParams.consistent()
    length = 2 * p.link_com
    # a uniform rod about its end: F = m l^2 / 3, COM at l/2
    assert p.link_mass * length**2 / 3 == pytest.approx(p.link_inertia, rel=1e-12)
    assert p.link_com == pytest.approx(0.41533, abs=1e-5)
    assert p.gravity_torque == pytest.approx(0.1 * 9.8 * 0.41533, rel=1e-4)
    assert p.gravity_torque < p.stall_torque
    assert uniform_rod_com(1.0, 3.0) == pytest.approx(1.5)


@pytest.mark.parametrize(("field", "value", "match"), [
    ("link_inertia", -0.023, r"plant\.link_inertia must be positive; got -0\.023 kg·m²"),
    ("rotor_inertia", 0.0, r"plant\.rotor_inertia must be positive"),
    ("inductance", 0.0, r"plant\.inductance must be positive; got 0\.0 H"),
    ("resistance", math.nan, r"plant\.resistance must be finite; got nan"),
    ("spring_stiffness", math.inf, r"plant\.spring_stiffness must be finite"),
    ("link_friction", -1.0, r"plant\.link_friction must be >= 0"),
    ("pole_pairs", 2.5, r"plant\.pole_pairs must be an integer"),
    ("voltage_limit", -1.0, r"plant\.voltage_limit must be positive"),
    ("reduction_ratio", 2.0, r"plant\.reduction_ratio must equal 1"),
    ("variant", "rigid", r"plant\.variant must be one of paper, table1, consistent"),
    ("flux_linkage", "big", r"plant\.flux_linkage must be a number"),
])
def test_invalid_plant_field_names_field_value_and_rule(field, value, match):
    # ParameterError is a ConfigError; unknown names (variant) are plain ConfigErrors
    with pytest.raises(ConfigError, match=match):
        PlantParams(**{field: value})


def test_consistent_plant_rejects_inconsistent_or_unholdable_links():
    with pytest.raises(ParameterError, match="parallel-axis"):
        PlantParams(link_mass=19.39, link_com=1.56)
    # light enough for the inertia, too heavy for the motor: m g l = 0.1*9.8*0.47 > 0.81? no,
    # so scale gravity up until it exceeds the stall torque
    with pytest.raises(ParameterError, match="stall torque"):
        PlantParams(gravity_accel=30.0)


def test_simulation_periods_must_be_consistent():
    with pytest.raises(ParameterError, match=r"dt must be <= simulation\.control_period"):
        SimulationParams(dt=1e-3, control_period=1e-4)
    with pytest.raises(ParameterError, match="integer multiple"):
        SimulationParams(dt=1e-4, control_period=2.5e-4)
    assert SimulationParams(dt=1e-4, control_period=1e-3).control_steps == 10
    with pytest.raises(ParameterError, match=r"simulation\.x0 must have 5 entries"):
        SimulationParams(x0=(1.0, 2.0))


def test_presets_are_printed_values():
    itw = paper_exogenous("itw")  # errata E9: M2 = [0.43, -2], aleph* = [[-0.3, 5], [-0.04, 0.45]]
    assert itw.M2 == (0.43, -2.0)
    assert itw.aleph == ((-0.3, 5.0), (-0.04, 0.45))
    assert paper_exogenous("wn").eps0 == (2.0, 1.0)
    assert paper_exogenous("ah").M1 == ((-0.25, -1.3), (1.0, -0.01))


def test_shipped_scenarios_load_with_paper_initial_states():
    assert set(available_scenarios()) >= {"paper-ah", "paper-itw", "paper-wn"}
    ah, itw, wn = (load_scenario(f"paper-{c}") for c in ("ah", "itw", "wn"))
    assert ah.simulation.x0 == (2.0, -2.0, -3.0, 0.0, 0.0)
    assert itw.simulation.x0 == (5.0, -3.0, 2.0, 0.0, 0.0)
    assert wn.disturbance.eps0 == (2.0, 1.0)
    assert (ah.reference.y_d, ah.reference.x2d) == (25.0, 30.0)


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_toml_extends_and_overrides(tmp_path):
    p = _write(tmp_path, 'extends = "paper-itw"\nname = "mine"\n[plant]\nvariant = "table1"\n'
                         'gravity = false\n[simulation]\nduration = 2.0\n')
    s = load_scenario(p)
    assert s.name == "mine"
    assert s.plant.variant == "table1"
    assert s.plant.gravity is False
    assert s.simulation.duration == 2.0
    assert s.disturbance.name == "itw"


@pytest.mark.parametrize(("text", "match"), [
    ('extends = "paper-ah"\n[plant]\nvariant = "consistent"\nlink_inertia = -1.0\n',
     r"plant\.link_inertia must be positive; got -1\.0"),
    ('extends = "paper-ah"\n[plant]\nvariant = "consistent"\nresistance = nan\n',
     r"plant\.resistance must be finite; got nan"),
    ('extends = "paper-ah"\n[plant]\nvariant = "consistent"\ninductance = 0\n',
     r"plant\.inductance must be positive"),
    ('extends = "paper-ah"\n[plant]\nvariant = "consistent"\ncolour = "red"\n',
     r"plant\.colour is not a known field"),
    ('extends = "paper-ah"\n[disturbance]\nkind = "gust"\n',
     r"disturbance\.kind must be one of"),
    ('extends = "paper-ah"\n[disturbance]\nkind = "step"\n',
     r"disturbance\.amplitude must be given; it is missing"),
    ('extends = "paper-ah"\n[simulation]\ndt = 1e-3\n',
     r"simulation\.dt must be <= simulation\.control_period"),
    ('name = "x"\n[plant]\nvariant = "consistent"\n',
     r"disturbance must be given; it is missing"),
    ('extends = "paper-ah"\n[plant\n', r"must be valid TOML"),
    ('extends = "no-such-scenario"\n', r"scenario must be one of"),
])
def test_bad_toml_gives_one_clear_error(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match) as info:
        load_scenario(_write(tmp_path, text))
    assert "\n" not in str(info.value)


def test_unknown_scenario_name_and_missing_file():
    with pytest.raises(ConfigError, match="scenario must be one of"):
        load_scenario("paper-xyz")
    with pytest.raises(ConfigError, match="config file must be readable"):
        load_scenario("/nonexistent/dir/s.toml")


def test_params_are_frozen_values():
    p = PlantParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.spring_stiffness = 2.0  # type: ignore[misc]
    assert dataclasses.replace(p, spring_stiffness=2.0).spring_stiffness == 2.0
    assert PlantParams() == PlantParams()
