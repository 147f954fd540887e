"""Campaign scale: wall time, peak memory of the whole process tree, and worker scaling.

Issue "Campaigns at the speed of the kernels" asks four numbers of this machine, which this
script measures (it asserts nothing; the numbers are recorded in docs/performance.md):

* the 200-run ``robustness`` campaign's wall time against the batch kernel's time for the
  same scenario-steps (``twin bench``'s "reference batch N=1000, 1 thread" rate);
* a 10,000-run campaign of 10 s runs: peak resident memory of the campaign and all its
  workers together (sampled every 0.2 s with psutil), and that it completes;
* scaling from 1 to 2 local workers on one campaign;
* the same campaign on a Dask LocalCluster (TLS, worker processes) against the local pool.

``dask-address`` runs the campaign on a running cluster, as a user of one would: ``dask
scheduler`` and two ``dask worker`` processes on 127.0.0.1 with TLS (the test of the killed
worker starts the same), started before and kept between campaigns. The first campaign
meets fresh workers (they import `twin` and load the kernels on their first task), the
second the same workers warm; each is compared with the local pool of 2, interleaved.

Run (idle machine; every case prints ``uptime``'s load so a loaded figure is recognisable)::

    python scripts/bench_campaign_scale.py --case memory --runs 10000 --duration 10
    python scripts/bench_campaign_scale.py --case robustness --workers 1
    python scripts/bench_campaign_scale.py --case scaling --runs 400 --duration 10
    python scripts/bench_campaign_scale.py --case dask --runs 400 --duration 10
    python scripts/bench_campaign_scale.py --case dask-address --runs 1000 --duration 10

Each case writes into a fresh temporary folder and prints one JSON line of results.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

#: How often the memory sampler reads the process tree. [s]
SAMPLE_PERIOD = 0.2


def _campaign_toml(runs: int, duration: float) -> str:
    """A campaign of ``runs`` runs: DOBC and K-only x 5 disturbances x runs/10 plants."""
    plants = max(runs // 10, 1)
    return f"""
name = "scale"
scenario = "paper-ah"
gains = "default-ah"
controllers = ["dobc", "k-only"]
engines = ["reference"]
seeds = [0]
seed = 7
batch_size = 500

[simulation]
duration = {duration}

[disturbances.ah]
kind = "ah"
[disturbances.itw]
kind = "itw"
[disturbances.wn]
kind = "wn"
[disturbances.step]
kind = "step"
amplitude = 0.5
start_time = 5.0
[disturbances.sine]
kind = "sine"
amplitude = 0.5
frequency_hz = 0.2

[parameter_errors]
parameters = ["spring_stiffness", "link_inertia", "rotor_inertia", "resistance",
              "inductance", "flux_linkage"]
nominal = true
random = {plants - 1}
magnitude = 0.2
"""


def _tree_rss(root: psutil.Process) -> int:
    """Resident bytes of ``root`` and every descendant now. [B]"""
    total = 0
    for p in [root, *root.children(recursive=True)]:
        with contextlib.suppress(psutil.Error):
            total += p.memory_info().rss
    return total


def _run(args: list[str]) -> dict:
    """Run ``twin campaign`` with ``args``; its wall time and the tree's peak RSS."""
    cmd = [sys.executable, "-m", "twin.cli", "campaign", *args, "--quiet", "--no-plots"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    root = psutil.Process(proc.pid)
    peak = [0]
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            peak[0] = max(peak[0], _tree_rss(root))
            stop.wait(SAMPLE_PERIOD)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    _out, err = proc.communicate()
    stop.set()
    th.join()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"campaign failed (exit {proc.returncode}): {err.strip()[-400:]}")
    return {"wall_s": wall, "peak_tree_rss_mib": peak[0] / 2**20}


def _rows(out: Path) -> list[dict]:
    rows = []
    for part in sorted((out / "parts").glob("part-*.jsonl")):
        rows.extend(json.loads(line) for line in part.read_text().splitlines())
    return rows


def _steps(rows: list[dict], dt: float = 1e-4) -> int:
    return sum(round(r["simulated_s"] / dt) + 1 for r in rows)


