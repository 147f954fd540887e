"""Experiment: a structure-of-arrays (SoA) reference batch kernel, against today's kernel.

docs/performance.md reports what this measured. Today's kernel
(:func:`twin.sim.kernels.reference_kernel`) runs one scenario at a time, all of its steps, with
its state in one run buffer. This experiment keeps the *same buffer words* but transposes them:
a block of NB scenarios is an (S, NB) array whose row w holds word w of every scenario, and
each physics step runs all NB scenarios in lockstep, phase by phase:

1. a scalar loop over the block for the libm calls (sin of the sample's h, sin of the plant
   step's midpoint gravity, Ψ(ε̂): tanh/atan for AH) and the gathers of σ2[k] and the
   reference row (these cannot be vectorised without changing libm, so bit-identity holds);
2. vector loops over the block for everything else (observer (9), adaptive law (17),
   controller (10), the plant's Φ x + Γ_B v + Γ_C h, eq. (4)), writing into a second buffer
   and copying back, so that LLVM sees no aliasing between the rows it reads and writes;
3. records and the divergence check every record period (scalar).

The arithmetic per scenario is the oracle's, in the oracle's order (no reassociation, no
FMA contraction), so the results are bit-identical to the per-scenario kernel and hence to
the Python loop; ``main`` checks that on the whole batch before it times anything.
NB is a compile-time constant: with a runtime NB the row strides are unknown and LLVM gives up
vectorising the big loops (too many runtime alias checks). This restates the model outside the
restricted-style sources (a second copy), and handles only what the bench batch needs: a group
with one observer order, activation, anti-windup and saturation-awareness, the voltage channel,
no payload, no sensors, one n_steps and N divisible by NB (:func:`uniform` checks).

Reads internal offsets of :mod:`twin.sim.kernels` (an experiment, not an API).

    python scripts/bench_soa_kernel.py [--n 1000] [--duration 0.2] [--block 200] [--repeats 7]
"""

from __future__ import annotations

import argparse
import functools
import math
import time

import numba
import numpy as np

from twin.control.controller import (
    MEM_E,
    MEM_EXCESS,
    MEM_H,
    MEM_K,
    MEM_R,
    MEM_SIGMA_HAT,
    MEM_SIZE,
    MEM_STARTED,
    MEM_U,
    MEM_W,
    MEM_Z,
    MEM_ZC,
)
from twin.control.reference import REF_FF, REF_R, REF_STATE
from twin.plant.disturbance import ITW_NEGATIVE, ITW_SLOPE, WN_SLOPE
from twin.sim import kernels as K_  # noqa: N812 (short: the offsets are read everywhere)
from twin.sim.kernels import _address_f64


def scratch_rows(n):
    """Rows of the scratch array t of :func:`soa_kernel` for observer order n."""
    return 16 + 3 * n + n * n


