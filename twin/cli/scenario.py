"""``twin scenario``: list the shipped scenarios, show one resolved (every key, defaults too).
"""

from __future__ import annotations

import argparse

from twin.cli.common import EXIT_OK

__all__ = ["register"]


def _cmd_show(args: argparse.Namespace) -> int:
    from twin.config import load_scenario
    from twin.config.dumping import scenario_toml

    print(f"# scenario {args.name}, resolved (defaults filled in, relative paths made "
          "absolute); loads back as the same scenario with --config")
    print(scenario_toml(load_scenario(args.name)), end="")
    return EXIT_OK


def _cmd_list(args: argparse.Namespace) -> int:
    from twin.config import available_scenarios, load_scenario

    for name in available_scenarios():
        print(f"{name:12s} {load_scenario(name).description}")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``twin scenario show|list`` to the subcommands."""
    p = sub.add_parser("scenario", help="show a scenario resolved, or list the shipped ones")
    cmds = p.add_subparsers(dest="scenario_command", metavar="ACTION", required=True,
                            parser_class=type(p))
    show = cmds.add_parser("show", help="print a scenario with every key resolved, as TOML")
    show.add_argument("name", metavar="NAME|FILE.toml",
                      help="shipped scenario name (paper-ah, paper-itw, paper-wn) or a TOML file")
    show.set_defaults(handler=_cmd_show)
    lst = cmds.add_parser("list", help="the shipped scenarios with their descriptions")
    lst.set_defaults(handler=_cmd_list)
