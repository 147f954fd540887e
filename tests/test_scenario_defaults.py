"""Scenario TOML: defaults for all but the scenario's own keys, typos named with the closest
key, relative paths against the file's folder, ``twin scenario show`` round trip."""

from __future__ import annotations

import json
import tomllib

import pytest

from twin.cli import main
from twin.config import Scenario, load_scenario, paper_exogenous, scenario_from_mapping
from twin.config.dumping import scenario_toml
from twin.errors import ConfigError

MINIMAL = 'name = "mine"\n[disturbance]\nkind = "itw"\n'


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def test_a_file_of_only_the_required_keys_loads_with_the_defaults(tmp_path):
    s = load_scenario(_write(tmp_path / "min.toml", MINIMAL))
    assert s == Scenario(name="mine", disturbance=paper_exogenous("itw"))


def test_the_defaults_are_the_shipped_values(tmp_path):
    """paper-ah's file spells out every key; its name, description and kind alone are equal."""
    shipped = load_scenario("paper-ah")
    text = (f'name = "paper-ah"\ndescription = {json.dumps(shipped.description)}\n'
            '[disturbance]\nkind = "ah"\n')
    assert load_scenario(_write(tmp_path / "ah.toml", text)) == shipped


@pytest.mark.parametrize(("text", "missing"), [
    ('[disturbance]\nkind = "ah"\n', "name must be given"),
    ('name = "x"\n', "disturbance must be given"),
    ('name = "x"\n[disturbance]\namplitude = 1.0\n', "disturbance.kind must be given"),
])
def test_the_required_keys_are_named_when_missing(tmp_path, text, missing):
    with pytest.raises(ConfigError, match=missing):
        load_scenario(_write(tmp_path / "m.toml", text))


@pytest.mark.parametrize(("text", "unknown", "closest"), [
    (MINIMAL + "[plant]\nsping_stiffness = 1.2\n", "plant.sping_stiffness",
     "plant.spring_stiffness"),
    (MINIMAL + "[simulation]\ncontrol_perod = 1e-3\n", "simulation.control_perod",
     "simulation.control_period"),
    # a typo in a required key names the typo, not "must be given"
    ('nmae = "x"\n[disturbance]\nkind = "ah"\n', "nmae", "name"),
    ('name = "x"\n[disturbance]\nknd = "ah"\n', "disturbance.knd", "disturbance.kind"),
])
def test_a_typo_is_named_with_the_closest_known_key(tmp_path, text, unknown, closest):
    with pytest.raises(ConfigError) as info:
        load_scenario(_write(tmp_path / "t.toml", text))
    assert str(info.value).startswith(f"{unknown} is not a known field")
    assert str(info.value).endswith(f"did you mean {closest}?")


def test_relative_paths_resolve_against_the_files_folder(tmp_path, monkeypatch):
    from twin.control.gains import gains_to_dict, resolve_gains

    folder = tmp_path / "study"
    _write(folder / "g.json", json.dumps(gains_to_dict(resolve_gains("default-ah", "ah"))))
    _write(folder / "base.toml", 'name = "base"\n[disturbance]\nkind = "ah"\n'
                                 '[controller]\ngains = "g.json"\n')
    child = _write(folder / "child.toml", 'extends = "base.toml"\nname = "child"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # neither file is in the working directory
    s = load_scenario(child)
    assert s.name == "child"
    assert s.controller.gains == str(folder / "g.json")
    assert main(["simulate", "--config", str(child), "--duration", "0.05", "--no-plots",
                 "--quiet", "--out", str(tmp_path / "out")]) == 0
    # keywords are not paths
    assert load_scenario(_write(folder / "kw.toml", MINIMAL)).controller.gains == "default"


@pytest.mark.parametrize("name", ["paper-ah", "paper-itw", "paper-wn"])
def test_scenario_show_prints_a_file_that_loads_back_equal(name, capsys):
    assert main(["scenario", "show", name]) == 0
    text = capsys.readouterr().out
    assert scenario_from_mapping(tomllib.loads(text)) == load_scenario(name)
    assert "dt = 0.0001  # [s]" in text  # every key with its unit, defaults included


def test_show_round_trips_plain_signals():
    from twin.config import StepParams

    s = Scenario(name="s", disturbance=StepParams(amplitude=0.3, start_time=2.0))
    assert scenario_from_mapping(tomllib.loads(scenario_toml(s))) == s


def test_gains_default_with_a_step_is_refused_alike_in_a_file_and_on_the_cli(tmp_path,
                                                                              capsys):
    quick = ["--duration", "0.05", "--no-plots", "--quiet", "--out", str(tmp_path / "o")]
    assert main(["simulate", "--disturbance", "step", *quick]) == 2
    cli = capsys.readouterr().err
    f = _write(tmp_path / "step.toml", 'extends = "paper-ah"\n[disturbance]\nkind = "step"\n'
                                       'amplitude = 0.5\nstart_time = 1.0\n')
    assert main(["simulate", "--config", str(f), *quick]) == 2
    assert capsys.readouterr().err == cli
    assert "controller.gains 'default' needs a disturbance preset" in cli
