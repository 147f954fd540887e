"""Trajectory or live chunks -> Rerun recordings: ``.rrd`` files, a spawned or a running viewer.

The only module importing ``rerun``; it does so inside the functions that need it, so
``import twin.io.recording`` (and everything to its left) never loads the Rerun SDK.

One run is one explicit :class:`rerun.RecordingStream` (application ``"twin"``) on a
``sim_time`` timeline (a duration). Entity paths mirror the model of Zhou, Lin, Yi (IEEE
Access), plant (4), observer (9), controller (10), law (17):

=================================  ===================================================
``link/q``, ``link/q_dot``         x1, x2 [rad, rad/s]
``motor/q_m``, ``motor/q_m_dot``   x3, x4 [rad, rad/s]
``motor/i_q``                      x5 [A]
``input/u``, ``input/applied``     u_q of (10) and sat(u_q + σ2) [V]
``disturbance/sigma``, ``…/sigma_hat``, ``…/error``   σ2, σ̂2, σ2 - σ̂2 [V]
``disturbance/eps/<i>``            ε_i of the true exogenous model (5), i = 1..n_ε
``observer/eps_hat/<i>``           ε̂_i of (9), i = 1..n_ε̂
``observer/aleph_hat/<i>_<j>``     ℵ̂_ij of (17), i, j = 1..n_ε̂
``controller/integral``            ∫e, the 6th component of χ̄ [rad·s]
``reference/y_d``, ``reference/error``   y_d and e = y - y_d [rad]
``reference/r``                    r(t), the reference the controller tracks (y_d or a ramp)
``constraints/x2d``                ±x_2d, the bound on |x2| [rad/s] (two samples: t = 0, end)
``constraints/voltage_limit``      ±the saturation limit [V] (two samples: t = 0, end)
``world/link``                     3-D link (a box), turned by q
``world/motor/rotor``              rotor disc with a mark (``…/mark``), turned by q_m
``world/spring``                   torsional spring between them: colour and width per
                                   sample from the twist q - q_m (:class:`twin.io.viewer.Scene`)
``world/gravity``                  arrow along gravity (-z), or "gravity off"
``world/dial``, ``world/target``   the link's angle dial (q = 0 down) and y_d on it
=================================  ===================================================

Indices in entity paths are 1-based, as in the paper (ε̂1, ℵ̂11). Series names and colours,
the 3-D geometry and a short run description are logged static; every time series goes in
fixed-size chunks through ``send_columns`` (never one ``log`` per sample). The sizes of the
scene, the camera and the default layout are :mod:`twin.io.viewer`'s.

Two entry points:

- :func:`save_trajectory` writes a finished :class:`twin.sim.trajectory.Trajectory` to an ``.rrd``;
- :func:`live_recording` opens a :class:`Recorder` that is a ``simulate(..., on_chunk=...)``
  callback streaming to a file, a spawned viewer or a running one while the run goes on;
  :func:`twin.io.sidecar.sidecar_recording` does the same in a separate process (what
  ``twin simulate --rerun`` uses), so that encoding costs the simulation almost nothing.

Files are written atomically: to a temporary name in the same folder, renamed when the stream
is flushed and closed (with its footer); an interrupted run leaves nothing under the final name.

Length (about 600 lines): what is logged, the targets and the recorder are one concept (a
recording; the layout and the scene's sizes are :mod:`twin.io.viewer`'s); the Rerun SDK is
imported inside functions only.
"""

from __future__ import annotations

import contextlib
import os
import socket
import sys
import uuid
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

from twin.errors import ConfigError
from twin.io import atomic_path
from twin.io.viewer import default_blueprint, scene_for

__all__ = [
    "APP_ID",
    "DEFAULT_ADDRESS",
    "MODES",
    "RRD_NAME",
    "SIGNALS",
    "TIMELINE",
    "Recorder",
    "RecordingTarget",
    "Signal",
    "check_target",
    "default_blueprint",
    "live_recording",
    "new_recording_id",
    "open_recording",
    "save_trajectory",
]

#: Rerun application id of every recording.
APP_ID = "twin"
#: The timeline of simulated time (a duration).
TIMELINE = "sim_time"
#: File name of a run's recording inside its output folder.
RRD_NAME = "run.rrd"
#: ``twin simulate --rerun`` choices.
MODES = ("off", "save", "spawn", "connect")
#: Where a Rerun viewer listens by default.
DEFAULT_ADDRESS = "rerun+http://127.0.0.1:9876/proxy"
#: How long to wait for a viewer to accept a TCP connection before calling it absent. [s]
#: Local viewers answer in microseconds; one second also covers a loaded machine.
CONNECT_TIMEOUT = 1.0
#: How long ``close`` may wait for buffered data to reach its sinks. [s]
#: A 60 s run is ~2 MB; a file or a local viewer takes well under a second for that.
FLUSH_TIMEOUT = 60.0

