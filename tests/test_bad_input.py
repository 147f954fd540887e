"""Bad input and damaged state become one line and exit 2 (or 3), never exit 1.

Each case below was an "internal error (a bug)" with a traceback-like message before.
"""

from __future__ import annotations

import json
from importlib import resources

import pytest

from twin.cli import main
from twin.errors import ConfigError
from twin.studies.campaign import store

QUICK = ["--gains", "paper", "--duration", "0.05", "--no-plots", "--quiet"]


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "internal error" not in err[0]
    return err[0]


def _shipped_ah_text() -> str:
    return resources.files("twin.control.data").joinpath("gains-ah.json").read_text("utf-8")


def test_non_utf8_scenario_toml_is_exit_2(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_bytes(b'extends = "paper-ah"\nname = "caf\xe9"\n')  # Latin-1, not UTF-8
    assert main(["simulate", "--config", str(p), *QUICK, "--out", str(tmp_path / "o")]) == 2
    assert "must be UTF-8 text" in _one_line(capsys)


def test_non_utf8_gains_file_is_exit_2(tmp_path, capsys):
    p = tmp_path / "g.json"
    p.write_bytes(_shipped_ah_text().replace('"blmi-ah"', '"blmi-\xff"').encode("latin-1"))
    assert main(["simulate", *QUICK[:-1], "--quiet", "--gains", str(p),
                 "--out", str(tmp_path / "o")]) == 2
    assert "must be UTF-8 text" in _one_line(capsys)


def test_non_utf8_campaign_file_is_exit_2(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_bytes(b'name = "\xff\xfe"\n')
    assert main(["campaign", "--config", str(p), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "must be UTF-8 text" in _one_line(capsys)


DEEP = 5000  # beyond Python's default recursion limit of 1000 frames (and the 3000 tried)


def test_deep_nesting_is_exit_2(tmp_path, capsys):
    toml = tmp_path / "deep.toml"
    toml.write_text('extends = "paper-ah"\nx = ' + "[" * DEEP + "]" * DEEP + "\n",
                    encoding="utf-8")
    assert main(["simulate", "--config", str(toml), *QUICK, "--out", str(tmp_path / "o")]) == 2
    _one_line(capsys)
    gains = tmp_path / "deep.json"
    gains.write_text('{"format": ' + "[" * DEEP + "]" * DEEP + "}", encoding="utf-8")
    assert main(["simulate", *QUICK[:-1], "--quiet", "--gains", str(gains),
                 "--out", str(tmp_path / "o")]) == 2
    _one_line(capsys)
    camp = tmp_path / "deep-campaign.toml"
    camp.write_text("x = " + "[" * DEEP + "]" * DEEP + "\n", encoding="utf-8")
    assert main(["campaign", "--config", str(camp), "--out", str(tmp_path / "o"),
                 "--quiet"]) == 2
    _one_line(capsys)


@pytest.mark.parametrize(("flags", "match"), [
    (["--duration", "1e308"], "simulation.duration must be at most 1e15 simulation.dt"),
    (["--control-period", "1e308"], "simulation.control_period must be at most"),
    (["--record-period", "1e308"], "simulation.record_period must be at most"),
    (["--dt", "1e-300"], "must be at most 1e15 simulation.dt"),
    (["--y-d", "1e308"], "reference.y_d must be smaller in magnitude"),
])
def test_huge_or_tiny_numbers_are_exit_2(tmp_path, capsys, flags, match):
    args = ["simulate", "--gains", "paper", "--no-plots", "--quiet", *flags,
            "--out", str(tmp_path / "o")]
    assert main(args) == 2
    assert match in _one_line(capsys)


@pytest.mark.parametrize("kind", ["step", "sine", "triangle"])
def test_huge_disturbance_amplitudes_are_exit_2(tmp_path, capsys, kind):
    p = tmp_path / "amp.toml"
    extra = "" if kind == "step" else "frequency_hz = 0.5\n"
    p.write_text(f'extends = "paper-ah"\n[disturbance]\nkind = "{kind}"\namplitude = 1e308\n'
                 + extra, encoding="utf-8")
    assert main(["simulate", "--config", str(p), "--gains", "paper-ah", "--duration", "0.05",
                 "--no-plots", "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert "disturbance amplitude" in _one_line(capsys)


def test_corrupt_campaign_manifest_is_exit_2(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / store.MANIFEST).write_text("[]", encoding="utf-8")
    assert main(["campaign", "--config", "tiny", "--out", str(out), "--quiet",
                 "--no-plots"]) == 2
    assert "must hold a campaign.json that is a JSON object" in _one_line(capsys).replace(
        store.MANIFEST, "campaign.json")


def test_a_part_line_that_is_not_a_row_is_exit_2(tmp_path):
    parts = tmp_path / "parts"
    parts.mkdir()
    (parts / "part-0.jsonl").write_text("{}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="must be a row object with a run_id") as e:
        store.load_rows(parts)
    assert e.value.exit_code == 2
    (parts / "part-0.jsonl").write_bytes(b'{"run_id": "\xff"}\n')
    with pytest.raises(ConfigError, match="UTF-8"):
        store.load_rows(parts)


@pytest.mark.parametrize("text", ['{"a": 1}', "[1, 2]", '[{"executed": 1}]'])
def test_sessions_that_are_not_a_list_of_sessions_are_exit_2(tmp_path, text):
    (tmp_path / store.SESSIONS).write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match="list of session objects"):
        store._read_sessions(tmp_path)


def test_gains_info_string_is_exit_2_before_the_run(tmp_path, capsys):
    d = json.loads(_shipped_ah_text())
    d["info"] = "just a string"
    p = tmp_path / "g.json"
    p.write_text(json.dumps(d), encoding="utf-8")
    out = tmp_path / "o"
    assert main(["simulate", "--duration", "0.05", "--no-plots", "--quiet", "--gains", str(p),
                 "--out", str(out)]) == 2
    assert "gains.info must be an object" in _one_line(capsys)
    assert not (out / "summary.json").exists()  # refused before the run: no partial set


def test_clarabel_panic_is_a_synthesis_failure(tmp_path, capfd):
    pytest.importorskip("cvxpy")
    code = main(["synthesize", "--margin", "1e20", "--no-analysis", "--max-iter", "1",
                 "--quiet", "--out", str(tmp_path / "g.json")])
    assert code == 3
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # Rust's panic message and backtrace are held back
    assert "solver_panic" in err[0]
    assert not (tmp_path / "g.json").exists()


@pytest.mark.parametrize("period", ["1.0", "0.03"])
def test_a_planning_step_off_the_control_grid_is_exit_2(tmp_path, capsys, period):
    # found by the slow Hypothesis suite: control_period = 1 s against the shipped plan's
    # 0.05 s planning step was "slice step cannot be zero" (exit 1)
    p = tmp_path / "s.toml"
    p.write_text(f'extends = "paper-ah"\n[simulation]\ncontrol_period = {period}\n'
                 f'duration = 0.06\n', encoding="utf-8")
    code = main(["simulate", "--config", str(p), "--out", str(tmp_path / "o"), "--no-plots",
                 "--quiet", "--no-fast"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert "internal error" not in err[-1]
    assert "reference.planning_dt must be an integer multiple of simulation.control_period" \
        in err[-1]
