"""Numba kernels of the compiled closed loop (:mod:`twin.sim.fast`); the only numba importer.

Nothing here restates the model: the kernels are built from the restricted-style sources
that the Python oracles run — :func:`twin.control.controller.build_dobc_sample` (observer (9),
adaptive law (17), controller (10)), :func:`twin.plant.engines.reference.build_reference_step`,
:func:`twin.plant.engines.mujoco.build_pmsm_step` and
:func:`twin.plant.engines.mujoco.build_state_readout`,
:func:`twin.plant.sensors.build_measure` (the sensors, when ``H_SENSORS`` is set) — compiled
with :func:`jit`. What this module adds is the loop contract of
:func:`twin.sim.loop.run_loop` (sample every ``control_steps``, v_k = sat(u + σ2[k]) held over
the step, record every ``record_steps``, divergence check) as :func:`build_tick`, and two drivers:

- :func:`reference_kernel`: a loop over scenarios, each run for a range of steps with the
  reference engine (single runs are a batch of one; one compiled kernel per sensors
  setting, :func:`reference_kernel_for`, each built the first time a run needs it, so the
  sensors-off loop holds none of the sensor code and a run without sensors compiles only it);
- :func:`control_callback`: a native ``mjcb_control`` for MuJoCo (numba ``@cfunc``) that
  does one tick per physics step before MuJoCo computes the actuation.

Run state
    Everything a run needs lives in one float64 buffer (:func:`buffer_size`): a header of
    counters and engine constants (``H_*``), the DOBC state (mem, χ̄, ε̂, ℵ̂, scratch) and the
    DOBC coefficients. For MuJoCo the buffer *is* ``MjData.userdata`` (so it is part of the
    integration state that ``mujoco.batch`` saves and restores per simulation); σ2 and the
    record rows live in caller-owned arrays whose addresses the header holds.

Callback guard (MuJoCo)
    ``mjcb_control`` is process-global, runs inside ``mj_step1`` *and* ``mj_forward``, and
    4 times per step under RK4. The callback acts only if the model's ``nuserdata`` can hold
    the header, the header carries :data:`MAGIC`, and the run is *armed* (the driver arms
    it only around its own ``mj_step`` / batch-step calls, never around an ``mj_forward``).
    It then advances once per physics step: on the first of the integrator's
    ``H_CALLS_PER_STEP`` callback calls (1 for Euler/implicit/implicitfast, 4 for RK4; the
    stage calls of RK4 see stage states and must not advance). Each advancing call checks
    ``mjData.time`` against k·dt and stops the run with :data:`STATUS_GUARD` if they disagree,
    so a miscount cannot pass silently. MuJoCo zeroes userdata when it resets a diverged
    simulation, so the callback mirrors status, step and record count to an outbox array.

Caching
    Kernels compile with ``cache=True``. numba's cache key of a closure hashes its cell
    contents, and a dispatcher pickles with a random uuid, so closures over dispatchers
    would never hit the cache; :func:`jit` gives every dispatcher a uuid derived from its
    content (bytecode, closure cells, referenced global constants, callees' uuids), which
    makes the key deterministic *and* changes it whenever a callee's source changes.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import uuid
from types import CodeType
from typing import Any

import numba
import numpy as np
from numba import types
from numba.core.dispatcher import Dispatcher
from numba.extending import _Intrinsic, intrinsic

from twin.control.controller import (
    MEM_R,
    MEM_SIGMA_HAT,
    MEM_SIZE,
    MEM_Z,
    MEM_ZC,
    DobcCoefficients,
    build_dobc_sample,
)
from twin.control.reference import REF_WIDTH
from twin.plant.engines.reference import (
    ReferenceStepCoefficients,
    build_reference_step,
    build_reference_step_torque,
)
from twin.plant.sensors import S_K, S_LINE, SLOT, MeasureCoefficients, build_measure, state_size

__all__ = [
    "MAGIC",
    "buffer_size",
    "build_tick",
    "control_callback",
    "jit",
    "pack_common",
    "pack_disturbance",
    "pack_mujoco",
    "pack_reference",
    "pack_sensors",
    "reference_kernel",
    "row_length",
    "sensor_block_size",
]

# ----------------------------------------------------------------------------------------
# jit with deterministic cache keys
# ----------------------------------------------------------------------------------------
_JIT_OPTIONS = {"cache": True, "nogil": True, "inline": "always"}


def _code_bytes(code: CodeType) -> bytes:
    """A canonical serialisation of a code object (``marshal`` output depends on refcounts)."""
    parts = [code.co_code, repr((code.co_names, code.co_varnames, code.co_freevars,
                                 code.co_cellvars)).encode()]
    for c in code.co_consts:
        parts.append(_code_bytes(c) if isinstance(c, CodeType) else repr(c).encode())
    return b"\x00".join(parts)


def _content_digest(f) -> str:
    """A digest of what ``f`` compiles to: bytecode, closure cells, global constants."""
    h = hashlib.sha256(_code_bytes(f.__code__))

    def feed(v: Any) -> None:
        if isinstance(v, Dispatcher | _Intrinsic):
            h.update(v._uuid.encode())
        elif isinstance(v, bool | int | float | str | tuple):
            h.update(repr(v).encode())
        elif isinstance(v, type) and hasattr(v, "_fields"):
            h.update(f"{v.__qualname__}{v._fields}".encode())
        else:
            h.update(type(v).__qualname__.encode())

    for cell in f.__closure__ or ():
        feed(cell.cell_contents)
    for name in f.__code__.co_names:
        if name in f.__globals__:
            feed(f.__globals__[name])
    return str(uuid.UUID(bytes=h.digest()[:16]))


def jit(f):
    """``numba.njit(cache=True, nogil=True)`` with a content-derived dispatcher uuid."""
    d = numba.njit(**_JIT_OPTIONS)(f)
    # private numba API; if it changes, closures merely stop hitting the cache
    with contextlib.suppress(AttributeError, AssertionError):
        d._set_uuid(_content_digest(f))
    return d


# ----------------------------------------------------------------------------------------
# raw-pointer helpers for the native callback
# ----------------------------------------------------------------------------------------
_F64P = types.CPointer(types.float64)


def _stable_intrinsic(defn):
    """``numba.extending.intrinsic`` with a uuid derived from the definition (see :func:`jit`)."""
    fn = intrinsic(defn)
    digest = hashlib.sha256(_code_bytes(defn.__code__)).digest()[:16]
    with contextlib.suppress(AttributeError, AssertionError):
        fn._set_uuid(str(uuid.UUID(bytes=digest)))
    return fn


@_stable_intrinsic
def _load_f64_ptr(typingctx, base, offset):
    """``*(double**)((char*)base + offset)``: a pointer field of a C struct."""
    sig = _F64P(types.voidptr, types.int64)

    def codegen(context, builder, signature, args):
        slot = builder.gep(args[0], [args[1]])
        return builder.load(builder.bitcast(slot, context.get_value_type(_F64P).as_pointer()))

    return sig, codegen


@_stable_intrinsic
def _load_i64(typingctx, base, offset):
    """``*(int64_t*)((char*)base + offset)``: an mjtSize field of a C struct."""
    sig = types.int64(types.voidptr, types.int64)

    def codegen(context, builder, signature, args):
        slot = builder.gep(args[0], [args[1]])
        ty = context.get_value_type(types.int64).as_pointer()
        return builder.load(builder.bitcast(slot, ty))

    return sig, codegen


@_stable_intrinsic
def _f64_field(typingctx, base, offset):
    """``(double*)((char*)base + offset)``: an mjtNum field of a C struct."""
    sig = _F64P(types.voidptr, types.int64)

    def codegen(context, builder, signature, args):
        slot = builder.gep(args[0], [args[1]])
        return builder.bitcast(slot, context.get_value_type(_F64P))

    return sig, codegen


@_stable_intrinsic
def _address_f64(typingctx, address):
    """``(double*)address`` for an integer address held in the run buffer."""
    if not isinstance(address, types.Integer):
        return None
    sig = _F64P(address)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(_F64P))

    return sig, codegen


# ----------------------------------------------------------------------------------------
# run buffer layout
# ----------------------------------------------------------------------------------------
#: First header word of a run buffer (MuJoCo: proves the userdata belongs to this path).
MAGIC = 7.0e-3 * 104729.0  # an arbitrary, non-round double

# loop header (both engines)
H_MAGIC = 0
H_ARMED = 1  # MuJoCo: 1 while the driver's stepping call runs
H_CALLS = 2  # MuJoCo: callback calls since the last advancing one
H_CALLS_PER_STEP = 3  # MuJoCo: callback calls per physics step (1, or 4 under RK4)
H_STATUS = 4  # STATUS_*
H_K = 5  # next physics step k
H_N = 6  # n_steps
H_DT = 7  # physics step [s]
H_C_STEPS = 8  # physics steps per control sample
H_R_STEPS = 9  # physics steps per record
H_C_COUNT = 10  # steps to the next control sample
H_R_COUNT = 11  # steps to the next record
H_U = 12  # u held since the last sample [V]
H_LIMIT = 13  # voltage limit of sat() [V]
H_BOUND = 14  # divergence limit
H_REC_COUNT = 15  # rows recorded
H_REC_CAP = 16  # rows the record array holds
H_N_EPS = 17  # observer order n
H_SIZE = 18  # length of the buffer
H_SIG_ADDR = 19  # MuJoCo: address of σ2 (n_steps + 1 doubles)
H_REC_ADDR = 20  # MuJoCo: address of the records (rec_cap × row_length doubles)
H_OUT_ADDR = 21  # MuJoCo: address of the outbox (OUT_SIZE doubles)
H_X = 22  # plant state x (5): the reference engine's state; MuJoCo's last read-out
H_PMSM = 27  # MuJoCo: pmsm_step state (3)
H_PMSM_CO = 30  # MuJoCo: PmsmCoefficients (8)
H_READOUT = 38  # MuJoCo: StateReadout (5)
H_ACT = 43  # MuJoCo: index of the motor in ctrl
H_NQ = 44  # MuJoCo: nq, nv, nu (array lengths)
H_NV = 45
H_NU = 46
H_REF = 47  # reference engine: ReferenceStepCoefficients (25 + 5 + 5 + 2)
H_RTAB_ADDR = 84  # MuJoCo and batches: address of the reference table (H_RTAB_ROWS × 9)
H_RTAB_ROWS = 85  # rows of the reference table (the last is held after)
# sensors (twin.plant.sensors; all 0 with sensors off): arrays owned by the caller
H_SENSORS = 86  # 1: the controller samples the measurement, 0: the exact state
H_SENS_ADDR = 87  # address of the sensor block (SB_*: coefficients, y, measure state)
H_NOISE_ADDR = 88  # address of the current noise, one per control sample [A]
H_NOISE_N = 89  # its length
H_MEAS_ADDR = 90  # address of the measured records (rec_cap × 5)
# disturbance channels and payload (appended; a zero block is the voltage channel, no payload)
H_CHANNEL = 91  # CHANNEL_CODES: 0 voltage, 1 link torque, 2 rotor torque
H_TAU_ADDR = 92  # address of τ_d (n_steps + 1 doubles) on a torque channel
H_GAMMA_R = 93  # reference engine: Γ_R of the rotor-torque column (5)
H_PAYLOAD_K = 98  # step k before which the payload's plant takes over; -1 none
H_REF_PAYLOAD = 99  # reference engine: ReferenceStepCoefficients with the payload (37)
H_GAMMA_R_PAYLOAD = 136  # reference engine: Γ_R with the payload (5)
H_DOBC = 141  # start of the DOBC state and coefficients
HEADER = H_DOBC
#: Codes of :data:`twin.config.CHANNELS` in ``H_CHANNEL``.
CHANNEL_CODES = {"voltage": 0.0, "link_torque": 1.0, "rotor_torque": 2.0}

STATUS_RUNNING = 0.0
STATUS_DONE = 1.0
STATUS_DIVERGED = 2.0
STATUS_GUARD = 3.0  # MuJoCo: the callback saw a time that is not k·dt

# outbox of the MuJoCo callback (survives MuJoCo's reset of a diverged simulation)
OUT_STATUS = 0
OUT_K = 1
OUT_REC_COUNT = 2
OUT_TIME = 3  # mjData.time seen by a guard stop [s]
OUT_X = 4  # state at a divergence (5)
OUT_SIZE = 9

# record row: t, x (5), ∫e, u, v, σ2, σ̂2, r, then ε̂ (n) and ℵ̂ (n × n, row-major)
ROW_BASE = 12

# sensor block (address H_SENS_ADDR): MeasureCoefficients (10), the last measurement y (5),
# then the state of twin.plant.sensors.measure
SB_CO = 0
SB_Y = 10
SB_STATE = 15


def row_length(n: int) -> int:
    """Length of a record row for observer order ``n``."""
    return ROW_BASE + n + n * n


def _dobc_state_size(n: int) -> int:
    return MEM_SIZE + 6 + n + n * n + 2 * n


def _dobc_coef_size(n: int) -> int:
    # K, chi_ref, M2, Fo, LB, Lm, Lp, LCh, LCbar, P2, 11 scalars
    return 6 + 6 + n + n * n + n + 6 * n + 6 * n + n + n + n * n + 11


def buffer_size(n: int) -> int:
    """Length of the run buffer for observer order ``n``."""
    return HEADER + _dobc_state_size(n) + _dobc_coef_size(n)


def _flat(v) -> list[float]:
    return np.asarray(v, dtype=float).ravel().tolist()


def pack_common(buf: np.ndarray, *, co: DobcCoefficients, n: int, n_steps: int, dt: float,
                control_steps: int, record_steps: int, limit: float, bound: float,
                rec_cap: int, x0, z0: float = 0.0, ref_rows: int = 1) -> None:
    """Fill the loop header and the DOBC part of ``buf`` (zeros elsewhere are expected).

    The DOBC state starts as :meth:`twin.control.controller.DobcController.reset` leaves it:
    ε̂ = 0, ℵ̂ = 0, ∫e = ``z0``. ``ref_rows`` is the length of the reference table
    (:meth:`twin.control.reference.SampledReference.table`) the run reads.
    """
    buf[H_MAGIC] = MAGIC
    buf[H_STATUS] = STATUS_RUNNING
    buf[H_N] = n_steps
    buf[H_DT] = dt
    buf[H_C_STEPS] = control_steps
    buf[H_R_STEPS] = record_steps
    buf[H_LIMIT] = limit
    buf[H_BOUND] = bound
    buf[H_REC_CAP] = rec_cap
    buf[H_N_EPS] = n
    buf[H_SIZE] = buffer_size(n)
    if ref_rows < 1:
        raise ValueError(f"ref_rows must be >= 1; got {ref_rows}")
    buf[H_RTAB_ROWS] = ref_rows
    buf[H_X:H_X + 5] = [float(v) for v in x0]
    o = HEADER
    buf[o + MEM_Z] = z0  # mem; χ̄, ε̂, ℵ̂, scratch stay zero
    buf[o + MEM_ZC] = z0
    o += _dobc_state_size(n)
    parts = [co.K, co.chi_ref, co.M2, co.Fo, co.LB, co.Lm, co.Lp, co.LCh, co.LCbar, co.P2,
             [co.zeta, co.aleph_sign, float(co.act_code), co.aware, co.limit, co.T, co.y_d,
              co.ramp_rate, co.gravity_torque, co.anti_windup, co.aw_gain]]
    flat = [v for p in parts for v in _flat(p)]
    if len(flat) != _dobc_coef_size(n):
        raise ValueError(f"DOBC coefficients must pack into {_dobc_coef_size(n)} numbers for "
                         f"n = {n}; got {len(flat)}")
    buf[o:o + len(flat)] = flat


def _reference_words(rco: ReferenceStepCoefficients) -> list[float]:
    return (_flat(rco.Phi) + _flat(rco.Gamma_B) + _flat(rco.Gamma_C)
            + [rco.gravity_torque, rco.half_dt])


def pack_reference(buf: np.ndarray, rco: ReferenceStepCoefficients, gamma_rotor=None,
                   payload: ReferenceStepCoefficients | None = None,
                   payload_gamma_rotor=None) -> None:
    """Write the reference engine's step constants into the header.

    ``gamma_rotor`` is Γ_R of the rotor-torque channel (zeros if None); ``payload`` and
    ``payload_gamma_rotor`` the constants once a payload is on (:func:`pack_disturbance`
    says from which step).
    """
    buf[H_REF:H_REF + 37] = _reference_words(rco)
    buf[H_GAMMA_R:H_GAMMA_R + 5] = [0.0] * 5 if gamma_rotor is None else _flat(gamma_rotor)
    if payload is not None:
        buf[H_REF_PAYLOAD:H_REF_PAYLOAD + 37] = _reference_words(payload)
        buf[H_GAMMA_R_PAYLOAD:H_GAMMA_R_PAYLOAD + 5] = _flat(payload_gamma_rotor)


def _address_word(addr: int) -> float:
    """An array address as a header word: a double holds it exactly below 2^53."""
    if not 0 < addr < 2**53:
        raise ValueError(f"array address must be in (0, 2^53); got {addr:#x}")
    return float(addr)


def pack_disturbance(buf: np.ndarray, *, channel: str, torque_addr: int = 0,
                     payload_step: int = -1) -> None:
    """Write the disturbance channel, the address of τ_d and the payload step."""
    buf[H_CHANNEL] = CHANNEL_CODES[channel]
    if channel != "voltage":
        buf[H_TAU_ADDR] = _address_word(torque_addr)
    buf[H_PAYLOAD_K] = float(payload_step)


def pack_mujoco(buf: np.ndarray, *, pmsm_state, pmsm, readout, actuator: int, nq: int,
                nv: int, nu: int, calls_per_step: int, sig_addr: int, rec_addr: int,
                out_addr: int, rtab_addr: int) -> None:
    """Write the MuJoCo part of the header (PMSM, read-out, sizes, array addresses)."""
    buf[H_PMSM:H_PMSM + 3] = [float(v) for v in pmsm_state]
    buf[H_PMSM_CO:H_PMSM_CO + 8] = [float(v) for v in pmsm]
    buf[H_READOUT:H_READOUT + 5] = [float(v) for v in readout]
    buf[H_ACT] = actuator
    buf[H_NQ], buf[H_NV], buf[H_NU] = nq, nv, nu
    buf[H_CALLS_PER_STEP] = calls_per_step
    for slot, addr in ((H_SIG_ADDR, sig_addr), (H_REC_ADDR, rec_addr), (H_OUT_ADDR, out_addr),
                       (H_RTAB_ADDR, rtab_addr)):
        buf[slot] = _address_word(addr)


def pack_table_address(buf: np.ndarray, table: np.ndarray) -> None:
    """Point the reference kernel of run ``buf`` at ``table`` (rows × REF_WIDTH, C-contiguous
    float64, kept alive by the caller while the run lasts), which it then reads instead of
    its ``rtabs`` row."""
    if table.dtype != np.float64 or not table.flags.c_contiguous or table.ndim != 2 \
            or table.shape[1] != REF_WIDTH:
        raise ValueError(f"a reference table must be C-contiguous float64 of shape "
                         f"(rows, {REF_WIDTH}); got {table.dtype}, shape {table.shape}")
    if table.shape[0] != int(buf[H_RTAB_ROWS]):
        raise ValueError(f"the table must have the run's {int(buf[H_RTAB_ROWS])} rows; got "
                         f"{table.shape[0]}")
    buf[H_RTAB_ADDR] = _address_word(table.ctypes.data)


def sensor_block_size(latency: int) -> int:
    """Length of the sensor block (``SB_*``) for a latency of ``latency`` control periods."""
    return SB_STATE + state_size(latency)


def pack_sensors(buf: np.ndarray, *, coefficients: MeasureCoefficients, block: np.ndarray,
                 noise: np.ndarray, measured: np.ndarray) -> None:
    """Turn the sensors on in ``buf``: the block, noise and measured-record array addresses.

    ``block`` (:func:`sensor_block_size`) is filled here (coefficients, zero state);
    ``noise`` holds one value per control sample [A]; ``measured`` (rec_cap × 5) receives
    the measurement the controller saw at each record. The caller keeps all three alive.
    """
    if block.size != sensor_block_size(coefficients.latency):
        raise ValueError(f"sensor block must have {sensor_block_size(coefficients.latency)} "
                         f"entries; got {block.size}")
    block[:] = 0.0
    block[SB_CO:SB_CO + 10] = [float(v) for v in coefficients]
    buf[H_SENSORS] = 1.0
    buf[H_NOISE_N] = noise.size
    for slot, a in ((H_SENS_ADDR, block), (H_NOISE_ADDR, noise), (H_MEAS_ADDR, measured)):
        if a.dtype != np.float64 or not a.flags.c_contiguous:
            raise ValueError("sensor arrays must be C-contiguous float64")
        buf[slot] = _address_word(a.ctypes.data)


# ----------------------------------------------------------------------------------------
# compiled pieces (restricted style; compiled only)
# ----------------------------------------------------------------------------------------
def build_views(jit_fn):
    """``dobc_views(buf) -> (mem, chi, eps_hat, aleph_hat, work, co)`` over a run buffer.

    The 2-D blocks are made with ``carray`` at their address rather than ``reshape``
    (numba's reshape goes through a C helper: ~0.1 µs per call for the six blocks, which
    the MuJoCo callback would pay every step).
    """

    def block(buf, o, rows, cols):
        return numba.carray(_address_f64(buf.ctypes.data + 8 * o), (rows, cols))

    block = jit_fn(block)

    def dobc_views(buf):
        n = int(buf[H_N_EPS])
        o = HEADER
        mem = buf[o:o + MEM_SIZE]
        o += MEM_SIZE
        chi = buf[o:o + 6]
        o += 6
        eps_hat = buf[o:o + n]
        o += n
        aleph_hat = block(buf, o, n, n)
        o += n * n
        work = buf[o:o + 2 * n]
        o += 2 * n
        K = buf[o:o + 6]
        o += 6
        chi_ref = buf[o:o + 6]
        o += 6
        M2 = buf[o:o + n]
        o += n
        Fo = block(buf, o, n, n)
        o += n * n
        LB = buf[o:o + n]
        o += n
        Lm = block(buf, o, n, 6)
        o += 6 * n
        Lp = block(buf, o, n, 6)
        o += 6 * n
        LCh = buf[o:o + n]
        o += n
        LCbar = buf[o:o + n]
        o += n
        P2 = block(buf, o, n, n)
        o += n * n
        co = DobcCoefficients(K, chi_ref, M2, Fo, LB, Lm, Lp, LCh, LCbar, P2, buf[o],
                              buf[o + 1], int(buf[o + 2]), buf[o + 3], buf[o + 4], buf[o + 5],
                              buf[o + 6], buf[o + 7], buf[o + 8], buf[o + 9], buf[o + 10])
        return mem, chi, eps_hat, aleph_hat, work, co

    return jit_fn(dobc_views)


def build_sensor_views(jit_fn):
    """``sensor_views(buf) -> (on, state, noise, mco, y, measured)``: the sensors of a run buffer.

    ``on`` is ``H_SENSORS`` as a bool, read once (a loop-invariant flag, where the header
    word is reloaded at every test). The arrays whose addresses the header holds
    (:func:`pack_sensors`): the state of
    :func:`twin.plant.sensors.measure`, the current noise, the block's last-measurement slot
    ``y`` (5) and the measured records (rec_cap × 5), with the
    :class:`twin.plant.sensors.MeasureCoefficients` read from the block. None of it changes
    during a run, so a driver builds it once per call (the reference kernel: per run
    segment) rather than every sample. With sensors off: empty arrays and zero coefficients.
    """

    def sensor_views(buf):
        if buf[H_SENSORS] == 0.0:
            empty = buf[:0]
            mco = MeasureCoefficients(0.0, 0.0, 0, 0.0, 0.0, 0, 0.0, 0.0, 0.0, 0)
            return (False, empty, empty, mco, empty,
                    numba.carray(_address_f64(buf.ctypes.data), (0, 5)))
        c = SB_CO
        head = numba.carray(_address_f64(int(buf[H_SENS_ADDR])), (SB_STATE,))
        latency = int(head[c + 9])
        sb = numba.carray(_address_f64(int(buf[H_SENS_ADDR])),
                          (SB_STATE + S_LINE + SLOT * (latency + 1),))
        mco = MeasureCoefficients(sb[c], sb[c + 1], int(sb[c + 2]), sb[c + 3], sb[c + 4],
                                  int(sb[c + 5]), sb[c + 6], sb[c + 7], sb[c + 8], latency)
        noise = numba.carray(_address_f64(int(buf[H_NOISE_ADDR])), (int(buf[H_NOISE_N]),))
        measured = numba.carray(_address_f64(int(buf[H_MEAS_ADDR])), (int(buf[H_REC_CAP]), 5))
        return True, sb[SB_STATE:], noise, mco, sb[SB_Y:SB_Y + 5], measured

    return jit_fn(sensor_views)


def build_sense(jit_fn):
    """``sense(k, x, buf, sensors) -> y``: one sensor sample at step k (:mod:`twin.plant.sensors`).

    The same :func:`twin.plant.sensors.build_measure` source as the Python loop's
    :class:`twin.plant.sensors.SensorModel`, on ``sensors`` (:func:`build_sensor_views`);
    ``y`` (5) is the block's last-measurement slot, also what a record writes.
    """
    measure = build_measure(jit_fn)

    def sense(k, x, buf, sensors):
        _, state, noise, mco, y, _ = sensors
        # the sample counter is >= 0: an unsigned index drops numba's negative-index wrap
        m = measure(x, k * buf[H_DT], state, noise[np.uint64(int(state[S_K]))], mco)
        y[0] = m[0]
        y[1] = m[1]
        y[2] = m[2]
        y[3] = m[3]
        y[4] = m[4]
        return y

    return jit_fn(sense)


def build_tick(jit_fn, sensors_on=None):
    """``tick(k, x, buf, mem, chi, eps_hat, aleph_hat, work, co, sig_k, ref, rec, sensors) -> v``.

    Physics step k of :func:`twin.sim.loop.run_loop` up to (not including) the engine step,
    with the measured state ``x`` (5): sample the DOBC if due (u held in the header; ``ref``
    the reference table, ``H_RTAB_ROWS`` × ``REF_WIDTH``; with ``H_SENSORS`` set it sees the
    measurement of ``sensors``, :func:`build_sensor_views`),
    v = sat(u + σ2[k]), and if a record is due check divergence (status
    :data:`STATUS_DIVERGED`, nothing recorded) or write row ``H_REC_COUNT`` of ``rec``.
    Returns v [V]; the caller steps the engine with it unless the status changed.

    ``sensors_on`` None: the run's flag ``sensors[0]`` decides at every sample; True or
    False: a build constant, so the compiled tick holds only the one path (the reference
    kernel builds both and picks one per run segment).
    """
    sample = build_dobc_sample(jit_fn)
    sense = build_sense(jit_fn)
    if sensors_on is None:
        def sensing(sensors):
            return sensors[0]
    else:
        constant = bool(sensors_on)

        def sensing(sensors):
            return constant
    sensing = jit_fn(sensing)

    def tick(k, x, buf, mem, chi, eps_hat, aleph_hat, work, co, sig_k, ref, rec, sensors):
        if buf[H_C_COUNT] == 0.0:
            if not sensing(sensors):
                buf[H_U] = sample(x, mem, chi, eps_hat, aleph_hat, work, co, ref)
            else:
                # Departs from (9), (10) and (17) as printed (they read the exact state):
                # with sensors on the controller sees only what the drive measures
                buf[H_U] = sample(sense(k, x, buf, sensors), mem, chi, eps_hat, aleph_hat,
                                  work, co, ref)
            buf[H_C_COUNT] = buf[H_C_STEPS]
        buf[H_C_COUNT] -= 1.0
        u = buf[H_U]
        v = u + sig_k
        limit = buf[H_LIMIT]
        if v > limit:
            v = limit
        elif v < -limit:
            v = -limit
        if buf[H_R_COUNT] == 0.0:
            bound = buf[H_BOUND]
            if not (abs(x[0]) < bound and abs(x[1]) < bound and abs(x[2]) < bound
                    and abs(x[3]) < bound and abs(x[4]) < bound):
                buf[H_STATUS] = STATUS_DIVERGED
                return v
            row = rec[int(buf[H_REC_COUNT])]
            row[0] = k * buf[H_DT]
            row[1] = x[0]
            row[2] = x[1]
            row[3] = x[2]
            row[4] = x[3]
            row[5] = x[4]
            row[6] = mem[MEM_ZC]
            row[7] = u
            row[8] = v
            row[9] = sig_k
            row[10] = mem[MEM_SIGMA_HAT]
            row[11] = mem[MEM_R]
            n = len(eps_hat)
            for j in range(n):
                row[ROW_BASE + j] = eps_hat[j]
            for i in range(n):
                for j in range(n):
                    row[ROW_BASE + n + i * n + j] = aleph_hat[i, j]
            if sensing(sensors):  # the measurement the controller saw last
                y = sensors[4]
                meas = sensors[5][int(buf[H_REC_COUNT])]
                for i in range(5):
                    meas[i] = y[i]
            buf[H_REC_COUNT] += 1.0
            buf[H_R_COUNT] = buf[H_R_STEPS]
        buf[H_R_COUNT] -= 1.0
        return v

    return jit_fn(tick)


def _build_advance(jit_fn, sensors_on):
    """``advance(k, stop, x, buf, ..., sensors) -> k``: the reference engine's steps k .. stop-1.

    One loop per value of ``sensors_on`` (:func:`build_tick`), so that the loop without
    sensors compiles with none of their code and the one with them without the tests.
    Returns the next step; stops early (at the step it was on) when the status changes.
    """
    tick = build_tick(jit_fn, sensors_on)
    step = build_reference_step(jit_fn)
    step_torque = build_reference_step_torque(jit_fn)
    coefficients = build_reference_coefficients(jit_fn)

    def advance(k, stop, n_steps, x, buf, mem, chi, eps_hat, aleph_hat, work, co, sig, ref, rec,
                sensors, k_payload, rco, gamma_r, channel, tau):
        while k < stop:
            v = tick(k, x, buf, mem, chi, eps_hat, aleph_hat, work, co, sig[k], ref, rec,
                     sensors)
            if buf[H_STATUS] != STATUS_RUNNING:
                return k
            if k < n_steps:
                if k == k_payload:
                    rco = coefficients(buf, H_REF_PAYLOAD)
                    gamma_r = buf[H_GAMMA_R_PAYLOAD:H_GAMMA_R_PAYLOAD + 5]
                if channel == 0.0:
                    step(x, v, rco)  # the engine's step, eq. (4)
                elif channel == 1.0:
                    step_torque(x, v, tau[k], 0.0, rco, gamma_r)  # link torque through C
                else:
                    step_torque(x, v, 0.0, tau[k], rco, gamma_r)  # rotor torque through E_R
            k += 1
        return k

    return jit_fn(advance)


def build_reference_coefficients(jit_fn):
    """``coefficients(buf, at)``: the ReferenceStepCoefficients stored at ``buf[at:]``."""

    def coefficients(buf, at):
        return ReferenceStepCoefficients(numba.carray(_address_f64(buf.ctypes.data + 8 * at),
                                                      (5, 5)),
                                         buf[at + 25:at + 30], buf[at + 30:at + 35],
                                         buf[at + 35], buf[at + 36])

    return jit_fn(coefficients)


def _build_reference_kernel(jit_fn, sensors_on: bool):
    """The reference kernel for the runs whose sensors are ``sensors_on`` (it skips others).

    One kernel per setting, each compiled on first use (:func:`reference_kernel`): a run
    without sensors compiles only the loop without them, as before the sensors existed.
    """
    views = build_views(jit_fn)
    sensor_views = build_sensor_views(jit_fn)
    advance = _build_advance(jit_fn, bool(sensors_on))
    coefficients = build_reference_coefficients(jit_fn)
    mine = bool(sensors_on)

    def run_one(buf, sig, rtab, rec, k_stop):
        buf = numba.carray(_address_f64(buf.ctypes.data), buf.shape)
        sig = numba.carray(_address_f64(sig.ctypes.data), sig.shape)
        if buf[H_RTAB_ADDR] == 0.0:  # the table is rtab (a single run)
            ref = numba.carray(_address_f64(rtab.ctypes.data),
                               (int(buf[H_RTAB_ROWS]), REF_WIDTH))
        else:  # the run's own table, by address (a batch: nothing copied)
            ref = numba.carray(_address_f64(int(buf[H_RTAB_ADDR])),
                               (int(buf[H_RTAB_ROWS]), REF_WIDTH))
        rec = numba.carray(_address_f64(rec.ctypes.data), rec.shape)
        mem, chi, eps_hat, aleph_hat, work, co = views(buf)
        sensors = sensor_views(buf)
        x = buf[H_X:H_X + 5]
        n_steps = int(buf[H_N])
        k = int(buf[H_K])
        stop = min(k_stop, n_steps + 1)
        # the payload's constants from step k_p on (the engine's change_plant)
        k_payload = int(buf[H_PAYLOAD_K])
        after = k_payload >= 0 and k > k_payload
        rco = coefficients(buf, H_REF_PAYLOAD if after else H_REF)
        gamma_r = buf[H_GAMMA_R_PAYLOAD:H_GAMMA_R_PAYLOAD + 5] if after else \
            buf[H_GAMMA_R:H_GAMMA_R + 5]
        channel = buf[H_CHANNEL]
        tau = numba.carray(_address_f64(int(buf[H_TAU_ADDR])), (n_steps + 1,)) \
            if channel != 0.0 else sig
        k = advance(k, stop, n_steps, x, buf, mem, chi, eps_hat, aleph_hat, work, co, sig, ref,
                    rec, sensors, k_payload, rco, gamma_r, channel, tau)
        buf[H_K] = k
        if buf[H_STATUS] == STATUS_RUNNING and k > n_steps:
            buf[H_STATUS] = STATUS_DONE

    run_one = jit_fn(run_one)

    def run_many(bufs, sigs, rtabs, recs, k_stop):
        for i in range(bufs.shape[0]):
            if bufs[i, H_STATUS] == STATUS_RUNNING and (bufs[i, H_SENSORS] != 0.0) == mine:
                run_one(bufs[i], sigs[i], rtabs[i], recs[i], k_stop)

    return jit_fn(run_many)


@functools.cache
def reference_kernel_for(sensors_on: bool):
    """The compiled reference kernel of the runs with sensors on (True) or off (False)."""
    return _build_reference_kernel(jit, bool(sensors_on))


@functools.cache
def reference_kernel():
    """``run(bufs, sigs, rtabs, recs, k_stop)``: advance every running scenario to ``k_stop``.

    ``bufs`` (N × S) run buffers, ``sigs`` (N × (n_steps_max + 1)) σ2 on the physics grid,
    ``rtabs`` (N × rows_max × REF_WIDTH) reference tables (scenario i reads its first
    ``bufs[i, H_RTAB_ROWS]`` rows; where ``bufs[i, H_RTAB_ADDR]`` is set, from that address
    instead, :func:`pack_table_address`, and ``rtabs[i]`` is not read),
    ``recs`` (N × rec_cap × row_length_max) record rows; scenario i runs steps
    ``bufs[i, H_K]`` .. ``min(k_stop, n_i + 1) - 1``. Runs with sensors off and on go to
    two compiled kernels (:func:`reference_kernel_for`), each compiled (or loaded from the
    cache) the first time a batch has such a run.
    """

    def run(bufs, sigs, rtabs, recs, k_stop):
        running = bufs[:, H_STATUS] == STATUS_RUNNING
        sensing = bufs[:, H_SENSORS] != 0.0
        for on in (False, True):
            if np.any(running & (sensing == on)):
                reference_kernel_for(on)(bufs, sigs, rtabs, recs, k_stop)

    return run


def _build_control(jit_fn, off_time: int, off_qpos: int, off_qvel: int, off_qacc: int,
                   off_ctrl: int, off_userdata: int, off_nuserdata: int, off_qfrc: int):
    from twin.plant.engines.mujoco import (
        PmsmCoefficients,
        StateReadout,
        build_pmsm_step,
        build_state_readout,
    )

    tick = build_tick(jit_fn)
    views = build_views(jit_fn)
    sensor_views = build_sensor_views(jit_fn)
    pmsm_step = build_pmsm_step(jit_fn)
    readout = build_state_readout(jit_fn)

    def control(m, d):
        if _load_i64(m, off_nuserdata) < HEADER:
            return  # not a model of this path: userdata too small
        p = _load_f64_ptr(d, off_userdata)
        head = numba.carray(p, (HEADER,))
        if head[H_MAGIC] != MAGIC or head[H_ARMED] == 0.0:
            return
        calls = head[H_CALLS] + 1.0
        head[H_CALLS] = 0.0 if calls >= head[H_CALLS_PER_STEP] else calls
        if calls != 1.0 or head[H_STATUS] != STATUS_RUNNING:
            return  # an RK4 stage call, or a finished run
        size = int(head[H_SIZE])
        if size > _load_i64(m, off_nuserdata):
            head[H_STATUS] = STATUS_GUARD
            return
        buf = numba.carray(p, (size,))
        out = numba.carray(_address_f64(int(buf[H_OUT_ADDR])), (OUT_SIZE,))
        k = int(buf[H_K])
        dt = buf[H_DT]
        t = numba.carray(_f64_field(d, off_time), (1,))[0]
        if abs(t - k * dt) > 0.25 * dt:
            buf[H_STATUS] = STATUS_GUARD
            out[OUT_STATUS] = STATUS_GUARD
            out[OUT_TIME] = t
            out[OUT_K] = k
            return
        n_steps = int(buf[H_N])
        qpos = numba.carray(_load_f64_ptr(d, off_qpos), (int(buf[H_NQ]),))
        qvel = numba.carray(_load_f64_ptr(d, off_qvel), (int(buf[H_NV]),))
        qacc = numba.carray(_load_f64_ptr(d, off_qacc), (int(buf[H_NV]),))
        ctrl = numba.carray(_load_f64_ptr(d, off_ctrl), (int(buf[H_NU]),))
        n = int(buf[H_N_EPS])
        sig = numba.carray(_address_f64(int(buf[H_SIG_ADDR])), (n_steps + 1,))
        ref = numba.carray(_address_f64(int(buf[H_RTAB_ADDR])),
                           (int(buf[H_RTAB_ROWS]), REF_WIDTH))
        rec = numba.carray(_address_f64(int(buf[H_REC_ADDR])),
                           (int(buf[H_REC_CAP]), ROW_BASE + n + n * n))
        ro = StateReadout(int(buf[H_READOUT]), int(buf[H_READOUT + 1]),
                          int(buf[H_READOUT + 2]), int(buf[H_READOUT + 3]),
                          buf[H_READOUT + 4])
        c = H_PMSM_CO
        pco = PmsmCoefficients(buf[c], buf[c + 1], buf[c + 2], buf[c + 3], buf[c + 4],
                               buf[c + 5], buf[c + 6], buf[c + 7])
        pm = buf[H_PMSM:H_PMSM + 3]
        x = buf[H_X:H_X + 5]
        readout(x, qpos, qvel, qacc, pm[0], ro)  # the engine's state()
        mem, chi, eps_hat, aleph_hat, work, co = views(buf)
        v = tick(k, x, buf, mem, chi, eps_hat, aleph_hat, work, co, sig[k], ref, rec,
                 sensor_views(buf))
        out[OUT_REC_COUNT] = buf[H_REC_COUNT]
        if buf[H_STATUS] != STATUS_RUNNING:
            out[OUT_STATUS] = buf[H_STATUS]
            out[OUT_K] = k
            for i in range(5):
                out[OUT_X + i] = x[i]
            return
        if k < n_steps:
            ctrl[int(buf[H_ACT])] = pmsm_step(pm, qvel[ro.rotor_v], v, pco)  # engine's step(v)
            channel = buf[H_CHANNEL]
            if channel != 0.0:  # the engine's step_torque: τ_d in qfrc_applied
                qfrc = numba.carray(_load_f64_ptr(d, off_qfrc), (int(buf[H_NV]),))
                tau = numba.carray(_address_f64(int(buf[H_TAU_ADDR])), (n_steps + 1,))
                if channel == 1.0:
                    qfrc[ro.link_v] = tau[k]
                    qfrc[ro.rotor_v] = 0.0
                else:
                    qfrc[ro.link_v] = 0.0
                    qfrc[ro.rotor_v] = tau[k]
        k += 1
        buf[H_K] = k
        out[OUT_K] = k
        if k > n_steps:
            buf[H_STATUS] = STATUS_DONE
            out[OUT_STATUS] = STATUS_DONE

    return numba.cfunc(types.void(types.voidptr, types.voidptr), cache=True)(control)


@functools.cache
def control_callback(layout):
    """The native ``mjcb_control`` (a numba cfunc) for a native layout.

    ``layout`` is a :class:`twin.plant.engines.native.NativeLayout`.

    Pass ``control_callback(layout).ctypes`` to ``mujoco.set_mjcb_control``. Compiles (or
    loads from the cache) on the first call for a layout.
    """
    return _build_control(jit, layout.time, layout.qpos, layout.qvel, layout.qacc, layout.ctrl,
                          layout.userdata, layout.nuserdata, layout.qfrc_applied)