_SCHEMES = ("rerun", "rerun+http", "rerun+https")

# ----------------------------------------------------------------------------------------
# what is logged
# ----------------------------------------------------------------------------------------
_Arrays = Mapping[str, np.ndarray]

# Colours (RGB): matplotlib's default 'tab10' cycle, so the viewer matches the PNG figures of
# :mod:`twin.io.figures`.
_BLUE, _ORANGE, _GREEN, _RED = (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)
_PURPLE, _GREY = (148, 103, 189), (127, 127, 127)
# Not in tab10, chosen for the viewer's dark theme: y_d in yellow (matplotlib draws it black,
# which vanishes on a dark background; Okabe-Ito's yellow, unlike any other series colour),
# light marks for what must stand out from the link and rotor.
_YELLOW, _LIGHT, _DIM = (240, 228, 66), (230, 230, 230), (90, 90, 90)
_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


@dataclass(frozen=True, slots=True, kw_only=True)
class Signal:
    """One scalar time series of a run and where it goes.

    Attributes
    ----------
    path
        Entity path, e.g. ``"link/q"``.
    name
        Legend name with its unit.
    color
        RGB colour, 0-255.
    values
        ``values(arrays)`` -> shape (n,) from a chunk shaped like ``Trajectory.arrays()``.
    """

    path: str
    name: str
    color: tuple[int, int, int]
    values: Callable[[_Arrays], np.ndarray]


def _state(i: int) -> Callable[[_Arrays], np.ndarray]:
    return lambda a: a["x"][:, i]


def _key(name: str) -> Callable[[_Arrays], np.ndarray]:
    return lambda a: a[name]


#: The fixed signals (the observer's and the exogenous model's depend on their order).
SIGNALS: tuple[Signal, ...] = (
    Signal(path="link/q", name="q = x1 [rad]", color=_BLUE, values=_state(0)),
    Signal(path="link/q_dot", name="q̇ = x2 [rad/s]", color=_BLUE, values=_state(1)),
    Signal(path="motor/q_m", name="q_m = x3 [rad]", color=_ORANGE, values=_state(2)),
    Signal(path="motor/q_m_dot", name="q̇_m = x4 [rad/s]", color=_ORANGE, values=_state(3)),
    Signal(path="motor/i_q", name="i_q = x5 [A]", color=_GREEN, values=_state(4)),
    Signal(path="input/u", name="u [V]", color=_ORANGE, values=_key("u")),
    Signal(path="input/applied", name="sat(u + σ2) [V]", color=_BLUE, values=_key("applied")),
    Signal(path="disturbance/sigma", name="σ2 [V]", color=_BLUE, values=_key("sigma")),
    Signal(path="disturbance/sigma_hat", name="σ̂2 [V]", color=_ORANGE,
           values=_key("sigma_hat")),
    Signal(path="disturbance/error", name="σ2 - σ̂2 [V]", color=_RED,
           values=lambda a: a["sigma"] - a["sigma_hat"]),
    Signal(path="controller/integral", name="integral of e [rad·s]", color=_PURPLE,
           values=_key("integral")),
    Signal(path="reference/y_d", name="y_d [rad]", color=_YELLOW, values=_key("y_d")),
    Signal(path="reference/r", name="r [rad]", color=_GREEN, values=_key("reference")),
    Signal(path="reference/error", name="e = y - y_d [rad]", color=_RED,
           values=lambda a: a["x"][:, 0] - a["y_d"]),
)


def _order_signals(n_eps: int, n_eps_hat: int) -> tuple[Signal, ...]:
    """ε_i (true model), ε̂_i and ℵ̂_ij: entity paths use the paper's 1-based indices."""
    out = [Signal(path=f"disturbance/eps/{i + 1}", name=f"ε{i + 1}",
                  color=_PALETTE[i % len(_PALETTE)],
                  values=lambda a, i=i: a["eps"][:, i]) for i in range(n_eps)]
    out += [Signal(path=f"observer/eps_hat/{i + 1}", name=f"ε̂{i + 1}",
                   color=_PALETTE[(n_eps + i) % len(_PALETTE)],
                   values=lambda a, i=i: a["eps_hat"][:, i]) for i in range(n_eps_hat)]
    out += [Signal(path=f"observer/aleph_hat/{i + 1}_{j + 1}", name=f"aleph_hat{i + 1}{j + 1}",
                   color=_PALETTE[(i * n_eps_hat + j) % len(_PALETTE)],
                   values=lambda a, i=i, j=j: a["aleph_hat"][:, i, j])
            for i in range(n_eps_hat) for j in range(n_eps_hat)]
    return tuple(out)


