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


def _rewritten(path, out, *, flip: bool = False, scenario_edit=None, redigest: bool = True):
    """A copy of the FMU, its gains' K_P sign-flipped (an unstable K) when ``flip``, its
    scenario's text passed through ``scenario_edit``; ``redigest``: the config's digests
    updated to the edited files (an edit made consistently), else left as exported."""
    import hashlib
    import json

    from twin.fmu.flexjoint_slave import CONFIG_FILE, GAINS_FILE, SCENARIO_FILE

    with zipfile.ZipFile(path) as src:
        items = [(item, src.read(item.filename)) for item in src.infolist()]
    edited = {}
    for k, (item, data) in enumerate(items):
        name = item.filename.rsplit("/", 1)[-1]
        if name == GAINS_FILE and flip:  # claimed as the verified design
            gains = json.loads(data)
            gains["K_P"] = [-v for v in gains["K_P"]]
            data = json.dumps(gains).encode()
        if name == SCENARIO_FILE and scenario_edit is not None:
            data = scenario_edit(data.decode()).encode()
        items[k] = (item, data)
        edited[name] = hashlib.sha256(data).hexdigest()
    with zipfile.ZipFile(out, "w") as dst:
        for item, data in items:
            if item.filename.endswith(CONFIG_FILE):
                config = json.loads(data)
                assert config["gains_verified"] is True
                if redigest:
                    config["sha256"] = {n: edited[n] for n in config["sha256"]}
                data = json.dumps(config).encode()
            dst.writestr(item, data)
    return out


def _resources(fmu, folder):
    """The FMU's resources/ extracted into ``folder``."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder, [n for n in z.namelist() if n.startswith("resources/")])
    return folder / "resources"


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


def _break_dt(text):
    assert "\ndt = 0.0001" in text
    return text.replace("\ndt = 0.0001", "\ndt = -1.0", 1)


def test_an_fmu_whose_scenario_was_broken_refuses_to_load(exported, tmp_path):
    from twin.errors import ConfigError
    from twin.fmu.flexjoint_slave import SCENARIO_FILE, _load_resources

    _, _, path = exported
    broken = _rewritten(path, tmp_path / "broken.fmu", scenario_edit=_break_dt)
    with pytest.raises(Exception):  # noqa: B017, PT011 - FMPy wraps the slave's refusal
        fmpy.simulate_fmu(str(broken), stop_time=0.01, step_size=1e-3, output=STATE)
    # the refusal names the file and the field, as twin's own loaders do
    with pytest.raises(ConfigError, match=r"dt.*-1\.0") as e:
        _load_resources(_resources(broken, tmp_path / "x"))
    assert SCENARIO_FILE in str(e.value)


def test_a_file_changed_without_its_digest_is_refused(exported, tmp_path):
    from twin.errors import ConfigError
    from twin.fmu.flexjoint_slave import GAINS_FILE, SCENARIO_FILE, _load_resources

    _, _, path = exported
    for name, kwargs in ((SCENARIO_FILE, {"scenario_edit": _break_dt}),
                         (GAINS_FILE, {"flip": True})):
        changed = _rewritten(path, tmp_path / f"{name}.fmu", redigest=False, **kwargs)
        with pytest.raises(ConfigError, match="must be the file exported with this FMU") as e:
            _load_resources(_resources(changed, tmp_path / name))
        assert name in str(e.value)
    # positive control: the same copy without a change loads
    same = _rewritten(path, tmp_path / "same.fmu", redigest=False)
    _load_resources(_resources(same, tmp_path / "same"))


def test_an_fmu_of_the_pickle_format_is_told_to_be_exported_again(tmp_path):
    from twin.errors import ConfigError
    from twin.fmu.flexjoint_slave import OLD_CONFIG_FILE, _load_resources

    (tmp_path / OLD_CONFIG_FILE).write_bytes(b"not read")
    with pytest.raises(ConfigError, match="export it again"):
        _load_resources(tmp_path)


def test_a_deeply_nested_config_is_one_clear_error(tmp_path):
    from twin.errors import ConfigError
    from twin.fmu.flexjoint_slave import CONFIG_FILE, _load_resources

    (tmp_path / CONFIG_FILE).write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ConfigError, match="must nest at most"):
        _load_resources(tmp_path)


def test_csv_disturbance_and_trajectory_samples_travel_inside_the_fmu(tmp_path):
    """The samples a scenario read from CSV files are carried, not their paths: the FMU runs
    the same where the files are absent or have changed since."""
    from twin.config import CsvSignalParams

    t = [float(a) for a in np.linspace(0.0, 0.1, 5)]
    (tmp_path / "dist.csv").write_text("t,value\n" + "".join(
        f"{a!r},{0.3 * float(np.sin(40 * a))!r}\n" for a in t))
    (tmp_path / "ref.csv").write_text("t,r\n" + "".join(f"{a!r},{2 * a!r}\n" for a in t))
    (tmp_path / "s.toml").write_text(
        'extends = "paper-ah"\n[disturbance]\nkind = "csv"\npath = "dist.csv"\n'
        '[reference]\nkind = "trajectory"\npath = "ref.csv"\n'
        '[simulation]\nduration = 0.1\n')
    s = load_scenario(str(tmp_path / "s.toml"))
    assert isinstance(s.disturbance, CsvSignalParams)
    g = load_checked_gains(s.controller.gains, disturbance="ah", plant=s.plant)
    fmu = build_fmu(s, g, tmp_path / "csv.fmu")
    # the files change (and then vanish) after the export: the FMU must not see it
    (tmp_path / "dist.csv").write_text("t,value\n0.0,-0.9\n")
    (tmp_path / "ref.csv").unlink()
    res = fmpy.simulate_fmu(str(fmu), stop_time=0.1, step_size=1e-3, output_interval=1e-3,
                            output=STATE)
    traj = simulate(s, gains=g, fast=False)
    np.testing.assert_array_equal(np.column_stack([res[n] for n in STATE]), traj.x)
    assert np.ptp(traj.x[:, 4]) > 0  # the run did something


def test_an_fmu_whose_gains_were_changed_after_export_refuses_to_load(exported, tmp_path):
    _, _, path = exported
    tampered = _rewritten(path, tmp_path / "tampered.fmu", flip=True)
    with pytest.raises(Exception):  # noqa: B017, PT011 - FMPy wraps the slave's refusal
        fmpy.simulate_fmu(str(tampered), stop_time=0.01, step_size=1e-3, output=STATE)
    # positive control: the same rewrite without the change loads and runs
    same = _rewritten(path, tmp_path / "same.fmu", flip=False)
    assert fmpy.simulate_fmu(str(same), stop_time=0.01, step_size=1e-3,
                             output=STATE)["q"].size > 0
