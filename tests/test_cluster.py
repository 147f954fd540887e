"""A campaign on a real Dask cluster: a scheduler and two workers in their own processes.

The scheduler and the workers are started with the ``dask`` command line on 127.0.0.1 and
speak TLS with certificates written to files (the way a cluster on other hosts is run,
docs/cluster.md); ``twin campaign --executor dask --address tls://...`` runs on them. The
rows must equal the local executor's, and when one worker is killed mid-campaign the
campaign still completes with every row exactly once (Dask reschedules the dead worker's
tasks on the other, which was started with ``--preload twin.studies.campaign.preload``).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")
pytest.importorskip("cryptography")

from test_campaign import deterministic  # noqa: E402

from twin.cli import main  # noqa: E402
from twin.studies.campaign import LocalExecutor, load_campaign, load_rows, run_campaign  # noqa: E402

pytestmark = [pytest.mark.slow,
              pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning",
                                         "ignore::ResourceWarning")]

#: 2 controllers x 2 disturbances x 4 seeds x 2 plants = 32 runs of 1 s: enough tasks that a
#: worker killed after the first rows still had work, short enough for the slow suite.
CAMPAIGN = """
name = "cluster-test"
scenario = "paper-ah"
gains = "default-ah"
controllers = ["dobc", "pid"]
seeds = [0, 1, 2, 3]
seed = 7
batch_size = 2
[simulation]
duration = 1.0
[disturbances.ah]
kind = "ah"
[disturbances.noise]
kind = "noise"
std = 0.2
bandwidth_hz = 5.0
[parameter_errors]
parameters = ["spring_stiffness", "flux_linkage"]
nominal = true
random = 1
magnitude = 0.2
"""

#: The second worker (the one that survives the kill) starts with twin's preload, the way
#: docs/cluster.md runs workers; the first without, as a plain ``dask worker``.
PRELOAD = ([], ["--preload", "twin.studies.campaign.preload"])

#: How long the cluster may take to come up on a loaded 2-core machine. [s]
START_TIMEOUT = 120.0


def _write_certificates(folder: Path) -> tuple[Path, Path]:
    """A self-signed certificate and its key as PEM files (one pair for every role)."""
    sec = distributed.security.Security.temporary()
    cert, key = folder / "cert.pem", folder / "key.pem"
    cert.write_text(sec.tls_ca_file, encoding="ascii")
    key.write_text(sec.tls_client_key, encoding="ascii")
    key.chmod(0o600)
    return cert, key


def _tls(cert: Path, key: Path) -> list[str]:
    return ["--tls-ca-file", str(cert), "--tls-cert", str(cert), "--tls-key", str(key)]


@contextlib.contextmanager
def _cluster(tmp: Path, cert: Path, key: Path):
    """``dask scheduler`` + two ``dask worker`` processes; yields (address, worker procs)."""
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    sched_file = tmp / "scheduler.json"
    procs: list[subprocess.Popen] = []
    log = open(tmp / "cluster.log", "wb")  # noqa: SIM115 - closed in the finally below
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--protocol", "tls",
             "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
             str(sched_file), *_tls(cert, key)], stdout=log, stderr=log, env=env))
        deadline = time.monotonic() + START_TIMEOUT
        while not sched_file.exists():
            if time.monotonic() > deadline or procs[0].poll() is not None:
                raise RuntimeError("the Dask scheduler did not start: "
                                   + (tmp / "cluster.log").read_text(errors="replace")[-2000:])
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        workers = [subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
             "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{i}",
             *_tls(cert, key), *PRELOAD[i]], stdout=log, stderr=log, env=env)
            for i in range(2)]
        procs.extend(workers)
        sec = distributed.security.Security(tls_ca_file=str(cert), tls_client_cert=str(cert),
                                            tls_client_key=str(key), require_encryption=True)
        with distributed.Client(address, security=sec, timeout="60s") as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT)
        yield address, workers
    finally:
        for p in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()


def test_a_campaign_on_a_tls_cluster_survives_a_killed_worker(tmp_path):
    cert, key = _write_certificates(tmp_path)
    cfg = tmp_path / "campaign.toml"
    cfg.write_text(CAMPAIGN, encoding="utf-8")
    spec = load_campaign(cfg)
    local = run_campaign(spec, tmp_path / "local", executor=LocalExecutor(1))
    with _cluster(tmp_path, cert, key) as (address, workers):
        out = tmp_path / "cluster"
        cmd = [sys.executable, "-m", "twin.cli", "campaign", "--config", str(cfg), "--out",
               str(out), "--executor", "dask", "--address", address, "--tls-ca", str(cert),
               "--tls-cert", str(cert), "--tls-key", str(key), "--quiet", "--no-plots"]
        campaign = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        # kill one worker once the first rows are on disk (the campaign is under way)
        deadline = time.monotonic() + START_TIMEOUT
        parts = out / "parts"
        while not (parts.is_dir() and any(parts.glob("*.jsonl"))):
            assert campaign.poll() is None, campaign.communicate()
            assert time.monotonic() < deadline, "no rows written by the cluster"
            time.sleep(0.1)
        killed_at = len(load_rows(parts))
        workers[0].kill()
        _, stderr = campaign.communicate(timeout=600)
        assert campaign.returncode == 0, stderr.decode(errors="replace")
    assert killed_at < len(local.rows)  # the kill came while runs were left
    rows = load_rows(parts)
    assert sorted(rows) == sorted(r["run_id"] for r in local.rows)  # none lost, none twice
    lines = [json.loads(line) for p in sorted(parts.glob("*.jsonl"))
             for line in p.read_text(encoding="utf-8").splitlines() if line.strip()]
    assert len(lines) == len(local.rows)
    by_id = {r["run_id"]: r for r in local.rows}
    assert deterministic([rows[i] for i in sorted(rows)]) == \
        deterministic([by_id[i] for i in sorted(rows)])
    assert "Dask cluster" in json.loads((out / "sessions.json").read_text())[-1]["executor"]


def test_the_cli_refuses_a_remote_address_without_credentials(capsys, tmp_path):
    cfg = tmp_path / "campaign.toml"
    cfg.write_text(CAMPAIGN, encoding="utf-8")
    code = main(["campaign", "--config", str(cfg), "--out", str(tmp_path / "o"), "--executor",
                 "dask", "--address", "tls://127.0.0.1:1"])
    assert code == 2
    assert "--insecure" in capsys.readouterr().err
