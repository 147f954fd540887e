"""MuJoCo's native side of the compiled path (:mod:`twin.sim.fast`): no Python per physics step.

The compiled path runs the per-step work (PMSM current, observer, adaptive law, controller) as
a native ``mjcb_control`` callback that keeps all its state in ``MjData.userdata``. This module
holds the MuJoCo-specific parts it needs, and nothing of the controller:

- :func:`native_layout`: the byte offsets, inside the ``mjData`` / ``mjModel`` structs, of the
  fields a native callback reads (``time``, ``qpos``, ``qvel``, ``qacc``, ``ctrl``,
  ``userdata``, ``nuserdata``, ``qfrc_applied``). They are derived from the fields' order in
  MuJoCo's own introspection tables (``mujoco.introspect``, generated from the headers of the
  installed build) and *verified* on the live structs against the arrays the bindings expose; any
  mismatch raises, so a changed layout can never be read silently.
- :func:`control_callback`: install a native ``mjcb_control`` for the duration of a block.
  The callback is process-global (MuJoCo calls it for every model in the process); the
  callback of :mod:`twin.sim.fast` therefore checks the model's ``nuserdata`` and a magic number
  before touching anything, and is only armed while the compiled path steps.
- :func:`step`: ``mj_step`` with ``nstep`` (the loop over steps runs in C).
- :class:`NativeBatch`: ``mujoco.batch.Batch`` (persistent: each simulation keeps its own
  ``MjData``, so ``qacc`` of the last step survives between calls, as the staggered state
  read-out needs) with the few operations the compiled path uses.
"""

from __future__ import annotations

import contextlib
import ctypes
import threading
from collections.abc import Iterator, Sequence
from typing import Any, NamedTuple

import mujoco
import numpy as np
from mujoco import batch as mj_batch

from twin.errors import ConfigError, PhysicsError
from twin.plant.engines.mujoco import MujocoEngine

__all__ = [
    "NativeBatch",
    "NativeLayout",
    "control_callback",
    "native_layout",
    "step",
    "warning_names",
]

#: mjData pointer fields the compiled callback reads (all ``mjtNum*``).
_DATA_POINTERS = ("qpos", "qvel", "qacc", "ctrl", "userdata", "qfrc_applied")
# Bytes scanned after the ``warning`` field to find ``time``: the header fields between them
# (timers, a few dozen ints) take a few hundred bytes; the struct goes on for kilobytes of
# pointers after ``time``, so the scan never leaves it.
_TIME_SCAN_BYTES = 2048
_PROBE_TIMES = (-12345.678901, 98765.4321)


class NativeLayout(NamedTuple):
    """Byte offsets of the fields a native callback reads.

    Attributes
    ----------
    time, qpos, qvel, qacc, ctrl, userdata
        Offsets in ``mjData`` (``time`` is an ``mjtNum``, the others ``mjtNum*``).
    nuserdata
        Offset of ``nuserdata`` (an ``mjtSize``, int64) in ``mjModel``.
    qfrc_applied
        Offset of ``qfrc_applied`` (``mjtNum*``) in ``mjData``: the torque channels.
    """

    time: int
    qpos: int
    qvel: int
    qacc: int
    ctrl: int
    userdata: int
    nuserdata: int
    qfrc_applied: int


def _field_names(struct: str) -> list[tuple[str, str]]:
    from mujoco.introspect import structs

    return [(f.name, str(f.type)) for f in structs.STRUCTS[struct].fields]


