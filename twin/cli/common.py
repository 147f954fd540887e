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
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "Parser",
    "add_scenario_options",
    "default_out",
    "float_arg",
    "run_summary",
    "scenario_from_args",
    "scenario_record",
    "write_run",
]


EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_CHECK_FAILED = 5
EXIT_INTERRUPTED = 130


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and raise ConfigError (exit code 2)."""

    def error(self, message: str) -> NoReturn:
        raise ConfigError(f"{self.prog}: {message}")


# ----------------------------------------------------------------------------------------
# shared helpers
# ----------------------------------------------------------------------------------------
def float_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number; got {text!r}") from None
    return value


def add_scenario_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scenario")
    g.add_argument("--scenario", default="paper-ah",
                   help="shipped scenario name (paper-ah, paper-itw, paper-wn) [paper-ah]")
    g.add_argument("--config", metavar="FILE.toml",
                   help="scenario TOML file (overrides --scenario)")
    g.add_argument("--plant", help="plant variant: paper, table1, consistent")
    g.add_argument("--no-gravity", action="store_true", help="switch the gravity term off")
    g.add_argument("--disturbance",
                   help="ah (attenuated harmonic), itw (irregular triangular wave), wn (the "
                        "paper's 'white noise': a decaying ~0.2 Hz oscillation), none, "
                        "step, sine, triangle, noise (signals use the "
                        "defaults of twin.config.default_disturbance)")
    g.add_argument("--gains",
                   help="paper, paper-ah|itw|wn, default, default-ah|itw|wn, or FILE.json")
    g.add_argument("--observer", choices=("printed", "saturation-aware"),
                   help="observer model input: u as printed in (9), or sat(u+σ̂2)-σ̂2")
    g.add_argument("--engine", help="reference, mujoco, dcmotor")
    g.add_argument("--duration", type=float_arg, help="simulated time [s]")
    g.add_argument("--dt", type=float_arg, help="physics step [s]")
    g.add_argument("--control-period", type=float_arg, help="controller sample period [s]")
    g.add_argument("--record-period", type=float_arg, help="recording period [s]")
    g.add_argument("--seed", type=int, help="random seed (noise disturbances)")
    g.add_argument("--y-d", type=float, dest="y_d", help="reference y_d [rad]")


def scenario_from_args(args: argparse.Namespace):
    """Load the scenario named by ``--config``/``--scenario`` and apply the override flags."""
    from twin.config import (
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


def scenario_record(s) -> dict[str, Any]:
    return dataclasses.asdict(s)


def write_run(out: Path, traj, summary: dict[str, Any], *, plots: bool = True) -> list[Path]:
    """Write summary.json, trajectory.npz, gains.json, scenario.json and figures into ``out``."""
    from twin.control.gains import gains_to_dict
    from twin.io import write_json, write_npz, write_with

    out.mkdir(parents=True, exist_ok=True)
    written = [
        write_json(out / "summary.json", summary),
        write_npz(out / "trajectory.npz", traj.arrays()),
        write_json(out / "scenario.json", scenario_record(traj.scenario)),
    ]
    if traj.gains is not None:
        written.append(write_json(out / "gains.json", gains_to_dict(traj.gains)))
    if plots and traj.t.size > 1:
        from twin.io.figures import figure_set

        for name, fig in figure_set(traj).items():
            written.append(write_with(out / f"{name}.png",
                                      lambda p, fig=fig: fig.savefig(p, format="png", dpi=110)))
    return written


def run_summary(traj, *, diverged: bool, error: str | None = None) -> dict[str, Any]:
    """summary.json content: metrics plus what was run."""
    import twin
    from twin.sim.metrics import summarize
    from twin.versions import dependency_versions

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
        "dependencies": dependency_versions(),
    })
    return out


def default_out(kind: str, scenario) -> Path:
    return Path("twin-runs") / kind / scenario.name
