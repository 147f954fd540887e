"""Fair tuning of the baselines: one procedure, one objective, the nominal plant.

Every baseline of :mod:`twin.control.baselines` gets its one design knob tuned the same way:

- ``pid``: the crossover ω_c of its rigid-body loop (k_p from |k_p G(jω_c)| = 1, T_i and
  T_d as documented in the module);
- ``adrc``: the controller bandwidth ω_c, with the observer bandwidth at 4 ω_c;
- ``lqr``: the input weight R of the LQR on (7) (Q as documented);
- ``k-only`` has no knob: it is the DOBC's synthesized K without the observer.

Objective (robust): the worst IAE of y - r over the 13 plants of the sensitivity campaign
(the nominal plant and each of K, F, J, R_s, L_s, psi alone at -20 % and +20 %), every
controller designed for the nominal plant, on the default ``paper-ah`` run (consistent
plant with gravity, the planned reference with its feedforward, the AH disturbance, the
scenario's conditional anti-windup, 60 s); a run that is not a campaign success on any of
the plants (max |x2| > x_2d, tail max |e| > 1 % of y_d, or diverged) ranks behind every
knob with fewer such plants (lexicographic: failing plants, then the worst IAE). The
nominal IAE alone (the objective of before) rewarded ever more gain and put every optimum
on the edge of its bracket. Search: a golden-section
search on log(knob) over the bracket below, ``--evaluations`` objective values per baseline
(13 runs each; PID and ADRC on their compiled loop, :mod:`twin.sim.baseline_kernels`). The
result is shipped as ``twin/control/data/baseline-tuning.json`` and
:func:`twin.control.baselines.make_controller` uses it by default.

Run: ``python scripts/tune_baselines.py [--baselines pid adrc lqr] [--evaluations 12]``
(about 5 minutes on 2 loaded cores).
Uses only the public API.
"""

from __future__ import annotations

import argparse
import dataclasses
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
from twin.errors import ParameterError, SimulationError
from twin.io.files import write_json
from twin.plant.model import make_plant
from twin.sim.baseline_kernels import simulate_baselines, supported
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate
from twin.sim.trajectory import realize_disturbance
from twin.studies.campaign.expansion import error_sets, perturbed_plant
from twin.studies.campaign.spec import ParameterErrors

OUT = Path(__file__).resolve().parent.parent / "twin" / "control" / "data" / TUNING_FILE
#: Search brackets of log10(knob): crossovers and bandwidths 0.2-20 rad/s (widened from 6 rad/s,
#: the link anti-resonance sqrt(K/F) = 7.1 rad/s, where the nominal optimum sat on the edge),
#: R over nine decades (the rule of thumb was 1e3; the nominal optimum sat on 1e-3).
BRACKETS = {"pid": (math.log10(0.2), math.log10(20.0)),
            "adrc": (math.log10(0.2), math.log10(20.0)),
            "lqr": (-6.0, 3.0)}
#: A run scores only if it is a success of the campaigns (twin.studies.campaign): tail max |e|
#: <= 1 % of y_d. Above ~3-5 rad/s PID and ADRC fall into a saturated limit cycle that keeps
#: 0.3-0.4 rad of tail error while the IAE of the move still falls: IAE alone picks it.
SUCCESS_BAND = 0.01
#: The plants of the robust objective: the sensitivity campaign's (nominal + one-at-a-time).
VERTICES = ParameterErrors(levels=(-0.2, 0.2))
RULE = {"pid": PID_CROSSOVER, "adrc": ADRC_CONTROL_BANDWIDTH, "lqr": LQR_R}


def controller(name: str, knob: float, scenario, gains):
    """The baseline ``name`` with its knob set (everything else as shipped)."""
    if name == "pid":
        return PidController.tuned(scenario, knob)
    if name == "adrc":
        return AdrcController.tuned(scenario, knob, 4.0 * knob)
    g = lqr_gains(scenario.plant, gains.design_model, R=knob)
    return scenario_dobc(scenario, g, make_plant(scenario.plant), name="lqr")


def plants(scenario):
    """(label, scenario) for each plant of :data:`VERTICES` the plant rules accept."""
    out = []
    for errors in error_sets(VERTICES, np.random.default_rng(0)):  # no random draws
        try:
            plant = perturbed_plant(scenario.plant, errors)
        except ParameterError:
            continue  # a rejected plant, as in a campaign
        out.append((errors.label, dataclasses.replace(scenario, plant=plant)))
    return out


