"""CLI: files promised are written; every bad input is one line and a documented exit code."""

from __future__ import annotations

import json
import platform

import numpy as np
import pytest
from helpers import load_npz

from twin.cli import main
from twin.io import atomic_path, write_json

QUICK = ["--gains", "paper", "--duration", "0.2", "--quiet"]


def test_simulate_writes_the_promised_files(tmp_path):
    assert main(["simulate", *QUICK, "--out", str(tmp_path)]) == 0
    for name in ("summary.json", "trajectory.npz", "gains.json", "scenario.json", "states.png",
                 "disturbance.png", "input.png", "output.png", "weights.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("final_abs_error", "max_abs_x2", "max_abs_u_applied", "saturated_fraction",
                "settling_time", "iae", "ise", "itae", "sigma_est_rms_error", "diverged",
                "plant", "disturbance", "gains", "engine", "wall_time_s", "real_time_factor"):
        assert key in summary, key
    assert summary["gains"] == "paper-ah"
    assert summary["diverged"] is False
    # provenance: the dependency set that produced the numbers
    assert summary["dependencies"]["numpy"] == np.__version__
    assert summary["dependencies"]["python"] == platform.python_version()
    data = load_npz(tmp_path / "trajectory.npz")
    for key in ("t", "x", "integral", "u", "applied", "sigma", "sigma_hat", "eps", "eps_hat",
                "aleph_hat", "y_d"):
        assert key in data
    assert data["x"].shape == (201, 5)
    assert abs(data["t"][-1] - 0.2) < 1e-12


def test_simulate_flags_override_the_scenario(tmp_path):
    assert main(["simulate", *QUICK, "--plant", "table1", "--no-gravity", "--disturbance",
                 "itw", "--no-plots", "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert (s["plant"], s["gravity"], s["disturbance"], s["gains"]) == (
        "table1", False, "itw", "paper-itw")


def _bad(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text('extends = "paper-ah"\n' + text, encoding="utf-8")
    return ["simulate", "--config", str(p), *QUICK, "--out", str(tmp_path / "out")]


@pytest.mark.parametrize(("args", "match"), [
    (["simulate", "--scenario", "nope"], "scenario must be one of"),
    (["simulate", "--plant", "rigid"], "plant.variant must be one of"),
    (["simulate", "--disturbance", "gust"], "disturbance.kind must be one of"),
    (["simulate", "--dt", "1e-3"], "simulation.dt must be <= simulation.control_period"),
    (["simulate", "--duration", "nan"], "simulation.duration must be finite"),
    (["simulate", "--seed", "-3"], "simulation.seed must be an integer >= 0"),
    (["simulate", "--gains", "nofile.json"], "gains file must be readable"),
    (["simulate", "--frobnicate"], "unrecognized arguments"),
])
def test_bad_flags_give_one_line_and_exit_2(capsys, args, match):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert match in err
    assert "Traceback" not in err


@pytest.mark.parametrize(("text", "match"), [
    ('[plant]\nvariant = "consistent"\nlink_inertia = -0.023\n',
     "plant.link_inertia must be positive; got -0.023 kg·m²"),
    ('[plant]\nvariant = "consistent"\ninductance = 0.0\n', "plant.inductance must be positive"),
    ('[plant]\nvariant = "consistent"\nresistance = nan\n', "plant.resistance must be finite"),
    ('[plant\n', "must be valid TOML"),
])
def test_bad_config_gives_one_line_and_exit_2(tmp_path, capsys, text, match):
    assert main(_bad(tmp_path, text)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert match in err
    assert not (tmp_path / "out").exists()


def test_missing_field_is_named(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text('name = "x"\n[plant]\nvariant = "consistent"\n', encoding="utf-8")
    assert main(["simulate", "--config", str(p)]) == 2
    assert "disturbance must be given; it is missing" in capsys.readouterr().err


def test_diverging_run_exits_4_and_marks_the_summary(tmp_path, capsys):
    p = tmp_path / "div.toml"
    p.write_text('extends = "paper-ah"\n[simulation]\ndivergence_limit = 5.0\n', encoding="utf-8")
    out = tmp_path / "out"
    code = main(["simulate", "--config", str(p), *QUICK, "--no-plots", "--out", str(out)])
    assert code == 4
    err = capsys.readouterr().err
    assert "diverged at t =" in err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is True
    assert "diverged" in summary["error"]


def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.json"

    def interrupted_write():
        with atomic_path(target) as tmp:
            tmp.write_text("{ half a fi")
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        interrupted_write()
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []
    write_json(target, {"a": 1})
    assert json.loads(target.read_text()) == {"a": 1}


def test_atomic_outputs_get_the_usual_file_mode(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        path = write_json(tmp_path / "m.json", {"a": 1})
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644  # not mkstemp's private 0600


def test_no_fast_runs_the_python_loop_and_fast_the_compiled_one(tmp_path, monkeypatch):
    pytest.importorskip("numba", reason="the compiled path needs numba (twin[fast])")
    import twin.sim.fast
    import twin.sim.loop

    calls = {"python": 0}
    loop = twin.sim.loop.run_loop

    def counting_loop(*args, **kwargs):
        calls["python"] += 1
        return loop(*args, **kwargs)

    def no_compiled(*_args, **_kwargs):
        raise AssertionError("--no-fast must not run the compiled path")

    monkeypatch.setattr(twin.sim.loop, "run_loop", counting_loop)
    with monkeypatch.context() as m:
        m.setattr(twin.sim.fast, "run", no_compiled)
        assert main(["simulate", *QUICK, "--no-fast", "--no-plots", "--out",
                     str(tmp_path / "py")]) == 0
    assert calls["python"] == 1
    assert json.loads((tmp_path / "py" / "summary.json").read_text())["path"] == "python"
    assert main(["simulate", *QUICK, "--fast", "--no-plots", "--out", str(tmp_path / "c")]) == 0
    assert calls["python"] == 1  # the compiled run did not enter the Python loop
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["path"] == "compiled"
    assert summary["jit_s"] >= 0.0