#: Bands drawn as two lines (+bound, -bound): entity path, legend names, colour.
_BANDS = (
    ("constraints/x2d", ("±x_2d [rad/s]", "±x_2d [rad/s]"), _RED),
    ("constraints/voltage_limit", ("±limit [V]", "±limit [V]"), _RED),
)

# 3-D scene (sizes: twin.io.viewer.Scene): z up, the joint axis along y, q = 0 with the link
# hanging down (-z), since h = -M g l sin(x1) of (4) makes q = 0 the stable equilibrium.
_JOINT_AXIS = (0.0, 1.0, 0.0)


# ----------------------------------------------------------------------------------------
# where a recording goes
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class RecordingTarget:
    """Where a live recording goes.

    Attributes
    ----------
    mode
        ``"save"`` (file only), ``"spawn"`` (start a viewer and stream to it) or
        ``"connect"`` (stream to a running viewer).
    path
        ``.rrd`` file to write; required for ``save``, optional for the live modes (then the
        stream goes to the viewer and the file).
    address
        Viewer URL ``rerun+http://HOST:PORT/proxy``: ``connect`` streams to it, ``spawn``
        starts a local viewer listening on its port.
    """

    mode: str
    path: Path | None = None
    address: str = DEFAULT_ADDRESS

    def __post_init__(self) -> None:
        live = tuple(m for m in MODES if m != "off")
        if self.mode not in live:
            raise ConfigError(f"rerun mode must be one of {', '.join(live)}; got {self.mode!r}")
        if self.path is not None:
            object.__setattr__(self, "path", Path(self.path))
        elif self.mode == "save":
            raise ConfigError("rerun save needs a file path; got none")
        if self.mode != "save":
            _host_port(self.address)


def _host_port(address: str) -> tuple[str, int]:
    """Host and port of a viewer URL ``rerun+http://HOST:PORT/proxy``."""
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError as e:
        raise ConfigError(f"rerun address must be a URL rerun+http://HOST:PORT/proxy; "
                          f"got {address!r} ({e})") from e
    if parts.scheme not in _SCHEMES or not parts.hostname or parts.path != "/proxy":
        raise ConfigError("rerun address must be a URL rerun+http://HOST:PORT/proxy (scheme "
                          f"{', '.join(_SCHEMES)}); got {address!r}")
    default_port = 443 if parts.scheme == "rerun+https" else 9876  # Rerun's standard ports
    return parts.hostname, port if port is not None else default_port


def _require_listener(host: str, port: int, what: str) -> None:
    """Raise ConfigError unless something accepts TCP connections at ``host:port``.

    Rerun's own gRPC sink connects in the background and only fails seconds later (at flush,
    with log noise), so the viewer's presence is checked here, up front, in one line.
    """
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT):
            pass
    except OSError as e:
        raise ConfigError(f"{what} must accept connections at {host}:{port}; got "
                          f"{e.strerror or e}") from e


