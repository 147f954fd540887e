"""Rerun recordings: read back with Rerun's own reader, they hold exactly the trajectory.

Every check reads the ``.rrd`` with ``rerun.chunk.RrdReader`` (the catalog extra) or the
``rerun`` CLI that ships with rerun-sdk; none looks at our own bookkeeping.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import console_script, load_npz, with_sim

import twin
from twin.cli import main
from twin.config import load_scenario
from twin.errors import ConfigError, RecordingError, SimulationError
from twin.io.recording import (
    SIGNALS,
    RecordingTarget,
    default_blueprint,
    live_recording,
    save_trajectory,
)
from twin.io.sidecar import PROCESS_NAME, fork_unsafe_reason, sidecar_recording
from twin.sim.simulate import simulate

pytest.importorskip("rerun.chunk", reason="reading .rrd files needs rerun-sdk[catalog]")
from rerun.chunk import RrdReader
from rerun.error_utils import RerunWarning

RERUN_CLI = console_script("rerun")
needs_cli = pytest.mark.skipif(RERUN_CLI is None,
                               reason="the `rerun` CLI of rerun-sdk is neither beside the "
                                      "interpreter nor on PATH")

#: Short run: 0.5 s at the 1 ms record period = 501 samples; ~0.1 s to simulate.
DURATION = 0.5
QUICK = ["--gains", "paper", "--duration", "0.2", "--quiet", "--no-plots"]
REPO = Path(twin.__file__).resolve().parents[1]


def _scenario(duration: float = DURATION):
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, controller=dataclasses.replace(s.controller, gains="paper"))
    return with_sim(s, duration=duration)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A finished trajectory, its saved .rrd and the recording read back as one table."""
    traj = simulate(_scenario())
    path = save_trajectory(traj, tmp_path_factory.mktemp("rrd") / "run.rrd")
    return traj, path, _table(path)


def _table(path: Path):
    """The recording of ``path`` on the sim_time index, as pandas (Rerun's own reader)."""
    store = RrdReader(path).stream().collect()
    return store.reader(index="sim_time", contents="/**").to_pandas()


def _scalars(table, entity: str) -> np.ndarray:
    """The Scalars column of ``entity``, one row per logged sample (rows shaped (k,))."""
    col = table[f"/{entity}:Scalars:scalars"].dropna()
    return np.stack([np.asarray(v, dtype=float) for v in col])


def _flat(cell) -> np.ndarray:
    """One table cell (a batch of scalars or of vectors) as a flat float array."""
    return np.hstack([np.asarray(v, dtype=float).ravel() for v in cell])


def _ns(t: np.ndarray) -> np.ndarray:
    return np.rint(t * 1e9).astype(np.int64)


def _order_paths(traj) -> dict[str, np.ndarray]:
    """Expected observer / exogenous-model series: entity path -> values."""
    out = {}
    for i in range(traj.eps.shape[1]):
        out[f"disturbance/eps/{i + 1}"] = traj.eps[:, i]
    n = traj.eps_hat.shape[1]
    for i in range(n):
        out[f"observer/eps_hat/{i + 1}"] = traj.eps_hat[:, i]
        for j in range(n):
            out[f"observer/aleph_hat/{i + 1}_{j + 1}"] = traj.aleph_hat[:, i, j]
    return out


def _expected(traj) -> dict[str, np.ndarray]:
    arrays = traj.arrays()
    return {**{s.path: s.values(arrays) for s in SIGNALS}, **_order_paths(traj)}


# ----------------------------------------------------------------------------------------
# saved trajectory, read back
# ----------------------------------------------------------------------------------------
def test_every_signal_reads_back_sample_for_sample(run):
    traj, _, table = run
    n = traj.t.size
    expected = _expected(traj)
    # n_ε = 2 (AH model): 14 fixed signals + 2 ε + 2 ε̂ + 4 ℵ̂
    assert len(expected) == len(SIGNALS) + 8
    # Every sample sits on the sim_time grid, rounded to the nanosecond (the timeline's unit).
    assert len(table) == n
    np.testing.assert_array_equal(table["sim_time"].to_numpy().astype(np.int64), _ns(traj.t))
    for path, values in expected.items():
        got = _scalars(table, path)
        assert got.shape == (n, 1), path
        # Tolerance zero: Scalars are stored as float64, the dtype of the trajectory.
        np.testing.assert_array_equal(got[:, 0], values, err_msg=path)


def test_sim_time_is_the_nearest_nanosecond(run, tmp_path):
    traj, _, _ = run
    # The same samples shifted to start at t = 4.103 s = 41030·1e-4 s, where float
    # truncation of t·1e9 would give 4 102 999 999 ns.
    t = (41030 + 10 * np.arange(traj.t.size)) * 1e-4
    assert int(t[0] * 1e9) == 4_102_999_999  # the trap is real
    path = save_trajectory(dataclasses.replace(traj, t=t), tmp_path / "shifted.rrd")
    table = _table(path)
    rows = table["/link/q:Scalars:scalars"].notna().to_numpy()  # not the constraint bands
    np.testing.assert_array_equal(table["sim_time"][rows].to_numpy().astype(np.int64), _ns(t))


