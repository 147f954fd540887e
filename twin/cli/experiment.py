"""``twin experiment``: an identification log from the twin itself (a stand-in for a test bench).
"""

from __future__ import annotations

import argparse
import sys

from twin.cli.common import (
    EXIT_CHECK_FAILED,
    EXIT_OK,
    add_limit_options,
    default_out,
    float_arg,
    limits_from_args,
)
from twin.errors import ConfigError

__all__ = ["register"]

#: File names written into ``--out``.
LOG_STEM = "experiment"
TRUTH_NAME = "truth.json"


def _cmd_experiment(args: argparse.Namespace) -> int:
    import dataclasses

    from twin.config import load_scenario
    from twin.io import write_json
    from twin.io.files import inside
    from twin.io.logs import write_trajectory_log
    from twin.io.progress import Progress
    from twin.sim.limits import check_run
    from twin.studies.experiment import Excitation, experiment_scenario, run_experiment

    limits = limits_from_args(args)
    truth = load_scenario(args.config if args.config else args.scenario,
                          max_bytes=limits.config_bytes)
    if args.seed is not None:
        truth = dataclasses.replace(truth, simulation=dataclasses.replace(truth.simulation,
                                                                          seed=args.seed))
    ex = Excitation(amplitude=args.amplitude, sweep_rate=args.sweep_rate,
                    sweep_end=args.sweep_end)
    check_run(experiment_scenario(truth, ex, duration=args.duration), limits)
    suffix = args.log_format
    if suffix is None:
        import importlib.util

        suffix = "parquet" if importlib.util.find_spec("pyarrow") is not None else "csv"
    elif suffix == "parquet":
        import importlib.util

        if importlib.util.find_spec("pyarrow") is None:
            raise ConfigError("--log-format parquet must have pyarrow installed (pip install "
                              "'twin[parquet]'); got no pyarrow module")
    from twin.io.outputs import staged_folder

    # checked and locked before the run; renamed into place when every file is written
    with staged_folder(args.out, default=default_out("experiment", truth), force=args.force,
                       known=(f"{LOG_STEM}.*", TRUTH_NAME)) as folder:
        out, stage = folder.final, folder.path
        progress = Progress(f"experiment {truth.name}", quiet=args.quiet)
        result = run_experiment(truth, excitation=ex, duration=args.duration,
                                controller=args.controller, fast=args.fast, progress=progress)
        write_trajectory_log(inside(stage, stage / f"{LOG_STEM}.{suffix}"), result.trajectory)
        write_json(inside(stage, stage / TRUTH_NAME), result.truth())
    log_path = out / f"{LOG_STEM}.{suffix}"
    env = result.truth()["envelope"]
    if not args.quiet:
        print(f"experiment {truth.name}: {args.duration:g} s on mujoco, sensors on, controller "
              f"{args.controller}; max|x2| = {env['max_abs_x2']:.3g} rad/s (x_2d = "
              f"{env['x2d']:g}), max|v| = {env['max_abs_v']:.3g} V, saturated "
              f"{100 * env['saturated_fraction']:.2g} % of the samples")
    print(f"log written to {log_path}, truth to {out / TRUTH_NAME}")
    if not result.envelope_ok:
        print(f"twin: error: the experiment must keep |x2| <= x_2d = {env['x2d']:g} rad/s; got "
              f"max|x2| = {env['max_abs_x2']:.6g} rad/s (lower --amplitude or --sweep-rate)",
              file=sys.stderr)
        return EXIT_CHECK_FAILED
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``twin experiment`` to the subcommands."""
    from twin.studies.experiment import CONTROLLERS, Excitation

    d = Excitation()
    p = sub.add_parser(
        "experiment", help="an identification log from the twin (MuJoCo, sensors on): "
                           "multisine + slow position sweep; writes the log and truth.json")
    p.add_argument("--scenario", default="paper-ah",
                   help="shipped scenario whose plant is the 'true' one [paper-ah]")
    p.add_argument("--config", metavar="FILE.toml",
                   help="scenario TOML of the true plant (and [sensors]; overrides --scenario)")
    p.add_argument("--out", metavar="DIR",
                   help="output folder, new or empty (see --force) [a new folder per run: "
                        "twin-runs/experiment/<name>/<run id>, and the link latest]")
    p.add_argument("--force", action="store_true",
                   help="replace the earlier run in --out (as a whole; only twin's outputs)")
    p.add_argument("--duration", type=float_arg, default=20.0, help="log length [s] [20]")
    p.add_argument("--seed", type=int, help="seed of the sensor noise [the scenario's]")
    p.add_argument("--amplitude", type=float_arg, default=d.amplitude,
                   help=f"peak of the multisine [V] [{d.amplitude}]")
    p.add_argument("--sweep-rate", type=float_arg, default=d.sweep_rate,
                   help=f"rate of the position sweep [rad/s] [{d.sweep_rate}]")
    p.add_argument("--sweep-end", type=float_arg, default=d.sweep_end,
                   help="link angle the sweep ends at, from hanging rest [rad] [2π]")
    p.add_argument("--controller", choices=CONTROLLERS, default="k-only",
                   help="the bench's controller, designed on the nominal plant [k-only]")
    p.add_argument("--log-format", choices=("parquet", "csv"),
                   help="log file format [parquet when pyarrow is installed, else csv]")
    p.add_argument("--fast", action=argparse.BooleanOptionalAction, default=None,
                   help="compiled loop (numba) [when installed]")
    p.add_argument("--quiet", action="store_true", help="no progress or summary line")
    add_limit_options(p)
    p.set_defaults(handler=_cmd_experiment)