def _require_display() -> None:
    """Raise ConfigError when a spawned native viewer could not open a window (Linux).

    Without this check the viewer dies at once and Rerun only notices after a 5 s timeout.
    """
    if sys.platform.startswith("linux") and not any(
            os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")):
        raise ConfigError("rerun spawn needs a display (DISPLAY or WAYLAND_DISPLAY); got "
                          "neither set; use --rerun save or connect instead")


def new_recording_id(scenario) -> str:
    """A fresh recording id naming the scenario, e.g. ``"paper-ah-3f2a9c1b0d4e"``."""
    return f"{scenario.name}-{uuid.uuid4().hex[:12]}"


# ----------------------------------------------------------------------------------------
# the recorder
# ----------------------------------------------------------------------------------------
def _time_column(t: np.ndarray):
    import rerun as rr

    # Round to the nearest nanosecond ourselves: Rerun's float path truncates t·1e9, which
    # puts t = 4.103 s (= 41030·1e-4) at 4 102 999 999 ns and makes the grid irregular.
    ns = np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _axis_quaternions(angle: np.ndarray) -> np.ndarray:
    """Unit quaternions [x, y, z, w] of rotations by ``angle`` about the joint axis, (n, 4).

    The same rotation as ``rr.RotationAxisAngle(axis=_JOINT_AXIS, radians=angle)``, built
    vectorised: a RotationAxisAngle column needs one Python object per sample (~16 µs each,
    measured), a quaternion column is one array.
    """
    half = 0.5 * np.asarray(angle, dtype=float)
    s, c = np.sin(half), np.cos(half)
    ax = np.asarray(_JOINT_AXIS)
    return np.column_stack([ax[0] * s, ax[1] * s, ax[2] * s, c])


class ChunkSink:
    """What simulate's ``on_chunk`` feeds: ``sink(arrays)`` per chunk, counted in ``n_sent``."""

    n_sent: int = 0

    def __call__(self, arrays) -> None:  # pragma: no cover - implemented by subclasses
        raise NotImplementedError

    def send_rest(self, traj) -> None:
        """Send the samples of ``traj`` after the first :attr:`n_sent` (e.g. of a diverged run)."""
        arrays = traj.arrays()
        if len(arrays["t"]) > self.n_sent:
            self({k: v[self.n_sent:] for k, v in arrays.items()})


class Recorder(ChunkSink):
    """A run's recording stream: call it with chunks (usable as ``simulate``'s ``on_chunk``).

    Build it with :func:`live_recording`, which opens the sinks and closes them; chunks are
    dicts shaped like :meth:`twin.sim.trajectory.Trajectory.arrays` holding only new samples.

    Attributes
    ----------
    stream
        The ``rerun.RecordingStream`` of this run.
    n_sent
        Samples sent so far.
    """

    def __init__(self, stream, scenario):
        self.stream = stream
        self.scenario = scenario
        self.n_sent = 0
        self.scene = scene_for(scenario.plant)
        self._order_signals: tuple[Signal, ...] | None = None
        self._log_static()

    # -- static content -------------------------------------------------------------------
    def _static(self, path: str, archetype) -> None:
        self.stream.log(path, archetype, static=True, strict=True)

    def _log_static(self) -> None:
        import rerun as rr

        s = self.scenario
        self.stream.send_recording_name(
            f"{s.name}: plant {s.plant.variant}, disturbance {s.disturbance.name}, "
            f"gains {s.controller.gains}, engine {s.simulation.engine}")
        self._static("run/description", rr.TextDocument(_describe(s), media_type="text/markdown"))
        for sig in SIGNALS:
            self._static(sig.path, rr.SeriesLines(names=sig.name, colors=[sig.color]))
        bounds = (s.reference.x2d, s.plant.voltage_limit)
        t_span = np.array([0.0, s.simulation.duration])
        for (path, names, color), bound in zip(_BANDS, bounds, strict=True):
            self._static(path, rr.SeriesLines(names=list(names), colors=[color, color]))
            values = np.tile([bound, -bound], 2)  # rows at t = 0 and t = duration
            self.stream.send_columns(
                path, indexes=[_time_column(t_span)],
                columns=rr.Scalars.columns(scalars=values).partition([2, 2]), strict=True)
        self._log_scene()

    def _log_scene(self) -> None:
        import rerun as rr

        p = self.scenario.plant
        scene = self.scene
        length = scene.link_length
        thick = scene.link_half_thickness
        self._static("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        self._static("world/link", rr.Boxes3D(
            centers=[[0.0, 0.0, -0.5 * length]], half_sizes=[[thick, thick, 0.5 * length]],
            colors=[_BLUE], fill_mode="solid"))
        rotor_at = (0.0, scene.rotor_offset, 0.0)
        self._static("world/motor", rr.Transform3D(translation=rotor_at))
        r, half_width = scene.rotor_radius, scene.rotor_half_width
        self._static("world/motor/rotor", rr.Cylinders3D(
            lengths=[2.0 * half_width], radii=[r], colors=[_ORANGE],
            rotation_axis_angles=[rr.RotationAxisAngle(axis=(1.0, 0.0, 0.0), degrees=90.0)],
            fill_mode="solid"))
        # a light bar from the centre to the rim, along the link when q = q_m: the angle
        # between bar and link is the spring's twist
        self._static("world/motor/rotor/mark", rr.Boxes3D(
            centers=[[0.0, half_width, -0.5 * r]],
            half_sizes=[[0.12 * r, 0.1 * half_width, 0.5 * r]], colors=[_LIGHT],
            fill_mode="solid"))
        self._static("world/shaft", rr.LineStrips3D(
            [[[0.0, 0.0, 0.0], list(rotor_at)]], colors=[_GREY], radii=[0.15 * thick]))
        # colour and width per sample (a static one would shadow them)
        self._static("world/spring", rr.LineStrips3D([scene.spring_coil()]))
        # the angle dial the link sweeps (q = 0 down, increasing counter-clockwise as seen
        # from +y, where the camera is) and the target angle y_d on it
        dial = scene.dial_radius
        circle = [scene.dial_point(a, dial) for a in np.linspace(0.0, 2.0 * np.pi, 97)]
        ticks = [[scene.dial_point(a, 0.94 * dial), scene.dial_point(a, 1.06 * dial)]
                 for a in 0.5 * np.pi * np.arange(4)]
        self._static("world/dial", rr.LineStrips3D([circle, *ticks], colors=[_DIM],
                                                   radii=[0.1 * thick]))
        self._static("world/dial/labels", rr.Points3D(
            [scene.dial_point(a, scene.label_radius) for a in 0.5 * np.pi * np.arange(4)],
            labels=["q = 0", "π/2", "π", "3π/2"], colors=[_DIM], radii=[0.0]))
        y_d = self.scenario.reference.y_d
        self._static("world/target", rr.LineStrips3D(
            # in front of the link (+y), which covers it once y = y_d
            [[[0.0, 2.0 * thick, 0.0], scene.dial_point(y_d, dial, y=2.0 * thick)]],
            colors=[_YELLOW], radii=[0.25 * thick], labels=[f"y_d = {y_d:g} rad"]))
        g = p.gravity_accel if p.gravity else 0.0
        self._static("world/gravity", rr.Arrows3D(
            origins=[scene.gravity_origin], vectors=[scene.gravity_vector],
            colors=[_LIGHT if p.gravity else _DIM], radii=[0.3 * thick],
            labels=[f"g = {g:g} m/s²" if p.gravity else "gravity off"]))

    def _log_order_styles(self, arrays: _Arrays) -> None:
        import rerun as rr

        n_eps = arrays["eps"].shape[1]
        n_hat = arrays["eps_hat"].shape[1]
        self._order_signals = _order_signals(n_eps, n_hat)
        for sig in self._order_signals:
            self._static(sig.path, rr.SeriesLines(names=sig.name, colors=[sig.color]))

    # -- time series ----------------------------------------------------------------------
    def __call__(self, arrays: _Arrays) -> None:
        """Send one chunk of samples (``simulate``'s ``on_chunk`` signature).

        Parameters
        ----------
        arrays
            New samples shaped like :meth:`Trajectory.arrays`: ``t`` (n,), ``x`` (n, 5), …
        """
        import rerun as rr

        n = len(arrays["t"])
        if n == 0:
            return
        if self._order_signals is None:
            self._log_order_styles(arrays)
        index = [_time_column(arrays["t"])]
        for sig in (*SIGNALS, *self._order_signals):
            self.stream.send_columns(sig.path, indexes=index, columns=rr.Scalars.columns(
                scalars=np.ascontiguousarray(sig.values(arrays), dtype=np.float64)),
                strict=True)
        x = arrays["x"]
        for path, angle in (("world/link", x[:, 0]), ("world/motor/rotor", x[:, 2])):
            self.stream.send_columns(path, indexes=index, columns=rr.Transform3D.columns(
                quaternion=_axis_quaternions(angle)), strict=True)
        twist = x[:, 0] - x[:, 2]
        scene = self.scene
        self.stream.send_columns("world/spring", indexes=index, columns=rr.LineStrips3D.columns(
            colors=scene.spring_colors(twist), radii=scene.spring_radii(twist)), strict=True)
        self.n_sent += n

    send = __call__



