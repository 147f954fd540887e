"""``twin synthesize``: LMI gain synthesis -> gains JSON and a table.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from twin.cli.common import (
    EXIT_OK,
    float_arg,
    prepare_out,
)
from twin.errors import ConfigError

__all__ = [
    "register",
    "synthesis_params_from_args",
]


# ========================================================================================
# twin synthesize (gain synthesis). Self-contained block: parser, handler, table.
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


def register(sub: argparse._SubParsersAction) -> None:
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
    p.add_argument("--config", metavar="FILE.toml",
                   help="design for the [plant] of this scenario TOML (e.g. the plant.toml of "
                        "twin calibrate) instead of the preset's plant")
    p.add_argument("--no-gravity", action="store_true",
                   help="gravity off (affects only the certification analysis)")
    p.add_argument("--mode", choices=("blmi", "paper-v3", "v3"), default="blmi",
                   help="V3 free (alternating scheme), printed, or given by --v3 [blmi]")
    c = p.add_argument_group("constants of (16) (default: SynthesisParams / printed preset)")
    c.add_argument("--beta", type=float_arg, help="decay rate beta (printed 1) [0.5]")
    c.add_argument("--varpi", type=_numbers, metavar="W1,W2,W3",
                   help="varpi1..3 [printed per case]")
    c.add_argument("--varpi4", type=float_arg, help="varpi4 [1e3; printed reading 1]")
    c.add_argument("--pi-eps", type=float_arg, help="Pi_eps = pi_eps I [Lipschitz constant of Psi]")
    c.add_argument("--aleph-bar", type=float_arg, help="Alephbar = a I [||Aleph*||_2^2]")
    c.add_argument("--cbar", choices=("paper", "none", "ramp"),
                   help="varpi1 column: Cbar (raw coordinates), none or ramp (error) [ramp]")
    c.add_argument("--v3", type=_v3_matrix, metavar="FILE.json|NUMBERS",
                   help="V3 for --mode v3 (n_eps rows of 6, physical units)")
    c.add_argument("--full-v3", action="store_true",
                   help="V3 free in all 6 columns (default: 5th column only)")
    c.add_argument("--mu-k", type=float_arg, help="gain bound mu_K (0 = none) [100]")
    c.add_argument("--mu-g", type=float_arg, help="gain bound mu_G (0 = none) [100]")
    c.add_argument("--margin", type=float_arg, help="strictness margin of (16) [1e-6]")
    c.add_argument("--scaling", choices=("balance", "physical", "none"),
                   help="solver coordinates [balance]")
    c.add_argument("--max-iter", type=int, help="alternating steps allowed [30]")
    c.add_argument("--impose", type=lambda s: tuple(v for v in s.split(",") if v),
                   metavar="29,30,ellipsoid,rho0", help="Theorem 2 set conditions to impose")
    c.add_argument("--level", type=float_arg, help="level pi of the imposed conditions")
    c.add_argument("--g2-scale", type=float_arg, help="G2 = g M2 in G = [G1, G2] [1]")
    c.add_argument("--solver", choices=("CLARABEL", "SCS"), help="[CLARABEL]")
    p.add_argument("--no-analysis", action="store_true",
                   help="skip the certification analysis of the result")
    p.add_argument("--out", metavar="FILE.json",
                   help="gains file [twin-runs/synthesize/gains-<case>.json]")
    p.add_argument("--quiet", action="store_true", help="no table")
    p.set_defaults(handler=_cmd_synthesize)


def synthesis_params_from_args(args: argparse.Namespace):
    """SynthesisParams of ``twin synthesize``: the mode's preset plus the given flags."""
    from twin.config import SynthesisParams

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
    from twin.config import PlantParams, load_scenario
    from twin.control.gains import gains_to_dict
    from twin.control.synthesis import synthesize
    from twin.io import write_json
    from twin.io.files import path_component

    scenario = load_scenario(f"paper-{args.disturbance}")
    if args.config is not None:
        if args.plant is not None:
            raise ConfigError("--plant and --config must not be given together (the file "
                              f"names its plant); got --plant {args.plant}")
        scenario = dataclasses.replace(scenario, plant=load_scenario(args.config).plant)
    variant = args.plant if args.plant is not None else scenario.plant.variant
    plant = (scenario.plant if variant == scenario.plant.variant
             else PlantParams.for_variant(variant))
    if args.no_gravity:
        plant = dataclasses.replace(plant, gravity=False)
    params = synthesis_params_from_args(args)
    out = Path(args.out) if args.out else Path("twin-runs") / "synthesize" / \
        path_component(f"gains-{args.disturbance}.json")
    if out.is_dir():
        raise ConfigError(f"--out must name a .json file, not a folder; got {str(out)!r}")
    prepare_out(out.parent, label="the folder of --out")  # before the solve, not after
    gains = synthesize(plant, scenario.disturbance, params, reference=scenario.reference,
                       x0=scenario.simulation.x0)
    write_json(out, gains_to_dict(gains))
    if not args.quiet:
        print(_format_synthesis(gains, plant, args.disturbance))
    print(f"gains written to {out}")
    return EXIT_OK


def _format_synthesis(gains, plant, case: str) -> str:
    import numpy as np

    from twin.control.gains import paper_gains
    from twin.control.synthesis import gain_report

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
