"""The shipped fair tuning of the baselines (scripts/tune_baselines.py, docs/baselines.md)."""

from __future__ import annotations

import pytest

from twin.config import load_scenario
from twin.control.baselines import (
    ADRC_CONTROL_BANDWIDTH,
    LQR_R,
    PID_CROSSOVER,
    PidController,
    fair_tuning,
    make_controller,
)
from twin.control.gains import paper_gains
from twin.errors import ConfigError


def test_the_fair_tuning_is_shipped_and_beats_the_rule_of_thumb():
    t = fair_tuning()
    for name in ("pid", "adrc", "lqr"):
        assert name in t, name
        # the search includes the bracket the rule lies in, so the optimum cannot be worse
        assert t[name]["iae"] <= t[name]["rule_iae"], name
    assert t["adrc"]["observer_bandwidth"] == pytest.approx(4.0 * t["adrc"]["control_bandwidth"])
    assert "IAE of y - r" in t["procedure"]


def test_make_controller_uses_the_fair_tuning_unless_asked_for_the_rule():
    s = load_scenario("paper-ah")
    g = paper_gains("ah")
    t = fair_tuning()
    fair = make_controller("pid", s, g)
    rule = make_controller("pid", s, g, tuning="rule")
    assert fair.kp == pytest.approx(PidController.tuned(s, t["pid"]["crossover"]).kp)
    assert rule.kp == pytest.approx(PidController.tuned(s, PID_CROSSOVER).kp)
    assert make_controller("adrc", s, g).wc == pytest.approx(t["adrc"]["control_bandwidth"])
    assert make_controller("adrc", s, g, tuning="rule").wc == ADRC_CONTROL_BANDWIDTH
    assert t["lqr"]["R"] != LQR_R
    with pytest.raises(ConfigError, match="tuning must be fair or rule"):
        make_controller("pid", s, g, tuning="best")
