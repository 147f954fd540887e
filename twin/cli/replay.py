"""``twin replay LOG --config FILE``: the twin beside a measured log (docs/replay.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from twin.cli.common import EXIT_CHECK_FAILED, EXIT_OK, float_arg

__all__ = ["register"]

REPLAY_JSON = "replay.json"


def _cmd_replay(args: argparse.Namespace) -> int:
    from twin.config import load_scenario
    from twin.io import write_json, write_with
    from twin.io.files import inside, path_component
    from twin.io.logs import read_log
    from twin.studies.replay import replay

    scenario = load_scenario(args.config if args.config else args.scenario)
    # every refusal of the loader is one line and exit 2; the plant's limit is enforced too
    log = read_log(args.log, voltage_limit=scenario.plant.voltage_limit,
                   gap_tolerance=args.gap_tolerance, resample=args.resample)
    from twin.io.outputs import staged_folder

    # checked and locked before the replay; renamed into place when every file is written
    with staged_folder(args.out, default=Path("twin-runs") / "replay" / path_component(
            Path(args.log).stem), force=args.force,
            known=(REPLAY_JSON, "*.png", "*.rrd")) as folder:
        out, stage = folder.final, folder.path
        result = replay(log, scenario, window=args.window, fast=args.fast)
        summary = result.summary()
        summary["log"] = str(args.log)
        summary["config"] = args.config or args.scenario
        written = [write_json(inside(stage, stage / REPLAY_JSON), summary)]
        if not args.no_plots:
            from twin.io.replay_output import replay_figures

            for name, fig in replay_figures(result).items():
                written.append(write_with(inside(stage, stage / f"{name}.png"),
                                          lambda p, fig=fig: fig.savefig(p, format="png", dpi=110)))
        if args.rerun:
            from twin.io.replay_output import RRD_NAME, write_replay_recording

            written.append(write_replay_recording(inside(stage, stage / RRD_NAME), result))
    if not args.quiet:
        print(_format(summary))
    print(f"results written to {out}")
    if args.check and not result.consistent:
        print(f"twin: error: the log must be consistent with the twin (normalised residual "
              f"energy J <= {result.threshold:g}); got J = {result.statistic:.4g}"
              + (f", first out of band: {result.alarm['channel']} in "
                 f"[{result.alarm['start']:g}, {result.alarm['end']:g}] s"
                 if result.alarm else ""), file=sys.stderr)
        return EXIT_CHECK_FAILED
    return EXIT_OK


def _format(s: dict) -> str:
    lines = [f"replay of {s['rows']} rows at {s['period']:g} s on the {s['plant']} plant "
             f"({s['path']}):", f"  {'channel':8s} {'max|r|':>10s} {'RMS':>10s} {'NRMSE':>10s} "
                               f"{'noise σ':>10s} {'RMS/σ':>8s}"]
    for c, v in s["channels"].items():
        lines.append(f"  {c:8s} {v['max_abs']:10.3g} {v['rms']:10.3g} {v['nrmse']:10.3g} "
                     f"{v['noise_level']:10.3g} {v['rms'] / v['noise_level']:8.3g}")
    k = s["consistency"]
    lines.append(f"  consistency J = {k['value']:.4g} (threshold {k['threshold']:g}): "
                 f"{'consistent' if k['consistent'] else 'NOT consistent'}")
    a = s["drift_alarm"]
    lines.append("  drift alarm: none" if a is None else
                 f"  drift alarm: {a['channel']} leaves its band in [{a['start']:g}, "
                 f"{a['end']:g}] s (RMS {a['rms']:.3g} > {a['band']:.3g} {a['unit']})")
    sh, st = s["sigma_hat"], s["sigma_hat_twin_current"]
    lines.append(f"  σ̂2 RMS {sh['rms']:.3g} V (logged i_q), {st['rms']:.3g} V (twin's i_q); "
                 f"second-half mean {sh['mean_second_half']:.3g}, "
                 f"{st['mean_second_half']:.3g} V")
    return "\n".join(lines)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``twin replay`` to the subcommands."""
    p = sub.add_parser("replay", help="run the twin beside a measured log: residuals, σ̂2, "
                                      "consistency check, drift alarm")
    p.add_argument("log", metavar="LOG", help="log file, .csv or .parquet (docs/log-format.md)")
    p.add_argument("--config", metavar="FILE.toml",
                   help="scenario of the twin: plant, [sensors] of the drive, gains")
    p.add_argument("--scenario", default="paper-ah", help="shipped scenario [paper-ah]")
    p.add_argument("--out", metavar="DIR",
                   help="output folder, new or empty (see --force) [a new folder per run: "
                        "twin-runs/replay/<log name>/<run id>, and the link latest]")
    p.add_argument("--force", action="store_true",
                   help="replace the earlier run in --out (as a whole; only twin's outputs)")
    p.add_argument("--check", action="store_true",
                   help="exit 5 when the consistency check fails")
    p.add_argument("--window", type=float_arg, default=1.0,
                   help="window of the drift alarm [s] [1]")
    p.add_argument("--resample", type=float_arg, metavar="DT",
                   help="resample the log to a uniform period DT [s] first (never implicit)")
    p.add_argument("--gap-tolerance", type=float_arg, default=0.5,
                   help="a step longer than (1 + this)·dt is refused as a gap [0.5]")
    p.add_argument("--rerun", action=argparse.BooleanOptionalAction, default=True,
                   help="write replay.rrd (/measured/... and /twin/... on one timeline) [on]")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--fast", action=argparse.BooleanOptionalAction, default=None,
                   help="compiled passes (numba) [when installed]")
    p.add_argument("--quiet", action="store_true", help="no summary table")
    p.set_defaults(handler=_cmd_replay)
