"""Helpers every ``twin`` command shares: exit codes, the parser class, scenario options, run files.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any, NoReturn

from twin.errors import ConfigError

__all__ = [
    "EXIT_CHECK_FAILED",
    "EXIT_ENVIRONMENT",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "RUN_FILES",
    "RUN_PATTERNS",
    "Parser",
    "add_limit_options",
    "add_scenario_options",
    "default_out",
    "float_arg",
    "limits_from_args",
    "prepare_out",
    "run_files",
    "run_summary",
    "scenario_from_args",
    "scenario_record",
    "write_run",
]


EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_CHECK_FAILED = 5
EXIT_ENVIRONMENT = 6  # the machine failed (full disk, read-only, recording process)
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143  # 128 + SIGTERM, the shell's convention


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and raise ConfigError (exit code 2)."""

    def error(self, message: str) -> NoReturn:
        # main prints "twin: error: "; the command is named once, after the message
        command = self.prog.removeprefix("twin").strip()
        raise ConfigError(f"{message} (see twin {command + ' ' if command else ''}--help)")


# ----------------------------------------------------------------------------------------
# shared helpers
# ----------------------------------------------------------------------------------------
def float_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number; got {text!r}") from None
    return value


def add_scenario_options(p: argparse.ArgumentParser, *, skip: tuple[str, ...] = ()) -> None:
    """The scenario flags; ``skip`` leaves out flags a command does not accept (``engine``)."""
    from twin.config import ANTI_WINDUP, REFERENCE_KINDS

    g = p.add_argument_group("scenario")
    add = g.add_argument

    def only(name: str, *a: Any, **kw: Any) -> None:
        if name not in skip:
            add(*a, **kw)

    g.add_argument("--scenario", default="paper-ah",
                   help="shipped scenario name (paper-ah, paper-itw, paper-wn) [paper-ah]")
    g.add_argument("--config", metavar="FILE.toml",
                   help="scenario TOML file (overrides --scenario)")
    g.add_argument("--plant", help="plant variant: paper, table1, consistent")
    g.add_argument("--no-gravity", action="store_true", help="switch the gravity term off")
    g.add_argument("--disturbance",
                   help="ah (attenuated harmonic), itw (irregular triangular wave), wn (the "
                        "paper's 'white noise': a decaying ~0.2 Hz oscillation), none, "
                        "step, sine, triangle, noise, payload (signals use the "
                        "defaults of twin.config.default_disturbance; csv needs --config)")
    g.add_argument("--channel", choices=("voltage", "link_torque", "rotor_torque"),
                   help="where the disturbance acts: the input voltage σ2 (the paper's), or "
                        "a torque on the link or the rotor [N·m] (docs/disturbances.md)")
    g.add_argument("--gains",
                   help="paper, paper-ah|itw|wn, default, default-ah|itw|wn, or FILE.json")
    g.add_argument("--unverified", action="store_true",
                   help="run a gains file that fails the re-check on load (Hurwitz, P1/P2 > 0, "
                        "LMI (16)) instead of refusing it (exit 3); its outputs say "
                        "'unverified'")
    g.add_argument("--observer", choices=("printed", "saturation-aware"),
                   help="observer model input: u as printed in (9), or sat(u+σ̂2)-σ̂2")
    g.add_argument("--anti-windup", choices=ANTI_WINDUP, dest="anti_windup",
                   help="on the controller's integral: none (as printed), conditional "
                        "integration or back-calculation")
    only("engine", "--engine", help="reference, mujoco, dcmotor")
    only("duration", "--duration", type=float_arg, help="simulated time [s]")
    g.add_argument("--dt", type=float_arg,
                   help="physics step [s] (a --dt above the record period records every step)")
    g.add_argument("--control-period", type=float_arg, help="controller sample period [s]")
    g.add_argument("--record-period", type=float_arg, help="recording period [s]")
    g.add_argument("--seed", type=int, help="random seed (noise disturbances)")
    g.add_argument("--y-d", type=float, dest="y_d", help="reference y_d [rad]")
    g.add_argument("--reference", choices=REFERENCE_KINDS,
                   help="reference kind: step (as printed; also the printed law without "
                        "anti-windup unless --anti-windup is given), ramp (at "
                        "reference.ramp_rate), planned (a move inside margined limits with "
                        "feedforward)")
    add_limit_options(p)


