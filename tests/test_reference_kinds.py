"""Reference kinds sine, trajectory (CSV) and multi_step; the model feedforward; sine metrics.

Claims: each kind samples the r, ṙ, r̈ it promises at the control ticks; the trajectory
loader refuses bad files (time, finiteness, |ṙ| > x_2d) with one line naming column and row;
the model feedforward is the plant's equilibrium at rest (the reference engine settles on it)
and removes most of the sine's tracking lag; sine and CSV references run on both engines and
the compiled path equals the Python loop.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twin.config import NoDisturbanceParams, PlantParams, ReferenceParams, load_scenario
from twin.config.loading import _Table, read_table
from twin.control.reference import sample_reference
from twin.control.reference_kinds import model_feedforward
from twin.errors import ConfigError, ParameterError
from twin.plant.engines.reference import ReferenceEngine
from twin.plant.model import make_plant
from twin.sim import fast
from twin.sim.metrics import sine_response
from twin.sim.simulate import simulate

needs_numba = pytest.mark.skipif(not fast.numba_available(), reason="numba not installed")
#: The cross-check's acceptance on positions (twin.studies.crosscheck.POSITION_TOLERANCE).
POSITION_TOLERANCE = 1e-3


def _sample(ref: ReferenceParams, n: int = 2001, period: float = 1e-3, x0=0.0):
    return sample_reference(ref, x0=(x0, 0.0, x0, 0.0, 0.0), period=period, n_samples=n,
                            plant=make_plant(PlantParams()))


def _scenario(ref: ReferenceParams, duration: float, engine: str = "reference"):
    base = load_scenario("paper-ah")
    return dataclasses.replace(
        base, disturbance=NoDisturbanceParams(), reference=ref,
        controller=dataclasses.replace(base.controller, gains="default-ah"),
        simulation=dataclasses.replace(base.simulation, duration=duration, engine=engine))


def _sine(**kw) -> ReferenceParams:
    base = load_scenario("paper-ah").reference
    return dataclasses.replace(base, **{"kind": "sine", "amplitude": 0.5,
                                        "frequency_hz": 0.5 / (2 * math.pi), **kw})


# ----------------------------------------------------------------------------------------
# sampling
# ----------------------------------------------------------------------------------------
def test_sine_is_the_ramp_plus_the_sine_with_analytic_derivatives():
    ref = ReferenceParams(kind="sine", y_d=2.0, ramp_rate=1.0, amplitude=0.3, frequency_hz=0.2,
                          offset=0.5)
    s = _sample(ref, n=6001)
    t = np.arange(6001) * 1e-3
    w = 2 * math.pi * 0.2
    centre = np.minimum(t * 1.0, 2.5)  # the ramp from 0 to y_d + offset at 1 rad/s
    # 1e-12: the same few operations in a different order
    assert np.allclose(s.r, centre + 0.3 * np.sin(w * t), rtol=0, atol=1e-12)
    moving = t < 2.5 - 1e-9
    expected_dot = np.where(moving, 1.0, 0.0) + 0.3 * w * np.cos(w * t)
    assert np.allclose(s.r_dot[1:-1], expected_dot[1:-1], rtol=0, atol=1e-12)
    assert np.allclose(s.r_ddot, -0.3 * w * w * np.sin(w * t), rtol=0, atol=1e-12)
    # without feedforward the feedback tracks [r, 0, r, 0, 0] like the ramp
    assert np.array_equal(s.state[:, 2], s.r)
    assert not s.feedforward.any()


def test_sine_faster_than_the_velocity_bound_is_refused():
    with pytest.raises(ParameterError, match=r"reference.amplitude·2π·frequency_hz \+ "
                                             r"ramp_rate must be <= reference.x2d .* got "
                                             r"32.4159 > 30 rad/s"):
        ReferenceParams(kind="sine", amplitude=5.0, frequency_hz=1.0, ramp_rate=1.0)


def test_multi_step_jump_holds_each_set_point_from_its_time():
    ref = ReferenceParams(kind="multi_step", y_d=1.0, ramp_rate=1.0, set_points=(3.0, -1.0),
                          step_times=(2.0, 4.0), step_transition="jump")
    s = _sample(ref, n=8001)
    t = np.arange(s.n_samples) * 1e-3
    assert s.r[np.searchsorted(t, 0.5)] == pytest.approx(0.5, abs=1e-12)  # still the ramp
    assert np.all(s.r[(t >= 2.0) & (t < 4.0)] == 3.0)
    assert np.all(s.r[t >= 4.0] == -1.0)
    assert s.r[-1] == -1.0
    assert not s.r_dot[t >= 2.0].any()


def test_multi_step_ramp_moves_to_each_set_point_at_the_ramp_rate():
    # steps at 2 s (to 3, reached at 4 s), 4.5 s (to -1) and 6 s (to 0.5, taken over
    # mid-move from r = 1.5 at 6 s, reached at 7 s)
    ref = ReferenceParams(kind="multi_step", y_d=1.0, ramp_rate=1.0,
                          set_points=(3.0, -1.0, 0.5), step_times=(2.0, 4.5, 6.0))
    assert ref.step_transition == "ramp"  # the default
    s = _sample(ref, n=12001)
    t = np.arange(s.n_samples) * 1e-3
    expected = np.interp(t, [0.0, 1.0, 2.0, 4.0, 4.5, 6.0, 7.0, 12.0],
                         [0.0, 1.0, 1.0, 3.0, 3.0, 1.5, 0.5, 0.5])
    # 1e-12: rate·(j·T) and the interpolation round differently
    assert np.allclose(s.r, expected, rtol=0, atol=1e-12)
    moving_up = (t >= 2.0) & (t < 4.0 - 1e-9)
    moving_down = (t >= 4.5) & (t < 7.0 - 1e-9)
    assert np.all(s.r_dot[moving_up] == 1.0)
    assert np.all(s.r_dot[moving_down] == -1.0)
    assert not s.r_dot[(t >= 7.0) | ((t >= 4.0) & (t < 4.5)) | ((t >= 1.0) & (t < 2.0))].any()
    assert not s.r_ddot.any()
    assert abs(np.diff(s.r)).max() <= 1e-3 + 1e-12  # no jump: at most rate·T a sample
    # ramp_rate 0: the ramp to y_d is the step, and so is every set-point change
    flat = _sample(dataclasses.replace(ref, ramp_rate=0.0), n=12001)
    jump = _sample(dataclasses.replace(ref, ramp_rate=0.0, step_transition="jump"), n=12001)
    assert np.array_equal(flat.r, jump.r)


@pytest.mark.parametrize(("kw", "message"), [
    ({"set_points": (1.0,), "step_times": ()}, r"same length >= 1 for multi_step; got 1 and 0"),
    ({"set_points": (1.0, 2.0), "step_times": (2.0, 1.0)},
     r"step_times must be >= 0 and strictly increasing; got entry 2 = 1.0 after 2.0"),
])
def test_multi_step_refusals(kw, message):
    with pytest.raises(ParameterError, match=message):
        ReferenceParams(kind="multi_step", **kw)


def _read(tmp_path, text: str, **keys) -> ReferenceParams:
    (tmp_path / "traj.csv").write_text(text, encoding="utf-8")
    table = {"y_d": 1.0, "x2d": 30.0, "ramp_rate": 1.0, "kind": "trajectory",
             "path": "traj.csv", **keys}
    return read_table(ReferenceParams, _Table(table, "reference", str(tmp_path / "s.toml")))


def test_trajectory_is_interpolated_and_derived(tmp_path):
    ref = _read(tmp_path, "t,r\n0,0\n1,1\n2,1\n")
    assert ref.trajectory_r == (0.0, 1.0, 1.0)
    assert ref.trajectory_r_dot == ()
    s = _sample(ref, n=5001)
    t = np.arange(s.n_samples) * 1e-3
    assert s.n_samples == 2001  # up to the file's last time; held afterwards
    assert s.r[500] == pytest.approx(0.5, abs=1e-12)
    # ṙ is the gradient of the samples (1, 0.5, 0) interpolated, 0 from the last time on
    assert s.r_dot[250] == pytest.approx(np.interp(0.25, [0, 1, 2], [1.0, 0.5, 0.0]))
    assert s.r_dot[-1] == 0.0
    assert s.r_ddot[-1] == 0.0
    assert t[-1] == pytest.approx(2.0)


def test_trajectory_derivatives_from_the_file_are_used(tmp_path):
    ref = _read(tmp_path, "t,r,r_dot,r_ddot\n0,0,0,2\n1,1,2,2\n")
    s = _sample(ref)
    assert s.r_dot[500] == pytest.approx(1.0)
    assert s.r_ddot[500] == pytest.approx(2.0)


@pytest.mark.parametrize(("text", "message"), [
    ("t,r\n0,0\n2,1\n1,2\n", r"column 't' row 3 must be later than row 2 \(non-monotonic "
                             r"time\); got 1.0 after 2.0 \[s\]"),
    ("t,r\n0,0\n1,inf\n", r"column 'r' row 2 must be finite; got inf \[rad\]"),
    ("t,r,r_dot\n0,0,0\n1,1,31\n", r"column 'r_dot' row 2 must be within ±reference.x2d = 30 "
                                   r"rad/s \(the velocity bound\); got 31 \[rad/s\]"),
    ("t,r\n0,0\n0.1,5\n", r"column 'r' row 2 \(its slope from the row before\) must be "
                          r"within ±reference.x2d = 30 rad/s .* got 50 \[rad/s\]"),
    ("t,angle\n0,0\n", r"column 'angle' must be one of t, r, r_dot, r_ddot; it is not"),
])
def test_trajectory_refusals_name_column_row_and_rule(tmp_path, text, message):
    with pytest.raises((ConfigError, ParameterError), match=message):
        _read(tmp_path, text)


def test_trajectory_needs_a_path(tmp_path):
    with pytest.raises(ConfigError, match=r"reference.path must name the trajectory CSV"):
        read_table(ReferenceParams, _Table({"y_d": 1.0, "x2d": 30.0, "ramp_rate": 1.0,
                                            "kind": "trajectory"}, "reference", "<test>"))


# ----------------------------------------------------------------------------------------
# feedforward
# ----------------------------------------------------------------------------------------
def test_model_feedforward_at_rest_is_the_equilibrium_the_plant_settles_on():
    p = PlantParams()
    plant = make_plant(p)
    r = np.array([0.6])
    state, v = model_feedforward(plant, r, np.zeros(1), np.zeros(1))
    engine = ReferenceEngine(plant, 1e-3)
    engine.reset([0.0] * 5)
    for _ in range(80_000):  # 80 s: > 60 time constants of the slowest (link) mode
        engine.step(float(v[0]))
    x = engine.state()
    # 1e-6: the exact-ZOH engine's fixed point, the transient decayed far below it
    assert np.allclose(x, state[0], rtol=0, atol=1e-6)


def test_model_feedforward_is_refused_on_the_paper_plant():
    with pytest.raises(ConfigError, match="feedforward model must be given a physical plant"):
        model_feedforward(make_plant(PlantParams.paper()), np.zeros(1), np.zeros(1),
                          np.zeros(1))


@needs_numba
def test_sine_tracking_lag_and_what_the_feedforward_removes():
    """r = ramp + 0.5 sin(0.5 t): a bounded tail error without feedforward, much less with."""
    out = {}
    for ff in ("none", "model"):
        tr = simulate(_scenario(_sine(feedforward=ff), 60.0), fast=True)
        tail = tr.t >= 48.0
        out[ff] = float(np.max(np.abs(tr.y[tail] - tr.reference[tail])))
        resp = sine_response(tr.t, tr.y, tr.reference, 0.5 / (2 * math.pi))
        out[ff + "_lag"] = resp["phase_lag"]
    assert out["none"] > 0.01 * 25.0 / 4  # not within a quarter of the 1 % band: a real lag
    assert out["model"] < out["none"] / 5
    assert abs(out["model_lag"]) < out["none_lag"] / 5


# ----------------------------------------------------------------------------------------
# end to end on both engines
# ----------------------------------------------------------------------------------------
@needs_numba
@pytest.mark.mujoco
@pytest.mark.parametrize("kind", ["sine", "trajectory"])
def test_sine_and_csv_trajectory_run_on_both_engines(tmp_path, kind):
    pytest.importorskip("mujoco")
    if kind == "sine":
        ref = _sine(feedforward="model")
    else:
        t = np.linspace(0.0, 8.0, 81)
        rows = "\n".join(f"{float(a)!r},{2.0 + 0.5 * math.sin(a)!r}" for a in t)
        ref = dataclasses.replace(_read(tmp_path, "t,r\n" + rows + "\n"), y_d=2.5,
                                  feedforward="model")
    runs = {e: simulate(dataclasses.replace(_scenario(ref, 8.0, e), simulation=dataclasses
                                            .replace(_scenario(ref, 8.0, e).simulation,
                                                     x0=(2.0, 0.0, 2.0, 0.0, 0.0))),
                        fast=True) for e in ("reference", "mujoco")}
    a, b = runs["reference"], runs["mujoco"]
    assert b.extras["path"] == "compiled"
    assert np.max(np.abs(a.x[:, 0] - b.x[:, 0])) <= POSITION_TOLERANCE
    assert np.array_equal(a.reference, b.reference)  # the same sampled reference
    assert np.ptp(a.reference) > 0.5  # it moved


@needs_numba
def test_compiled_path_matches_python_on_a_sine_reference():
    s = _scenario(_sine(feedforward="model"), 1.0)
    assert np.array_equal(simulate(s, fast=False).x, simulate(s, fast=True).x)


# ----------------------------------------------------------------------------------------
# metrics and run ids
# ----------------------------------------------------------------------------------------
def test_sine_response_reads_amplitude_ratio_and_phase_lag():
    t = np.linspace(0.0, 50.0, 50_001)
    w = 2 * math.pi * 0.3
    r = 1.0 + 0.1 * t + 2.0 * np.sin(w * t)
    y = 1.0 + 0.1 * t + 1.6 * np.sin(w * t - 0.4)
    got = sine_response(t, y, r, 0.3)
    # 1e-9: an exact least-squares fit of signals in the fitted basis
    assert got["amplitude_ratio"] == pytest.approx(0.8, abs=1e-9)
    assert got["phase_lag"] == pytest.approx(0.4, abs=1e-9)


def test_run_id_defaults_match_the_reference_defaults():
    from twin.studies.campaign.expansion import _REFERENCE_OPTION_DEFAULTS, _canonical

    record = _canonical(ReferenceParams())
    for name, default in _REFERENCE_OPTION_DEFAULTS.items():
        assert record[name] == default, name


@pytest.mark.parametrize("controller", ["dobc", "k-only", "lqr", "pid", "adrc"])
def test_every_controller_tracks_the_moving_reference(controller):
    """Each baseline follows the sine it is given (r in the Trajectory is the sine's)."""
    from twin.control.baselines import make_controller
    from twin.control.gains import resolve_gains

    s = _scenario(_sine(), 2.0)
    gains = resolve_gains("default-ah", "ah")
    tr = simulate(s, gains=gains, controller=make_controller(controller, s, gains),
                  fast=False)
    expected = sample_reference(s.reference, x0=s.simulation.x0, period=1e-4,
                                n_samples=20_001, plant=make_plant(s.plant)).r
    assert np.array_equal(tr.reference, expected[::10])  # recorded every 10 control samples
