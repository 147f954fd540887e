"""``twin limits``: the minimum-time bound of a scenario on the command line."""

from __future__ import annotations

import json

from twin.cli import main


def test_limits_prints_and_writes_the_bound_without_gravity(tmp_path, capsys):
    # --no-gravity keeps it to one bisection (a few solves on the 50 ms grid)
    assert main(["limits", "--scenario", "paper-ah", "--no-gravity", "--plan-dt", "0.05",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "min_time_bound = " in out
    data = json.loads((tmp_path / "limits.json").read_text())
    assert data["scenario"] == "paper-ah"
    assert data["with_gravity"] is None
    assert data["min_time_bound_gravity"] is False
    # the independently measured 15.3 s (10 ms, 20 ms grids; another formulation)
    # plus two 50 ms steps at most
    assert 15.25 <= data["min_time_bound"] <= 15.5
    assert data["without_gravity"]["verification_error"] < 1e-6  # exact ZOH, see test_planning
    assert f"{data['min_time_bound']:.2f} s" in out


def test_limits_bad_plan_dt_is_one_line_and_exit_2(capsys):
    assert main(["limits", "--plan-dt", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "twin limits: --plan-dt must be positive; got 0.0 s" in err


def test_limits_holding_voltage_beyond_the_limit_is_exit_2(capsys):
    # Table 1's link (M g l = 296 N·m) cannot be held at y_d = 25 rad (sin = -0.13) by
    # 1 V (the motor holds 0.81 N·m): a bad request, named before any solve
    assert main(["limits", "--plant", "table1", "--plan-dt", "0.05"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "v_max must be >= the voltage that holds the link at y_d = 25 rad" in err