@contextlib.contextmanager
def _dask_cluster(tmp: Path, preload: bool):
    """``dask scheduler`` + two ``dask worker`` processes (TLS, 127.0.0.1), with
    ``--preload twin.studies.campaign.preload`` if ``preload``; yields the address and the
    TLS options of ``twin campaign``."""
    import distributed

    sec = distributed.security.Security.temporary()
    cert, key = tmp / "cert.pem", tmp / "key.pem"
    cert.write_text(sec.tls_ca_file, encoding="ascii")
    key.write_text(sec.tls_client_key, encoding="ascii")
    key.chmod(0o600)
    tls = ["--tls-ca-file", str(cert), "--tls-cert", str(cert), "--tls-key", str(key)]
    sched_file = tmp / "scheduler.json"
    log = open(tmp / "cluster.log", "wb")  # noqa: SIM115 - closed below
    procs = [subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--protocol", "tls",
         "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
         str(sched_file), *tls], stdout=log, stderr=log)]
    try:
        deadline = time.monotonic() + 120
        while not sched_file.exists():
            if time.monotonic() > deadline or procs[0].poll() is not None:
                raise SystemExit("the Dask scheduler did not start")
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        procs += [subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
             "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard", *tls,
             *(["--preload", "twin.studies.campaign.preload"] if preload else [])],
            stdout=log, stderr=log) for _ in range(2)]
        client_sec = distributed.security.Security(
            tls_ca_file=str(cert), tls_client_cert=str(cert), tls_client_key=str(key),
            require_encryption=True)
        with distributed.Client(address, security=client_sec, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address, ["--tls-ca", str(cert), "--tls-cert", str(cert), "--tls-key", str(key)]
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        log.close()


def _same_rows(a: list[dict], b: list[dict]) -> bool:
    def key(rows):
        return sorted(json.dumps({k: v for k, v in r.items() if k != "wall_time_s"},
                                 sort_keys=True) for r in rows)
    return key(a) == key(b)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=["memory", "robustness", "scaling", "dask",
                                       "dask-address"],
                    required=True)
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--kernel-msteps", type=float, default=None,
                    help="the batch kernel's M scenario-steps/s on one thread (twin bench)")
    ap.add_argument("--preload", action="store_true",
                    help="dask-address: start the workers with twin.studies.campaign.preload")
    a = ap.parse_args()
    result: dict = {"case": a.case, "load_before": os.getloadavg(), "cpus": os.cpu_count(),
                    "preload": a.preload}
    with tempfile.TemporaryDirectory(prefix="twin-scale-") as tmp:
        tmp = Path(tmp)
        cfg = tmp / "scale.toml"
        cfg.write_text(_campaign_toml(a.runs, a.duration), encoding="utf-8")
        if a.case == "robustness":
            w = ["--workers", str(a.workers)] if a.workers else []
            result.update(_run(["--config", "robustness", "--out", str(tmp / "r"), *w]))
            rows = _rows(tmp / "r")
        elif a.case == "memory":
            w = ["--workers", str(a.workers)] if a.workers else []
            result.update(_run(["--config", str(cfg), "--out", str(tmp / "m"), *w]))
            rows = _rows(tmp / "m")
        elif a.case == "scaling":
            one = _run(["--config", str(cfg), "--out", str(tmp / "w1"), "--workers", "1"])
            two = _run(["--config", str(cfg), "--out", str(tmp / "w2"), "--workers", "2"])
            rows = _rows(tmp / "w2")
            result.update({"one_worker": one, "two_workers": two,
                           "speedup": one["wall_s"] / two["wall_s"]})
        elif a.case == "dask-address":
            with _dask_cluster(tmp, a.preload) as (address, tls):
                runs = {}
                for name in ("local-1", "dask-fresh", "local-2", "dask-warm"):
                    args = ["--config", str(cfg), "--out", str(tmp / name), "--workers", "2"]
                    if name.startswith("dask"):
                        args += ["--executor", "dask", "--address", address, *tls]
                    runs[name] = _run(args)
            rows = _rows(tmp / "dask-warm")
            result.update({
                **runs,
                "fresh_over_local": runs["dask-fresh"]["wall_s"] / runs["local-1"]["wall_s"],
                "warm_over_local": runs["dask-warm"]["wall_s"] / runs["local-2"]["wall_s"],
                "rows_identical": _same_rows(_rows(tmp / "local-1"), rows)
                and _same_rows(_rows(tmp / "dask-fresh"), rows)})
            result["wall_s"] = runs["dask-warm"]["wall_s"]
        else:
            local = _run(["--config", str(cfg), "--out", str(tmp / "l"), "--workers", "2"])
            dask = _run(["--config", str(cfg), "--out", str(tmp / "d"), "--workers", "2",
                         "--executor", "dask"])
            rows = _rows(tmp / "d")
            same = sorted(json.dumps({k: v for k, v in r.items() if k != "wall_time_s"},
                                     sort_keys=True) for r in _rows(tmp / "l")) == \
                sorted(json.dumps({k: v for k, v in r.items() if k != "wall_time_s"},
                                  sort_keys=True) for r in rows)
            result.update({"local": local, "dask": dask,
                           "dask_over_local": dask["wall_s"] / local["wall_s"],
                           "rows_identical": same})
        result["rows"] = len(rows)
        result["scenario_steps"] = _steps(rows)
        wall = result.get("wall_s") or result.get("two_workers", result.get("local", {}))["wall_s"]
        result["msteps_per_s"] = result["scenario_steps"] / wall / 1e6
        if a.kernel_msteps:
            kernel_s = result["scenario_steps"] / (a.kernel_msteps * 1e6)
            result["kernel_s"] = kernel_s
            result["over_kernel"] = wall / kernel_s
    result["load_after"] = os.getloadavg()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