def test_link_and_rotor_boxes_turn_by_the_simulated_angles(run):
    traj, _, table = run
    for entity, angle in (("world/link", traj.x[:, 0]), ("world/motor/rotor", traj.x[:, 2])):
        quat = np.stack([np.asarray(v[0], dtype=float)
                         for v in table[f"/{entity}:Transform3D:quaternion"]])
        assert quat.shape == (traj.t.size, 4), entity
        # Rotation about the joint axis y only.
        np.testing.assert_array_equal(quat[:, [0, 2]], 0.0)
        got = 2.0 * np.arctan2(quat[:, 1], quat[:, 3])
        wrapped = np.angle(np.exp(1j * (got - angle)))
        # Quaternions are stored as float32: components carry ~6e-8 relative error, the
        # recovered angle (mod 2π) a few 1e-8 rad; 1e-6 rad leaves a margin of ten.
        assert np.max(np.abs(wrapped)) < 1e-6, entity
        # The angles really move (the check above is not about a constant).
        assert np.ptp(angle) > 1.0


def test_constraints_are_the_bounds_at_start_and_end(run):
    traj, _, table = run
    s = traj.scenario
    for entity, bound in (("constraints/x2d", s.reference.x2d),
                          ("constraints/voltage_limit", s.plant.voltage_limit)):
        col = table[f"/{entity}:Scalars:scalars"]
        rows = col.notna().to_numpy()
        np.testing.assert_array_equal(table["sim_time"][rows].to_numpy().astype(np.int64),
                                      _ns(np.array([0.0, s.simulation.duration])))
        np.testing.assert_array_equal(_scalars(table, entity), [[bound, -bound]] * 2)


def test_spring_colour_and_width_follow_the_twist_q_minus_q_m(run):
    traj, _, table = run
    p = traj.scenario.plant
    twist = traj.x[:, 0] - traj.x[:, 2]
    # Full colour and width where the spring carries the motor's stall torque l_p·ψ·u_max/R_s.
    full = p.pole_pairs * p.flux_linkage * p.voltage_limit / p.resistance / p.spring_stiffness
    level = np.clip(np.abs(twist) / full, 0.0, 1.0)
    assert level.max() == 1.0  # both ends of the scale occur (x0 twists the spring by 5 rad)
    assert level.min() < 0.5
    radii = np.stack([_flat(v) for v in table["/world/spring:LineStrips3D:radii"]])[:, 0]
    colours = np.array([_rgb(int(v[0])) for v in table["/world/spring:LineStrips3D:colors"]])
    assert radii.shape == colours.shape[:1] == (traj.t.size,)
    thin = 0.004 * 2.0 * p.link_com
    # three times as wide at full scale; float32 storage: 1e-6 relative
    np.testing.assert_allclose(radii, thin * (1.0 + 2.0 * level), rtol=1e-6)
    np.testing.assert_array_equal(colours[level == 1.0], [[214, 39, 40]] * int(np.sum(level == 1)))
    order = np.argsort(level)
    assert np.all(np.diff(colours[order, 1].astype(int)) <= 0)  # greener when relaxed
    assert np.ptp(colours[:, 1]) > 50


def test_gravity_arrow_points_down_and_says_when_gravity_is_off(run, tmp_path):
    traj, path, _ = run
    static = _static(path)
    (vector,) = static["/world/gravity:Arrows3D:vectors"][0]
    # h = -M g l sin(q) of (4) pulls the link towards q = 0, which the scene draws as -z.
    np.testing.assert_array_equal(np.sign(vector), [0.0, 0.0, -1.0])
    assert static["/world/gravity:Arrows3D:labels"][0][0] == "g = 9.8 m/s²"
    off = dataclasses.replace(traj, scenario=dataclasses.replace(
        traj.scenario, plant=dataclasses.replace(traj.scenario.plant, gravity=False)))
    labels = _static(save_trajectory(off, tmp_path / "off.rrd"))["/world/gravity:Arrows3D:labels"]
    assert labels[0][0] == "gravity off"


def test_target_marker_points_at_y_d_on_the_dial(run):
    traj, path, _ = run
    strip = _static(path)["/world/target:LineStrips3D:strips"][0][0]
    x, _, z = np.asarray(strip[-1], dtype=float)
    # The link's angle q is measured from -z, counter-clockwise seen from +y: (-sin q, ·, -cos q)
    angle = np.arctan2(-x, -z)
    y_d = traj.scenario.reference.y_d
    # float32 storage of the point: ~1e-7 rad
    assert abs(np.angle(np.exp(1j * (angle - y_d)))) < 1e-5