def _describe(s) -> str:
    sim = s.simulation
    return "\n".join([
        f"# {s.name}", "", s.description or "", "",
        f"- plant: {s.plant.variant} (gravity {'on' if s.plant.gravity else 'off'})",
        f"- disturbance: {s.disturbance.name}",
        f"- gains: {s.controller.gains}; observer: {s.controller.observer.variant}",
        f"- reference: y_d = {s.reference.y_d:g} rad, x_2d = {s.reference.x2d:g} rad/s",
        f"- engine: {sim.engine}; dt = {sim.dt:g} s, control period {sim.control_period:g} s, "
        f"record period {sim.record_period:g} s, duration {sim.duration:g} s, seed {sim.seed}",
    ])


def check_target(target: RecordingTarget) -> None:
    """Check, without loading Rerun, that the target's viewer can be reached.

    ``connect``: something accepts connections at the address; ``spawn``: a display exists.
    Called by :func:`live_recording` and before a recording process is started
    (:mod:`twin.io.sidecar`), so that a missing viewer is one ConfigError before any work.

    Raises
    ------
    ConfigError
    """
    if target.mode == "connect":
        _require_listener(*_host_port(target.address), f"the Rerun viewer at {target.address}")
    if target.mode == "spawn":
        _require_display()


@contextlib.contextmanager
def open_recording(scenario, target: RecordingTarget, file: Path | None, *,
                   recording_id: str | None = None) -> Iterator[Recorder]:
    """Open a run's stream to the viewer of ``target`` and/or ``file``; yield its Recorder.

    The building block of :func:`live_recording` and of the recording process of
    :mod:`twin.io.sidecar`: ``file`` is written in place (no rename). On normal exit the stream
    is flushed and disconnected, so ``file`` is complete (footer included); on an exception
    it is only disconnected. :func:`check_target` is not called here.

    Parameters
    ----------
    scenario
        The :class:`twin.config.Scenario` being run.
    target
        Mode and viewer address (``target.path`` is not used: ``file`` is).
    file
        The ``.rrd`` file to write, or None (live modes only).
    recording_id
        Rerun recording id; default :func:`new_recording_id`.

    Yields
    ------
    Recorder
    """
    import rerun as rr

    stream = rr.RecordingStream(APP_ID, recording_id=recording_id or new_recording_id(scenario),
                                send_properties=True)
    try:
        sinks = []
        if target.mode == "spawn":
            port = _host_port(target.address)[1]
            stream.spawn(port=port, connect=False, hide_welcome_screen=True)
            _require_listener("127.0.0.1", port, "the spawned Rerun viewer (needs a display)")
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
        elif target.mode == "connect":
            sinks.append(rr.GrpcSink(target.address))
        if file is not None:
            sinks.append(rr.FileSink(file))
        stream.set_sinks(*sinks, default_blueprint=default_blueprint(scenario))
        yield Recorder(stream, scenario)
        stream.flush(timeout_sec=FLUSH_TIMEOUT)
    finally:
        stream.disconnect()


