"""``twin crosscheck``: the reference, MuJoCo and dcmotor engines against each other.

Exit code 5 when a tolerance fails.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from twin.cli.common import (
    EXIT_CHECK_FAILED,
    EXIT_OK,
    add_scenario_options,
    default_out,
    float_arg,
    scenario_from_args,
)
from twin.errors import ConfigError

__all__ = [
    "register",
]


def _cmd_crosscheck(args: argparse.Namespace) -> int:
    from twin.control.integrity import load_checked_gains
    from twin.io import write_json, write_npz, write_with
    from twin.io.files import inside
    from twin.studies.crosscheck import (
        CASES,
        CHANNEL_LABELS,
        CHANNELS,
        PAIRS,
        crosscheck,
        difference_series,
        overlay_series,
    )

    for flag, value in (("--open-duration", args.open_duration),
                        ("--closed-duration", args.closed_duration)):
        if not value > 0.0:
            raise ConfigError(f"twin crosscheck: {flag} must be positive; got {value} s")
    scenario = scenario_from_args(args)
    cases = tuple(args.cases.split(",")) if args.cases else CASES
    bad = [c for c in cases if c not in CASES]
    if bad:
        raise ConfigError(f"twin crosscheck: --cases must be among {', '.join(CASES)}; "
                          f"got {bad[0]!r}")
    gains = load_checked_gains(scenario.controller.gains, disturbance=scenario.disturbance.name,
                               plant=scenario.plant, unverified=args.unverified)
    from twin.io.outputs import staged_folder

    # checked and locked before the run; renamed into place when every file is written
    with staged_folder(args.out, default=default_out("crosscheck", scenario), force=args.force,
                       known=("crosscheck.json", "crosscheck.npz", "*.png")) as folder:
        out, stage = folder.final, folder.path

        def progress(label: str) -> None:
            if not args.quiet:
                print(f"crosscheck: {label}", file=sys.stderr, flush=True)

        result = crosscheck(scenario, gains, open_duration=args.open_duration,
                            closed_duration=args.closed_duration, integrator=args.integrator,
                            cases=cases, progress=progress)
        write_json(inside(stage, stage / "crosscheck.json"), result.report)
        arrays = {}
        for case, runs in result.runs.items():
            for engine, run in runs.items():
                for name in ("t", "x", "u", "applied"):
                    arrays[f"{case}/{engine}/{name}"] = getattr(run, name)
        write_npz(inside(stage, stage / "crosscheck.npz"), arrays)
        if not args.no_plots:
            from twin.io.figures import overlay_figure

            for case, runs in result.runs.items():
                head = (f"{case} — {scenario.name}: plant {scenario.plant.variant}, dt "
                        f"{scenario.simulation.dt:g} s, integrator {args.integrator}")
                pairs = result.report["cases"][case]["pairs"]
                tols = {f"{b} - {a}": [pairs[f"{a}-vs-{b}"]["channels"][ch]["tolerance"]
                                       for ch in CHANNELS]
                        for a, b, _ in PAIRS if f"{a}-vs-{b}" in pairs}
                for stem, series, what, tol in (
                        (f"crosscheck-{case}", overlay_series(runs), "engines", None),
                        (f"crosscheck-{case}-diff", difference_series(runs),
                         "differences against their tolerances", tols)):
                    fig = overlay_figure(series, labels=CHANNEL_LABELS, title=f"{what}: {head}",
                                         tolerances=tol)
                    write_with(inside(stage, stage / f"{stem}.png"),
                               lambda p, fig=fig: fig.savefig(p, format="png", dpi=100))
    if not args.quiet:
        print(_format_crosscheck(result.report))
    print(f"results written to {out}")
    if not result.passed:
        print(f"twin: crosscheck failed: {', '.join(result.report['failures'])}",
              file=sys.stderr)
        return EXIT_CHECK_FAILED
    return EXIT_OK


def _cell(ch: str, v: dict[str, Any]) -> str:
    """``ch max/tolerance``; a channel beyond its bound that passes the first-order
    convergence test (crosscheck.json ``first_order_ratio``) or the event-timing test
    (``event_shift_ratio``, ``event_aligned_max``) says so instead of looking failed."""
    text = f"{ch} {v['max']:.2e}/{v['tolerance']:.1e}"
    if "event_shift_ratio" in v:
        return text + (
            f" (> tol, ratio {v['first_order_ratio']:.2f} at dt/2; a saturation switch moves "
            f"{1e3 * v['event_shift_s']:.3g} ms, {1e3 * v['event_shift_at_half_dt_s']:.3g} ms "
            f"at dt/2: ratio {v['event_shift_ratio']:.2f}; aligned on it "
            f"{v['event_aligned_max']:.2e}/{v['tolerance']:.1e}{'' if v['pass'] else ', FAIL'})")
    if "first_order_ratio" in v:
        return text + (f" (> tol; converges at first order: halving dt gives ratio "
                       f"{v['first_order_ratio']:.2f}{'' if v['pass'] else ', FAIL'})")
    return text + ("" if v["pass"] else " FAIL")


def _format_crosscheck(report: dict[str, Any]) -> str:
    lines = [f"crosscheck {report['scenario']}: plant {report['plant']}, dt {report['dt_s']:g} s, "
             f"integrator {report['integrator']}  (max |difference| / tolerance)"]
    for case, c in report["cases"].items():
        sat = c.get("saturated_fraction")
        extra = "" if sat is None else (
            f"  (input saturated {100 * sat:.0f} % of the run"
            + ("" if c.get("last_saturated_s") is None
               else f", last at t = {c['last_saturated_s']:.3g} s") + ")")
        lines.append(f"  {case}{extra}")
        for pair, p in c["pairs"].items():
            cells = [_cell(ch, v) for ch, v in p["channels"].items()]
            lines.append(f"    {pair:22s} " + "  ".join(cells))
    lines.append("  passed" if report["passed"] else f"  FAILED: {', '.join(report['failures'])}")
    return "\n".join(lines)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("crosscheck",
                       help="compare the reference, MuJoCo and dcmotor engines (exit 5 on failure)")
    add_scenario_options(p, skip=("engine", "duration"))  # it runs every engine, own lengths
    g = p.add_argument_group("crosscheck")
    g.add_argument("--open-duration", type=float_arg, default=2.0,
                   help="length of the open-loop chirp and step runs [s] [2]")
    g.add_argument("--closed-duration", type=float_arg, default=10.0,
                   help="length of the closed-loop runs [s] [10]")
    g.add_argument("--integrator", default="euler",
                   choices=("euler", "implicitfast", "implicit", "rk4"),
                   help="MuJoCo integrator of the MuJoCo engines [euler]")
    g.add_argument("--cases", help="comma-separated subset of open-chirp, open-step, closed, "
                                   "closed-regulation [all]")
    p.add_argument("--out", metavar="DIR",
                   help="output folder, new or empty (see --force) [a new folder per run: "
                        "twin-runs/crosscheck/<scenario>/<run id>, and the link latest]")
    p.add_argument("--force", action="store_true",
                   help="replace the earlier run in --out (as a whole; only twin's outputs)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress or table")
    p.set_defaults(handler=_cmd_crosscheck)