def add_limit_options(p: argparse.ArgumentParser, *, campaign: bool = False) -> None:
    """The resource caps of :class:`twin.config.limits.Limits` as flags."""
    from twin.config.limits import DEFAULT_LIMITS

    d = DEFAULT_LIMITS
    g = p.add_argument_group("resource caps (checked before anything is allocated)")
    g.add_argument("--max-steps", type=int, metavar="N", default=d.steps,
                   help=f"physics steps of one run [{d.steps}]")
    g.add_argument("--max-noise-samples", type=int, metavar="N", default=d.noise_samples,
                   help=f"samples of a noise disturbance [{d.noise_samples}]")
    g.add_argument("--max-config-bytes", type=int, metavar="N", default=d.config_bytes,
                   help=f"size of a config file (TOML) [{d.config_bytes}]")
    if campaign:
        g.add_argument("--max-runs", type=int, metavar="N", default=d.campaign_runs,
                       help=f"runs of a campaign [{d.campaign_runs}]")


def limits_from_args(args: argparse.Namespace):
    """:class:`twin.config.limits.Limits` from the flags of :func:`add_limit_options`."""
    from twin.config.limits import DEFAULT_LIMITS, Limits

    return Limits(steps=args.max_steps, noise_samples=args.max_noise_samples,
                  config_bytes=args.max_config_bytes,
                  campaign_runs=getattr(args, "max_runs", DEFAULT_LIMITS.campaign_runs))


def scenario_from_args(args: argparse.Namespace):
    """Load the scenario named by ``--config``/``--scenario`` and apply the override flags."""
    from twin.config import PlantParams, default_disturbance, load_scenario

    limits = limits_from_args(args)
    s = load_scenario(args.config if args.config else args.scenario,
                      max_bytes=limits.config_bytes)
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
    if args.disturbance == "exogenous":
        raise ConfigError("--disturbance exogenous must come with its model (M1, M2, aleph, "
                          "activation, eps0): give them in a scenario file's [disturbance] "
                          "table (kind = \"exogenous\", docs/scenario-schema.md), or use a "
                          "preset: ah, itw, wn; got --disturbance exogenous alone")
    if args.disturbance is not None:
        # gains "paper"/"default" then pick the case of the new disturbance, exactly as in a
        # file: a plain signal (step, sine, ...) has none, and resolve_gains says so
        s = dataclasses.replace(s, disturbance=default_disturbance(args.disturbance))
    if getattr(args, "channel", None) is not None:
        if not hasattr(s.disturbance, "channel"):
            raise ConfigError(f"--channel must be given a disturbance that has one; got "
                              f"disturbance.kind {s.disturbance.kind!r}")
        s = dataclasses.replace(s, disturbance=dataclasses.replace(s.disturbance,
                                                                   channel=args.channel))
    if args.gains is not None:
        controller = dataclasses.replace(controller, gains=args.gains)
    if args.observer is not None:
        controller = dataclasses.replace(
            controller, observer=dataclasses.replace(controller.observer, variant=args.observer))
    if getattr(args, "anti_windup", None) is not None:
        controller = dataclasses.replace(controller, anti_windup=args.anti_windup)
    elif getattr(args, "reference", None) == "step":
        # the printed case: the step of (6) with the law (10) as printed, no anti-windup
        controller = dataclasses.replace(controller, anti_windup="none")
    sim_changes = {k: v for k, v in (
        ("engine", getattr(args, "engine", None)),
        ("duration", getattr(args, "duration", None)), ("dt", args.dt),
        ("control_period", args.control_period), ("record_period", args.record_period),
        ("seed", args.seed)) if v is not None}
    if args.dt is not None and args.record_period is None \
            and s.simulation.record_period < args.dt:
        sim_changes["record_period"] = args.dt  # a coarser step records every step
    reference = s.reference
    if args.y_d is not None:
        reference = dataclasses.replace(reference, y_d=args.y_d)
    if getattr(args, "reference", None) is not None:
        reference = dataclasses.replace(reference, kind=args.reference)
    s = dataclasses.replace(s, controller=controller, reference=reference,
                            simulation=dataclasses.replace(s.simulation, **sim_changes))
    from twin.sim.limits import check_run

    check_run(s, limits)  # before any work allocates the run
    return s


