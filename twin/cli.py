"""Command-line interface ``twin``: parses, loads configuration, calls the library, writes files.

No math lives here. Every error a user can cause is printed as one line on stderr and
mapped to an exit code (also in README):

====  ==================================================================
code  meaning
====  ==================================================================
0     success
1     internal error (a bug; rerun with ``--debug`` for the traceback)
2     bad input: usage, configuration, parameter (ConfigError, ParameterError)
3     synthesis failed: infeasible LMI, inaccurate solve, failed verification
4     simulation failed: divergence, non-finite state, physics engine error
5     a check failed: cross-check tolerance, reproduction or campaign acceptance
130   interrupted (Ctrl-C); no partial file is left under a final name
====  ==================================================================
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from twin.errors import ConfigError, SimulationError, TwinError

__all__ = ["EXIT_CHECK_FAILED", "main"]

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_CHECK_FAILED = 5
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and raise ConfigError (exit code 2)."""

    def error(self, message: str) -> NoReturn:
        raise ConfigError(f"{self.prog}: {message}")


# ----------------------------------------------------------------------------------------
# shared helpers
# ----------------------------------------------------------------------------------------
def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number; got {text!r}") from None
    return value


def _add_scenario_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scenario")
    g.add_argument("--scenario", default="paper-ah",
                   help="shipped scenario name (paper-ah, paper-itw, paper-wn) [paper-ah]")
    g.add_argument("--config", metavar="FILE.toml",
                   help="scenario TOML file (overrides --scenario)")
    g.add_argument("--plant", help="plant variant: paper, table1, consistent")
    g.add_argument("--no-gravity", action="store_true", help="switch the gravity term off")
    g.add_argument("--disturbance",
                   help="ah, itw, wn, none, step, sine, triangle, noise (signals use the "
                        "defaults of twin.params.default_disturbance)")
    g.add_argument("--gains",
                   help="paper, paper-ah|itw|wn, default, default-ah|itw|wn, or FILE.json")
    g.add_argument("--observer", choices=("printed", "saturation-aware"),
                   help="observer model input: u as printed in (9), or sat(u+σ̂2)-σ̂2")
    g.add_argument("--engine", help="reference, mujoco, dcmotor")
    g.add_argument("--duration", type=_float, help="simulated time [s]")
    g.add_argument("--dt", type=_float, help="physics step [s]")
    g.add_argument("--control-period", type=_float, help="controller sample period [s]")
    g.add_argument("--record-period", type=_float, help="recording period [s]")
    g.add_argument("--seed", type=int, help="random seed (noise disturbances)")
    g.add_argument("--y-d", type=float, dest="y_d", help="reference y_d [rad]")


def scenario_from_args(args: argparse.Namespace):
    """Load the scenario named by ``--config``/``--scenario`` and apply the override flags."""
    from twin.params import (
        PAPER_PRESETS,
        PlantParams,
        default_disturbance,
        load_scenario,
    )

    s = load_scenario(args.config if args.config else args.scenario)
    if args.plant is not None or args.no_gravity:
        variant = args.plant if args.plant is not None else s.plant.variant
        fields = {f.name: getattr(s.plant, f.name) for f in dataclasses.fields(PlantParams)}
        if variant != s.plant.variant:
            # a different variant starts from its own preset (e.g. Table 1's heavy link)
            fields = {f.name: getattr(PlantParams.for_variant(variant), f.name)
                      for f in dataclasses.fields(PlantParams)}
            fields["gravity"] = s.plant.gravity
        if args.no_gravity:
            fields["gravity"] = False
        fields["variant"] = variant
        s = dataclasses.replace(s, plant=PlantParams(**fields))
    controller = s.controller
    if args.disturbance is not None:
        old = s.disturbance.name
        new = default_disturbance(args.disturbance)
        if controller.gains in ("paper", "default") and new.name not in PAPER_PRESETS \
                and old in PAPER_PRESETS:
            controller = dataclasses.replace(controller, gains=f"{controller.gains}-{old}")
        s = dataclasses.replace(s, disturbance=new)
    if args.gains is not None:
        controller = dataclasses.replace(controller, gains=args.gains)
    if args.observer is not None:
        controller = dataclasses.replace(
            controller, observer=dataclasses.replace(controller.observer, variant=args.observer))
    sim_changes = {k: v for k, v in (
        ("engine", args.engine), ("duration", args.duration), ("dt", args.dt),
        ("control_period", args.control_period), ("record_period", args.record_period),
        ("seed", args.seed)) if v is not None}
    reference = s.reference
    if args.y_d is not None:
        reference = dataclasses.replace(reference, y_d=args.y_d)
    return dataclasses.replace(
        s, controller=controller, reference=reference,
        simulation=dataclasses.replace(s.simulation, **sim_changes))


