"""Figures: what each panel promises is on it (scales, limits, shading, thresholds)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twin.config import load_scenario
from twin.io import figures
from twin.sim.simulate import simulate
from twin.sim.verdict import TRACKING_BAND


@pytest.fixture(scope="module")
def traj():
    """3 s of paper-ah: saturated at first, then not (the shading has both states)."""
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, y_d=4.0),
                            simulation=dataclasses.replace(s.simulation, duration=8.0))
    return simulate(s, fast=False)


def _lines(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def test_the_figure_band_is_the_verdicts():
    assert figures.TRACKING_BAND == TRACKING_BAND


def test_output_shows_y_minus_r_and_abs_error_on_a_log_scale(traj):
    fig = figures.output_figure(traj)
    top, mid, bottom = fig.axes[:3]
    assert "y - r" in _lines(mid)
    assert np.allclose(_lines(mid)["y - r"].get_ydata(), traj.y - traj.reference)
    assert bottom.get_yscale() == "log"
    band = [v for k, v in _lines(bottom).items() if k.startswith("1 % of |y_d|")]
    assert band
    assert band[0].get_ydata()[0] == pytest.approx(0.01 * 4.0)
    # legends sit outside the axes (anchored right of them)
    assert top.get_legend().get_bbox_to_anchor().x0 > top.get_window_extent().x1 - 1


def test_input_draws_command_and_applied_against_the_limit_on_one_axis(traj):
    fig = figures.input_figure(traj)
    ax = fig.axes[0]
    lines = _lines(ax)
    assert "u (command)" in lines
    assert "sat(u + σ2) (applied)" in lines
    limits = [v for k, v in lines.items() if k.startswith("±u_max")]
    assert limits[0].get_ydata()[0] == traj.scenario.plant.voltage_limit
    assert any(c.get_label() == "input saturated" for c in ax.collections)  # shaded


def test_states_show_the_spring_deflection(traj):
    fig = figures.states_figure(traj)
    defl = _lines(fig.axes[2])["q - q_m"].get_ydata()
    assert np.allclose(defl, traj.x[:, 0] - traj.x[:, 2])


def test_titles_name_the_observer_variant(traj):
    for name, fig in figures.figure_set(traj).items():
        assert "observer saturation-aware" in fig._suptitle.get_text(), name


def test_weights_of_an_unexcited_law_are_not_drawn_as_data(traj):
    quiet = dataclasses.replace(traj, aleph_hat=np.full_like(traj.aleph_hat, 3e-21))
    ax = figures.weights_figure(quiet).axes[0]
    assert not ax.get_lines()
    assert "not excited" in ax.texts[0].get_text()
    ax = figures.weights_figure(traj).axes[0]  # the real run's weights move: drawn
    assert len(ax.get_lines()) == traj.aleph_hat.shape[1] ** 2


def _rows():
    rng = np.random.default_rng(1)
    return [{"controller": c, "status": "ok", "iae": 1.0 + rng.random(),
             "tail_max_abs_error": 10.0 ** rng.uniform(-5, 1), "max_abs_x2": 20 + rng.random(),
             "control_energy": 5.0, "saturated_fraction": 0.2,
             "sigma_est_rms_error": 0.01 * (1 + 0.1 * rng.random())}
            for c in ("dobc", "pid") for _ in range(10)]


def test_campaign_boxes_draw_thresholds_and_use_log_only_for_wide_ranges():
    fig = figures.campaign_box_figure(_rows(), controllers=("dobc", "pid"), title="t",
                                      thresholds={"tail_max_abs_error": 0.25,
                                                  "max_abs_x2": 30.0})
    by_label = {ax.get_ylabel(): ax for ax in fig.axes}
    tail = by_label["max |e| over the last 20 % [rad]"]
    assert tail.get_yscale() == "log"  # six decades
    assert any(line.get_label().startswith("success threshold") and line.get_ydata()[0] == 0.25
               for line in tail.get_lines())
    assert by_label["RMS(σ2 - σ̂2) [V]"].get_yscale() == "linear"  # within 10 %
    assert any(line.get_label().startswith("success threshold") and line.get_ydata()[0] == 30.0
               for line in by_label["max |x2| [rad/s]"].get_lines())


def test_the_heat_map_is_colour_blind_safe():
    fig = figures.success_grid_figure(["a", "b"], {"dobc": [(1, 2), (2, 2)]}, title="t")
    assert fig.axes[0].images[0].get_cmap().name == "cividis"


def test_difference_overlay_of_runs_that_agree_exactly_draws_without_a_warning(tmp_path):
    # an open-loop u difference is exactly 0 and every pair's tolerance is the same: the log
    # panel has one value only (matplotlib warns of singular limits; the suite makes it an error)
    t = np.linspace(0.0, 1.0, 11)
    series = {"b - a": (t, np.column_stack([np.zeros(11), np.linspace(1e-4, 1e-3, 11)])),
              "c - a": (t, np.column_stack([np.zeros(11), np.linspace(2e-4, 2e-3, 11)]))}
    tols = {"b - a": [0.01, 1e-3], "c - a": [0.01, 1e-3]}
    fig = figures.overlay_figure(series, labels=("u [V]", "q [rad]"), title="t",
                                 tolerances=tols)
    fig.savefig(tmp_path / "d.png", format="png", dpi=50)
    u_axis, q_axis = fig.axes[:2]
    assert u_axis.get_ylim() == pytest.approx((1e-3, 0.1))  # a decade either side of 0.01
    lo, hi = q_axis.get_ylim()
    assert lo <= 1e-4
    assert hi >= 2e-3