def _score(traj, scenario) -> tuple[bool, float]:
    """(campaign success, IAE of y - r [rad·s]); IAE +inf if |x2| > x_2d or it diverged."""
    if isinstance(traj, SimulationError):
        return False, math.inf
    m = summarize(traj)
    if not m["max_abs_x2"] <= scenario.reference.x2d:
        return False, math.inf
    ok = m["tail_max_abs_error"] <= SUCCESS_BAND * abs(scenario.reference.y_d)
    return bool(ok), float(np.trapezoid(np.abs(traj.y - traj.reference), traj.t))


def objective(name: str, knob: float, scenario, gains, vertices
              ) -> tuple[tuple[int, float], float, str]:
    """((plants that fail, worst IAE of y - r [rad·s]), the nominal IAE, the worst plant).

    Minimised lexicographically: first the number of ``vertices`` on which the run is no
    campaign success, then the worst IAE over all of them (so that the search also moves
    inside a region where some plant fails). The controller is designed for the nominal
    ``scenario``.
    """
    ctl = controller(name, knob, scenario, gains)
    runs = [v for _, v in vertices]
    if all(supported(v, ctl) is None for v in runs):
        trajs = simulate_baselines(runs, [ctl] * len(runs),
                                   [realize_disturbance(v) for v in runs])
    else:
        trajs = []
        for v in runs:
            try:
                trajs.append(simulate(v, gains=gains, controller=ctl))
            except SimulationError as e:
                trajs.append(e)
    scores = [_score(t, v) for t, v in zip(trajs, runs, strict=True)]
    iae = [value for _, value in scores]
    worst = int(np.argmax(iae))
    failures = sum(1 for ok, _ in scores if not ok)
    return (failures, iae[worst]), iae[0], vertices[worst][0]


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
    vertices = plants(s)
    assert vertices[0][0] == "nominal"
    result = dict(fair_tuning()) if args.out == OUT else {}
    result["procedure"] = ("golden-section search on log10(knob), "
                           f"{args.evaluations} objective values per baseline; objective the "
                           "worst IAE of y - r over the nominal plant and K, F, J, R_s, L_s, psi "
                           "one at a time at -20 % and +20 % (controllers designed for the "
                           "nominal plant; default paper-ah run: planned reference, conditional "
                           "anti-windup, AH, 60 s) subject to max|x2| <= x_2d and tail max|e| <= "
                           "1 % of y_d on every plant")
    result["plants"] = [label for label, _ in vertices]
    for name in args.baselines:
        start = time.perf_counter()
        cache: dict[float, tuple[float, float, str]] = {}

        def f(logk, name=name, cache=cache):
            if logk not in cache:
                cache[logk] = objective(name, 10.0 ** logk, s, gains, vertices)
                (failures, worst), nominal, where = cache[logk]
                print(f"  {name} knob {10.0 ** logk:.4g}: {failures} plants fail, worst IAE "
                      f"{worst:.4g} ({where}), nominal {nominal:.4g}", flush=True)
            return cache[logk][0]

        lo, hi = BRACKETS[name]
        best, (failures, value), _ = golden(f, lo, hi, args.evaluations)
        (rule_failures, rule_value), rule_nominal, _ = objective(name, RULE[name], s, gains,
                                                                 vertices)
        knob = 10.0 ** best
        entry = {"pid": {"crossover": knob}, "adrc": {"control_bandwidth": knob,
                                                       "observer_bandwidth": 4.0 * knob},
                 "lqr": {"R": knob}}[name]
        edge = min(abs(best - lo), abs(best - hi)) < 0.02 * (hi - lo)
        entry.update(iae=value, nominal_iae=cache[best][1], worst_plant=cache[best][2],
                     failed_plants=failures, rule_knob=RULE[name], rule_iae=rule_value,
                     rule_nominal_iae=rule_nominal, rule_failed_plants=rule_failures,
                     bracket=[10.0 ** lo, 10.0 ** hi], on_bracket_edge=bool(edge),
                     evaluations=len(cache))
        result[name] = entry
        print(f"{name}: knob {knob:.4g} worst IAE {value:.4g} (rule {RULE[name]:g}: "
              f"{rule_value:.4g}){' ON THE BRACKET EDGE' if edge else ''}, "
              f"{time.perf_counter() - start:.0f} s", flush=True)
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