def _scenario_record(s) -> dict[str, Any]:
    return dataclasses.asdict(s)


def write_run(out: Path, traj, summary: dict[str, Any], *, plots: bool = True) -> list[Path]:
    """Write summary.json, trajectory.npz, gains.json, scenario.json and figures into ``out``."""
    from twin.gains import gains_to_dict
    from twin.io import write_json, write_npz, write_with

    out.mkdir(parents=True, exist_ok=True)
    written = [
        write_json(out / "summary.json", summary),
        write_npz(out / "trajectory.npz", traj.arrays()),
        write_json(out / "gains.json", gains_to_dict(traj.gains)),
        write_json(out / "scenario.json", _scenario_record(traj.scenario)),
    ]
    if plots and traj.t.size > 1:
        from twin.plotting import figure_set

        for name, fig in figure_set(traj).items():
            written.append(write_with(out / f"{name}.png",
                                      lambda p, fig=fig: fig.savefig(p, format="png", dpi=110)))
    return written


def run_summary(traj, *, diverged: bool, error: str | None = None) -> dict[str, Any]:
    """summary.json content: metrics plus what was run."""
    import twin
    from twin.metrics import summarize

    s = traj.scenario
    out: dict[str, Any] = {}
    if traj.t.size > 1:
        out.update(summarize(traj))
    out.update({
        "diverged": diverged,
        "error": error,
        "scenario": s.name,
        "plant": s.plant.variant,
        "gravity": s.plant.gravity,
        "disturbance": s.disturbance.name,
        "gains": traj.gains.name,
        "observer": s.controller.observer.variant,
        "engine": traj.engine,
        "duration_s": s.simulation.duration,
        "simulated_s": traj.duration,
        "dt_s": s.simulation.dt,
        "control_period_s": s.simulation.control_period,
        "y_d": s.reference.y_d,
        "x2d": s.reference.x2d,
        "wall_time_s": traj.wall_time,
        "real_time_factor": traj.real_time_factor if traj.wall_time > 0 else None,
        "twin_version": twin.__version__,
    })
    return out


def _default_out(kind: str, scenario) -> Path:
    return Path("twin-runs") / kind / scenario.name


# ----------------------------------------------------------------------------------------
# twin simulate
# ----------------------------------------------------------------------------------------
def _cmd_simulate(args: argparse.Namespace) -> int:
    from twin.progress import Progress
    from twin.simulate import simulate

    scenario = scenario_from_args(args)
    out = Path(args.out) if args.out else _default_out("simulate", scenario)
    progress = Progress(f"simulate {scenario.name}", quiet=args.quiet)
    failure: SimulationError | None = None
    with _rerun_recording(args, scenario, out) as recorder:
        try:
            traj = simulate(scenario, progress=progress, on_chunk=recorder)
        except SimulationError as e:
            failure = e
            if recorder is not None and e.trajectory is not None:
                recorder.send_rest(e.trajectory)
    if failure is not None:
        e = failure
        if e.trajectory is not None and e.trajectory.t.size:
            write_run(out, e.trajectory, run_summary(e.trajectory, diverged=True, error=str(e)),
                      plots=not args.no_plots)
            print(f"partial results of the diverged run written to {out}", file=sys.stderr)
        raise failure
    summary = run_summary(traj, diverged=False)
    write_run(out, traj, summary, plots=not args.no_plots)
    if not args.quiet:
        print(_format_summary(summary))
    print(f"results written to {out}")
    return EXIT_OK


