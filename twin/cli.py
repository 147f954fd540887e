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
        write_json(out / "scenario.json", _scenario_record(traj.scenario)),
    ]
    if traj.gains is not None:
        written.append(write_json(out / "gains.json", gains_to_dict(traj.gains)))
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
        "gains": None if traj.gains is None else traj.gains.name,
        "controller": traj.controller,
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
        "path": traj.extras.get("path", "python"),
        "path_reason": traj.extras.get("path_reason"),
        "jit_s": traj.extras.get("jit_s"),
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
    try:
        traj = simulate(scenario, progress=progress, fast=args.fast)
    except SimulationError as e:
        if e.trajectory is not None and e.trajectory.t.size:
            write_run(out, e.trajectory, run_summary(e.trajectory, diverged=True, error=str(e)),
                      plots=not args.no_plots)
            print(f"partial results of the diverged run written to {out}", file=sys.stderr)
        raise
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
    path = s.get("path", "python")
    how = f"  {'path':26s} {path}"
    if path == "compiled" and s.get("jit_s") is not None:
        how += f" (JIT compile or cache load {s['jit_s']:.2f} s)"
    elif s.get("path_reason"):
        how += f" ({s['path_reason']})"
    return "\n".join([head, *(f"  {k:26s} {f(s.get(k))}" for k in keys), how])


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
    p.add_argument("--fast", action=argparse.BooleanOptionalAction, default=None,
                   help="compiled loop (numba) instead of the Python one [default: compiled "
                        "when numba is installed, the controller is the DOBC and the engine "
                        "is reference or mujoco]")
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


# ========================================================================================
# twin crosscheck (issue 4, branch mujoco) -- self-contained block, registered through
# _EXTRA_COMMANDS; nothing outside this block was changed for it.
# ========================================================================================
def _cmd_crosscheck(args: argparse.Namespace) -> int:
    from twin.crosscheck import CASES, CHANNEL_LABELS, crosscheck, difference_series, overlay_series
    from twin.gains import resolve_gains
    from twin.io import write_json, write_npz, write_with

    for flag, value in (("--engine", args.engine), ("--duration", args.duration)):
        if value is not None:
            raise ConfigError(f"twin crosscheck: {flag} must not be given (it runs every engine "
                              "and uses --open-duration/--closed-duration); got "
                              f"{flag} {value}")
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
    gains = resolve_gains(scenario.controller.gains, scenario.disturbance.name)
    out = Path(args.out) if args.out else _default_out("crosscheck", scenario)

    def progress(label: str) -> None:
        if not args.quiet:
            print(f"crosscheck: {label}", file=sys.stderr, flush=True)

    result = crosscheck(scenario, gains, open_duration=args.open_duration,
                        closed_duration=args.closed_duration, integrator=args.integrator,
                        cases=cases, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "crosscheck.json", result.report)
    arrays = {}
    for case, runs in result.runs.items():
        for engine, run in runs.items():
            for name in ("t", "x", "u", "applied"):
                arrays[f"{case}/{engine}/{name}"] = getattr(run, name)
    write_npz(out / "crosscheck.npz", arrays)
    if not args.no_plots:
        from twin.plotting import overlay_figure

        for case, runs in result.runs.items():
            head = (f"{case} — {scenario.name}: plant {scenario.plant.variant}, dt "
                    f"{scenario.simulation.dt:g} s, integrator {args.integrator}")
            for stem, series, what in ((f"crosscheck-{case}", overlay_series(runs), "engines"),
                                       (f"crosscheck-{case}-diff", difference_series(runs),
                                        "differences")):
                fig = overlay_figure(series, labels=CHANNEL_LABELS, title=f"{what}: {head}")
                write_with(out / f"{stem}.png",
                           lambda p, fig=fig: fig.savefig(p, format="png", dpi=100))
    if not args.quiet:
        print(_format_crosscheck(result.report))
    print(f"results written to {out}")
    if not result.passed:
        print(f"twin: crosscheck failed: {', '.join(result.report['failures'])}",
              file=sys.stderr)
        return EXIT_CHECK_FAILED
    return EXIT_OK


def _format_crosscheck(report: dict[str, Any]) -> str:
    lines = [f"crosscheck {report['scenario']}: plant {report['plant']}, dt {report['dt_s']:g} s, "
             f"integrator {report['integrator']}  (max |difference| / tolerance)"]
    for case, c in report["cases"].items():
        lines.append(f"  {case}")
        for pair, p in c["pairs"].items():
            cells = [f"{ch} {v['max']:.2e}/{v['tolerance']:.1e}{'' if v['pass'] else ' FAIL'}"
                     for ch, v in p["channels"].items()]
            lines.append(f"    {pair:22s} " + "  ".join(cells))
    lines.append("  passed" if report["passed"] else f"  FAILED: {', '.join(report['failures'])}")
    return "\n".join(lines)


def _register_crosscheck(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("crosscheck",
                       help="compare the reference, MuJoCo and dcmotor engines (exit 5 on failure)")
    _add_scenario_options(p)
    g = p.add_argument_group("crosscheck")
    g.add_argument("--open-duration", type=_float, default=2.0,
                   help="length of the open-loop chirp and step runs [s] [2]")
    g.add_argument("--closed-duration", type=_float, default=10.0,
                   help="length of the closed-loop runs [s] [10]")
    g.add_argument("--integrator", default="euler",
                   choices=("euler", "implicitfast", "implicit", "rk4"),
                   help="MuJoCo integrator of the MuJoCo engines [euler]")
    g.add_argument("--cases", help="comma-separated subset of open-chirp, open-step, closed, "
                                   "closed-regulation [all]")
    p.add_argument("--out", metavar="DIR", help="output folder [twin-runs/crosscheck/<scenario>]")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress or table")
    p.set_defaults(handler=_cmd_crosscheck)


_EXTRA_COMMANDS.append(_register_crosscheck)
# ========================================================================================
# end of twin crosscheck block
# ========================================================================================


# ========================================================================================
# twin bench (issue 7, branch speed) -- self-contained block, registered through
# _EXTRA_COMMANDS.
# ========================================================================================
def _cmd_bench(args: argparse.Namespace) -> int:
    from twin.bench import BenchConfig, format_report, run_bench
    from twin.io import write_json

    cfg = BenchConfig.quick() if args.quick else BenchConfig()
    if args.repeats is not None:
        if args.repeats < 1:
            raise ConfigError(f"twin bench: --repeats must be >= 1; got {args.repeats}")
        cfg = dataclasses.replace(cfg, repeats=args.repeats)
    out = Path(args.out) if args.out else Path("twin-runs") / "bench"

    def log(msg: str) -> None:
        if not args.quiet:
            print(f"bench: {msg}", file=sys.stderr, flush=True)

    report = run_bench(cfg, log=log)
    path = write_json(out / "bench.json", report)
    print(format_report(report))
    print(f"results written to {path}")
    return EXIT_OK


def _register_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure µs per physics step of every path (bench.json)")
    p.add_argument("--quick", action="store_true",
                   help="short rows, 3 repeats, no cold-compile subprocess (a few seconds)")
    p.add_argument("--repeats", type=int, help="interleaved repeats per row [5; 3 with --quick]")
    p.add_argument("--out", metavar="DIR", help="output folder [twin-runs/bench]")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(handler=_cmd_bench)


_EXTRA_COMMANDS.append(_register_bench)
# ========================================================================================
# end of twin bench block
# ========================================================================================


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
