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
6     recording failed: the Rerun recording process failed, died or did not finish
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

from twin.errors import ConfigError, RecordingError, SimulationError, TwinError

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

    scenario = scenario_from_args(args)
    out = Path(args.out) if args.out else _default_out("simulate", scenario)
    progress = Progress(f"simulate {scenario.name}", quiet=args.quiet)
    failure: SimulationError | None = None
    # The recording process starts first: it imports Rerun while this one imports the
    # engine, and it is forked before MuJoCo or numba exist here.
    try:
        with _rerun_recording(args, scenario, out) as recorder:
            from twin.simulate import simulate

            try:
                traj = simulate(scenario, progress=progress, on_chunk=recorder,
                                fast=args.fast)
            except SimulationError as e:
                failure = e
                if recorder is not None and e.trajectory is not None:
                    recorder.send_rest(e.trajectory)
            if recorder is not None:
                recorder.end()  # the recording closes while the other files are written
            if failure is not None:
                e = failure
                if e.trajectory is not None and e.trajectory.t.size:
                    write_run(out, e.trajectory, run_summary(e.trajectory, diverged=True,
                                                             error=str(e)),
                              plots=not args.no_plots)
                    print(f"partial results of the diverged run written to {out}",
                          file=sys.stderr)
            else:
                summary = run_summary(traj, diverged=False)
                write_run(out, traj, summary, plots=not args.no_plots)
    except RecordingError as e:
        if failure is None:
            raise
        # The divergence is the error to report (exit 4); the lost recording is a note.
        print(f"twin: recording not written: {e}", file=sys.stderr)
    if failure is not None:
        raise failure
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
    """Context manager yielding the recorder asked for on the command line, or None.

    The recording runs in a separate process (:func:`twin.sidecar.sidecar_recording`), so
    that importing Rerun and encoding cost the simulation loop almost nothing.
    """
    import contextlib

    mode = args.rerun if args.rerun is not None else ("save" if args.rrd else "off")
    if mode == "off":
        if args.rrd:
            raise ConfigError(f"--rrd needs --rerun save, spawn or connect; got --rerun off "
                              f"with --rrd {args.rrd}")
        return contextlib.nullcontext(None)
    from twin.recording import RRD_NAME, RecordingTarget
    from twin.sidecar import sidecar_recording

    path = Path(args.rrd) if args.rrd else (out / RRD_NAME if mode == "save" else None)
    target = RecordingTarget(mode=mode, path=path, address=args.rerun_address)
    return sidecar_recording(scenario, target)


# ----------------------------------------------------------------------------------------
# entry point
# ----------------------------------------------------------------------------------------
Command = Callable[[argparse.Namespace], int]
_EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


# ========================================================================================
# twin synthesize (issue 3: gain synthesis). Self-contained block: parser, handler, table.
# ========================================================================================
def _numbers(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.replace(";", ",").split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be comma-separated numbers; got {text!r}") from None


def _v3_matrix(text: str) -> tuple[tuple[float, ...], ...]:
    """--v3: a JSON file holding a list of rows, or 6·n_ε comma-separated numbers."""
    import json

    path = Path(text)
    if path.suffix == ".json" or path.exists():
        try:
            rows = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"--v3 file must be a readable JSON list of rows; got {text!r} "
                              f"({e})") from e
        return tuple(tuple(r) for r in rows)
    values = _numbers(text)
    if not values or len(values) % 6:
        raise ConfigError(f"--v3 must hold n_eps rows of 6 numbers; got {len(values)} numbers")
    return tuple(values[i:i + 6] for i in range(0, len(values), 6))