def test_series_names_and_geometry_are_static(run):
    traj, path, _ = run
    static = RrdReader(path).stream().collect().reader(index=None).to_pandas()
    assert len(static) == 1
    for sig in SIGNALS:
        assert list(static[f"/{sig.path}:SeriesLines:names"][0]) == [sig.name]
    for entity in _order_paths(traj):
        assert f"/{entity}:SeriesLines:names" in static.columns, entity
    for col in ("/world/link:Boxes3D:half_sizes", "/world/motor/rotor:Cylinders3D:radii",
                "/world/motor/rotor/mark:Boxes3D:half_sizes", "/world/spring:LineStrips3D:strips",
                "/world/gravity:Arrows3D:vectors", "/world/dial:LineStrips3D:strips",
                "/world/target:LineStrips3D:strips", "/world/motor:Transform3D:translation",
                "/run/description:TextDocument:text"):
        assert col in static.columns, col
    # No time series leaks into the static store.
    assert not any(c.endswith(":Scalars:scalars") for c in static.columns)


def test_recording_is_named_by_the_scenario(run):
    _, path, _ = run
    (entry,) = RrdReader(path).recordings()
    assert entry.application_id == "twin"
    assert entry.recording_id.startswith("paper-ah-")


@needs_cli
def test_rerun_rrd_verify_passes_and_catches_a_truncated_copy(run, tmp_path):
    _, path, _ = run
    ok = subprocess.run([RERUN_CLI, "rrd", "verify", str(path)], capture_output=True,
                        text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    # Negative control: the same bytes without their tail (footer) must fail verification.
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    bad = subprocess.run([RERUN_CLI, "rrd", "verify", str(cut)], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode != 0


# ----------------------------------------------------------------------------------------
# blueprint
# ----------------------------------------------------------------------------------------
def _blueprint(path: Path) -> dict[str, dict[str, list]]:
    """The embedded blueprint: entity path -> {"Archetype:field": last logged batch}."""
    reader = RrdReader(path)
    (entry,) = reader.blueprints()
    assert entry.application_id == "twin"
    # Arrow, not pandas: the time-axis ranges are a union type pandas cannot hold.
    table = reader.stream(store=entry).collect().reader(index="blueprint").to_arrow_table()
    out: dict[str, dict[str, list]] = {}
    for name in table.column_names:
        if ":" in name:
            entity, field = name.split(":", 1)
            values = [v for v in table.column(name).to_pylist() if v is not None]
            if values:
                out.setdefault(entity, {})[field] = values[-1]
    return out


def _views(bp) -> dict[str, dict]:
    """View entity -> kind, title, queries, legend (visible, corner) and eye (if any)."""
    out = {}
    for entity, fields in bp.items():
        if "ViewBlueprint:class_identifier" in fields:
            legend = bp.get(f"{entity}/PlotLegend", {})
            out[entity] = {
                "kind": fields["ViewBlueprint:class_identifier"][0],
                "title": fields["ViewBlueprint:display_name"][0],
                "queries": bp[f"{entity}/ViewContents"]["ViewContents:query"],
                "legend": (legend.get("PlotLegend:visible", [None])[0],
                           legend.get("PlotLegend:corner", [None])[0]),
                "eye": bp.get(f"{entity}/EyeControls3D"),
            }
    return out


def _matches(query: str, logged: set[str]) -> set[str]:
    if query.endswith("/**"):
        return {e for e in logged if e.startswith(query[:-2])}
    return {query} & logged


#: Colour words the panel titles use for the series colours of twin.io.recording.
_COLOUR_WORDS = {(31, 119, 180): "blue", (255, 127, 14): "orange", (44, 160, 44): "green",
                 (214, 39, 40): "red", (240, 228, 66): "yellow"}


def _rgb(packed: int) -> tuple[int, int, int]:
    """0xRRGGBBAA (Rerun's colour component) -> (r, g, b)."""
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def test_blueprint_builds_and_is_embedded_in_the_file(run):
    _, path, _ = run
    assert default_blueprint() is not None  # the generic layout (no scenario) builds too
    views = _views(_blueprint(path))
    kinds = sorted(v["kind"] for v in views.values())
    assert kinds == ["3D", *["TimeSeries"] * 11]


def test_blueprint_groups_are_labelled_tabs_without_empty_cells(run):
    _, path, _ = run
    bp = _blueprint(path)
    containers = {e: f for e, f in bp.items() if "ContainerBlueprint:container_kind" in f}
    tabs = [f["ContainerBlueprint:display_name"][0] for f in containers.values()
            if f["ContainerBlueprint:container_kind"][0] == 1]  # ContainerKind.Tabs
    for group in ("States", "Disturbance", "Input", "Output", "DNN weights"):
        assert any(t.startswith(f"{group} (Figs. ") for t in tabs), (group, tabs)
    for entity, fields in containers.items():
        # no grid (whose last row can have an empty cell) and no empty container
        assert fields["ContainerBlueprint:container_kind"][0] != 4, entity  # Grid
        assert fields.get("ContainerBlueprint:contents"), entity


def test_blueprint_puts_command_and_applied_input_and_output_and_references_together(run):
    _, path, _ = run
    panels = [set(v["queries"]) for v in _views(_blueprint(path)).values()]
    assert {"/input/u", "/input/applied", "/constraints/voltage_limit"} in panels
    assert {"/link/q", "/reference/r", "/reference/y_d"} in panels


def test_blueprint_views_show_every_logged_series_and_only_logged_ones(run):
    _, path, table = run
    logged = {c.split(":")[0] for c in table.columns if c.endswith(":Scalars:scalars")}
    queries = [q for v in _views(_blueprint(path)).values() for q in v["queries"]
               if q != "$origin/**"]
    for q in queries:
        assert _matches(q, logged), f"blueprint query {q!r} matches no logged entity"
    shown = set().union(*(_matches(q, logged) for q in queries))
    assert shown == logged


def test_hidden_legends_are_said_by_the_title(run):
    # A panel without a legend names its series' colours in its title (one series: none).
    _, path, table = run
    logged = {c.split(":")[0] for c in table.columns if c.endswith(":Scalars:scalars")}
    static = _static(path)
    n_checked = 0
    for view in _views(_blueprint(path)).values():
        if view["kind"] != "TimeSeries":
            continue
        visible, corner = view["legend"]
        assert visible is not None, view["title"]  # every panel chooses
        if visible:
            assert corner is not None, view["title"]
            continue
        entities = set().union(*(_matches(q, logged) for q in view["queries"]))
        colours = {_rgb(c) for e in entities
                   for c in static[f"{e}:SeriesLines:colors"][0]}
        if len(colours) > 1:
            n_checked += 1
            for colour in colours:
                assert f"({_COLOUR_WORDS[colour]})" in view["title"], (view["title"], colour)
    assert n_checked >= 5


def _relative_luminance(rgb) -> float:
    """WCAG 2 relative luminance of an sRGB colour, 0..1."""
    c = np.asarray(rgb, dtype=float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return float(lin @ [0.2126, 0.7152, 0.0722])


#: The viewer's dark background, measured in its screenshots.
DARK_BACKGROUND = (13, 13, 13)


def test_every_series_colour_stands_out_on_the_dark_theme(run):
    _, path, _ = run
    static = _static(path)
    background = _relative_luminance(DARK_BACKGROUND)
    series = [c.split(":")[0] for c in static.columns if c.endswith(":SeriesLines:colors")]
    assert "/reference/y_d" in series
    for entity in series:
        for packed in static[f"{entity}:SeriesLines:colors"][0]:
            contrast = (_relative_luminance(_rgb(packed)) + 0.05) / (background + 0.05)
            # 3:1 is WCAG's minimum for graphics against their background; the old y_d
            # colour (20, 20, 20) had 1.1:1.
            assert contrast >= 3.0, (entity, _rgb(packed), contrast)


def _font_safe(text: str) -> bool:
    """Only Latin, Latin-1, Greek, combining accents and a few symbols (± ² π...)."""
    return all(ord(ch) < 0x250 or 0x300 <= ord(ch) < 0x400 or ch in "–" for ch in text)


def test_titles_and_series_names_use_no_glyph_outside_the_viewer_font(run):
    # `rerun --headless` panics on ℵ (U+2135), which the old "DNN weight ℵ̂" title used.
    _, path, _ = run
    assert not _font_safe("DNN weight ℵ̂")  # the check catches the glyph that panicked
    texts = [v["title"] for v in _views(_blueprint(path)).values()]
    bp = _blueprint(path)
    texts += [f["ContainerBlueprint:display_name"][0] for f in bp.values()
              if "ContainerBlueprint:display_name" in f]
    static = _static(path)
    texts += [n for c in static.columns if c.endswith((":SeriesLines:names", ":labels"))
              for n in static[c][0]]
    assert len(texts) > 30
    for text in texts:
        assert _font_safe(text), text


def _scene_points(static) -> np.ndarray:
    """Every point of the static 3-D scene that must be in view, world frame (k, 3). [m]"""
    strips = static["/world/dial:LineStrips3D:strips"][0]
    labels = static["/world/dial/labels:Points3D:positions"][0]
    origin = np.asarray(static["/world/gravity:Arrows3D:origins"][0][0], dtype=float)
    vector = np.asarray(static["/world/gravity:Arrows3D:vectors"][0][0], dtype=float)
    rotor = np.asarray(static["/world/motor:Transform3D:translation"][0][0], dtype=float)
    return np.vstack([*(np.asarray(v, dtype=float) for strip in strips for v in strip),
                      *(np.asarray(v, dtype=float) for v in labels),
                      origin, origin + vector, rotor])


def test_camera_frames_the_whole_joint(run):
    traj, path, _ = run
    static = _static(path)
    (view,) = [v for v in _views(_blueprint(path)).values() if v["kind"] == "3D"]
    eye = np.asarray(view["eye"]["EyeControls3D:position"][0])
    target = np.asarray(view["eye"]["EyeControls3D:look_target"][0])
    np.testing.assert_array_equal(view["eye"]["EyeControls3D:eye_up"][0], [0.0, 0.0, 1.0])
    forward = (target - eye) / np.linalg.norm(target - eye)
    # The dial circle is the link's sweep plus 12 %: the whole joint at every angle.
    circle = np.asarray([np.asarray(v, dtype=float)
                         for v in static["/world/dial:LineStrips3D:strips"][0][0]])
    np.testing.assert_allclose(np.linalg.norm(circle[:, [0, 2]], axis=1),
                               1.12 * 2.0 * traj.scenario.plant.link_com,
                               rtol=1e-6)  # float32 storage
    points = _scene_points(static)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - eye
    depth = rel @ forward
    assert depth.min() > 0.0  # all in front of the camera
    horizontal, vertical = np.abs(rel @ right) / depth, np.abs(rel @ up) / depth
    # Rerun's 3-D camera has a vertical field of view of 55° (tan 27.5° = 0.52); the panel
    # is wider than tall, so the same bound is safe horizontally.
    half = np.tan(np.radians(27.5))
    assert max(horizontal.max(), vertical.max()) < half
    # ... and the scene is not a speck: it fills most of the view.
    assert vertical.max() > 0.6 * half


# ----------------------------------------------------------------------------------------
# live recording
# ----------------------------------------------------------------------------------------
def test_live_chunked_stream_equals_the_saved_trajectory(run, tmp_path):
    traj, _, saved = run
    live_path = tmp_path / "live.rrd"
    with live_recording(traj.scenario, RecordingTarget(mode="save", path=live_path)) as rec:
        # 97 does not divide 501: the last chunk is a remainder.
        live_traj = simulate(traj.scenario, on_chunk=rec, chunk_size=97)
        assert rec.n_sent == live_traj.t.size
    live = _table(live_path)
    assert list(live.columns) == list(saved.columns)
    for col in live.columns:
        if col.endswith((":Scalars:scalars", ":Transform3D:quaternion", ":LineStrips3D:colors",
                         ":LineStrips3D:radii")):
            a = np.stack([_flat(v) for v in live[col].dropna()])
            b = np.stack([_flat(v) for v in saved[col].dropna()])
            # Exact: the same deterministic run, stored with the same dtypes.
            np.testing.assert_array_equal(a, b, err_msg=col)
    np.testing.assert_array_equal(live["sim_time"], saved["sim_time"])


def test_exception_mid_run_leaves_no_file(tmp_path):
    path = tmp_path / "run.rrd"
    calls = []

    def record_until_failure():
        with live_recording(_scenario(), RecordingTarget(mode="save", path=path)) as rec:
            def on_chunk(arrays):
                rec(arrays)
                calls.append(len(arrays["t"]))
                if len(calls) == 2:
                    raise RuntimeError("injected failure after two chunks")

            simulate(_scenario(), on_chunk=on_chunk, chunk_size=100)

    with pytest.raises(RuntimeError, match="injected"):
        record_until_failure()
    assert calls == [100, 100]  # it did write before failing
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []  # the temporary file is gone too


def test_diverged_run_records_the_samples_before_divergence(tmp_path):
    # |q̇| swings past 20 rad/s ~84 ms into this run: a 20 limit stops it after two chunks.
    scenario = with_sim(_scenario(duration=5.0), divergence_limit=20.0)
    path = tmp_path / "run.rrd"
    with live_recording(scenario, RecordingTarget(mode="save", path=path)) as rec:
        with pytest.raises(SimulationError) as info:
            simulate(scenario, on_chunk=rec, chunk_size=40)
        partial = info.value.trajectory
        assert 0 < rec.n_sent < partial.t.size  # the tail was never streamed
        rec.send_rest(partial)
    np.testing.assert_array_equal(_scalars(_table(path), "link/q")[:, 0], partial.x[:, 0])


def test_recording_target_rejects_bad_values():
    with pytest.raises(ConfigError, match="rerun mode must be one of save, spawn, connect"):
        RecordingTarget(mode="off")
    with pytest.raises(ConfigError, match="rerun save needs a file path"):
        RecordingTarget(mode="save")
    with pytest.raises(ConfigError, match="rerun address must be a URL"):
        RecordingTarget(mode="connect", address="http://127.0.0.1:9876")


def test_importing_the_library_does_not_load_rerun():
    code = ("import sys, twin.sim.simulate, twin.io.recording, twin.cli; "
            "twin.cli.build_parser(); print('rerun' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=60, check=True)
    assert out.stdout.strip() == "False"


# ----------------------------------------------------------------------------------------
# recording process (twin.io.sidecar)
# ----------------------------------------------------------------------------------------
needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="finding the recording process needs Linux /proc")


def _static(path: Path):
    return RrdReader(path).stream().collect().reader(index=None).to_pandas()


def _layout(path: Path) -> list[tuple]:
    """The blueprint's views and containers without their random ids, sorted."""
    items: dict[str, list[tuple[str, str]]] = {}
    for entity, fields in _blueprint(path).items():
        kind, _, rest = entity.lstrip("/").partition("/")
        if kind not in ("view", "container"):
            continue
        uid, _, sub = rest.partition("/")
        for field, value in fields.items():
            # A container's contents name its children by id: keep only their number.
            shown = len(value) if field.endswith(":contents") else value
            items.setdefault(f"{kind}/{uid}", []).append((f"{sub}:{field}", str(shown)))
    return sorted(tuple(sorted(v)) for v in items.values())


def assert_same_recording(got: Path, expected: Path) -> None:
    """Same samples, static content and layout (recording ids and chunking may differ)."""
    a, b = _table(got), _table(expected)
    assert list(a.columns) == list(b.columns)
    np.testing.assert_array_equal(a["sim_time"], b["sim_time"])
    for col in a.columns:
        if col.endswith((":Scalars:scalars", ":Transform3D:quaternion", ":LineStrips3D:colors",
                         ":LineStrips3D:radii")):
            x = np.stack([_flat(v) for v in a[col].dropna()])
            y = np.stack([_flat(v) for v in b[col].dropna()])
            # Exact: the same deterministic samples, stored with the same dtypes.
            np.testing.assert_array_equal(x, y, err_msg=col)
    sa, sb = _static(got), _static(expected)
    assert list(sa.columns) == list(sb.columns)
    for col in sa.columns:
        assert str(sa[col].tolist()) == str(sb[col].tolist()), col
    assert _layout(got) == _layout(expected)


def test_sidecar_recording_equals_the_in_process_recording(run, tmp_path):
    traj, saved, _ = run
    path = tmp_path / "sidecar.rrd"
    with sidecar_recording(traj.scenario, RecordingTarget(mode="save", path=path)) as rec:
        # This test session has imported Rerun: fork would be unsafe, spawn is used.
        assert rec.start_method == "spawn"
        live_traj = simulate(traj.scenario, on_chunk=rec, chunk_size=97)
        assert rec.n_sent == live_traj.t.size
    assert_same_recording(path, saved)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left
    # Negative control: one sample one ulp off is a different recording.
    x = traj.x.copy()
    x[-1, 0] = np.nextafter(x[-1, 0], np.inf)
    other = save_trajectory(dataclasses.replace(traj, x=x), tmp_path / "other" / "run.rrd")
    with pytest.raises(AssertionError, match="link/q"):
        assert_same_recording(other, saved)
    with pytest.raises(ProcessLookupError):  # the recording process has exited (and is reaped)
        os.kill(rec.pid, 0)


#: Run in a fresh interpreter, like the CLI: the sidecar is forked (nothing unsafe loaded).
_FORKED_RUN = """
import dataclasses, sys
from pathlib import Path
from twin.config import load_scenario
from twin.io.recording import RecordingTarget
from twin.io.sidecar import fork_unsafe_reason, sidecar_recording
s = load_scenario("paper-ah")
s = dataclasses.replace(s, controller=dataclasses.replace(s.controller, gains="paper"))
s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration={duration}))
assert fork_unsafe_reason() is None, fork_unsafe_reason()
with sidecar_recording(s, RecordingTarget(mode="save", path=Path(sys.argv[1]))) as rec:
    from twin.sim.simulate import simulate
    simulate(s, on_chunk=rec, chunk_size=97)
print(rec.start_method, "rerun" in sys.modules)
"""


def test_forked_sidecar_recording_equals_the_in_process_recording(run, tmp_path):
    _, saved, _ = run
    path = tmp_path / "forked.rrd"
    out = subprocess.run([sys.executable, "-c", _FORKED_RUN.format(duration=DURATION),
                          str(path)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.returncode == 0, out.stderr
    # Forked, and the simulating process never imported Rerun.
    assert out.stdout.split() == ["fork", "False"]
    assert_same_recording(path, saved)


def test_fork_is_refused_where_it_is_unsafe(tmp_path):
    assert "rerun" in fork_unsafe_reason()  # this session imported Rerun (RrdReader)
    target = RecordingTarget(mode="save", path=tmp_path / "run.rrd")
    with pytest.raises(ConfigError, match="start_method fork must be safe in this process"), \
            sidecar_recording(_scenario(), target, start_method="fork"):
        pass
    with pytest.raises(ConfigError, match="start_method must be one of"), \
            sidecar_recording(_scenario(), target, start_method="thread"):
        pass
    assert list(tmp_path.iterdir()) == []


def test_sidecar_is_refused_in_a_daemonic_process(tmp_path, monkeypatch):
    import multiprocessing

    # A pool worker may not start children: a clear ConfigError instead of an assertion.
    monkeypatch.setattr(multiprocessing.current_process(), "daemon", True, raising=False)
    with pytest.raises(ConfigError, match="got a daemonic process"), \
            sidecar_recording(_scenario(), RecordingTarget(mode="save", path=tmp_path / "r.rrd")):
        pass
    assert list(tmp_path.iterdir()) == []


def test_sidecar_failure_is_one_error_and_leaves_no_file(tmp_path):
    path = tmp_path / "run.rrd"
    pids = []

    def send_a_bad_chunk():
        with sidecar_recording(_scenario(), RecordingTarget(mode="save", path=path)) as rec:
            pids.append(rec.pid)
            rec({"t": np.zeros(3)})

    # Injected failure inside the recording process: a chunk holding only its times (the
    # recorder first looks up the model orders, in "eps").
    with pytest.raises(RecordingError, match=r"recording process failed: KeyError: 'eps'") \
            as info:
        send_a_bad_chunk()
    assert "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ProcessLookupError):
        os.kill(pids[0], 0)


def test_interrupt_in_the_parent_aborts_the_sidecar(tmp_path):
    path = tmp_path / "run.rrd"
    calls = []

    def interrupt_after_two_chunks(arrays):
        rec(arrays)
        calls.append(len(arrays["t"]))
        if len(calls) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt), \
            sidecar_recording(_scenario(), RecordingTarget(mode="save", path=path)) as rec:
        simulate(_scenario(), on_chunk=interrupt_after_two_chunks, chunk_size=100)
    assert calls == [100, 100]
    assert list(tmp_path.iterdir()) == []  # neither run.rrd nor its temporary file
    with pytest.raises(ProcessLookupError):
        os.kill(rec.pid, 0)


def test_diverged_run_through_the_sidecar_keeps_the_samples_before_divergence(tmp_path):
    scenario = with_sim(_scenario(duration=5.0), divergence_limit=20.0)  # as the test above
    path = tmp_path / "run.rrd"
    with sidecar_recording(scenario, RecordingTarget(mode="save", path=path)) as rec:
        with pytest.raises(SimulationError) as info:
            simulate(scenario, on_chunk=rec, chunk_size=40)
        partial = info.value.trajectory
        assert 0 < rec.n_sent < partial.t.size
        rec.send_rest(partial)
    np.testing.assert_array_equal(_scalars(_table(path), "link/q")[:, 0], partial.x[:, 0])


# ----------------------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------------------
def test_cli_save_writes_a_complete_run_rrd(tmp_path):
    assert main(["simulate", *QUICK, "--rerun", "save", "--out", str(tmp_path)]) == 0
    data = load_npz(tmp_path / "trajectory.npz")
    table = _table(tmp_path / "run.rrd")
    np.testing.assert_array_equal(_scalars(table, "link/q")[:, 0], data["x"][:, 0])
    np.testing.assert_array_equal(_scalars(table, "input/applied")[:, 0], data["applied"])
    assert not list(tmp_path.glob(".*.part"))


def test_cli_diverged_run_exits_4_and_records_the_samples_before_divergence(tmp_path, capsys):
    config = tmp_path / "div.toml"
    config.write_text('extends = "paper-ah"\n[simulation]\ndivergence_limit = 20.0\n',
                      encoding="utf-8")
    out = tmp_path / "out"
    assert main(["simulate", "--config", str(config), *QUICK, "--rerun", "save",
                 "--out", str(out)]) == 4
    assert "diverged at t =" in capsys.readouterr().err
    with np.load(out / "trajectory.npz") as data:  # the partial trajectory
        t, q = data["t"], data["x"][:, 0]
    assert 0 < t.size < 201
    np.testing.assert_array_equal(_scalars(_table(out / "run.rrd"), "link/q")[:, 0], q)


def test_cli_rrd_flag_chooses_the_file_and_implies_save(tmp_path):
    target = tmp_path / "elsewhere" / "mine.rrd"
    assert main(["simulate", *QUICK, "--rrd", str(target), "--out", str(tmp_path / "o")]) == 0
    assert _scalars(_table(target), "link/q").shape == (201, 1)
    assert not (tmp_path / "o" / "run.rrd").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(("args", "match"), [
    (["--rerun", "connect", "--rerun-address", "rerun+http://127.0.0.1:{port}/proxy"],
     "must accept connections at 127.0.0.1:{port}"),
    (["--rerun", "connect", "--rerun-address", "localhost:9876"], "rerun address must be a URL"),
    (["--rerun", "off", "--rrd", "x.rrd"], "--rrd needs --rerun save, spawn or connect"),
    (["--rerun", "stream"], "invalid choice"),
    pytest.param(["--rerun", "spawn"], "rerun spawn needs a display",
                 marks=pytest.mark.skipif(not sys.platform.startswith("linux"),
                                          reason="the display check is Linux-only")),
])
def test_cli_rerun_errors_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, args, match):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):  # spawn: no display here
        monkeypatch.delenv(var, raising=False)
    port = _free_port()
    args = [a.format(port=port) for a in args]
    assert main(["simulate", *QUICK, *args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert match.format(port=port) in err
    assert not (tmp_path / "out").exists()


def _wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def _listening(port: int) -> bool:
    with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
        return True
    return False


@needs_cli
def test_cli_connect_streams_the_run_to_a_running_viewer(tmp_path):
    # A headless stand-in for a viewer: the rerun CLI's gRPC server saving what it receives.
    port = _free_port()
    received = tmp_path / "received.rrd"
    server = subprocess.Popen([RERUN_CLI, "--port", str(port), "--save", str(received)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              preexec_fn=_default_sigint)
    try:
        _wait_for(lambda: _listening(port), 20, "the rerun gRPC server")
        address = f"rerun+http://127.0.0.1:{port}/proxy"
        assert main(["simulate", *QUICK, "--rerun", "connect", "--rerun-address", address,
                     "--out", str(tmp_path / "out")]) == 0
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=120)  # a generous bound: the server saves on exit, slowly under load
    data = load_npz(tmp_path / "out" / "trajectory.npz")
    assert not (tmp_path / "out" / "run.rrd").exists()  # streamed, not saved
    # The server writes what it receives as a plain stream, without the footer of a saved file.
    with pytest.warns(RerunWarning, match="no footer"):
        table = _table(received)
    np.testing.assert_array_equal(_scalars(table, "link/q")[:, 0], data["x"][:, 0])


def _start_long_cli_run(out: Path) -> subprocess.Popen:
    """`twin simulate --rerun save` of a 60 s run (~6 s of work) in a subprocess.

    ``--no-fast``: the plain-Python loop, so that the run lasts long enough to be killed in
    the middle (the compiled loop finishes 60 s in ~0.1 s).
    """
    cmd = [sys.executable, "-m", "twin.cli", "simulate", "--gains", "paper", "--duration", "60",
           "--no-fast", "--quiet", "--no-plots", "--rerun", "save", "--out", str(out)]
    return subprocess.Popen(cmd, env={**os.environ, "PYTHONPATH": str(REPO)},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)


def _default_sigint() -> None:
    """In the child before exec: SIGINT back to its default action.

    A test runner started in the background by a non-interactive shell inherits SIGINT as
    *ignored*, and so would the children; then Python installs no KeyboardInterrupt handler
    and the Ctrl-C tests would test nothing.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


#: A partial run.rrd this large holds samples, not just the stream header (12 bytes) and the
#: static data (~10 kB): one chunk of 2000 samples is ~1 MB.
STARTED_BYTES = 100_000


def _rrd_temporaries(out: Path) -> list[Path]:
    """``.run.rrd.*`` files in ``out`` or in a staging folder of it (twin.io.outputs)."""
    return [*out.parent.glob(f".{out.name}.*.staging/.run.rrd.*"), *out.glob(".run.rrd.*")]


def _partial_files(out: Path) -> list[Path]:
    """Temporary run.rrd files that already hold recorded samples.

    They are in the run's staging folder beside ``out`` until the run commits its folder.
    """
    found = []
    for p in _rrd_temporaries(out):
        with contextlib.suppress(FileNotFoundError):  # SIGINT cleanup may race the listing
            if p.stat().st_size > STARTED_BYTES:
                found.append(p)
    return found


def _proc_stat(pid: int) -> tuple[str, str, int] | None:
    """(comm, state, ppid) of a process from /proc, or None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    comm = text[text.index("(") + 1:text.rindex(")")]
    state, ppid = text[text.rindex(")") + 2:].split()[:2]
    return comm, state, int(ppid)


def _sidecar_of(pid: int) -> int:
    """The recording process started by ``pid`` (waits for it to be named)."""
    found: list[int] = []

    def look() -> bool:
        for stat in Path("/proc").glob("[0-9]*/stat"):
            info = _proc_stat(int(stat.parent.name))
            if info is not None and info[0] == PROCESS_NAME and info[2] == pid:
                found.append(int(stat.parent.name))
        return bool(found)

    _wait_for(look, 60, "the recording process")
    (child,) = found
    # Started by fork (the parent had nothing fork-unsafe loaded), not by spawn.
    assert b"spawn_main" not in Path(f"/proc/{child}/cmdline").read_bytes()
    return child


def _recording_in_progress(proc: subprocess.Popen, out: Path) -> int:
    """Wait until ``proc``'s recording process has written samples; return its pid."""
    sidecar = _sidecar_of(proc.pid)
    _wait_for(lambda: _partial_files(out) or proc.poll() is not None, 60,
              "the run to start writing run.rrd")
    assert proc.poll() is None, "the run ended before it could be interrupted"
    return sidecar


def _gone(pid: int) -> bool:
    info = _proc_stat(pid)
    return info is None or info[1] in ("Z", "X")  # exited (a zombie waits for its reaper)


@needs_proc
@pytest.mark.parametrize("sig", [pytest.param(signal.SIGKILL, id="SIGKILL"),
                                 pytest.param(signal.SIGINT, id="SIGINT")])
def test_killed_run_leaves_no_file_and_no_recording_process(tmp_path, sig):
    out = tmp_path / "out"
    proc = _start_long_cli_run(out)
    try:
        sidecar = _recording_in_progress(proc, out)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=60)
        # The recording process notices (abort, or EOF when its parent died) and exits.
        _wait_for(lambda: _gone(sidecar), 60, "the recording process to exit")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert not (out / "run.rrd").exists()
    # Neither side leaves the temporary file: after SIGKILL the recording process removes it.
    assert _rrd_temporaries(out) == []
    if sig == signal.SIGINT:
        assert proc.returncode == 130, stderr  # Ctrl-C: the documented exit code
    else:
        assert proc.returncode == -signal.SIGKILL


@needs_proc
def test_dead_recording_process_is_one_line_exit_6_and_no_file(tmp_path):
    out = tmp_path / "out"
    proc = _start_long_cli_run(out)
    try:
        sidecar = _recording_in_progress(proc, out)
        os.kill(sidecar, signal.SIGKILL)  # injected failure: e.g. the OOM killer
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 6, stderr
    assert stderr.count("\n") == 1, stderr
    assert stderr.startswith("twin: error: the Rerun recording process")
    assert "killed by signal 9" in stderr
    assert not (out / "run.rrd").exists()
    assert _rrd_temporaries(out) == []  # the parent removed the temporary file