def scenario_record(s) -> dict[str, Any]:
    return dataclasses.asdict(s)


#: Files :func:`write_run` writes into a run's folder (figures: ``<name>.png`` of
#: :data:`twin.io.figures.FIGURES`, listed by :func:`run_files`).
RUN_FILES = ("summary.json", "trajectory.npz", "scenario.json", "gains.json")
#: Everything a run folder of ``twin simulate`` may hold (for ``--force`` on a folder written
#: before folders carried their list of files, :data:`twin.io.outputs.MANIFEST`).
RUN_PATTERNS = (*RUN_FILES, "*.png", "run.rrd", "*.csv", "*.parquet", "*.csv.json",
                "*.parquet.json")


def run_files(out: Path) -> tuple[Path, ...]:
    """Every path :func:`write_run` may write into ``out`` (data files and figures)."""
    from twin.io.figures import FIGURES

    return tuple(out / n for n in (*RUN_FILES, *(f"{name}.png" for name in FIGURES)))


def write_run(out: Path, traj, summary: dict[str, Any], *, plots: bool = True) -> list[Path]:
    """Write summary.json, trajectory.npz, gains.json, scenario.json and figures into ``out``.

    Each path is checked, resolved, to lie inside ``out`` (:func:`twin.io.files.inside`).
    """
    from twin.control.gains import gains_to_dict
    from twin.io import write_json, write_npz, write_with
    from twin.io.files import inside

    out.mkdir(parents=True, exist_ok=True)

    def at(name: str) -> Path:
        return inside(out, out / name)

    written = [
        write_json(at("summary.json"), summary),
        write_npz(at("trajectory.npz"), traj.arrays()),
        write_json(at("scenario.json"), scenario_record(traj.scenario)),
    ]
    if traj.gains is not None:
        written.append(write_json(at("gains.json"), gains_to_dict(traj.gains)))
    if plots and traj.t.size > 1:
        from twin.io.figures import figure_set

        for name, fig in figure_set(traj).items():
            written.append(write_with(at(f"{name}.png"),
                                      lambda p, fig=fig: fig.savefig(p, format="png", dpi=110)))
    return written


def run_summary(traj, *, diverged: bool, error: str | None = None) -> dict[str, Any]:
    """summary.json content: metrics plus what was run."""
    import twin
    from twin.sim.metrics import summarize
    from twin.versions import dependency_versions

    s = traj.scenario
    from twin.sim.verdict import run_verdict

    out: dict[str, Any] = {}
    if traj.t.size > 1:
        out.update(summarize(traj))
        out["verdict"] = run_verdict(traj, diverged=diverged).to_dict()
    out.update({
        "diverged": diverged,
        "error": error,
        "scenario": s.name,
        "plant": s.plant.variant,
        "gravity": s.plant.gravity,
        "disturbance": s.disturbance.name,
        "disturbance_kind": s.disturbance.kind,
        "gains": None if traj.gains is None else traj.gains.name,
        "controller": traj.controller,
        "observer": s.controller.observer.variant,
        "reference": s.reference.kind,
        "anti_windup": s.controller.anti_windup,
        "engine": traj.engine,
        "sensors": s.sensors.enabled,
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
        "dependencies": dependency_versions(),
    })
    return out


def prepare_out(out: Path, *, label: str = "--out") -> Path:
    """Create the output folder ``out`` and prove it writable, before any work starts.

    A probe file is created in it and removed. Raises ConfigError (exit 2, one line) when
    ``out`` is a file, or cannot be created or written (read-only, no permission, full).
    """
    import os
    import tempfile

    if out.exists() and not out.is_dir():
        raise ConfigError(f"{label} must be a folder; got {str(out)!r}, which is a file")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".twin-write-probe.", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ConfigError(f"{label} must be a folder twin can create and write; got "
                          f"{str(out)!r} ({e.strerror or type(e).__name__})") from e
    return out


def default_out(kind: str, scenario) -> Path:
    """``twin-runs/<kind>/<scenario name as one safe path component>``."""
    from twin.io.files import path_component

    return Path("twin-runs") / kind / path_component(scenario.name)