def native_layout(model: mujoco.MjModel, data: mujoco.MjData) -> NativeLayout:
    """Find and verify the offsets of :class:`NativeLayout` on ``model`` and ``data``.

    ``data`` must have nonzero ``nq``, ``nv``, ``nu`` and ``nuserdata`` (the verification
    compares each pointer slot with the address of the bound array). ``data.time`` is probed
    and restored.

    Raises
    ------
    ConfigError
        The installed MuJoCo's structs do not have the expected layout (the compiled path
        is then unavailable).
    """
    try:
        fields = _field_names("mjData")
        model_fields = _field_names("mjModel")
    except (ImportError, KeyError, AttributeError) as e:
        raise ConfigError(f"the compiled MuJoCo path must read mujoco.introspect; it failed: "
                          f"{e}") from e
    names = [n for n, _ in fields]
    if model.nuserdata <= 0 or min(model.nq, model.nv, model.nu) <= 0:
        raise ConfigError(f"native_layout must be given a model with nq, nv, nu and nuserdata "
                          f"> 0; got nuserdata = {model.nuserdata}")
    base = data._address
    # time: probe two distinct values and keep the one slot that follows both
    scan0 = data.warning.number.ctypes.data
    scan0 -= scan0 % 8
    n_scan = _TIME_SCAN_BYTES // 8
    saved = data.time
    slots = None
    try:
        for probe in _PROBE_TIMES:
            data.time = probe
            words = np.ctypeslib.as_array((ctypes.c_double * n_scan).from_address(scan0))
            hits = set(np.flatnonzero(words == probe).tolist())
            slots = hits if slots is None else slots & hits
    finally:
        data.time = saved
    if not slots or len(slots) != 1:
        raise ConfigError("the compiled MuJoCo path must find mjData.time uniquely; found "
                          f"{0 if not slots else len(slots)} candidate slots")
    time_off = scan0 - base + 8 * slots.pop()
    # the pointer fields follow time and energy[2]; every field in between is a pointer
    try:
        first = names.index("energy") + 1
    except ValueError as e:
        raise ConfigError("mjData must have the field energy after time") from e
    if names[first - 2] != "time":
        raise ConfigError(f"mjData must have time right before energy; got {names[first - 2]}")
    offsets = {}
    for name in _DATA_POINTERS:
        idx = names.index(name)
        between = fields[first:idx + 1]
        if not all(t.endswith("*") for _, t in between):
            raise ConfigError(f"mjData fields from energy to {name} must all be pointers")
        off = time_off + 8 * 3 + 8 * (idx - first)
        held = ctypes.c_uint64.from_address(base + off).value
        if held != getattr(data, name).ctypes.data:
            raise ConfigError(f"mjData.{name} must sit at byte {off}; the slot holds another "
                              "address (unexpected MuJoCo struct layout)")
        offsets[name] = off
    # mjModel.nuserdata: the size header is a run of mjtSize (int64) fields
    mnames = [n for n, _ in model_fields]
    idx = mnames.index("nuserdata")
    if not all(t == "mjtSize" for _, t in model_fields[:idx + 1]):
        raise ConfigError("mjModel's size header must be mjtSize fields up to nuserdata")
    nud_off = 8 * idx
    if ctypes.c_int64.from_address(model._address + nud_off).value != model.nuserdata:
        raise ConfigError(f"mjModel.nuserdata must sit at byte {nud_off}; it does not")
    return NativeLayout(time=time_off, nuserdata=nud_off, **offsets)


_INSTALL_LOCK = threading.Lock()
_installed: list[Any] = []  # [callback, depth, previous] while installed by this module


@contextlib.contextmanager
def control_callback(callback: Any) -> Iterator[None]:
    """Install ``callback`` (a native function, e.g. a numba cfunc's ``.ctypes``) as
    ``mjcb_control`` for the block, then restore the previous callback.

    The callback is process-global: while the block runs, every ``mj_step`` and
    ``mj_forward`` in the process calls it. Nested or concurrent blocks (threads) with the
    same callback share one installation, removed when the last block exits; a different
    callback while one is installed raises ConfigError.
    """
    with _INSTALL_LOCK:
        if _installed:
            if _installed[0] is not callback:
                raise ConfigError("control_callback must not install a second native "
                                  "mjcb_control while another is installed")
            _installed[1] += 1
        else:
            previous = mujoco.get_mjcb_control()
            mujoco.set_mjcb_control(callback)
            _installed[:] = [callback, 1, previous]
    try:
        yield
    finally:
        with _INSTALL_LOCK:
            _installed[1] -= 1
            if _installed[1] == 0:
                mujoco.set_mjcb_control(_installed[2])
                _installed.clear()


