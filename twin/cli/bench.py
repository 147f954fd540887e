"""``twin bench``: µs per physics step of every path (bench.json).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from twin.cli.common import (
    EXIT_OK,
)
from twin.errors import ConfigError

__all__ = [
    "register",
]


def _cmd_bench(args: argparse.Namespace) -> int:
    from twin.io import write_json
    from twin.studies.bench import BenchConfig, format_report, run_bench

    cfg = BenchConfig.quick() if args.quick else BenchConfig()
    if args.repeats is not None:
        if args.repeats < 1:
            raise ConfigError(f"twin bench: --repeats must be >= 1; got {args.repeats}")
        cfg = dataclasses.replace(cfg, repeats=args.repeats)
    from twin.io.outputs import staged_folder

    def log(msg: str) -> None:
        if not args.quiet:
            print(f"bench: {msg}", file=sys.stderr, flush=True)

    with staged_folder(args.out, default=Path("twin-runs") / "bench", force=args.force,
                       known=("bench.json",)) as folder:
        report = run_bench(cfg, log=log)
        write_json(folder.path / "bench.json", report)
    print(format_report(report))
    print(f"results written to {folder.final / 'bench.json'}")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure µs per physics step of every path (bench.json)")
    p.add_argument("--quick", action="store_true",
                   help="short rows, 3 repeats, no cold-compile subprocess (a few seconds)")
    p.add_argument("--repeats", type=int, help="interleaved repeats per row [5; 3 with --quick]")
    p.add_argument("--out", metavar="DIR",
                   help="output folder, new or empty (see --force) [a new folder per run: "
                        "twin-runs/bench/<run id>, and the link latest]")
    p.add_argument("--force", action="store_true",
                   help="replace the earlier run in --out (as a whole; only twin's outputs)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(handler=_cmd_bench)
