"""Anti-windup of the controller's integral (errata E25) and the printed configuration."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import pytest
from helpers import lqr_observer_gains, with_sim

from twin.cli.common import add_scenario_options, scenario_from_args
from twin.config import ControllerParams, ObserverParams, PlantParams, load_scenario
from twin.control.controller import DobcController, dobc_coefficients
from twin.control.reference import step_reference
from twin.errors import ConfigError
from twin.plant.model import make_plant
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate
from twin.studies.reproduce import RunSpec

X_FAR = [-30.0, 0.0, -30.0, 0.0, 0.0]  # 55 rad short of y_d: u far beyond the 1 V limit
T = 1e-3


def _controller(anti_windup, tracking_time=0.05):
    g = lqr_observer_gains(PlantParams(), load_scenario("paper-ah").disturbance)
    co = dobc_coefficients(make_plant(PlantParams()), g, ObserverParams(),
                           load_scenario("paper-ah").reference, T, anti_windup=anti_windup,
                           tracking_time=tracking_time)
    return g, DobcController(co, g.design_model.order,
                             reference_samples=step_reference(25.0, T))


def test_conditional_integration_skips_increments_that_push_a_clipped_command():
    g, none = _controller("none")
    _, cond = _controller("conditional")
    u = [none.sample(X_FAR) for _ in range(50)]
    for _ in range(50):
        cond.sample(X_FAR)
    assert min(u) > 1.0  # saturated throughout
    assert g.K[5] < 0.0  # so K_I ∫e pushes u further up while e < 0
    assert none.integral == pytest.approx(49 * T * (X_FAR[0] - 25.0), rel=1e-12)
    assert cond.integral == 0.0  # every increment would have pushed the command further


def test_back_calculation_bleeds_the_excess_into_the_integral():
    g, bc = _controller("back-calculation", tracking_time=0.1)
    u0 = bc.sample(X_FAR)
    bc.sample(X_FAR)
    excess = 1.0 - u0  # σ̂2 = 0 at the first sample: sat(u0) - u0 with u0 > 1 V
    inc = T * (X_FAR[0] - 25.0)
    want = inc + T * excess / (g.K[5] * 0.1)
    assert bc.integral == pytest.approx(want, rel=1e-12)
    # the bled part K_I (∫ - increment) has the sign of the excess: it pulls the command back
    assert excess < 0.0
    assert g.K[5] * (bc.integral - inc) < 0.0


def test_unknown_anti_windup_is_one_clear_error():
    with pytest.raises(ConfigError, match=r"controller\.anti_windup must be one of"):
        _controller("clamp")
    with pytest.raises(ConfigError, match="anti_windup"):
        ControllerParams(anti_windup="clamp")


@pytest.fixture(scope="module")
def ramp_ah():
    s = load_scenario("paper-ah")
    return with_sim(dataclasses.replace(s, reference=dataclasses.replace(s.reference,
                                                                         kind="ramp")),
                    duration=30.0)


def test_conditional_integration_removes_the_windup_of_the_ramp(ramp_ah):
    runs = {}
    for aw in ("none", "conditional"):
        s = dataclasses.replace(ramp_ah, controller=dataclasses.replace(ramp_ah.controller,
                                                                        anti_windup=aw))
        runs[aw] = summarize(simulate(s))
    # measured 19.3 rad·s without and 0.59 rad·s with it (docs/planning.md): a factor 10
    # between the bounds is what the claim needs, with room for the engine or grid
    assert runs["none"]["max_abs_integral"] > 10.0
    assert runs["conditional"]["max_abs_integral"] < 1.0
    assert runs["conditional"]["overshoot"] < runs["none"]["overshoot"]


@pytest.mark.parametrize("aw", ["conditional", "back-calculation"])
def test_anti_windup_runs_identically_on_both_loops(ramp_ah, aw):
    pytest.importorskip("numba", reason="the compiled path needs numba (twin[fast])")
    s = dataclasses.replace(with_sim(ramp_ah, duration=1.5), controller=dataclasses.replace(
        ramp_ah.controller, anti_windup=aw))
    py = simulate(s, fast=False)
    fa = simulate(s, fast=True)
    assert fa.extras["path"] == "compiled"
    # same IEEE operations in the same order (tests/test_fast.py): bit for bit
    assert np.array_equal(fa.x, py.x)
    assert np.array_equal(fa.integral, py.integral)
    none = simulate(dataclasses.replace(s, controller=dataclasses.replace(
        s.controller, anti_windup="none")), fast=False)
    assert np.max(np.abs(none.integral - py.integral)) > 1e-3  # negative control: it acts


def test_cli_printed_flags_give_the_reproduction_reports_printed_run():
    p = argparse.ArgumentParser()
    add_scenario_options(p)
    args = p.parse_args(["--scenario", "paper-ah", "--plant", "paper", "--reference", "step",
                         "--observer", "printed", "--gains", "paper", "--duration", "2"])
    cli = scenario_from_args(args)
    spec = RunSpec(key="ah-printed-paper-gravity", case="ah", plant="paper", gravity=True,
                   gains="paper-ah", engine="reference", duration=2.0, printed_form=True)
    printed = spec.scenario()
    a, b = simulate(cli, fast=False), simulate(printed, fast=False)
    assert a.gains.name == b.gains.name
    for name, x in a.arrays().items():
        assert np.array_equal(x, b.arrays()[name]), name  # bit for bit
    assert cli.controller.anti_windup == "none"
    assert cli.reference.kind == "step"
