"""Process hygiene: no campaign worker outlives its parent; SIGTERM unwinds like Ctrl-C.

Each test starts a real ``twin`` process, signals it while its workers are busy and then
looks, with psutil, for any descendant still alive. A worker left behind is re-parented to
PID 1 and would run forever; the tests fail on one.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")

REPO = Path(__file__).resolve().parents[1]
#: Longest wait for a process to start its workers or to end after a signal. [s] Generous:
#: the machine is shared and a spawn worker imports numpy, scipy and MuJoCo first.
START_TIMEOUT = 90.0
END_TIMEOUT = 20.0

CAMPAIGN = """
name = "hygiene"
scenario = "paper-ah"
gains = "default-ah"
controllers = ["dobc", "pid"]
engines = ["{engine}"]
seeds = {seeds}
batch_size = {batch_size}

[simulation]
duration = {duration}

[disturbances.ah]
kind = "ah"
"""


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO),
                                                         os.environ.get("PYTHONPATH", "")])}


def _campaign(tmp_path: Path, *, workers: int, duration: float, batch_size: int = 100,
              new_session: bool = False, engine: str = "reference"
              ) -> tuple[subprocess.Popen, Path]:
    cfg = tmp_path / "hygiene.toml"
    cfg.write_text(CAMPAIGN.format(duration=duration, batch_size=batch_size,
                                   seeds=list(range(20)), engine=engine), encoding="utf-8")
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "twin.cli", "campaign", "--config", str(cfg), "--out", str(out),
         "--workers", str(workers), "--quiet", "--no-plots"],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=new_session)
    return proc, out


def _busy_workers(proc: subprocess.Popen, n: int, *, cpu: float = 1.5) -> list:
    """The descendants of ``proc`` once ``n`` pool workers have used ``cpu`` seconds. [s]"""
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + START_TIMEOUT
    while time.monotonic() < deadline and proc.poll() is None:
        kids = parent.children(recursive=True)
        workers = [k for k in kids if _is_worker(k)]
        if len(workers) >= n and all(_cpu(w) >= cpu for w in workers[:n]):
            return kids
        time.sleep(0.2)
    pytest.fail(f"the campaign did not start {n} busy workers (rc {proc.poll()})")


def _is_worker(p) -> bool:
    try:
        return "multiprocessing.spawn" in " ".join(p.cmdline()) and \
            "resource_tracker" not in " ".join(p.cmdline())
    except psutil.Error:
        return False


def _cpu(p) -> float:
    try:
        t = p.cpu_times()
        return t.user + t.system
    except psutil.Error:
        return 0.0


def _alive(p) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def _survivors(procs) -> list:
    """The processes of ``procs`` still alive after :data:`END_TIMEOUT`; they are killed."""
    deadline = time.monotonic() + END_TIMEOUT
    alive = list(procs)
    while alive and time.monotonic() < deadline:
        alive = [p for p in alive if _alive(p)]
        time.sleep(0.1)
    left = []
    for p in alive:  # only processes this test started (its own campaign's workers)
        try:
            left.append((p.pid, " ".join(p.cmdline())[:80]))
            p.kill()
        except psutil.Error:
            pass
    return left


@pytest.mark.slow  # ~7 s each: a two-worker pool starts and is killed
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_no_pool_worker_survives_a_killed_campaign(tmp_path, sig):
    proc, _ = _campaign(tmp_path, workers=2, duration=30.0)  # long: must outlast the kill
    kids = _busy_workers(proc, 2)
    assert len(kids) >= 2  # the pool exists: otherwise the test proves nothing
    proc.send_signal(sig)
    proc.communicate(timeout=END_TIMEOUT + 30)
    left = _survivors(kids)
    assert left == [], f"processes outlived the campaign after {sig.name}: {left}"
    if sig == signal.SIGTERM:
        assert proc.returncode == 143


@pytest.mark.slow  # ~30 s: the campaign must still be running when the signal lands
def test_sigterm_flushes_the_finished_rows_like_ctrl_c(tmp_path):
    # one worker: the runs execute in the campaign's own process, one after the other; a
    # batch of 100 is never full, so only the flush on SIGTERM writes rows. On MuJoCo a run
    # costs ~0.13 s of CPU per simulated second here: with 30 s runs one seed's task (DOBC and
    # PID) is ~8 s and the 20 seeds ~160 s, so at 25 s of CPU (imports ~3-8 s, then the first
    # tasks) the signal lands mid-campaign (with 1 s runs an idle machine finished all 40
    # before 10 s of CPU, and the test failed)
    proc, out = _campaign(tmp_path, workers=1, duration=30.0, batch_size=100, engine="mujoco")
    deadline = time.monotonic() + START_TIMEOUT
    parent = psutil.Process(proc.pid)
    while time.monotonic() < deadline and proc.poll() is None and _cpu(parent) < 25.0:
        time.sleep(0.2)  # imports (~3-6 s of CPU) and then the first tasks
    assert proc.poll() is None, "the campaign ended before the signal: the test proves nothing"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=END_TIMEOUT + 30)
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == "twin: terminated (SIGTERM)"
    rows = [line for part in (out / "parts").glob("part-*.jsonl")
            for line in part.read_text().splitlines()]
    sessions = json.loads((out / "sessions.json").read_text())
    assert len(rows) >= 1  # rows finished before the signal are on disk
    assert len(rows) < 40  # ... and the signal landed before the end
    assert sessions[-1]["executed"] == len(rows)


def test_ctrl_c_to_the_process_group_prints_no_worker_traceback(tmp_path):
    proc, _ = _campaign(tmp_path, workers=2, duration=30.0, new_session=True)
    kids = _busy_workers(proc, 2, cpu=0.0)  # at once: the workers are still importing
    os.killpg(proc.pid, signal.SIGINT)  # what the terminal does on Ctrl-C
    _, err = proc.communicate(timeout=END_TIMEOUT + 30)
    left = _survivors(kids)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "KeyboardInterrupt" not in err
    assert left == []
