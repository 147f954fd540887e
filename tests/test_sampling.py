"""Sample-rate check: a pole too fast for the control period is named, with the period."""

from __future__ import annotations

import json

import numpy as np
import pytest

from twin.cli import main
from twin.config import load_scenario
from twin.control.integrity import load_checked_gains
from twin.control.sampling import POLE_PERIOD_LIMIT, sample_rate_findings


def _gains(name):
    s = load_scenario(name)
    return s, load_checked_gains("default", disturbance=s.disturbance.name, plant=s.plant,
                                 unverified=False)


@pytest.mark.parametrize("name", ["paper-ah", "paper-itw", "paper-wn"])
def test_shipped_gains_suit_the_shipped_period(name):
    s, gains = _gains(name)
    assert sample_rate_findings(gains, s.plant, s.simulation.control_period) == ()


def test_a_100hz_observer_period_is_named_with_its_pole():
    s, gains = _gains("paper-itw")
    found = {f.loop: f for f in sample_rate_findings(gains, s.plant, 0.01)}
    assert "observer" in found
    f = found["observer"]
    assert f.pole.real < 0
    assert f.product > POLE_PERIOD_LIMIT
    # the named pole is the fastest of the observer matrix M1 + L B* M2 (recomputed here)
    from twin.plant.model import extended_system, make_plant

    ext = extended_system(make_plant(s.plant))
    m = gains.design_model
    M = np.asarray(m.M1) + np.outer(gains.L_matrix @ ext.B, np.asarray(m.M2))
    assert abs(f.pole) == pytest.approx(np.abs(np.linalg.eigvals(M)).max(), rel=1e-12)
    assert f"{f.pole.real:.4g} rad/s" in f.message()
    assert "0.01 s" in f.message()
    # the suggested period is accepted
    longest = POLE_PERIOD_LIMIT / abs(f.pole)
    assert not any(g.loop == "observer"
                   for g in sample_rate_findings(gains, s.plant, 0.99 * longest))


ITW_100HZ = ["simulate", "--scenario", "paper-itw", "--dt", "0.01", "--control-period", "0.01",
             "--duration", "1", "--no-plots", "--quiet"]


def test_cli_warns_on_a_coarse_period_and_strict_refuses(tmp_path, capsys):
    assert main([*ITW_100HZ, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "twin: warning: observer pole -" in err
    assert "control period 0.01 s" in err
    # the warning is in the run's summary too, not only on a terminal that scrolled away
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    warned = [w for w in summary["sample_rate_warnings"] if w["loop"] == "observer"]
    assert warned
    assert warned[0]["pole_times_period"] > POLE_PERIOD_LIMIT
    assert warned[0]["period_s"] == 0.01
    assert warned[0]["message"] in err
    assert main([*ITW_100HZ, "--strict", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "simulation.control_period must suit" in err
    assert not (tmp_path / "b").exists()  # refused before any folder is made


def test_a_run_at_the_shipped_period_records_no_sample_rate_warning(tmp_path):
    args = ["simulate", "--scenario", "paper-itw", "--duration", "0.2", "--no-plots", "--quiet",
            "--out", str(tmp_path / "a")]
    assert main(args) == 0
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["sample_rate_warnings"] == []