def _format_summary(s: dict[str, Any]) -> str:
    def f(v: Any) -> str:
        if v is None:
            return "never"
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    keys = ("final_abs_error", "tail_max_abs_error", "max_abs_x2", "max_abs_u_applied",
            "saturated_fraction", "settling_time", "iae", "tail_sigma_est_rms_error",
            "real_time_factor")
    head = (f"{s['scenario']}: plant {s['plant']}, disturbance {s['disturbance']}, "
            f"gains {s['gains']}, observer {s['observer']}, engine {s['engine']}")
    return "\n".join([head, *(f"  {k:26s} {f(s.get(k))}" for k in keys)])


# ----------------------------------------------------------------------------------------
# Rerun recording of a run (issue 5): --rerun off|save|spawn|connect, --rrd, --rerun-address
# ----------------------------------------------------------------------------------------
def _add_rerun_options(p: argparse.ArgumentParser) -> None:
    from twin.recording import DEFAULT_ADDRESS, MODES  # does not load the Rerun SDK

    g = p.add_argument_group("rerun")
    g.add_argument("--rerun", choices=MODES,
                   help="record the run with Rerun: save = run.rrd in the output folder, "
                        "spawn = start a viewer and stream to it, connect = stream to a "
                        "running viewer (--rerun-address) [off; save when --rrd is given]")
    g.add_argument("--rrd", metavar="PATH",
                   help="write the recording to PATH (with spawn/connect: as well as "
                        "streaming) [<out>/run.rrd for save]")
    g.add_argument("--rerun-address", metavar="URL", default=DEFAULT_ADDRESS,
                   help="viewer to stream to with connect; spawn starts its viewer on this "
                        f"URL's port [{DEFAULT_ADDRESS}]")


def _rerun_recording(args: argparse.Namespace, scenario, out: Path):
    """Context manager yielding the live Recorder asked for on the command line, or None."""
    import contextlib

    mode = args.rerun if args.rerun is not None else ("save" if args.rrd else "off")
    if mode == "off":
        if args.rrd:
            raise ConfigError(f"--rrd needs --rerun save, spawn or connect; got --rerun off "
                              f"with --rrd {args.rrd}")
        return contextlib.nullcontext(None)
    from twin.recording import RRD_NAME, RecordingTarget, live_recording

    path = Path(args.rrd) if args.rrd else (out / RRD_NAME if mode == "save" else None)
    target = RecordingTarget(mode=mode, path=path, address=args.rerun_address)
    return live_recording(scenario, target)


# ----------------------------------------------------------------------------------------
# entry point
# ----------------------------------------------------------------------------------------
Command = Callable[[argparse.Namespace], int]
_EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


def build_parser() -> argparse.ArgumentParser:
    """The ``twin`` argument parser with all subcommands."""
    parser = _Parser(prog="twin", description=__doc__.split("\n")[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("simulate", help="run one closed-loop scenario")
    _add_scenario_options(p)
    p.add_argument("--out", metavar="DIR", help="output folder [twin-runs/simulate/<scenario>]")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress or summary table")
    _add_rerun_options(p)
    p.set_defaults(handler=_cmd_simulate)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if getattr(args, "handler", None) is None:
            parser.print_help()
            return EXIT_OK
        return int(args.handler(args))
    except TwinError as e:
        if debug:
            raise
        print(f"twin: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:  # the CLI never shows a traceback unless --debug
        if debug:
            raise
        print(f"twin: internal error: {type(e).__name__}: {e} (rerun with --debug)",
              file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
