"""Overhead of recording a run with Rerun: `twin simulate --rerun save` vs `--rerun off`.

The same run (scenario, gains, engine, duration) is executed as a fresh `twin simulate`
process with and without the recording, in interleaved order (off, save, off, save, ...) so
that slow drifts of a shared machine hit both alike; the report gives medians and their
ratio. Two clocks are reported:

- end to end: the whole command (interpreter start, imports, loop, flush, files written);
- loop: ``wall_time_s`` of summary.json, the simulation loop including the chunks streamed;

and the CPU time (user + system, all threads) of the end-to-end process and of its recording
process (twin.io.sidecar: Rerun is imported and encodes there, on another core), which a shared
machine disturbs less than wall time. The CPU cost of recording can therefore exceed its
wall-clock cost on a machine with an idle core, and a machine without one (load average >=
cores) turns that CPU into wall time: the 1-minute load average is reported with the ratios.

``--baseline DIR`` also runs ``--rerun save`` with the ``twin`` package found in DIR (e.g.
``git archive main | tar -x -C DIR``), interleaved with the others, to compare implementations.

Usage::

    python scripts/bench_rerun.py                       # 20 s run, reference engine, 5 pairs
    python scripts/bench_rerun.py --engine mujoco --repeats 7
    python scripts/bench_rerun.py --duration 60         # also shows the size of a 60 s run.rrd
    python scripts/bench_rerun.py --baseline /tmp/main  # vs the recording of another checkout

Not a test: timings depend on the machine. Target: end-to-end ratio <= 1.10.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_RATIO = 1.10
#: The checkout this script belongs to: its ``twin`` is the one timed (``python -m`` puts the
#: working directory first on sys.path, so each run starts in the checkout it measures).
REPO = Path(__file__).resolve().parents[1]


def load_average() -> float:
    """The 1-minute load average (NaN where /proc/loadavg does not exist)."""
    try:
        return float(Path("/proc/loadavg").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return float("nan")


def run_once(mode: str, args: argparse.Namespace, out: Path) -> dict[str, float]:
    """One `twin simulate` process; returns its end-to-end and loop wall times [s]."""
    rerun_mode, checkout = ("save", args.baseline) if mode == "baseline" else (mode, REPO)
    cmd = [sys.executable, "-m", "twin.cli", "simulate", "--scenario", args.scenario,
           "--gains", args.gains, "--engine", args.engine, "--duration", str(args.duration),
           "--no-plots", "--quiet", "--rerun", rerun_mode, "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    load = load_average()
    # RUSAGE_CHILDREN counts every waited-for descendant: the recording process too.
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env, cwd=checkout)
    total = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    rrd = out / "run.rrd"
    return {"total": total, "loop": summary["wall_time_s"], "cpu": cpu, "load": load,
            "rrd_bytes": rrd.stat().st_size if rrd.exists() else 0}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--engine", default="reference", help="reference, mujoco, dcmotor")
    p.add_argument("--duration", type=float, default=20.0, help="simulated time [s]")
    p.add_argument("--repeats", type=int, default=5, help="pairs of runs (off, save)")
    p.add_argument("--scenario", default="paper-ah")
    p.add_argument("--gains", default="paper")
    p.add_argument("--baseline", type=Path, metavar="DIR",
                   help="also time --rerun save with the twin package in DIR (interleaved)")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1; got {args.repeats}")
    if args.baseline is not None:
        args.baseline = args.baseline.resolve()
        cli = args.baseline / "twin"
        if not ((cli / "cli.py").is_file() or (cli / "cli" / "__init__.py").is_file()):
            p.error(f"--baseline must be a folder holding the twin package; got {args.baseline}")

    modes = ("off", "save", "baseline") if args.baseline is not None else ("off", "save")
    times: dict[str, list[dict[str, float]]] = {m: [] for m in modes}
    with tempfile.TemporaryDirectory(prefix="bench-rerun-") as tmp:
        for k in range(args.repeats):
            order = modes if k % 2 == 0 else modes[::-1]
            for mode in order:
                times[mode].append(run_once(mode, args, Path(tmp) / f"{mode}-{k}"))
                r = times[mode][-1]
                print(f"  round {k + 1}/{args.repeats} {mode:8s}: {r['total']:.3f} s end to "
                      f"end, {r['loop']:.3f} s loop, {r['cpu']:.3f} s CPU, load {r['load']:.2f}",
                      file=sys.stderr, flush=True)

    def med(mode: str, key: str) -> float:
        return statistics.median(r[key] for r in times[mode])

    size = med("save", "rrd_bytes")
    loads = [r["load"] for rs in times.values() for r in rs]
    print(file=sys.stderr, flush=True)
    print(f"run: {args.scenario}, gains {args.gains}, engine {args.engine}, "
          f"{args.duration:g} s simulated, {args.repeats} interleaved rounds (medians)")
    print(f"machine: {os.cpu_count()} cores, 1-min load average {min(loads):.2f} .. "
          f"{max(loads):.2f} (median {statistics.median(loads):.2f}) before the runs")
    head = f"{'median':12s}{'off [s]':>10s}{'save [s]':>10s}{'ratio':>8s}"
    if args.baseline is not None:
        head += f"{'baseline [s]':>14s}{'ratio':>8s}"
    print(head)
    for key, label in (("total", "end to end"), ("loop", "loop"), ("cpu", "CPU")):
        off, save = med("off", key), med("save", key)
        line = f"{label:12s}{off:10.3f}{save:10.3f}{save / off:8.3f}"
        if args.baseline is not None:
            base = med("baseline", key)
            line += f"{base:14.3f}{base / off:8.3f}"
        print(line)
    ratio = med("save", "total") / med("off", "total")
    print(f"run.rrd: {size / 1e6:.2f} MB ({size / max(args.duration, 1e-12) / 1e3:.0f} kB per "
          "simulated second)")
    print(f"end-to-end ratio {ratio:.3f}: target <= {TARGET_RATIO:.2f} "
          f"{'met' if ratio <= TARGET_RATIO else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
