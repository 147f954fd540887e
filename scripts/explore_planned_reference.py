"""Exploration: the DOBC tracking a planned reference, with and without anti-windup.

Not a test and not part of the package: an exploratory copy of the control law with a planned
reference, written here (a copy of the sampled DOBC of ``twin.controller`` with three
changes) to measure what the planned reference and anti-windup buy before the package's
controller is changed. Uses only the public API.

The exploratory law, at control sample k (t_k = k·T) with the plan's state x_ref,k, reference
r_k = x_ref,k[0] and feedforward voltage v_ff,k (:func:`twin.control.planning.plan_reference`):

    u_k = v_ff,k + K_P (x_k - x_ref,k) + K_I z_k - σ̂2,k              (eq. (10) about the plan)

with z the controller's integral of e = y - r. The observer (9) is fed χ̄ = [x; ∫e] with
the pure integral ∫e (it models ż = y - r exactly, so an anti-windup correction of the
controller's z would look like a disturbance to it) and w = sat(u + σ̂2) - σ̂2 (the
saturation-aware input of the shipped scenarios). Anti-windup variants on z:

- ``none``: z = ∫e;
- ``conditional``: the increment of z is skipped while the command u + σ̂2 is beyond the
  limit and the increment would push it further;
- ``back-calculation``: z_{k+1} = z_k + T e + T (sat(c_k) - c_k)/(K_I T_t), c = u + σ̂2,
  with the tracking time T_t (``--tracking-time``);
- ``conditional-shared``: ``conditional``, but the observer is fed the conditioned z (the
  naive implementation), to measure what the separate pure integral buys.

The same law about the shipped ramp (x_ref = [r, 0, r, 0, 0], no feedforward) is the
shipped law; its ``none`` row must equal the shipped run (an oracle of the copy).

Run: ``python scripts/explore_planned_reference.py [--cases ah itw wn] [--dt 0.05]``;
prints one table row per case and variant (settling time, settling_ratio = settling /
minimum time with gravity, peak |u|, peak |z|, overshoot past y_d, max |y - r| after 2 s,
max |x2|, tail max |e|) and writes nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from twin.config import load_scenario
from twin.control.controller import Controller, dobc_coefficients, reference_value
from twin.control.gains import resolve_gains
from twin.control.observer import observer_step
from twin.control.planning import check_reference, min_time, plan_reference
from twin.plant.model import make_plant
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate

VARIANTS = ("none", "conditional", "back-calculation", "conditional-shared")


class PlannedDobc(Controller):
    """The sampled DOBC about a planned reference (module docstring), plain Python."""

    def __init__(self, co, n_eps, ref, *, anti_windup="none", tracking_time=0.05):
        self.co = co
        self.n_eps = n_eps
        self.name = f"dobc-planned:{anti_windup}"
        self.anti_windup = anti_windup
        self.tracking_time = tracking_time
        self.x_ref = ref.states.tolist()
        self.v_ff = ref.voltage.tolist()
        self.reset()

    def reset(self):
        n = self.n_eps
        self.k = 0
        self.z_obs = 0.0  # ∫e fed to the observer [rad·s]
        self.z = 0.0  # the controller's integral [rad·s]
        self.e_prev = 0.0
        self.h_prev = 0.0
        self.r_prev = 0.0
        self.w_prev = 0.0
        self.excess = 0.0  # sat(c) - c at the last sample [V]
        self.last_c = 0.0  # the command c = u + σ̂2 at the last sample [V]
        self.chi = [0.0] * 6
        self.eps = [0.0] * n
        self.aleph = [[0.0] * n for _ in range(n)]
        self.work = [0.0] * (2 * n)
        self._sigma_hat = 0.0
        self._r = 0.0

    def sample(self, x):
        co = self.co
        T, K, lim = co.T, co.K, co.limit
        j = min(self.k, len(self.v_ff) - 1)
        xr = self.x_ref[j]
        r = xr[0]
        e = x[0] - r
        h = -co.gravity_torque * math.sin(x[0])  # eq. (4)
        if self.k > 0:
            inc = 0.5 * T * (self.e_prev + e)  # trapezoid, as the shipped controller
            self.z_obs += inc
            if self.anti_windup == "conditional-shared":
                # the observer sees the conditioned z: decided before its step, from the last
                # sample's command (what a single shared integrator would do)
                pushes = ((self.last_c > lim and K[5] * inc > 0.0)
                          or (self.last_c < -lim and K[5] * inc < 0.0))
                z_seen = self.z if pushes else self.z + inc
            else:
                z_seen = self.z_obs
            observer_step(self.eps, self.aleph, self.work, self.chi, x, z_seen,
                          self.w_prev, self.h_prev + h, 0.5 * (self.r_prev + r), co)
            if self.anti_windup == "back-calculation":
                self.z += inc + T * self.excess / (K[5] * self.tracking_time)
            elif self.anti_windup == "conditional-shared":
                self.z = z_seen
            elif self.anti_windup == "conditional":
                sigma = sum(m * v for m, v in zip(co.M2, self.eps, strict=True))
                trial = self._law(x, xr, j, self.z + inc, sigma) + sigma
                pushes = (trial > lim and K[5] * inc > 0.0) or (trial < -lim and K[5] * inc < 0.0)
                if not pushes:
                    self.z += inc
            else:
                self.z += inc
        sigma = sum(m * v for m, v in zip(co.M2, self.eps, strict=True))  # σ̂2 = M2 ε̂, (9)
        u = self._law(x, xr, j, self.z, sigma)
        c = u + sigma
        s = min(lim, max(-lim, c))
        self.excess = s - c
        self.last_c = c
        self.w_prev = s - sigma  # saturation-aware observer input (errata E14)
        self.chi[:5] = x
        self.chi[5] = self.z if self.anti_windup == "conditional-shared" else self.z_obs
        self.e_prev, self.h_prev, self.r_prev = e, h, r
        self._sigma_hat, self._r = sigma, r
        self.k += 1
        return u

    def _law(self, x, xr, j, z, sigma):
        K = self.co.K
        fb = sum(K[i] * (x[i] - xr[i]) for i in range(5))
        return self.v_ff[j] + fb + K[5] * z - sigma  # eq. (10) about the plan

    @property
    def integral(self):
        return self.z

    @property
    def sigma_hat(self):
        return self._sigma_hat

    @property
    def reference(self):
        return self._r

    @property
    def eps_hat(self):
        return self.eps

    @property
    def aleph_hat(self):
        return self.aleph


@dataclasses.dataclass(frozen=True)
class RampPlan:
    """The shipped ramp as a plan: x_ref = [r, 0, r, 0, 0], no feedforward.

    With it :class:`PlannedDobc` is the shipped error-coordinates law u = K (χ̄ - [r, 0, r,
    0, 0, 0]) - σ̂2 (an oracle of the copy, and the base of the anti-windup variants).
    """

    states: np.ndarray
    voltage: np.ndarray


def ramp_plan(x0: float, y_d: float, rate: float, period: float) -> RampPlan:
    n = math.ceil(abs(y_d - x0) / rate / period) + 1
    r = np.array([reference_value(k * period, x0, y_d, rate) for k in range(n)])
    states = np.zeros((n, 5))
    states[:, 0] = r
    states[:, 2] = r
    return RampPlan(states=states, voltage=np.zeros(n))


def metrics(traj, bound_time):
    s = summarize(traj)
    late = traj.t >= 2.0
    settle = s["settling_time"]
    return {
        "settling": settle,
        "ratio": None if settle is None else settle / bound_time,
        "peak_u": float(np.max(np.abs(traj.u))),
        "t_peak_u": float(traj.t[np.argmax(np.abs(traj.u))]),
        "peak_u_after_2s": float(np.max(np.abs(traj.u[late]))),
        "peak_int": float(np.max(np.abs(traj.integral))),
        "overshoot": s["overshoot"],
        "max_y_r_after_2s": float(np.max(np.abs(traj.x[late, 0] - traj.reference[late]))),
        "max_x2": s["max_abs_x2"],
        "tail_max_e": s["tail_max_abs_error"],
    }


def fmt(v, spec=".2f"):
    return "-" if v is None else format(v, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["ah", "itw", "wn"])
    ap.add_argument("--dt", type=float, default=0.05, help="planning step [s]")
    ap.add_argument("--margin", type=float, default=0.9, help="voltage margin")
    ap.add_argument("--factor", type=float, default=1.2, help="horizon / bound")
    ap.add_argument("--tracking-time", type=float, default=0.05, help="T_t [s]")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--references", nargs="+", default=["ramp", "planned"],
                    help="exploratory runs about the shipped ramp and/or the planned reference")
    args = ap.parse_args()
    print("| case | controller | settling [s] | ratio | peak u [V] (at t [s]; after 2 s) | "
          "peak ∫e [rad·s] | "
          "overshoot [rad] | max|y-r| t>2s [rad] | max|x2| [rad/s] | tail max|e| [rad] |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for case in args.cases:
        sc = load_scenario(f"paper-{case}")
        # the shipped law before the planned reference: the 1 rad/s ramp, no anti-windup
        sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation,
                                                                    duration=args.duration),
                                 reference=dataclasses.replace(sc.reference, kind="ramp"),
                                 controller=dataclasses.replace(sc.controller,
                                                                anti_windup="none"))
        plant = make_plant(sc.plant)
        x0, y_d, x2d = list(sc.simulation.x0), sc.reference.y_d, sc.reference.x2d
        vmax = plant.voltage_limit
        t0 = time.perf_counter()
        bound = min_time(plant, x0, y_d, v_max=vmax, x2_max=x2d, dt=args.dt)
        flat = min_time(plant, x0, y_d, v_max=vmax, x2_max=x2d, dt=args.dt, gravity=False)
        t1 = time.perf_counter()
        ref = plan_reference(plant, x0, y_d, v_max=vmax, x2_max=x2d, dt=args.dt,
                             control_period=sc.simulation.control_period,
                             voltage_margin=args.margin, velocity_margin=1.0,
                             horizon_factor=args.factor, bound=bound)
        t2 = time.perf_counter()
        chk = check_reference(ref)
        print(f"<!-- {case}: bound {bound.time:.2f} s with gravity ({bound.iterations} SCP "
              f"iterations, {len(bound.statuses)} solves, verification error "
              f"{bound.verification_error:.2g} rad), {flat.time:.2f} s without; bound "
              f"{t1 - t0:.1f} s wall; plan {ref.horizon:.2f} s at |v| <= {ref.v_limit:g} V "
              f"({ref.iterations} SCP iterations, {t2 - t1:.1f} s wall), check {chk} -->",
              flush=True)
        gains = resolve_gains(sc.controller.gains, sc.disturbance.name)
        base = simulate(sc, gains=gains)
        m = metrics(base, bound.time)
        rows = [("shipped (ramp 1 rad/s)", m)]
        co = dobc_coefficients(plant, gains, sc.controller.observer, sc.reference,
                               sc.simulation.control_period)
        ramp = ramp_plan(x0[0], y_d, sc.reference.ramp_rate, sc.simulation.control_period)
        for label, plan in (("ramp", ramp), ("planned", ref)):
            if label not in args.references:
                continue
            for variant in args.variants:
                ctl = PlannedDobc(co, gains.design_model.order, plan, anti_windup=variant,
                                  tracking_time=args.tracking_time)
                traj = simulate(sc, gains=gains, controller=ctl)
                rows.append((f"{label}, anti-windup {variant}", metrics(traj, bound.time)))
        for name, m in rows:
            print(f"| {case} | {name} | {fmt(m['settling'])} | {fmt(m['ratio'])} | "
                  f"{m['peak_u']:.2f} ({m['t_peak_u']:.2f}; {m['peak_u_after_2s']:.2f}) | "
                  f"{m['peak_int']:.2f} | {m['overshoot']:.3f} | "
                  f"{m['max_y_r_after_2s']:.3f} | {m['max_x2']:.1f} | "
                  f"{m['tail_max_e']:.2e} |", flush=True)


if __name__ == "__main__":
    main()
