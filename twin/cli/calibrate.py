"""``twin calibrate``: fit the plant to measured logs -> calibration.json, plant.toml, report.

Exit codes as every command (:mod:`twin.cli`): 2 for a bad log or option, 3 when the fit does
not converge from any start (the reason is on the line).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from twin.cli.common import EXIT_OK, float_arg
from twin.errors import ConfigError

__all__ = ["register"]


def _names(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate", help="fit K, F, H, J, R_s, L_s, psi, M g l to measured logs",
        description="Grey-box output-error calibration: the plant runs open loop on each log's "
                    "voltage and its parameters minimise the weighted error of q, q_m and i_q "
                    "(where logged), with standard errors, correlations and an "
                    "identifiability check. Writes calibration.json, plant.toml (for twin "
                    "simulate --config and twin synthesize --config), report.md and figures.")
    p.add_argument("logs", nargs="+", metavar="LOG", help="logs to fit (.csv or .parquet)")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="output folder, new or empty (see --force)")
    p.add_argument("--force", action="store_true",
                   help="replace the earlier run in --out (as a whole; only twin's outputs)")
    p.add_argument("--config", metavar="START.toml",
                   help="scenario TOML whose [plant] is the start (default: the consistent "
                        "plant)")
    p.add_argument("--free", type=_names, metavar="K,F,H,J,R_s,L_s,psi,mgl",
                   help="parameters to fit [all eight; mgl only with gravity on]")
    p.add_argument("--friction", type=_names, default=(), metavar="link,rotor",
                   help="also fit a (smoothed) Coulomb friction on these joints")
    p.add_argument("--validate", action="append", default=[], metavar="LOG",
                   help="held-out log to validate on (repeatable)")
    p.add_argument("--latency", type=int, metavar="N",
                   help="measurement latency [samples] (default: the log's declared "
                        "sensors.latency_periods, else estimated from v and i_q, else 0)")
    p.add_argument("--resample", type=float_arg, metavar="DT",
                   help="resample every log to this period first [s]")
    p.add_argument("--no-offsets", action="store_true",
                   help="do not fit constant channel offsets")
    p.add_argument("--seed", type=int, default=0, help="seed of the random restarts [0]")
    p.add_argument("--restarts", type=int, default=2,
                   help="random restarts after the documented starts fail [2]")
    p.add_argument("--max-iter", type=int, default=100,
                   help="trust-region evaluations per stage [100]")
    p.add_argument("--rse-max", type=float_arg, default=None,
                   help="largest relative standard error called identified [0.01]")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.add_argument("--quiet", action="store_true", help="no progress and no summary")
    p.set_defaults(handler=_cmd_calibrate)


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from twin.config import PlantParams, load_scenario
    from twin.io import write_json, write_text, write_with
    from twin.io.files import inside
    from twin.io.logs import read_log
    from twin.studies.calibration import calibrate, log_data
    from twin.studies.calibration.outputs import (
        calibration_record,
        plant_toml,
        report_markdown,
    )
    from twin.studies.calibration.uncertainty import RSE_MAX
    from twin.studies.calibration.validation import validate

    for flag, value, low in (("--restarts", args.restarts, 0), ("--max-iter", args.max_iter, 1)):
        if value < low:
            raise ConfigError(f"{flag} must be an integer >= {low}; got {value}")
    rse = RSE_MAX if args.rse_max is None else args.rse_max
    if not 0.0 < rse < 1.0:
        raise ConfigError(f"--rse-max must be in (0, 1); got {rse}")
    start = load_scenario(args.config).plant if args.config else PlantParams()

    def load(paths: list[str], kind: str):
        data, seen = [], set()
        for path in paths:
            name = Path(path).name
            if name in seen:
                raise ConfigError(f"{kind} logs must have distinct file names; got {name!r} "
                                  "twice")
            seen.add(name)
            log = read_log(path, voltage_limit=start.voltage_limit, resample=args.resample)
            data.append(log_data(log, name, latency=args.latency))
        return data

    fit_logs = load(args.logs, "fitted")
    held = load(args.validate, "held-out")
    clash = {d.name for d in fit_logs} & {d.name for d in held}
    if clash:
        raise ConfigError(f"--validate logs must differ from the fitted ones; got "
                          f"{sorted(clash)[0]!r} in both")

    def progress(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    from twin.io.outputs import staged_folder

    # checked and locked before the fit; renamed into place when every file is written
    with staged_folder(args.out, force=args.force,
                       known=("calibration.json", "plant.toml", "report.md", "*.png")
                       ) as folder:
        out, stage = folder.final, folder.path
        result = calibrate(fit_logs, start, free=args.free, friction=args.friction,
                           offsets=not args.no_offsets, seed=args.seed, restarts=args.restarts,
                           max_iterations=args.max_iter, rse_max=rse, progress=progress)
        validation = validate(result, held) if held else None

        def at(name: str) -> Path:
            return inside(stage, stage / name)

        figures = []
        if not args.no_plots:
            from twin.io.figures import overlay_figure
            from twin.studies.calibration.validation import predict_log

            for kind, logs in (("fit", fit_logs), ("validate", held)):
                for d in logs:
                    Y = predict_log(result, d)
                    cols = [c for c in range(3) if d.y[0, c] == d.y[0, c]]
                    labels = tuple(("q [rad]", "q_m [rad]", "i_q [A]")[c] for c in cols)
                    fig = overlay_figure({"measured": (d.t, d.y[:, cols]),
                                          "calibrated twin": (d.t, Y[:, cols])}, labels=labels,
                                         title=f"{kind}: {d.name}")
                    name = f"{kind}-{Path(d.name).stem}.png"
                    write_with(at(name), lambda p, fig=fig: fig.savefig(p, format="png", dpi=100))
                    figures.append(name)
        write_json(at("calibration.json"), calibration_record(result, validation))
        write_text(at("plant.toml"), plant_toml(result))
        write_text(at("report.md"), report_markdown(result, validation, figures))
    if not args.quiet:
        print(_summary(result, validation))
    print(f"results written to {out}")
    return EXIT_OK


def _summary(result, validation) -> str:
    lines = [f"calibrate: {len(result.logs)} log(s), {result.iterations} iterations, "
             f"{result.wall_time:.1f} s, cost {result.cost:.6g}"]
    for n in result.free:
        v, se = result.values[n], result.std_errors[n]
        mark = "" if result.identified[n] else f"  NOT identified ({result.reasons[n]})"
        lines.append(f"  {n:9s} {v:.6g} ± {se:.3g}{mark}")
    if validation is not None:
        for log, ch in validation.nrmse.items():
            lines.append(f"  held-out {log}: " + ", ".join(f"NRMSE {c} {v:.4g}"
                                                          for c, v in ch.items()))
        if validation.flagged:
            lines.append("  FLAGGED: " + "; ".join(validation.reasons))
    return "\n".join(lines)
