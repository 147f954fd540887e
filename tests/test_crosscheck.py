"""The cross-check's verdicts (twin.studies.crosscheck) on constructed runs: no engine needed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twin.config import load_scenario
from twin.studies.crosscheck import (
    CLOSED_REFERENCE_KIND,
    CLOSED_TARGET_OFFSET,
    Run,
    _closed_scenario,
    _event_timing,
    event_aligned_max,
    saturation_switches,
)

#: Record samples of the constructed runs (1 ms each, like the default record period).
N = 600
#: Height of the current dip after leaving saturation, as in the default closed case. [A]
EDGE = 0.034
#: Its decay, 3 samples: narrower than the switch shifts below, so the plain max |difference|
#: is the full height whatever the shift (the situation of the default closed case).
WIDTH = 3.0


def edge(k_switch: int) -> np.ndarray:
    """i_q with a steep dip right after the saturation exit at sample ``k_switch``. [A]"""
    k = np.arange(N)
    return 0.05 - np.where(k >= k_switch, EDGE * np.exp(-(k - k_switch) / WIDTH), 0.0)


def exit_run(k_switch: int | None, engine: str, bump: float = 0.0) -> Run:
    """A run saturated (1 V) until ``k_switch``, then linear (0.95 V); None: never leaves."""
    k = np.arange(N)
    applied = np.where(k < (N if k_switch is None else k_switch), 1.0, 0.95)
    x = np.zeros((N, 5))
    x[:, 4] = edge(N if k_switch is None else k_switch)
    x[500, 4] += bump  # a difference far from the switch
    return Run(t=k * 1e-3, x=x, u=applied, applied=applied, engine=engine)


def test_saturation_switches_are_the_first_samples_of_the_new_state():
    assert saturation_switches(exit_run(300, "a"), 1.0).tolist() == [300]
    assert saturation_switches(exit_run(None, "a"), 1.0).size == 0


def test_event_aligned_max_forgives_a_shifted_edge_only_near_the_switches():
    a, b = edge(300), edge(280)
    events = np.array([300, 280])
    assert np.max(np.abs(b - a)) > 0.9 * EDGE  # the plain max sees the whole edge
    # a pure shift of 20 samples: what is left is the edges' difference at the first sample
    # outside the window, 21 samples after the later switch (41 after the earlier)
    tail = EDGE * (np.exp(-21 / WIDTH) - np.exp(-41 / WIDTH))
    assert event_aligned_max(a, b, events, 20) == pytest.approx(tail, rel=1e-9)
    assert event_aligned_max(a, b, events, 10) > 0.5 * EDGE  # a shift beyond the one allowed
    far = b.copy()
    far[500] += 0.01  # 200 samples from the switches: no shift allowed there
    assert event_aligned_max(a, far, events, 20) == pytest.approx(0.01, rel=1e-9)


def test_event_timing_accepts_a_switch_shift_that_halves_with_dt():
    verdict = _event_timing("i_q", 1e-3, (exit_run(300, "a"), exit_run(280, "b")),
                            (exit_run(300, "a"), exit_run(290, "b")), 1.0)
    assert verdict["pass"] is True
    assert verdict["event_shift_s"] == pytest.approx(0.020)
    assert verdict["event_shift_at_half_dt_s"] == pytest.approx(0.010)
    assert verdict["event_shift_ratio"] == pytest.approx(2.0)
    assert verdict["event_aligned_max"] < EDGE * np.exp(-20 / WIDTH)  # the tail, see above


def test_event_timing_rejects_a_shift_that_does_not_halve_with_dt():
    verdict = _event_timing("i_q", 1e-3, (exit_run(300, "a"), exit_run(280, "b")),
                            (exit_run(300, "a"), exit_run(281, "b")), 1.0)
    assert verdict["pass"] is False  # an O(1) timing difference: refinement would not help
    assert verdict["event_shift_ratio"] == pytest.approx(20 / 19)


def test_event_timing_rejects_a_difference_the_alignment_does_not_explain():
    verdict = _event_timing("i_q", 1e-3, (exit_run(300, "a"), exit_run(280, "b", bump=0.01)),
                            (exit_run(300, "a"), exit_run(290, "b")), 1.0)
    assert verdict["pass"] is False
    assert verdict["event_aligned_max"] == pytest.approx(0.01, rel=1e-9)


def test_event_timing_rejects_unmatched_switches_and_leaves_runs_without_switches_alone():
    verdict = _event_timing("i_q", 1e-3, (exit_run(300, "a"), exit_run(280, "b")),
                            (exit_run(300, "a"), exit_run(None, "b")), 1.0)
    assert verdict["pass"] is False
    assert "b 0x" in verdict["reason"]
    assert _event_timing("i_q", 1e-3, (exit_run(None, "a"), exit_run(None, "b")),
                         (exit_run(None, "a"), exit_run(None, "b")), 1.0) is None


@pytest.mark.parametrize("case", ["closed", "closed-regulation"])
def test_closed_cases_pin_their_reference_kind(case):
    base = load_scenario("paper-ah")
    other = dataclasses.replace(base, reference=dataclasses.replace(base.reference, kind="step"))
    s = _closed_scenario(other, case, 10.0)
    assert s.reference.kind == CLOSED_REFERENCE_KIND == "ramp"
    if case == "closed":
        assert s.reference.y_d == base.simulation.x0[0] + CLOSED_TARGET_OFFSET
    assert s.simulation.duration == 10.0
