"""Solve and ship the planned references of the shipped scenarios (``twin/control/data/plans``).

A planned reference (``reference.kind = "planned"``) costs seconds of convex solves (the
minimum-time bound by bisection and SCP, then the margined move). The plans of the three
shipped scenarios are solved once here and shipped, so that ``twin simulate`` and the tests
load them; :func:`twin.control.reference.planned_reference` uses a shipped plan only when
its request (plant parameters, x0, y_d, x_2d, margins, horizon factor, planning step)
equals the scenario's, and solves otherwise. AH and WN share x0 and therefore one plan.

Run: ``python scripts/ship_plans.py [--check]``; ``--check`` solves again and compares with
the shipped files instead of writing them (exit 1 when a knot moved by more than
``--tolerance``). Uses only the public API.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from twin.config import load_scenario
from twin.control.planning import plan_reference
from twin.control.reference import plan_record, plan_request
from twin.io.files import write_json
from twin.plant.model import make_plant

OUT = Path(__file__).resolve().parent.parent / "twin" / "control" / "data" / "plans"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["ah", "itw", "wn"])
    ap.add_argument("--check", action="store_true", help="compare instead of writing")
    ap.add_argument("--tolerance", type=float, default=1e-6,
                    help="largest knot change --check accepts [SI units]")
    args = ap.parse_args()
    seen: dict[str, str] = {}
    status = 0
    for case in args.cases:
        s = load_scenario(f"paper-{case}")
        ref = s.reference
        plant = make_plant(s.plant)
        request = plan_request(plant, s.simulation.x0, ref.y_d, x2_max=ref.x2d,
                               voltage_margin=ref.voltage_margin,
                               velocity_margin=ref.velocity_margin,
                               horizon_factor=ref.horizon_factor, planning_dt=ref.planning_dt)
        key = json.dumps(request, sort_keys=True)
        if key in seen:
            print(f"{case}: same request as {seen[key]}, one plan serves both")
            continue
        seen[key] = case
        plan = plan_reference(plant, s.simulation.x0, ref.y_d, v_max=plant.voltage_limit,
                              x2_max=ref.x2d, dt=ref.planning_dt,
                              control_period=ref.planning_dt, voltage_margin=ref.voltage_margin,
                              velocity_margin=ref.velocity_margin,
                              horizon_factor=ref.horizon_factor)
        rec = plan_record(plan, request)
        path = OUT / f"plan-{case}.json"
        if args.check:
            old = json.loads(path.read_text(encoding="utf-8"))
            moved = float(np.max(np.abs(np.asarray(old["knots"]) - plan.knots)))
            print(f"{case}: largest knot change {moved:.3g} (tolerance {args.tolerance:g})")
            status |= int(not moved <= args.tolerance)
        else:
            write_json(path, rec)
            print(f"{case}: horizon {plan.horizon:.2f} s, bound {plan.bound.time:.2f} s, "
                  f"{len(plan.statuses)} solves -> {path}")
    return status


if __name__ == "__main__":
    sys.exit(main())