def _register_synthesize(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synthesize", help="synthesize K, L, G1 from LMI (16) and re-verify them",
        description="Synthesize the DOBC gains from LMI (16) (Theorem 1) in cvxpy + Clarabel, "
                    "re-verify them with numpy and write a gains JSON. Defaults are the working "
                    "design (V3 free, beta 0.5, varpi4 1e3, ramp column); --mode paper-v3 "
                    "starts from the printed reading (V3 printed, beta 1, varpi4 1, Cbar y_d).")
    p.add_argument("--disturbance", choices=("ah", "itw", "wn"), default="ah",
                   help="paper preset of the design model; also picks scenario paper-<case> "
                        "for x0, y_d, x_2d and the ramp rate [ah]")
    p.add_argument("--plant", choices=("paper", "table1", "consistent"),
                   help="plant variant [the scenario's: consistent]")
    p.add_argument("--no-gravity", action="store_true",
                   help="gravity off (affects only the certification analysis)")
    p.add_argument("--mode", choices=("blmi", "paper-v3", "v3"), default="blmi",
                   help="V3 free (alternating scheme), printed, or given by --v3 [blmi]")
    c = p.add_argument_group("constants of (16) (default: SynthesisParams / printed preset)")
    c.add_argument("--beta", type=_float, help="decay rate beta (printed 1) [0.5]")
    c.add_argument("--varpi", type=_numbers, metavar="W1,W2,W3",
                   help="varpi1..3 [printed per case]")
    c.add_argument("--varpi4", type=_float, help="varpi4 [1e3; printed reading 1]")
    c.add_argument("--pi-eps", type=_float, help="Pi_eps = pi_eps I [Lipschitz constant of Psi]")
    c.add_argument("--aleph-bar", type=_float, help="Alephbar = a I [||Aleph*||_2^2]")
    c.add_argument("--cbar", choices=("paper", "none", "ramp"),
                   help="varpi1 column: Cbar (raw coordinates), none or ramp (error) [ramp]")
    c.add_argument("--v3", type=_v3_matrix, metavar="FILE.json|NUMBERS",
                   help="V3 for --mode v3 (n_eps rows of 6, physical units)")
    c.add_argument("--full-v3", action="store_true",
                   help="V3 free in all 6 columns (default: 5th column only)")
    c.add_argument("--mu-k", type=_float, help="gain bound mu_K (0 = none) [100]")
    c.add_argument("--mu-g", type=_float, help="gain bound mu_G (0 = none) [100]")
    c.add_argument("--margin", type=_float, help="strictness margin of (16) [1e-6]")
    c.add_argument("--scaling", choices=("balance", "physical", "none"),
                   help="solver coordinates [balance]")
    c.add_argument("--max-iter", type=int, help="alternating steps allowed [30]")
    c.add_argument("--impose", type=lambda s: tuple(v for v in s.split(",") if v),
                   metavar="29,30,ellipsoid,rho0", help="Theorem 2 set conditions to impose")
    c.add_argument("--level", type=_float, help="level pi of the imposed conditions")
    c.add_argument("--g2-scale", type=_float, help="G2 = g M2 in G = [G1, G2] [1]")
    c.add_argument("--solver", choices=("CLARABEL", "SCS"), help="[CLARABEL]")
    p.add_argument("--no-analysis", action="store_true",
                   help="skip the certification analysis of the result")
    p.add_argument("--out", metavar="FILE.json",
                   help="gains file [twin-runs/synthesize/gains-<case>.json]")
    p.add_argument("--quiet", action="store_true", help="no table")
    p.set_defaults(handler=_cmd_synthesize)


def synthesis_params_from_args(args: argparse.Namespace):
    """SynthesisParams of ``twin synthesize``: the mode's preset plus the given flags."""
    from twin.params import SynthesisParams

    base = SynthesisParams.printed() if args.mode == "paper-v3" else SynthesisParams()
    changes: dict[str, Any] = {"mode": args.mode}
    for flag, name in (("beta", "beta"), ("varpi", "varpi"), ("varpi4", "varpi4"),
                       ("pi_eps", "pi_eps"), ("aleph_bar", "aleph_bar"), ("cbar", "cbar"),
                       ("v3", "v3"), ("margin", "margin"), ("scaling", "scaling"),
                       ("max_iter", "max_iter"), ("impose", "conditions"), ("level", "level"),
                       ("g2_scale", "g2_scale"), ("solver", "solver")):
        value = getattr(args, flag)
        if value is not None:
            changes[name] = value
    for flag, name in (("mu_k", "mu_K"), ("mu_g", "mu_G")):
        value = getattr(args, flag)
        if value is not None:
            changes[name] = value if value > 0 else None
    if args.full_v3:
        changes["structured_L"] = False
    if args.no_analysis:
        changes["certification"] = None
    return dataclasses.replace(base, **changes)


def _cmd_synthesize(args: argparse.Namespace) -> int:
    from twin.gains import gains_to_dict
    from twin.io import write_json
    from twin.params import PlantParams, load_scenario
    from twin.synthesis import synthesize

    scenario = load_scenario(f"paper-{args.disturbance}")
    variant = args.plant if args.plant is not None else scenario.plant.variant
    plant = (scenario.plant if variant == scenario.plant.variant
             else PlantParams.for_variant(variant))
    if args.no_gravity:
        plant = dataclasses.replace(plant, gravity=False)
    params = synthesis_params_from_args(args)
    gains = synthesize(plant, scenario.disturbance, params, reference=scenario.reference,
                       x0=scenario.simulation.x0)
    out = Path(args.out) if args.out else Path("twin-runs") / "synthesize" / \
        f"gains-{args.disturbance}.json"
    write_json(out, gains_to_dict(gains))
    if not args.quiet:
        print(_format_synthesis(gains, plant, args.disturbance))
    print(f"gains written to {out}")
    return EXIT_OK


