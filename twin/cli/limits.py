"""``twin limits``: the minimum-time bound of a scenario (|v| <= v_max, |x2| <= x_2d).

Prints the bound with and without gravity; ``--out DIR`` also writes ``limits.json``.
A bound that cannot be computed at all (no feasible horizon) exits 3; a gravity SCP that
does not converge is printed as such and the bound without gravity still stands.
"""

from __future__ import annotations

import argparse
import sys

from twin.cli.common import EXIT_OK, add_scenario_options, float_arg, scenario_from_args
from twin.errors import ConfigError

__all__ = ["register"]


def _cmd_limits(args: argparse.Namespace) -> int:
    from twin.io import write_json
    from twin.studies.limits import limits

    if not args.plan_dt > 0.0:
        raise ConfigError(f"twin limits: --plan-dt must be positive; got {args.plan_dt} s")
    import contextlib

    from twin.io.outputs import staged_folder

    scenario = scenario_from_args(args)
    with (staged_folder(args.out, force=args.force, known=("limits.json",)) if args.out
          else contextlib.nullcontext()) as folder:
        report = limits(scenario, dt=args.plan_dt)
        if folder is not None:
            write_json(folder.path / "limits.json", report.to_dict())
    if not args.quiet:
        print(f"{scenario.name}: minimum-time move from x0 = {list(scenario.simulation.x0)} "
              f"to rest at y_d = {scenario.reference.y_d:g} rad, |v| <= "
              f"{report.without_gravity.v_max:g} V, |x2| <= {scenario.reference.x2d:g} rad/s, "
              f"ZOH grid {args.plan_dt:g} s")
        for label, b in (("without gravity", report.without_gravity),
                         ("with gravity", report.with_gravity)):
            if b is None:
                continue
            print(f"  {label}: {b.time:.2f} s ({len(b.statuses)} solves, largest "
                  f"{max(b.solve_times):.2f} s; SCP iterations {b.iterations}; verification "
                  f"|y(T) - y_d| = {b.verification_error:.2g} rad)")
        if report.gravity_error is not None:
            print(f"  with gravity: not available ({report.gravity_error})")
        print(f"min_time_bound = {report.bound.time:.2f} s")
    sys.stdout.flush()
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("limits", help="minimum-time bound of a scenario (with, without gravity)")
    add_scenario_options(p)
    g = p.add_argument_group("limits")
    g.add_argument("--plan-dt", type=float_arg, default=0.02,
                   help="planning step; the voltage is held over each [s] [0.02]")
    p.add_argument("--out", metavar="DIR",
                   help="also write DIR/limits.json (DIR new or empty; see --force)")
    p.add_argument("--force", action="store_true",
                   help="replace the earlier run in --out (as a whole; only twin's outputs)")
    p.add_argument("--quiet", action="store_true", help="print nothing")
    p.set_defaults(handler=_cmd_limits)
