"""``twin export-fmu``: the plant (with an optional built-in DOBC) as an FMI 2.0 co-simulation FMU.

Needs the extra ``twin[fmi]``. The FMU runs only where a Python with ``twin`` and
``pythonfmu`` is installed (see :mod:`twin.fmu`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from twin.cli.common import EXIT_OK, add_scenario_options, scenario_from_args

__all__ = [
    "register",
]


def _cmd_export_fmu(args: argparse.Namespace) -> int:
    from twin.control.integrity import load_checked_gains
    from twin.errors import ConfigError
    from twin.fmu import build_fmu

    out = Path(args.out)
    if out.suffix != ".fmu":
        raise ConfigError(f"twin export-fmu: --out must name a .fmu file; got {args.out!r}")
    if out.exists() and out.is_dir():
        raise ConfigError(f"twin export-fmu: --out must be a file; got {args.out!r}, which is "
                          "a folder")
    scenario = scenario_from_args(args)
    gains = load_checked_gains(scenario.controller.gains, disturbance=scenario.disturbance.name,
                               plant=scenario.plant, unverified=args.unverified)
    build_fmu(scenario, gains, out, dobc=not args.no_dobc)
    print(f"FMU written to {out} (FMI 2.0 co-simulation, model TwinFlexJoint, built-in DOBC "
          f"{'off' if args.no_dobc else 'on'})")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export-fmu",
                       help="export the plant (+ DOBC) as an FMI 2.0 co-simulation FMU "
                            "(needs twin[fmi])")
    add_scenario_options(p)
    p.add_argument("--out", metavar="FILE.fmu", required=True, help="the FMU to write")
    p.add_argument("--no-dobc", action="store_true",
                   help="start with the built-in DOBC off (parameter dobc_enabled = false): "
                        "the input u_in is then the voltage command")
    p.set_defaults(handler=_cmd_export_fmu)
