"""The run verdict: PASS/FAIL against the scenario's own limits, the hint, --check exit 5."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from twin.cli import main
from twin.config import load_scenario
from twin.sim.simulate import simulate
from twin.sim.verdict import TRACKING_BAND, run_verdict


@pytest.fixture(scope="module")
def base_traj():
    """A real 0.2 s record whose arrays the tests replace with made-up motions."""
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=0.2))
    return simulate(s, fast=False)


def _made_up(traj, y, x2, r=None):
    """``traj`` with link angle ``y``, link speed ``x2`` and reference ``r`` (default y_d)."""
    x = traj.x.copy()
    x[:, 0], x[:, 1] = y, x2
    y_d = traj.y_d
    return dataclasses.replace(traj, x=x, reference=y_d.copy() if r is None else r)


def test_a_run_settled_inside_the_band_within_x2d_passes(base_traj):
    y_d = base_traj.y_d
    t = base_traj.t
    y = y_d + (2.0 - y_d) * np.exp(-t / 0.01)  # settles in a few 10 ms, long before the tail
    v = run_verdict(_made_up(base_traj, y, np.full(t.size, 29.9)))
    assert v.passed, v.lines()
    assert v.hint is None
    assert [c.name for c in v.checks] == ["tracking", "velocity", "settled"]


def test_each_limit_fails_on_its_own(base_traj):
    t, y_d = base_traj.t, base_traj.y_d
    settled = y_d + (2.0 - y_d) * np.exp(-t / 0.01)
    # x2 above x_2d = 30 rad/s once: only the velocity check fails
    x2 = np.zeros(t.size)
    x2[5] = 30.01
    v = run_verdict(_made_up(base_traj, settled, x2))
    assert not v.passed
    assert {c.name: c.passed for c in v.checks} == {"tracking": True, "velocity": False,
                                                    "settled": True}
    # an offset of 1.5 % of y_d in the tail: tracking fails (> 1 %), settled holds (< 2 %)
    offset = settled + 0.015 * np.abs(y_d) * (t > 0.1)
    v = run_verdict(_made_up(base_traj, offset, np.zeros(t.size)))
    assert {c.name: c.passed for c in v.checks} == {"tracking": False, "velocity": True,
                                                    "settled": True}
    tracking = v.checks[0]
    assert tracking.limit == pytest.approx(TRACKING_BAND * abs(y_d[0]))
    assert tracking.unit == "rad"


def test_a_run_ending_on_its_ramp_fails_with_a_hint(base_traj):
    t = base_traj.t
    r = 2.0 + 1.0 * t  # the 1 rad/s ramp of paper-ah, far from y_d = 25 rad at 0.2 s
    v = run_verdict(_made_up(base_traj, r, np.ones(t.size), r=r))
    assert not v.passed
    assert v.hint is not None
    assert "before the reference reached y_d" in v.hint
    assert "--duration" in v.hint


def test_a_diverged_run_fails(base_traj):
    v = run_verdict(base_traj, diverged=True)
    assert not v.passed
    assert v.checks[0].name == "diverged"


@pytest.mark.parametrize("flags", [["--plant", "table1"], ["--plant", "paper", "--gains",
                                                             "paper"]])
def test_runs_that_break_the_papers_limits_fail_and_check_exits_5(tmp_path, capsys, flags):
    # --reference ramp, explicitly: the printed plants cannot hold the link at y_d with 1 V,
    # so the default's planned move is refused (exit 2, test_reference); the ramp runs them
    assert main(["simulate", *flags, "--reference", "ramp", "--no-plots", "--check",
                 "--out", str(tmp_path)]) == 5
    printed = capsys.readouterr().out
    assert "verdict: FAIL" in printed
    assert "rad/s > x_2d = 30 rad/s" in printed
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["verdict"]["result"] == "FAIL"
    assert not next(c for c in summary["verdict"]["checks"] if c["name"] == "velocity")["passed"]


def test_the_default_scenario_passes_and_a_short_run_gets_a_hint(tmp_path, capsys):
    assert main(["simulate", "--no-plots", "--check", "--quiet", "--out", str(tmp_path)]) == 0
    assert "verdict: PASS" in capsys.readouterr().out
    assert json.loads((tmp_path / "summary.json").read_text())["verdict"]["passed"] is True
    short = ["simulate", "--duration", "10", "--no-plots", "--quiet"]
    # (each run into a new folder: an explicit --out must be new or empty)
    assert main([*short, "--out", str(tmp_path / "short")]) == 0  # a FAIL without --check
    assert "verdict: FAIL" in capsys.readouterr().out              # is reported, not an exit
    assert main([*short, "--check", "--out", str(tmp_path / "checked")]) == 5
    printed = capsys.readouterr().out
    assert "hint: the run ended before the reference reached y_d" in printed


def test_summary_metrics_carry_units(tmp_path, capsys):
    assert main(["simulate", "--duration", "0.2", "--gains", "paper", "--no-plots",
                 "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    for line in ("final_abs_error", "max_abs_x2", "max_abs_u_applied", "iae"):
        row = next(r for r in printed.splitlines() if r.strip().startswith(line))
        assert row.split()[-1] in ("rad", "rad/s", "V", "rad·s"), row