def step(engine: MujocoEngine, nstep: int) -> None:
    """``nstep`` MuJoCo steps of ``engine``'s model and data in one call (loop in C)."""
    mujoco.mj_step(engine.model, engine.data, nstep=int(nstep))


def warning_names(counts: Sequence[int]) -> list[str]:
    """Names of the MuJoCo warnings whose counters in ``counts`` (mjNWARNING) are nonzero."""
    return [name.removeprefix("mjWARN_") for name, w in mujoco.mjtWarning.__members__.items()
            if name != "mjNWARNING" and counts[int(w)]]


class NativeBatch:
    """A persistent ``mujoco.batch.Batch``: simulation i runs on ``models[i]``.

    Load each simulation from a freshly reset engine (:meth:`load`), then :meth:`start`:
    the simulation's state becomes the engine's, and its ``MjData`` gets the engine's reset
    acceleration (which the staggered state read-out uses at the first step). The batch is
    persistent, so each simulation keeps its own ``MjData`` (and ``qacc``) between calls.

    Parameters
    ----------
    models
        One model per simulation; they must share the layout (same MJCF, same ``nuserdata``).
    nthread
        Threads of the batch (the caller's included).
    """

    def __init__(self, models: Sequence[mujoco.MjModel], nthread: int):
        self.nsim = len(models)
        self.batch = mj_batch.Batch(models[0], self.nsim, int(nthread), persistent=True)
        if any(m is not models[0] for m in models):
            self.batch.set_models(list(models))
        self.userdata = self.batch.bind("userdata")
        self._qvel = self.batch.bind("qvel")
        self._pending: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []

    def load(self, sim: int, engine: MujocoEngine) -> None:
        """Copy the integration state of ``engine`` (just reset) into simulation ``sim``."""
        spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
        row = np.empty(mujoco.mj_stateSize(engine.model, spec))
        mujoco.mj_getState(engine.model, engine.data, row, spec)
        self.batch.state[sim] = row
        self._pending.append((sim, engine.data.qvel.copy(), engine.reset_qvel.copy(),
                              engine.data.qacc.copy()))

    def start(self) -> None:
        """Give every loaded simulation its engine's reset acceleration (exactly), in place.

        Runs ``mj_forward`` in each simulation's own ``MjData`` at the velocities the reset
        ran it at, then restores the staggered velocities; no callback may be installed.

        Raises
        ------
        ConfigError
            A simulation's acceleration differs from its engine's (it must be bit-identical).
        """
        for sim, _, reset_qvel, _ in self._pending:
            self._qvel[sim] = reset_qvel
        self.batch.forward()
        qacc = self.batch.bind("qacc")
        for sim, staggered, _, engine_qacc in self._pending:
            if not np.array_equal(qacc[sim], engine_qacc):
                raise ConfigError(f"batched simulation {sim} must reproduce its engine's reset "
                                  "acceleration exactly; it differs by "
                                  f"{np.max(np.abs(qacc[sim] - engine_qacc)):.3g}")
            self._qvel[sim] = staggered
        self._pending.clear()

    def step(self, nstep: int) -> None:
        """``nstep`` steps of every simulation (on the batch's threads, GIL released)."""
        try:
            self.batch.step(nstep=int(nstep))
        except mj_batch.SimulationError as e:
            raise PhysicsError(f"MuJoCo raised in a batched simulation: {e}") from e

    def warnings(self, sim: int) -> list[str]:
        """Names of the warnings simulation ``sim`` raised so far."""
        return warning_names(self.batch.warning[sim, :, 1].tolist())
