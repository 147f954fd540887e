"""``twin linearize``: the plant and the sampled DOBC loop as linear systems (python-control).

Writes into ``--out``: ``linear.json`` (matrices, gain and phase margins at the plant input,
closed-loop poles with damping and natural frequency, the synthesis eigenvalues, units),
``bode-plant.png`` and ``bode-loop.png``. Needs the extra ``twin[control]``.
"""

from __future__ import annotations

import argparse
import math

from twin.cli.common import (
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


def _cmd_linearize(args: argparse.Namespace) -> int:
    import numpy as np

    from twin.control.integrity import load_checked_gains
    from twin.io import write_json, write_with
    from twin.io.files import inside
    from twin.linear import bode_data, linear_report

    if not math.isfinite(args.angle):
        raise ConfigError(f"twin linearize: --angle must be finite; got {args.angle} [rad]")
    scenario = scenario_from_args(args)
    gains = load_checked_gains(scenario.controller.gains, disturbance=scenario.disturbance.name,
                               plant=scenario.plant, unverified=args.unverified)
    from twin.io.outputs import staged_folder

    # checked and locked before the work; renamed into place when every file is written
    with staged_folder(args.out, default=default_out("linearize", scenario), force=args.force,
                       known=("linear.json", "*.png")) as folder:
        out, stage = folder.final, folder.path
        rep = linear_report(scenario, gains, angle=args.angle)
        write_json(inside(stage, stage / "linear.json"), rep.data)
        if not args.no_plots:
            from twin.io.figures import bode_figure

            T = scenario.simulation.control_period
            nyquist = math.pi / T
            w_plant = np.logspace(-2, math.log10(nyquist) + 1, 600)
            w_loop = np.logspace(-2, math.log10(nyquist) - 1e-3, 600)
            head = (f"{scenario.name}: plant {scenario.plant.variant}, gains {gains.name}, "
                    f"angle {args.angle:g} rad")
            figs = {
                "bode-plant": bode_figure({"plant v -> q": (w_plant, *bode_data(rep.plant,
                                                                              w_plant))},
                                          title=f"Plant (4), linearised — {head}"),
                "bode-loop": bode_figure({"return ratio at v": (w_loop, *bode_data(rep.loop_gain,
                                                                                 w_loop))},
                                         title=f"Sampled DOBC loop cut at the plant input, T = "
                                               f"{T:g} s — {head}", nyquist=nyquist),
            }
            for stem, fig in figs.items():
                write_with(inside(stage, stage / f"{stem}.png"),
                           lambda p, fig=fig: fig.savefig(p, format="png", dpi=100))
    if not args.quiet:
        m = rep.data["margins"]
        cl = rep.data["closed_loop"]
        slowest = min(cl["poles"], key=lambda r: -r["abs_z"])
        print(f"linearize {scenario.name}: gain margin x{_fmt(m['gain_margin_upper'])} "
              f"({_fmt(m['gain_margin_upper_db'])} dB) up, x{_fmt(m['gain_margin_lower'])} "
              f"down, phase margin {_fmt(m['phase_margin_deg'])} deg; "
              f"closed loop {'stable' if cl['stable'] else 'UNSTABLE'}, slowest pole "
              f"s = {slowest['s_re']:.4g}{slowest['s_im']:+.4g}j 1/s "
              f"(damping {slowest['damping']:.3g})")
    print(f"results written to {out}")
    return EXIT_OK


def _fmt(v) -> str:
    return "none" if v is None else f"{v:.4g}"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("linearize",
                       help="linear systems of the plant and the sampled loop: Bode, margins, "
                            "poles (needs twin[control])")
    add_scenario_options(p)
    g = p.add_argument_group("linearize")
    g.add_argument("--angle", type=float_arg, default=0.0,
                   help="link angle the gravity term is linearised about [rad] [0]")
    p.add_argument("--out", metavar="DIR",
                   help="output folder, new or empty (see --force) [a new folder per run: "
                        "twin-runs/linearize/<scenario>/<run id>, and the link latest]")
    p.add_argument("--force", action="store_true",
                   help="replace the earlier run in --out (as a whole; only twin's outputs)")
    p.add_argument("--no-plots", action="store_true", help="skip the Bode PNG figures")
    p.add_argument("--quiet", action="store_true", help="no summary line")
    p.set_defaults(handler=_cmd_linearize)
