"""``twin simulate``: one closed-loop run (trajectory, summary, figures, optional Rerun recording).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from twin.cli.common import (
    EXIT_CHECK_FAILED,
    EXIT_OK,
    RUN_PATTERNS,
    add_scenario_options,
    default_out,
    run_files,
    run_summary,
    scenario_from_args,
    write_run,
)
from twin.errors import ConfigError, RecordingError, SimulationError

__all__ = [
    "register",
]


# ----------------------------------------------------------------------------------------
# twin simulate
# ----------------------------------------------------------------------------------------
def _cmd_simulate(args: argparse.Namespace) -> int:
    from twin.control.integrity import UNVERIFIED_SUFFIX, load_checked_gains
    from twin.io.outputs import staged_folder
    from twin.io.progress import Progress

    scenario = scenario_from_args(args)
    # refused here (exit 3) before any folder, recording or engine exists
    gains = load_checked_gains(scenario.controller.gains, disturbance=scenario.disturbance.name,
                               plant=scenario.plant, unverified=args.unverified)
    rate_warnings = _check_sample_rate(gains, scenario, strict=args.strict)
    mode = _recording_mode(args)  # a usage error here leaves no folder
    progress = Progress(f"simulate {scenario.name}", quiet=args.quiet)
    failure: SimulationError | None = None
    # The recording process starts first: it imports Rerun while this one imports the
    # engine, and it is forked before MuJoCo or numba exist here.
    shown = scenario  # the recording's description names the gains spec: label it too
    if gains.name.endswith(UNVERIFIED_SUFFIX):
        shown = dataclasses.replace(scenario, controller=dataclasses.replace(
            scenario.controller, gains=scenario.controller.gains + UNVERIFIED_SUFFIX))
    # the run's folder: new per run without --out, staged and renamed into place when the
    # run's files are all written (twin.io.outputs); checked and locked before the run
    with staged_folder(args.out, default=default_out("simulate", scenario), force=args.force,
                       known=RUN_PATTERNS) as folder:
        out = folder.final
        log_out = _check_log_out(args.log_out, out)
        try:
            with _rerun_recording(args, mode, shown, folder) as recorder:
                from twin.sim.simulate import simulate

                try:
                    traj = simulate(scenario, gains=gains, progress=progress,
                                    on_chunk=recorder, fast=args.fast)
                except SimulationError as e:
                    failure = e
                    if recorder is not None and e.trajectory is not None:
                        recorder.send_rest(e.trajectory)
                if recorder is not None:
                    recorder.end()  # the recording closes while the other files are written
                if failure is not None:
                    e = failure
                    if e.trajectory is not None and e.trajectory.t.size:
                        partial = run_summary(e.trajectory, diverged=True, error=str(e))
                        partial["sample_rate_warnings"] = rate_warnings
                        write_run(folder.path, e.trajectory, partial, plots=not args.no_plots)
                        if log_out is not None:
                            _write_log(log_out, e.trajectory)
                        print(f"partial results of the diverged run written to {out}",
                              file=sys.stderr)
                else:
                    summary = run_summary(traj, diverged=False)
                    summary["sample_rate_warnings"] = rate_warnings
                    write_run(folder.path, traj, summary, plots=not args.no_plots)
                    if log_out is not None:
                        _write_log(log_out, traj)
        except RecordingError as e:
            if failure is None:
                raise
            # The divergence is the error to report (exit 4); the lost recording is a note.
            print(f"twin: recording not written: {e}", file=sys.stderr)
    if failure is not None:
        raise failure
    if not args.quiet:
        print(_format_summary(summary))
    verdict = summary.get("verdict")
    if verdict is not None:
        from twin.sim.verdict import verdict_lines

        print("\n".join(verdict_lines(verdict)))
    print(f"results written to {out}")
    if log_out is not None:
        print(f"log written to {log_out}")
    if args.check and verdict is not None and not verdict["passed"]:
        return EXIT_CHECK_FAILED
    return EXIT_OK


def _check_log_out(value: str | None, out: Path) -> Path | None:
    """``--log-out`` must end in .csv or .parquet (Parquet: pyarrow installed), not name a
    folder or another output of the run; checked before the run (exit 2)."""
    if value is None:
        return None
    path = Path(value)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ConfigError(f"--log-out must end in .csv or .parquet; got {value!r}")
    if path.is_dir():
        raise ConfigError(f"--log-out must name a file, not a folder; got {value!r}")
    if suffix == ".parquet":
        import importlib.util

        if importlib.util.find_spec("pyarrow") is None:
            raise ConfigError("--log-out .parquet must have pyarrow installed (pip install "
                              f"'twin[parquet]'); got {value!r} without it")
    taken = {p.resolve(): p.name for p in run_files(out)}
    if path.resolve() in taken:
        raise ConfigError(f"--log-out must not name another output of the run; got {value!r}, "
                          f"which is the run's {taken[path.resolve()]}")
    return path


def _write_log(path: Path, traj) -> None:
    """The run as a twin log (docs/log-format.md): measured signals when sensors were on."""
    from twin.io.logs import write_trajectory_log

    if path.parent != Path():
        path.parent.mkdir(parents=True, exist_ok=True)
    write_trajectory_log(path, traj)


def _check_sample_rate(gains, scenario, *, strict: bool) -> list[dict]:
    """Warn on stderr (raise ConfigError with --strict) when the period is too long for a pole.

    Returns the findings as summary.json's ``sample_rate_warnings`` (empty when none).
    """
    from twin.control.sampling import sample_rate_findings

    found = sample_rate_findings(gains, scenario.plant, scenario.simulation.control_period)
    for finding in found:
        if strict:
            raise ConfigError(f"simulation.control_period must suit the fastest poles "
                              f"(--strict); got {finding.message()}")
        print(f"twin: warning: {finding.message()}", file=sys.stderr)
    return [f.as_dict() for f in found]


def _format_summary(s: dict[str, Any]) -> str:
    from twin.sim.metrics import METRIC_UNITS

    units = {**METRIC_UNITS, "saturated_fraction": "of the run", "settling_time": "s",
             "real_time_factor": "simulated s per wall s"}

    def f(k: str, v: Any) -> str:
        if v is None:
            return "never"
        text = f"{v:.4g}" if isinstance(v, float) else str(v)
        return f"{text} {units.get(k, '')}".rstrip()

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
    return "\n".join([head, *(f"  {k:26s} {f(k, s.get(k))}" for k in keys), how])


# ----------------------------------------------------------------------------------------
# Rerun recording of a run: --rerun off|save|spawn|connect, --rrd, --rerun-address
# ----------------------------------------------------------------------------------------
def _add_rerun_options(p: argparse.ArgumentParser) -> None:
    from twin.io.recording import DEFAULT_ADDRESS, MODES  # does not load the Rerun SDK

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


def _recording_mode(args: argparse.Namespace) -> str:
    """The ``--rerun`` mode asked for; a usage error (``--rrd`` without a mode) raises."""
    mode = args.rerun if args.rerun is not None else ("save" if args.rrd else "off")
    if mode == "off" and args.rrd:
        raise ConfigError(f"--rrd needs --rerun save, spawn or connect; got --rerun off "
                          f"with --rrd {args.rrd}")
    return mode


def _rerun_recording(args: argparse.Namespace, mode: str, scenario, folder):
    """Context manager yielding the recorder asked for on the command line, or None.

    The recording runs in a separate process (:func:`twin.io.sidecar.sidecar_recording`), so
    that importing Rerun and encoding cost the simulation loop almost nothing. Its file goes
    into the run's staging folder (``folder``, a :class:`twin.io.outputs.StagedFolder`) when
    it is ``<out>/run.rrd`` or another path inside the run's folder.
    """
    import contextlib

    if mode == "off":
        return contextlib.nullcontext(None)
    from twin.io.recording import RRD_NAME, RecordingTarget
    from twin.io.sidecar import sidecar_recording

    out = folder.final
    path = Path(args.rrd) if args.rrd else (out / RRD_NAME if mode == "save" else None)
    if args.rrd:
        _check_rrd(path, out)
    target = RecordingTarget(mode=mode, path=None if path is None else folder.at(path),
                             address=args.rerun_address)
    return sidecar_recording(scenario, target)


def _check_rrd(path: Path, out: Path) -> None:
    """``--rrd`` must not name the output folder or another output of the run."""
    target = path.resolve()
    if target == out.resolve() or path.is_dir():
        raise ConfigError(f"--rrd must name a file, not a folder; got {str(path)!r}")
    taken = {p.resolve(): p.name for p in run_files(out)}
    if target in taken:
        raise ConfigError(f"--rrd must not name another output of the run; got {str(path)!r}, "
                          f"which is the run's {taken[target]}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``twin simulate`` to the subcommands."""
    p = sub.add_parser("simulate", help="run one closed-loop scenario")
    add_scenario_options(p)
    p.add_argument("--out", metavar="DIR",
                   help="output folder, new or empty (see --force) [a new folder per run: "
                        "twin-runs/simulate/<scenario>/<run id>, and the link latest]")
    p.add_argument("--force", action="store_true",
                   help="replace the earlier run in --out (as a whole; only twin's outputs)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--log-out", metavar="FILE",
                   help="also write the run as a log, FILE.csv or FILE.parquet plus "
                        "FILE.<ext>.json (docs/log-format.md): the measured signals when "
                        "[sensors] is on, the true state otherwise; read back by twin replay")
    p.add_argument("--quiet", action="store_true", help="no progress or summary table")
    p.add_argument("--strict", action="store_true",
                   help="refuse (exit 2) instead of warning when an observer or controller "
                        "pole is too fast for the control period")
    p.add_argument("--check", action="store_true",
                   help="exit 5 when the verdict is FAIL (tail tracking within 1 %% of y_d, "
                        "|x2| <= x_2d, settled before the tail)")
    p.add_argument("--fast", action=argparse.BooleanOptionalAction, default=None,
                   help="compiled loop (numba) instead of the Python one [default: compiled "
                        "when numba is installed, the controller is the DOBC, the engine is "
                        "reference or mujoco and the run has >= 50000 steps]")
    _add_rerun_options(p)
    p.set_defaults(handler=_cmd_simulate)
