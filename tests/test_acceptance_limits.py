"""Acceptance: the shipped scenarios respect the plant's limits (planned reference, E24).

The shipped defaults themselves (``load_scenario("paper-ah")`` etc.: reference.kind =
planned, controller.anti_windup = conditional), nothing selected by the test.
On the consistent plant with gravity, each default scenario (AH, ITW, WN) must, on both
engines: settle within 1.25x the minimum-time bound (settling_ratio <= 1.25), overshoot y_d
by at most 0.25 rad, stay within 0.5 rad of its reference after the first 2 s, keep
|x2| <= x_2d = 30 rad/s, and end within 1 % of y_d (max |e| over the last 20 %). These are
the targets of the design, not measured values; the measured margins are in
docs/planning.md (ratio 1.16, overshoot <= 0.003 rad, max |y - r| <= 0.016 rad).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twin.config import load_scenario
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate

#: The acceptance targets (module docstring).
MAX_SETTLING_RATIO = 1.25
MAX_OVERSHOOT = 0.25  # [rad]
MAX_ERROR_TO_REFERENCE = 0.5  # [rad] after the first 2 s
TAIL_BAND = 0.01  # fraction of y_d


def _run(case: str, engine: str):
    s = load_scenario(f"paper-{case}")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, engine=engine))
    return s, simulate(s)


@pytest.mark.parametrize("engine", [
    "reference", pytest.param("mujoco", marks=[pytest.mark.mujoco, pytest.mark.slow])])
@pytest.mark.parametrize("case", ["ah", "itw", "wn"])
def test_default_scenario_respects_its_limits(case, engine):
    pytest.importorskip("numba", reason="60 s runs need the compiled path (twin[fast])")
    s, traj = _run(case, engine)
    assert s.reference.kind == "planned"  # the shipped default, not selected here
    assert s.controller.anti_windup == "conditional"
    assert s.plant.gravity
    m = summarize(traj)
    assert m["min_time_bound"] is not None
    assert m["settling_ratio"] <= MAX_SETTLING_RATIO
    assert m["overshoot"] <= MAX_OVERSHOOT
    assert m["max_abs_error_to_reference"] <= MAX_ERROR_TO_REFERENCE
    assert m["max_abs_x2"] <= s.reference.x2d
    assert m["tail_max_abs_error"] <= TAIL_BAND * abs(s.reference.y_d)
    # no windup: the integral stays three orders of magnitude below the ramp's 19 rad·s
    # (measured 0.016-0.047 rad·s; 0.5 leaves room for either engine)
    assert m["max_abs_integral"] < 0.5


def test_the_ramp_of_before_misses_the_targets_the_plan_meets():
    # negative control of the acceptance test: the 1 rad/s ramp (the shipped reference
    # before the plan) fails the same criteria, so the test can fail
    pytest.importorskip("numba", reason="60 s runs need the compiled path (twin[fast])")
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, kind="ramp"))
    m = summarize(simulate(s))
    assert m["settling_ratio"] > MAX_SETTLING_RATIO
    assert m["max_abs_error_to_reference"] > MAX_ERROR_TO_REFERENCE


def test_planned_runs_identically_on_both_loops():
    pytest.importorskip("numba", reason="the compiled path needs numba (twin[fast])")
    s = load_scenario("paper-wn")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=1.0))
    py = simulate(s, fast=False)
    fa = simulate(s, fast=True)
    assert fa.extras["path"] == "compiled"
    assert np.array_equal(fa.x, py.x)  # same IEEE operations in the same order
    assert np.array_equal(fa.reference, py.reference)
    assert py.extras["reference"]["kind"] == "planned"
