"""The shipped fair tuning of the baselines (scripts/tune_baselines.py, docs/baselines.md)."""

from __future__ import annotations

import math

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


def test_the_fair_tuning_is_robust_and_inside_its_brackets():
    """The objective is the worst IAE over the sensitivity campaign's 13 plants, each run a
    campaign success, and no optimum sits on the edge of its search bracket (the
    nominal-only objective of before put all three there)."""
    t = fair_tuning()
    assert t["plants"][0] == "nominal"
    assert len(t["plants"]) == 13  # nominal + 6 parameters x (-20 %, +20 %)
    knob = {"pid": "crossover", "adrc": "control_bandwidth", "lqr": "R"}
    for name, key in knob.items():
        e = t[name]
        lo, hi = e["bracket"]
        assert not e["on_bracket_edge"], name
        # strictly inside: more than 2 % of the log-bracket from either edge (the script's
        # definition of the edge)
        span = math.log10(hi) - math.log10(lo)
        assert math.log10(lo) + 0.02 * span < math.log10(e[key]) < math.log10(hi) - 0.02 * span
        # the worst plant is never better than the nominal one
        assert e["iae"] >= e["nominal_iae"], name
        # the tuned knob is a campaign success on all 13 plants (tail and |x2|)
        assert e["failed_plants"] == 0, name
        assert e["worst_plant"] in t["plants"], name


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
