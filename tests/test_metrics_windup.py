"""The windup and limit metrics of twin.sim.metrics.summarize, and the campaign's columns."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import with_sim

from twin.config import load_scenario
from twin.sim.metrics import REFERENCE_GRACE, summarize
from twin.sim.simulate import simulate
from twin.studies.campaign.spec import COLUMN_NAMES, METRICS


@pytest.fixture(scope="module")
def run():
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, kind="ramp"))
    return simulate(with_sim(s, duration=5.0), fast=False)


def test_windup_metrics_are_what_they_say(run):
    m = summarize(run)
    assert m["max_abs_u_command"] == float(np.max(np.abs(run.u)))
    assert m["max_abs_u_command"] > m["max_abs_u_applied"]  # the ramp's command is clipped
    assert m["max_abs_integral"] == float(np.max(np.abs(run.integral)))
    late = run.t >= REFERENCE_GRACE
    assert m["max_abs_error_to_reference"] == float(
        np.max(np.abs(run.y[late] - run.reference[late])))
    # the first 2 s are excluded: the start (5 rad of spring deflection) is further off
    assert float(np.max(np.abs(run.y - run.reference))) > m["max_abs_error_to_reference"]


def test_settling_ratio_divides_by_the_bound(run):
    # the shipped plan of this move carries the bound (17.5 s at 50 ms, with gravity)
    assert run.extras["reference"]["kind"] == "ramp"
    m = summarize(run)
    assert m["min_time_bound"] == pytest.approx(17.5, abs=0.05)  # one 50 ms planning step
    assert m["settling_time"] is None  # 5 s: not settled, so no ratio
    assert m["settling_ratio"] is None
    given = summarize(run, min_time_bound=2.0)
    assert given["min_time_bound"] == 2.0


def test_campaign_tables_carry_the_new_metrics():
    names = [n for n, _ in METRICS]
    for key in ("max_abs_u_command", "max_abs_integral", "max_abs_error_to_reference",
                "min_time_bound", "settling_ratio", "overshoot", "settling_time"):
        assert key in names
        assert key in COLUMN_NAMES