def _format_synthesis(gains, plant, case: str) -> str:
    import numpy as np

    from twin.gains import paper_gains
    from twin.synthesis import gain_report

    info = gains.info

    def vec(v) -> str:
        return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"

    def eigs(pairs) -> str:
        return "[" + ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}"
                               for re, im in pairs) + "]"

    rep = info["verification"]["eigenvalues"]
    L = np.asarray(gains.L)
    structured = not np.any(np.delete(L, 4, axis=1))
    lines = [
        f"synthesize {gains.name}: plant {plant.variant} (gravity "
        f"{'on' if plant.gravity else 'off'}), mode {info['mode']}, coordinates "
        f"{gains.coordinates}",
        f"  status        {info['status']} ({info['solver']}), {info['iterations']} solves, "
        f"{info['solve_time_s']:.2f} s solving, {info['total_time_s']:.2f} s total",
        "  margins       " + "  ".join(f"{k} {v:.4g}" for k, v in info["margins"].items()),
        f"  K_P           {vec(gains.K_P)}",
        f"  K_I           {gains.K_I:.4g}",
        ("  L[:, 5]       " + vec(L[:, 4]) + " (other columns 0)") if structured
        else "  L             " + "; ".join(vec(r) for r in L),
        f"  G1            {vec(gains.G1)}",
        f"  eig(A*+B*K)   {eigs(rep['eig_AK'])}",
        f"  eig(M1+LB*M2) {eigs(rep['eig_observer'])}",
        f"  max Re eig(A*+B*G1) {rep['max_re_AG']:.4g}",
        f"  claim         {info['claim'].split(':')[0]}",
    ]
    cert = info.get("certification")
    if cert is not None and cert.get("applicable"):
        s = cert["summary"]

        def num(v, unit=""):
            return "not solved (see statuses)" if v is None else f"{v:.4g}{unit}"
        lines.append(
            "  certification (measured): 4-vertex Lyapunov "
            f"{'holds' if s['lyapunov_4_vertices'] else 'fails'}; max|G rho| on invariant E "
            f"{num(s['max_abs_G_rho_on_E'])} (<= 1 needed); |x2| bound on E with rho0 "
            f"{num(s['x2_bound_on_E'], ' rad/s')} (<= {cert['assumptions']['x2d']:g}); "
            f"Theorem-2 certificate {'found' if s['theorem2_certificate'] else 'none'}")
    printed = gain_report(paper_gains(case), plant)
    lines.append(
        f"  printed gains paper-{case} on this plant: max Re eig(A*+B*K) "
        f"{printed['max_re_AK']:+.4g}, max Re eig(A*+B*G1) {printed['max_re_AG']:+.4g}, "
        f"eig(M1+LB*M2) {eigs(printed['eig_observer'])}, L B* = {vec(printed['LB'])}")
    return "\n".join(lines)


_EXTRA_COMMANDS.append(_register_synthesize)
# ========================================================================================
# end of twin synthesize
# ========================================================================================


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
                        "when numba is installed, the controller is the DOBC, the engine is "
                        "reference or mujoco and the run has >= 50000 steps]")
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
# twin reproduce
# ========================================================================================
README_START = "<!-- verdicts:start (generated by `twin reproduce --readme README.md`) -->"
README_END = "<!-- verdicts:end -->"


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import base64

    from twin.io import write_json, write_text, write_with
    from twin.plotting import figure_set
    from twin.progress import Progress
    from twin.reproduce import readme_section, render_html, render_markdown, reproduce

    out = Path(args.out) if args.out else Path("twin-runs") / "reproduce"
    bar = Progress("reproduce", quiet=args.quiet)
    engines = tuple(e for e in args.engines.split(",") if e)
    from twin.params import ENGINES

    unknown = [e for e in engines if e not in ENGINES]
    if unknown:
        raise ConfigError(f"twin reproduce: --engines must be a comma-separated subset of "
                          f"{', '.join(ENGINES)}; got {unknown[0]!r}")
    rep = reproduce(quick=args.quick, engines=engines, progress=lambda _label, f: bar(f))
    md_figs: dict[str, list[str]] = {}
    html_figs: dict[str, list[tuple[str, str]]] = {}
    if not args.no_plots:
        fig_bar = Progress("figures", quiet=args.quiet)
        runs = [r for r in rep.runs if r.trajectory is not None and r.trajectory.t.size > 1]
        for i, r in enumerate(runs):
            for name, fig in figure_set(r.trajectory).items():
                rel = f"figures/{r.spec.key}/{name}.png"
                path = write_with(out / rel, lambda p, fig=fig: fig.savefig(
                    p, format="png", dpi=80 if args.quick else 100))
                md_figs.setdefault(r.spec.key, []).append(rel)
                html_figs.setdefault(r.spec.key, []).append(
                    (name, base64.b64encode(path.read_bytes()).decode("ascii")))
            fig_bar((i + 1) / len(runs))
    write_json(out / "verdicts.json", rep.verdicts())
    write_text(out / "report.md", render_markdown(rep, md_figs))
    write_text(out / "report.html", render_html(rep, html_figs))
    if args.readme:
        readme = Path(args.readme)
        text = readme.read_text(encoding="utf-8") if readme.exists() else ""
        if README_START not in text or README_END not in text:
            raise ConfigError(f"--readme file must contain the markers {README_START!r} and "
                              f"{README_END!r}; got {str(readme)!r} without them")
        head, rest = text.split(README_START, 1)
        _, tail = rest.split(README_END, 1)
        write_text(readme, head + README_START + "\n" + readme_section(rep.verdicts())
                   + README_END + tail)
    c = rep.counts()
    if not args.quiet:
        print(f"{c['reproduced']} reproduced, {c['not reproduced']} not reproduced, "
              f"{c['not checkable']} not checkable")
    print(f"report written to {out / 'report.md'} and {out / 'report.html'}")
    return EXIT_OK


