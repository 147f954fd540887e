"""``twin campaign``: many runs, resumable, on a local pool or a Dask cluster.

Exit code 5 when the campaign's acceptance fails.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from twin.cli.common import (
    EXIT_CHECK_FAILED,
    EXIT_OK,
    add_limit_options,
    limits_from_args,
    prepare_out,
)
from twin.errors import ConfigError

__all__ = [
    "register",
]


def _cmd_campaign(args: argparse.Namespace) -> int:
    from twin.studies.campaign import DaskExecutor, LocalExecutor
    from twin.studies.campaign.executors import tls_security

    if args.address is not None and args.executor != "dask":
        raise ConfigError(f"twin campaign: --address needs --executor dask; got --executor "
                          f"{args.executor} with --address {args.address}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"twin campaign: --workers must be >= 1; got {args.workers}")
    tls = (args.tls_ca, args.tls_cert, args.tls_key)
    if any(tls) and args.executor != "dask":
        raise ConfigError("twin campaign: --tls-ca/--tls-cert/--tls-key need --executor dask "
                          "and --address")
    if (args.insecure or args.dashboard) and args.executor != "dask":
        raise ConfigError("twin campaign: --insecure and --dashboard need --executor dask")
    if any(tls) and not (args.tls_ca and args.tls_cert):
        raise ConfigError("twin campaign: --tls-ca and --tls-cert must both be given (and "
                          "--tls-key unless the certificate file holds the key)")
    if args.executor == "dask":
        security = (tls_security(ca_file=args.tls_ca, cert=args.tls_cert, key=args.tls_key)
                    if any(tls) else None)
        executor = DaskExecutor(args.address, args.workers, security=security,
                                insecure=args.insecure, dashboard=args.dashboard)
    else:
        executor = LocalExecutor(args.workers)
    # a local pool's workers start once the campaign is read (no more than it has runs) and
    # end here, at once on an error or an interrupt
    try:
        code = _load_and_run(args, executor)
    except BaseException:
        executor.close(now=True)
        raise
    executor.close()
    return code


def _load_and_run(args: argparse.Namespace, executor) -> int:
    from twin.io import write_with
    from twin.io.outputs import folder_lock
    from twin.io.progress import Progress
    from twin.studies.campaign import (
        acceptance_failures,
        expand,
        load_campaign,
        run_campaign,
        success_by_error,
        success_by_error_set,
        write_results,
    )

    spec = load_campaign(args.config, gains=args.gains, unverified=args.unverified,
                         limits=limits_from_args(args))
    # the workers import while this process checks the folder and expands the campaign
    executor.start(at_most=len(expand(spec)))
    out = prepare_out(Path(args.out))
    # one campaign at a time in a folder: a second one is refused (exit 2) naming the holder
    with folder_lock(out):
        bar = Progress(f"campaign {spec.name}", quiet=args.quiet)
        result = run_campaign(spec, out, executor=executor, progress=bar)
        written = write_results(out, result)
        if not args.no_plots:
            from twin.io.figures import (
                campaign_box_figure,
                success_grid_figure,
                success_rate_figure,
            )

            title = f"campaign {spec.name}: {len(result.rows)} runs, gains {spec.gains.name}"
            labels, counts = success_by_error(result.rows)
            sets, grid = success_by_error_set(result.rows)
            for stem, fig in (
                    ("boxplots", campaign_box_figure(
                        result.rows, controllers=spec.controllers, title=title,
                        thresholds={"tail_max_abs_error": spec.success_band
                                    * abs(spec.base.reference.y_d),
                                    "max_abs_x2": spec.base.reference.x2d})),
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


def _shipped_campaigns() -> tuple[str, ...]:
    """Names of the campaign files shipped in ``twin/studies/campaigns`` (no import of it)."""
    from importlib import resources

    root = resources.files("twin.studies").joinpath("campaigns")
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="many runs: controllers x disturbances x parameter "
                                        "errors x engines, resumable, local or on Dask")
    p.add_argument("--config", required=True, metavar="FILE.toml",
                   help="campaign TOML, or a shipped name ("
                        f"{', '.join(_shipped_campaigns())})")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder; rerun with the same DIR to resume")
    p.add_argument("--gains", help="override the campaign's gains (spec or FILE.json)")
    p.add_argument("--unverified", action="store_true",
                   help="run gains that fail the re-check on load instead of refusing them "
                        "(exit 3); the outputs say 'unverified'")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local process pool, or a Dask distributed cluster [local]")
    p.add_argument("--address", metavar="URL",
                   help="Dask scheduler address (tls://host:8786; needs --tls-* or "
                        "--insecure) [a new LocalCluster on 127.0.0.1 with temporary TLS "
                        "certificates]")
    p.add_argument("--tls-ca", metavar="PEM", help="CA certificate of the remote cluster")
    p.add_argument("--tls-cert", metavar="PEM", help="client certificate for --address")
    p.add_argument("--tls-key", metavar="PEM", help="client key for --address")
    p.add_argument("--insecure", action="store_true",
                   help="connect to --address without TLS (anyone who reaches the scheduler "
                        "can run code in its workers)")
    p.add_argument("--dashboard", action="store_true",
                   help="serve the LocalCluster's Dask dashboard on 127.0.0.1:8787 [off: its "
                        "HTTP servers serve nothing]")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the pool or LocalCluster [all cores]")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress or summary table")
    add_limit_options(p, campaign=True)
    p.set_defaults(handler=_cmd_campaign)
