"""Fair tuning of the baselines: one procedure, one objective, the nominal plant.

Every baseline of :mod:`twin.control.baselines` gets its one design knob tuned the same way:

- ``pid``: the crossover ω_c of its rigid-body loop (k_p from |k_p G(jω_c)| = 1, T_i and
  T_d as documented in the module);
- ``adrc``: the controller bandwidth ω_c, with the observer bandwidth at 4 ω_c;
- ``lqr``: the input weight R of the LQR on (7) (Q as documented);
- ``k-only`` has no knob: it is the DOBC's synthesized K without the observer.

Objective: the IAE of y - r of the nominal ``paper-ah`` run (consistent plant with gravity,
the planned reference with its feedforward, the AH disturbance, the scenario's anti-windup,
60 s), subject to max |x2| <= x_2d (a violating or diverging run scores +inf). Search: a
golden-section search on log(knob) over the bracket below, ``--evaluations`` runs per
baseline. The result is shipped as ``twin/control/data/baseline-tuning.json`` and
:func:`twin.control.baselines.make_controller` uses it by default.

Run: ``python scripts/tune_baselines.py [--baselines pid adrc lqr] [--evaluations 12]``.
Uses only the public API.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from twin.config import load_scenario
from twin.control.baselines import (
    ADRC_CONTROL_BANDWIDTH,
    LQR_R,
    PID_CROSSOVER,
    TUNING_FILE,
    AdrcController,
    PidController,
    fair_tuning,
    lqr_gains,
)
from twin.control.controller import scenario_dobc
from twin.control.integrity import load_checked_gains
from twin.errors import SimulationError
from twin.io.files import write_json
from twin.plant.model import make_plant
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate

OUT = Path(__file__).resolve().parent.parent / "twin" / "control" / "data" / TUNING_FILE
#: Search brackets of log10(knob): crossovers and bandwidths 0.2-6 rad/s (below the link
#: anti-resonance sqrt(K/F) = 7.1 rad/s), R over six decades (the rule of thumb was 1e3).
BRACKETS = {"pid": (math.log10(0.2), math.log10(6.0)),
            "adrc": (math.log10(0.2), math.log10(6.0)),
            "lqr": (-3.0, 3.0)}
RULE = {"pid": PID_CROSSOVER, "adrc": ADRC_CONTROL_BANDWIDTH, "lqr": LQR_R}


def controller(name: str, knob: float, scenario, gains):
    """The baseline ``name`` with its knob set (everything else as shipped)."""
    if name == "pid":
        return PidController.tuned(scenario, knob)
    if name == "adrc":
        return AdrcController.tuned(scenario, knob, 4.0 * knob)
    g = lqr_gains(scenario.plant, gains.design_model, R=knob)
    return scenario_dobc(scenario, g, make_plant(scenario.plant), name="lqr")


def objective(name: str, knob: float, scenario, gains) -> float:
    """IAE of y - r [rad·s] over the run; +inf if |x2| > x_2d or the run diverged."""
    try:
        traj = simulate(scenario, gains=gains, controller=controller(name, knob, scenario,
                                                                     gains))
    except SimulationError:
        return math.inf
    if not summarize(traj)["max_abs_x2"] <= scenario.reference.x2d:
        return math.inf
    return float(np.trapezoid(np.abs(traj.y - traj.reference), traj.t))


def golden(f, lo: float, hi: float, n: int):
    """Golden-section minimisation of f on [lo, hi] with n evaluations; (x, f(x), log)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    log = [(c, fc), (d, fd)]
    for _ in range(max(0, n - 2)):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
            log.append((c, fc))
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
            log.append((d, fd))
    best = min(log, key=lambda p: p[1])
    return best[0], best[1], log


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baselines", nargs="+", default=["pid", "adrc", "lqr"])
    ap.add_argument("--evaluations", type=int, default=12)
    ap.add_argument("--out", type=Path, default=OUT, help="where to write (default: shipped)")
    args = ap.parse_args()
    s = load_scenario("paper-ah")
    gains = load_checked_gains(s.controller.gains, disturbance=s.disturbance.name,
                               plant=s.plant)
    result = dict(fair_tuning()) if args.out == OUT else {}
    result["procedure"] = ("golden-section search on log10(knob), "
                           f"{args.evaluations} runs per baseline; objective IAE of y - r "
                           "over the nominal paper-ah run (planned reference, AH, 60 s) "
                           "subject to max|x2| <= x_2d")
    for name in args.baselines:
        start = time.perf_counter()
        cache: dict[float, float] = {}

        def f(logk, name=name, cache=cache):
            if logk not in cache:
                cache[logk] = objective(name, 10.0 ** logk, s, gains)
                print(f"  {name} knob {10.0 ** logk:.4g}: IAE {cache[logk]:.4g}", flush=True)
            return cache[logk]

        lo, hi = BRACKETS[name]
        best, value, _ = golden(f, lo, hi, args.evaluations)
        rule_value = objective(name, RULE[name], s, gains)
        knob = 10.0 ** best
        entry = {"pid": {"crossover": knob}, "adrc": {"control_bandwidth": knob,
                                                       "observer_bandwidth": 4.0 * knob},
                 "lqr": {"R": knob}}[name]
        entry.update(iae=value, rule_knob=RULE[name], rule_iae=rule_value,
                     evaluations=len(cache))
        result[name] = entry
        print(f"{name}: knob {knob:.4g} IAE {value:.4g} (rule {RULE[name]:g}: IAE "
              f"{rule_value:.4g}), {time.perf_counter() - start:.0f} s", flush=True)
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