@functools.cache
def soa_kernel(n: int, code: int, anti_windup: int, aware: bool):
    """The lockstep step loop over one block ``B`` (S x NB: word w of scenario s at B[w, s])."""
    H = K_.HEADER
    MEM = H
    CHI = H + MEM_SIZE
    EPS = CHI + 6
    AL = EPS + n
    WORK = AL + n * n
    CO = H + K_._dobc_state_size(n)
    KK = CO
    CREF = KK + 6
    M2 = CREF + 6
    FO = M2 + n
    LB = FO + n * n
    LM = LB + n
    LP = LM + 6 * n
    LCH = LP + 6 * n
    LCB = LCH + n
    P2 = LCB + n
    SC = P2 + n * n
    ZETA, SIGN, LIMIT, T, GT, AWG = SC, SC + 1, SC + 4, SC + 5, SC + 8, SC + 10
    HX = K_.H_X
    RF = K_.H_REF
    PHI, GB, GC, GTP, HDT = RF, RF + 25, RF + 30, RF + 35, RF + 36
    n2 = n * n
    R0 = K_.ROW_BASE

    @numba.njit(cache=False, nogil=True, fastmath=False, boundscheck=False, inline="always")
    def run(B, sigs, rtabs, recs, k_stop, n_steps, c_steps, r_steps, t, alive, snap, B2):
        N = B.shape[1]
        # rows of the scratch t (rows, N)
        SIN0, G, R, FF, XR, PSI = 0, 1, 2, 3, 4, 9
        NEW = 9 + n  # new eps (n)
        k = int(B[K_.H_K, 0])
        c_count = B[K_.H_C_COUNT, 0]
        r_count = B[K_.H_R_COUNT, 0]
        stop = min(k_stop, n_steps + 1)
        for s in range(N):
            alive[s] = 1.0 if B[K_.H_STATUS, s] == K_.STATUS_RUNNING else 0.0
        while k < stop:
            # scalar pass: libm calls and gathers (depend on x_k and ε̂ at the previous sample)
            sample = c_count == 0.0
            for s in range(N):
                x0 = B[HX, s]
                x1 = B[HX + 1, s]
                t[G, s] = -B[GTP, s] * math.sin(x0 + B[HDT, s] * x1)
                if sample:
                    t[SIN0, s] = math.sin(x0)
                    j = int(B[MEM + MEM_K, s])
                    last = int(B[K_.H_RTAB_ROWS, s]) - 1
                    if j > last:
                        j = last
                    row = rtabs[s, j]
                    t[R, s] = row[REF_R]
                    t[FF, s] = row[REF_FF]
                    for q in range(5):
                        t[XR + q, s] = row[REF_STATE + q]
                    for q in range(n):
                        e = B[EPS + q, s]
                        if code == 1:
                            p = math.tanh(e) if q == 0 else math.atan(e)
                        elif code == 2:
                            p = 1.0 / (1.0 + math.exp(-ITW_SLOPE * e)) if e >= 0.0 else ITW_NEGATIVE
                        elif code == 3:
                            p = math.tanh(WN_SLOPE * e)
                        else:
                            p = e
                        t[PSI + q, s] = p
            if sample:
                started = B[MEM + MEM_STARTED, 0] > 0.0  # lockstep: the same for all
                if started:
                    for s in range(N):
                        x0 = B[HX, s]
                        r_new = t[R, s]
                        e_new = x0 - r_new
                        h_new = -B[GT, s] * t[SIN0, s]
                        Tm = B[T, s]
                        inc = 0.5 * Tm * (B[MEM + MEM_E, s] + e_new)
                        z_new = B[MEM + MEM_Z, s] + inc
                        # observer step
                        norm = 0.0
                        for q in range(n):
                            e = B[EPS + q, s]
                            norm += e * e
                        norm = math.sqrt(norm)
                        w_prev = B[MEM + MEM_W, s]
                        h_sum = B[MEM + MEM_H, s] + h_new
                        r_mid = 0.5 * (B[MEM + MEM_R, s] + r_new)
                        sign = B[SIGN, s]
                        for i in range(n):
                            rate = B[LB + i, s] * w_prev + B[LCB + i, s] * r_mid
                            for q in range(n):
                                rate += (B[FO + i * n + q, s] * B[EPS + q, s]
                                         + sign * B[AL + i * n + q, s] * t[PSI + q, s])
                            mo = LM + 6 * i
                            po = LP + 6 * i
                            t[NEW + i, s] = (B[EPS + i, s] + Tm * rate + B[LCH + i, s] * h_sum
                                             + B[mo, s] * x0 + B[mo + 1, s] * B[HX + 1, s]
                                             + B[mo + 2, s] * B[HX + 2, s]
                                             + B[mo + 3, s] * B[HX + 3, s]
                                             + B[mo + 4, s] * B[HX + 4, s]
                                             + B[mo + 5, s] * z_new
                                             + B[po, s] * B[CHI, s] + B[po + 1, s] * B[CHI + 1, s]
                                             + B[po + 2, s] * B[CHI + 2, s]
                                             + B[po + 3, s] * B[CHI + 3, s]
                                             + B[po + 4, s] * B[CHI + 4, s]
                                             + B[po + 5, s] * B[CHI + 5, s])
                        zeta = B[ZETA, s]
                        for i in range(n):
                            p2e = 0.0
                            for q in range(n):
                                p2e += B[P2 + i * n + q, s] * B[EPS + q, s]
                            p2e *= zeta
                            for q in range(n):
                                a = B[AL + i * n + q, s]
                                B2[AL + i * n + q, s] = a + Tm * (p2e * t[PSI + q, s] - norm * a)
                        for i in range(n):
                            B2[EPS + i, s] = t[NEW + i, s]
                        for q in range(n):  # the oracle's scratch: Ψ(ε̂), then the new ε̂
                            B2[WORK + q, s] = t[PSI + q, s]
                            B2[WORK + n + q, s] = t[NEW + q, s]
                        if anti_windup == 2:
                            zc_new = (B[MEM + MEM_ZC, s] + inc
                                      + Tm * B[MEM + MEM_EXCESS, s] * B[AWG, s])
                        else:
                            zc_new = B[MEM + MEM_ZC, s] + inc
                        B2[MEM + MEM_K, s] = B[MEM + MEM_K, s] + 1.0
                        B2[MEM + MEM_R, s] = r_new
                        B2[CHI, s] = x0
                        B2[CHI + 1, s] = B[HX + 1, s]
                        B2[CHI + 2, s] = B[HX + 2, s]
                        B2[CHI + 3, s] = B[HX + 3, s]
                        B2[CHI + 4, s] = B[HX + 4, s]
                        B2[CHI + 5, s] = z_new
                        B2[MEM + MEM_Z, s] = z_new
                        B2[MEM + MEM_E, s] = e_new
                        B2[MEM + MEM_H, s] = h_new
                        sigma_hat = 0.0
                        for i in range(n):
                            sigma_hat += B[M2 + i, s] * t[NEW + i, s]
                        u = (B[KK, s] * (x0 - B[CREF, s] * t[XR, s])
                             + B[KK + 1, s] * (B[HX + 1, s] - B[CREF + 1, s] * t[XR + 1, s])
                             + B[KK + 2, s] * (B[HX + 2, s] - B[CREF + 2, s] * t[XR + 2, s])
                             + B[KK + 3, s] * (B[HX + 3, s] - B[CREF + 3, s] * t[XR + 3, s])
                             + B[KK + 4, s] * (B[HX + 4, s] - B[CREF + 4, s] * t[XR + 4, s])
                             + B[KK + 5, s] * (zc_new - B[CREF + 5, s] * r_new) - sigma_hat)
                        u += t[FF, s]
                        lim = B[LIMIT, s]
                        if anti_windup == 1 and inc != 0.0:
                            cmd = u + sigma_hat
                            push = B[KK + 5, s] * inc
                            if (cmd > lim and push > 0.0) or (cmd < -lim and push < 0.0):
                                u -= push
                                zc_new = B[MEM + MEM_ZC, s]
                        B2[MEM + MEM_ZC, s] = zc_new
                        w = u
                        if aware:
                            sat = u + sigma_hat
                            if sat > lim:
                                sat = lim
                            elif sat < -lim:
                                sat = -lim
                            w = sat - sigma_hat
                        cmd = u + sigma_hat
                        clipped = cmd
                        if clipped > lim:
                            clipped = lim
                        elif clipped < -lim:
                            clipped = -lim
                        B2[MEM + MEM_EXCESS, s] = clipped - cmd
                        B2[MEM + MEM_W, s] = w
                        B2[MEM + MEM_U, s] = u
                        B2[MEM + MEM_SIGMA_HAT, s] = sigma_hat
                        B2[K_.H_U, s] = u
                    for row in (MEM + MEM_K, MEM + MEM_R, MEM + MEM_Z, MEM + MEM_E,
                                MEM + MEM_H, MEM + MEM_ZC, MEM + MEM_EXCESS, MEM + MEM_W,
                                MEM + MEM_U, MEM + MEM_SIGMA_HAT, K_.H_U):
                        dst, src = B[row], B2[row]
                        for s in range(N):
                            dst[s] = src[s]
                    for row in range(CHI, WORK + 2 * n):
                        dst, src = B[row], B2[row]
                        for s in range(N):
                            dst[s] = src[s]
                else:
                    for s in range(N):
                        x0 = B[HX, s]
                        r_new = t[R, s]
                        e_new = x0 - r_new
                        h_new = -B[GT, s] * t[SIN0, s]
                        Tm = B[T, s]
                        inc = 0.0
                        z_new = B[MEM + MEM_Z, s]
                        zc_new = B[MEM + MEM_ZC, s]
                        B[MEM + MEM_STARTED, s] = 1.0
                        B[MEM + MEM_K, s] += 1.0
                        B[MEM + MEM_R, s] = r_new
                        B[CHI, s] = x0
                        B[CHI + 1, s] = B[HX + 1, s]
                        B[CHI + 2, s] = B[HX + 2, s]
                        B[CHI + 3, s] = B[HX + 3, s]
                        B[CHI + 4, s] = B[HX + 4, s]
                        B[CHI + 5, s] = z_new
                        B[MEM + MEM_Z, s] = z_new
                        B[MEM + MEM_E, s] = e_new
                        B[MEM + MEM_H, s] = h_new
                        sigma_hat = 0.0
                        for i in range(n):
                            sigma_hat += B[M2 + i, s] * B[EPS + i, s]
                        u = (B[KK, s] * (x0 - B[CREF, s] * t[XR, s])
                             + B[KK + 1, s] * (B[HX + 1, s] - B[CREF + 1, s] * t[XR + 1, s])
                             + B[KK + 2, s] * (B[HX + 2, s] - B[CREF + 2, s] * t[XR + 2, s])
                             + B[KK + 3, s] * (B[HX + 3, s] - B[CREF + 3, s] * t[XR + 3, s])
                             + B[KK + 4, s] * (B[HX + 4, s] - B[CREF + 4, s] * t[XR + 4, s])
                             + B[KK + 5, s] * (zc_new - B[CREF + 5, s] * r_new) - sigma_hat)
                        u += t[FF, s]
                        lim = B[LIMIT, s]
                        if anti_windup == 1 and inc != 0.0:
                            cmd = u + sigma_hat
                            push = B[KK + 5, s] * inc
                            if (cmd > lim and push > 0.0) or (cmd < -lim and push < 0.0):
                                u -= push
                                zc_new = B[MEM + MEM_ZC, s]
                        B[MEM + MEM_ZC, s] = zc_new
                        w = u
                        if aware:
                            sat = u + sigma_hat
                            if sat > lim:
                                sat = lim
                            elif sat < -lim:
                                sat = -lim
                            w = sat - sigma_hat
                        cmd = u + sigma_hat
                        clipped = cmd
                        if clipped > lim:
                            clipped = lim
                        elif clipped < -lim:
                            clipped = -lim
                        B[MEM + MEM_EXCESS, s] = clipped - cmd
                        B[MEM + MEM_W, s] = w
                        B[MEM + MEM_U, s] = u
                        B[MEM + MEM_SIGMA_HAT, s] = sigma_hat
                        B[K_.H_U, s] = u
                c_count = float(c_steps)
            c_count -= 1.0
            # v = sat(u + σ2[k]) (t[R] reused)
            for s in range(N):
                v = B[K_.H_U, s] + sigs[s, k]
                lim = B[K_.H_LIMIT, s]
                if v > lim:
                    v = lim
                elif v < -lim:
                    v = -lim
                t[R, s] = v
            if r_count == 0.0:
                for s in range(N):
                    if alive[s] == 0.0:
                        continue
                    bound = B[K_.H_BOUND, s]
                    if not (abs(B[HX, s]) < bound and abs(B[HX + 1, s]) < bound
                            and abs(B[HX + 2, s]) < bound and abs(B[HX + 3, s]) < bound
                            and abs(B[HX + 4, s]) < bound):
                        alive[s] = 0.0
                        B[K_.H_STATUS, s] = K_.STATUS_DIVERGED
                        B[K_.H_K, s] = k
                        B[K_.H_C_COUNT, s] = c_count
                        B[K_.H_R_COUNT, s] = r_count
                        for q in range(B.shape[0]):
                            snap[s, q] = B[q, s]
                        continue
                    cnt = int(B[K_.H_REC_COUNT, s])
                    row = recs[s, cnt]
                    row[0] = k * B[K_.H_DT, s]
                    for q in range(5):
                        row[1 + q] = B[HX + q, s]
                    row[6] = B[MEM + MEM_ZC, s]
                    row[7] = B[K_.H_U, s]
                    row[8] = t[R, s]
                    row[9] = sigs[s, k]
                    row[10] = B[MEM + MEM_SIGMA_HAT, s]
                    row[11] = B[MEM + MEM_R, s]
                    for q in range(n + n2):
                        row[R0 + q] = B[EPS + q, s]
                    B[K_.H_REC_COUNT, s] += 1.0
                r_count = float(r_steps)
            r_count -= 1.0
            if k < n_steps:
                X0, X1, X2, X3, X4 = B[HX], B[HX + 1], B[HX + 2], B[HX + 3], B[HX + 4]
                V, GG = t[R], t[G]
                for i in range(5):
                    p = PHI + 5 * i
                    a0, a1, a2, a3, a4 = B[p], B[p + 1], B[p + 2], B[p + 3], B[p + 4]
                    gb, gc, out = B[GB + i], B[GC + i], t[XR + i]
                    for s in range(N):
                        out[s] = (a0[s] * X0[s] + a1[s] * X1[s] + a2[s] * X2[s]
                                  + a3[s] * X3[s] + a4[s] * X4[s] + gb[s] * V[s] + gc[s] * GG[s])
                for i in range(5):
                    xi, out = B[HX + i], t[XR + i]
                    for s in range(N):
                        if alive[s] != 0.0:
                            xi[s] = out[s]
            k += 1
        for s in range(N):
            if alive[s] == 0.0 and B[K_.H_STATUS, s] == K_.STATUS_DIVERGED:
                for q in range(B.shape[0]):
                    B[q, s] = snap[s, q]
            if alive[s] != 0.0:
                B[K_.H_K, s] = k
                B[K_.H_C_COUNT, s] = c_count
                B[K_.H_R_COUNT, s] = r_count
                if k > n_steps:
                    B[K_.H_STATUS, s] = K_.STATUS_DONE

    return run