def _register_reproduce(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="audit every printed claim of the paper (report)")
    p.add_argument("--out", metavar="DIR", help="output folder [twin-runs/reproduce]")
    p.add_argument("--quick", action="store_true",
                   help="shortened runs (printed gains 5 s, synthesized 30 s)")
    p.add_argument("--engines", default="reference,mujoco",
                   help="engines of the synthesized-gain runs [reference,mujoco]")
    p.add_argument("--readme", metavar="FILE",
                   help="also rewrite the verdicts section of this README")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(handler=_cmd_reproduce)


_EXTRA_COMMANDS.append(_register_reproduce)
# ========================================================================================
# end of twin reproduce block
# ========================================================================================


# ========================================================================================
# twin campaign (issue 8)
# ========================================================================================
def _cmd_campaign(args: argparse.Namespace) -> int:
    from twin.campaign import (
        DaskExecutor,
        LocalExecutor,
        acceptance_failures,
        load_campaign,
        run_campaign,
        success_by_error,
        success_by_error_set,
        write_results,
    )
    from twin.io import write_with
    from twin.progress import Progress

    if args.address is not None and args.executor != "dask":
        raise ConfigError(f"twin campaign: --address needs --executor dask; got --executor "
                          f"{args.executor} with --address {args.address}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"twin campaign: --workers must be >= 1; got {args.workers}")
    spec = load_campaign(args.config, gains=args.gains)
    out = Path(args.out)
    executor = (DaskExecutor(args.address, args.workers) if args.executor == "dask"
                else LocalExecutor(args.workers))
    bar = Progress(f"campaign {spec.name}", quiet=args.quiet)
    result = run_campaign(spec, out, executor=executor, progress=bar)
    written = write_results(out, result)
    if not args.no_plots:
        from twin.plotting import campaign_box_figure, success_grid_figure, success_rate_figure

        title = f"campaign {spec.name}: {len(result.rows)} runs, gains {spec.gains.name}"
        labels, counts = success_by_error(result.rows)
        sets, grid = success_by_error_set(result.rows)
        for stem, fig in (
                ("boxplots", campaign_box_figure(result.rows, controllers=spec.controllers,
                                                 title=title)),
                ("success-vs-error", success_rate_figure(labels, counts, title=title)),
                ("success-by-error-set", success_grid_figure(sets, grid, title=title))):
            written.append(write_with(out / f"{stem}.png",
                                      lambda p, fig=fig: fig.savefig(p, format="png", dpi=100)))
    if not args.quiet:
        print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"{len(result.rows)} runs ({result.executed} executed now) in {result.wall_time:.1f} s;"
          f" results written to {out}")
    failures = acceptance_failures(result)
    if failures:
        print(f"twin: campaign acceptance failed: {'; '.join(failures)}", file=sys.stderr)
        return EXIT_CHECK_FAILED
    return EXIT_OK


def _register_campaign(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="many runs: controllers x disturbances x parameter "
                                        "errors x engines, resumable, local or on Dask")
    p.add_argument("--config", required=True, metavar="FILE.toml",
                   help="campaign TOML, or a shipped name (robustness, tiny)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder; rerun with the same DIR to resume")
    p.add_argument("--gains", help="override the campaign's gains (spec or FILE.json)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local process pool, or a Dask distributed cluster [local]")
    p.add_argument("--address", metavar="URL",
                   help="Dask scheduler address (tcp://host:8786) [a new LocalCluster]")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the pool or LocalCluster [all cores]")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress or summary table")
    p.set_defaults(handler=_cmd_campaign)


_EXTRA_COMMANDS.append(_register_campaign)
# ========================================================================================
# end of twin campaign block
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