@contextlib.contextmanager
def live_recording(scenario, target: RecordingTarget, *,
                   recording_id: str | None = None) -> Iterator[Recorder]:
    """Open a run's recording, yield its :class:`Recorder`, and close it (in this process).

    On normal exit the stream is flushed and disconnected (the file gets its footer) and the
    file is renamed to ``target.path``. On any exception, KeyboardInterrupt included, the
    stream is disconnected and the temporary file removed: nothing appears under
    ``target.path``. :func:`twin.io.sidecar.sidecar_recording` does the same in a separate
    process, off the simulation's critical path.

    Parameters
    ----------
    scenario
        The :class:`twin.config.Scenario` being run (names, bounds, geometry).
    target
        Where the recording goes.
    recording_id
        Rerun recording id; default :func:`new_recording_id`.

    Yields
    ------
    Recorder

    Raises
    ------
    ConfigError
        ``connect``: no viewer at the address; ``spawn``: the viewer did not start.
    """
    check_target(target)
    with contextlib.ExitStack() as files:
        tmp = files.enter_context(atomic_path(target.path)) if target.path is not None else None
        with open_recording(scenario, target, tmp, recording_id=recording_id) as rec:
            yield rec


def save_trajectory(traj, path: str | Path, *, recording_id: str | None = None,
                    chunk_size: int = 10_000) -> Path:
    """Write a finished trajectory to an ``.rrd`` file (atomically, complete with footer).

    Parameters
    ----------
    traj
        A :class:`twin.sim.trajectory.Trajectory`.
    path
        The ``.rrd`` file.
    recording_id
        Rerun recording id; default :func:`new_recording_id`.
    chunk_size
        Samples per ``send_columns`` batch.

    Returns
    -------
    Path
        ``path``.
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ConfigError(f"chunk_size must be a positive integer; got {chunk_size!r}")
    path = Path(path)
    arrays = traj.arrays()
    n = len(arrays["t"])
    with live_recording(traj.scenario, RecordingTarget(mode="save", path=path),
                        recording_id=recording_id) as rec:
        for start in range(0, n, chunk_size):
            rec({k: v[start:start + chunk_size] for k, v in arrays.items()})
    return path