@functools.cache
def blocks_kernel(n, code, aw, aware, S, NB):
    """Blocks of NB scenarios with compile-time shapes (constant row strides: LLVM vectorises)."""
    inner = soa_kernel(n, code, aw, aware)
    TR = scratch_rows(n)
    @numba.njit(nogil=True, boundscheck=False)
    def run(Bb, sigs, rtabs, recs, k_stop, n_steps, c_steps, r_steps, scratch):
        nb = Bb.shape[0]
        base = scratch.ctypes.data
        t = numba.carray(_address_f64(base), (TR, NB))
        alive = numba.carray(_address_f64(base + 8 * TR * NB), (NB,))
        snap = numba.carray(_address_f64(base + 8 * (TR + 1) * NB), (NB, S))
        B2 = numba.carray(_address_f64(base + 8 * (TR + 1 + S) * NB), (S, NB))
        for blk in range(nb):
            B = numba.carray(_address_f64(Bb.ctypes.data + 8 * S * NB * blk), (S, NB))
            a = blk * NB
            inner(B, sigs[a:a + NB], rtabs[a:a + NB], recs[a:a + NB], k_stop, n_steps, c_steps,
                  r_steps, t, alive, snap, B2)
    return run

def pack(bufs, NB):
    """(N, S) run buffers -> block-major (N/NB, S, NB)."""
    N, S = bufs.shape
    assert N % NB == 0
    return np.ascontiguousarray(bufs.reshape(N // NB, NB, S).transpose(0, 2, 1))

def unpack(Bb):
    """Block-major (N/NB, S, NB) -> (N, S)."""
    nb, S, NB = Bb.shape
    return Bb.transpose(0, 2, 1).reshape(nb * NB, S)

def run_blocks(bufs, sigs, rtabs, recs, NB=40, k_stop=10**9):
    """Run a uniform group (:func:`uniform`) from its packed state; returns the final buffers."""
    n = int(bufs[0, K_.H_N_EPS])
    SC = K_.HEADER + K_._dobc_state_size(n) + 6 + 6 + n + n * n + n + 6 * n + 6 * n + n + n + n * n
    S = bufs.shape[1]
    kern = blocks_kernel(n, int(bufs[0, SC + 2]), int(bufs[0, SC + 9]),
                         bool(bufs[0, SC + 3] > 0), S, NB)
    Bb = pack(bufs, NB)
    scratch = np.empty((scratch_rows(n) + 1 + 2 * S) * NB)
    kern(Bb, sigs, rtabs, recs, k_stop, int(bufs[0, K_.H_N]), int(bufs[0, K_.H_C_STEPS]),
         int(bufs[0, K_.H_R_STEPS]), scratch)
    return unpack(Bb)


def uniform(bufs: np.ndarray) -> None:
    """Raise ValueError unless the group can run in lockstep here (module docstring)."""
    n = int(bufs[0, K_.H_N_EPS])
    sc = K_.HEADER + K_._dobc_state_size(n) + 6 + 6 + n + n * n + n + 12 * n + 2 * n + n * n
    for word in (K_.H_N_EPS, K_.H_N, K_.H_C_STEPS, K_.H_R_STEPS, K_.H_K, K_.H_C_COUNT,
                 K_.H_R_COUNT, K_.HEADER + MEM_STARTED, sc + 2, sc + 3, sc + 9):
        if not np.all(bufs[:, word] == bufs[0, word]):
            raise ValueError(f"header word {word} must be the same for the whole group")
    if np.any(bufs[:, K_.H_SENSORS] != 0.0) or np.any(bufs[:, K_.H_CHANNEL] != 0.0):
        raise ValueError("sensors and torque channels are not in this experiment")
    if np.any(bufs[:, K_.H_PAYLOAD_K] >= 0.0):
        raise ValueError("payloads are not in this experiment")


def main() -> None:
    from twin.config import load_scenario
    from twin.control.baselines import lqr_observer_gains
    from twin.sim import fast
    from twin.studies.bench import _batch_scenarios

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=0.2)
    ap.add_argument("--block", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    base = load_scenario("paper-ah")
    gains = lqr_observer_gains(base.plant, base.disturbance)
    scen = _batch_scenarios(base, a.n, a.duration, "reference", np.random.default_rng(20261207))
    batch = fast.prepare_reference_batch([fast.prepare_scenario(s, gains=gains) for s in scen])
    bufs0, sigs, rtabs = batch.bufs, batch.sigs, batch.stacked_tables()
    uniform(bufs0)
    steps = batch.scenario_steps
    kern = kernels_reference()
    rec_a, rec_b = batch.recs.copy(), batch.recs.copy()
    ref = bufs0.copy()
    kern(ref, sigs, rtabs, rec_a, 10**9)
    soa = run_blocks(bufs0.copy(), sigs, rtabs, rec_b, a.block)
    same = np.array_equal(ref, soa) and np.array_equal(rec_a, rec_b)
    print(f"SoA bit-identical to the reference kernel (buffers and records): {same}")
    runs = {"per-scenario kernel": lambda: kern(bufs0.copy(), sigs, rtabs, rec_a, 10**9),
            f"SoA, NB = {a.block}": lambda: run_blocks(bufs0.copy(), sigs, rtabs, rec_b, a.block)}
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    wall: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(a.repeats):  # interleaved: a change of machine load hits both
        for name, go in runs.items():
            w, c = time.perf_counter(), time.thread_time()
            go()
            cpu[name].append(time.thread_time() - c)
            wall[name].append(time.perf_counter() - w)
    # the thread's CPU time does not count the time the scheduler gives other processes
    print("| kernel | CPU ns/step best | median | wall ns/step best | median | M steps/s (CPU) |")
    print("|---|---:|---:|---:|---:|---:|")
    for name in runs:
        c = sorted(x / steps * 1e9 for x in cpu[name])
        w = sorted(x / steps * 1e9 for x in wall[name])
        print(f"| {name} | {c[0]:.1f} | {c[len(c) // 2]:.1f} | {w[0]:.1f} | {w[len(w) // 2]:.1f}"
              f" | {1e3 / c[len(c) // 2]:.2f} |")
    ratio = sorted(x / y for x, y in zip(*cpu.values(), strict=True))
    print(f"paired CPU-time speed-up, median: {ratio[len(ratio) // 2]:.2f}")


def kernels_reference():
    """Today's per-scenario kernel (compiled or loaded from numba's cache)."""
    return K_.reference_kernel()


if __name__ == "__main__":
    main()
