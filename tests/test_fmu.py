"""twin.fmu: the FMI 2.0 co-simulation FMU, simulated by FMPy, against twin simulate."""

from __future__ import annotations

import dataclasses
import zipfile

import numpy as np
import pytest

pytest.importorskip("pythonfmu", reason="pythonfmu (extra twin[fmi]) missing")
fmpy = pytest.importorskip("fmpy", reason="fmpy (extra twin[fmi]) missing")

from fmpy.validation import validate_fmu  # noqa: E402

from twin.cli import main  # noqa: E402
from twin.config import load_scenario  # noqa: E402
from twin.control.integrity import load_checked_gains  # noqa: E402
from twin.fmu import build_fmu  # noqa: E402
from twin.sim.simulate import simulate  # noqa: E402

STATE = ["q", "q_dot", "q_m", "q_m_dot", "i_q"]
DURATION = 0.3  # [s]: 3000 physics steps with the DOBC, a few seconds through FMPy


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=DURATION))
    g = load_checked_gains(s.controller.gains, disturbance=s.disturbance.name, plant=s.plant)
    path = build_fmu(s, g, tmp_path_factory.mktemp("fmu") / "twin.fmu")
    return s, g, path


def test_the_fmu_passes_fmpy_model_description_validation(exported):
    _, _, path = exported
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path), validate=True)
    assert md.fmiVersion == "2.0"
    assert md.coSimulation is not None
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["u_in"].causality == "input"
    assert by_name["u_in"].unit == "V"
    assert by_name["spring_stiffness"].causality == "parameter"
    assert by_name["spring_stiffness"].unit == "N.m/rad"
    assert {by_name[n].causality for n in STATE} == {"output"}
    assert {u.name for u in md.unitDefinitions} >= {"rad", "rad/s", "A", "V"}
    with zipfile.ZipFile(path) as z:
        assert "binaries/linux64/TwinFlexJoint.so" in z.namelist()


def test_the_fmu_with_its_dobc_matches_twin_simulate(exported):
    s, g, path = exported
    res = fmpy.simulate_fmu(str(path), stop_time=DURATION, step_size=1e-3,
                            output_interval=1e-3, output=STATE)
    traj = simulate(s, gains=g, fast=False)
    X = np.column_stack([res[n] for n in STATE])
    np.testing.assert_allclose(res["time"], traj.t, rtol=0, atol=1e-12)
    # 0: the slave runs the loop contract of twin.sim.loop with the same engine and
    # controller objects on the same σ2 samples; measured 0.0
    np.testing.assert_array_equal(X, traj.x)
    assert np.ptp(traj.x[:, 0]) > 0.1  # the link moved


def test_the_fmu_parameters_change_the_plant(exported):
    """Negative control: a stiffer spring (an FMI parameter) must change the response."""
    s, _, path = exported
    nominal = fmpy.simulate_fmu(str(path), stop_time=0.1, step_size=1e-3, output=["q_dot"])
    stiff = fmpy.simulate_fmu(str(path), stop_time=0.1, step_size=1e-3, output=["q_dot"],
                              start_values={"spring_stiffness": 2 * s.plant.spring_stiffness})
    assert np.abs(stiff["q_dot"] - nominal["q_dot"]).max() > 1e-3


def test_cli_export_fmu_writes_the_fmu_and_refuses_a_bad_name(tmp_path, capsys):
    out = tmp_path / "twin.fmu"
    assert main(["export-fmu", "--duration", "0.1", "--out", str(out), "--no-dobc"]) == 0
    md = fmpy.read_model_description(str(out))
    dobc = next(v for v in md.modelVariables if v.name == "dobc_enabled")
    assert dobc.start == "false"
    assert main(["export-fmu", "--out", str(tmp_path / "twin.zip")]) == 2
    err = capsys.readouterr().err
    assert "--out must name a .fmu file" in err
    assert not (tmp_path / "twin.zip").exists()


def _rewritten(path, out, *, flip: bool = False, scenario_edit=None):
    """A copy of the FMU, its gains' K_P sign-flipped (an unstable K) when ``flip``, its
    scenario's text passed through ``scenario_edit``."""
    import json

    from twin.fmu.flexjoint_slave import CONFIG_FILE, GAINS_FILE, SCENARIO_FILE

    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename.endswith(CONFIG_FILE):
                assert json.loads(data)["gains_verified"] is True
            if item.filename.endswith(GAINS_FILE) and flip:  # claimed as the verified design
                gains = json.loads(data)
                gains["K_P"] = [-k for k in gains["K_P"]]
                data = json.dumps(gains).encode()
            if item.filename.endswith(SCENARIO_FILE) and scenario_edit is not None:
                data = scenario_edit(data.decode()).encode()
            dst.writestr(item, data)
    return out


def test_the_fmu_carries_its_scenario_and_gains_as_text_not_pickle(exported):
    import json
    import tomllib

    from twin.config.loading import scenario_from_mapping
    from twin.control.gains import gains_from_dict, gains_to_dict
    from twin.fmu.flexjoint_slave import CONFIG_FILE, GAINS_FILE, SCENARIO_FILE

    s, g, path = exported
    with zipfile.ZipFile(path) as z:
        names = {n.rsplit("/", 1)[-1]: n for n in z.namelist() if n.startswith("resources/")}
        assert not [n for n in names if n.endswith((".pkl", ".pickle"))]
        config = json.loads(z.read(names[CONFIG_FILE]))
        scenario = scenario_from_mapping(tomllib.loads(z.read(names[SCENARIO_FILE]).decode()))
        gains = gains_from_dict(json.loads(z.read(names[GAINS_FILE])))
    assert config["dobc"] is True
    assert config["gains_verified"] is True
    assert scenario == s  # the exported scenario, read back by the schema's reader
    assert gains_to_dict(gains) == gains_to_dict(g)  # every number, exactly


def test_an_fmu_whose_scenario_was_broken_refuses_to_load(exported, tmp_path):
    from twin.errors import ConfigError
    from twin.fmu.flexjoint_slave import SCENARIO_FILE, _load_resources

    _, _, path = exported

    def edit(text):
        assert "\ndt = 0.0001" in text
        return text.replace("\ndt = 0.0001", "\ndt = -1.0", 1)

    broken = _rewritten(path, tmp_path / "broken.fmu", scenario_edit=edit)
    with pytest.raises(Exception):  # noqa: B017, PT011 - FMPy wraps the slave's refusal
        fmpy.simulate_fmu(str(broken), stop_time=0.01, step_size=1e-3, output=STATE)
    # the refusal names the field, as twin's own loaders do
    with zipfile.ZipFile(broken) as z:
        z.extractall(tmp_path / "x", [n for n in z.namelist() if n.startswith("resources/")])
    with pytest.raises(ConfigError, match=r"dt.*-1\.0") as e:
        _load_resources(tmp_path / "x" / "resources")
    assert SCENARIO_FILE in str(e.value)


def test_an_fmu_whose_gains_were_changed_after_export_refuses_to_load(exported, tmp_path):
    _, _, path = exported
    tampered = _rewritten(path, tmp_path / "tampered.fmu", flip=True)
    with pytest.raises(Exception):  # noqa: B017, PT011 - FMPy wraps the slave's refusal
        fmpy.simulate_fmu(str(tampered), stop_time=0.01, step_size=1e-3, output=STATE)
    # positive control: the same rewrite without the change loads and runs
    same = _rewritten(path, tmp_path / "same.fmu", flip=False)
    assert fmpy.simulate_fmu(str(same), stop_time=0.01, step_size=1e-3,
                             output=STATE)["q"].size > 0
