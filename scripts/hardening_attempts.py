"""Re-run the hardening attempts: hostile or unlucky inputs, signals and folder faults.

Each attempt runs ``twin`` (a subprocess, in a fresh folder) or a small library check and is
classified as

- clean: the documented exit code, at most a line or two on stderr, nothing left behind;
- traceback: a Python traceback on stderr;
- hang: no result within the attempt's time limit;
- silent: another exit code without a traceback (e.g. 0 for input that must be refused);
- lost: files outside the output folder, a partial or mixed set, temporaries, or a process
  that outlived its parent.

Usage::

    python scripts/hardening_attempts.py [--json attempts.json] [--only 4,5]

Needs root for the tmpfs attempts (full disk, read-only filesystem); they are skipped
(counted as not tried) elsewhere. Takes a few minutes on two cores.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
QUICK = ["--gains", "paper", "--duration", "0.05", "--quiet", "--no-plots"]
OUTCOMES = ("clean", "traceback", "hang", "silent", "lost")


@dataclass
class Result:
    item: int
    name: str
    outcome: str
    detail: str = ""


@dataclass
class Run:
    code: int | None
    err: str
    work: Path
    extra: dict = field(default_factory=dict)


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO),
                                                         os.environ.get("PYTHONPATH", "")])}


def twin(work: Path, *args: str, timeout: float = 240.0, stdin=None) -> Run:
    try:
        r = subprocess.run([sys.executable, "-m", "twin.cli", *args], cwd=work, env=_env(),
                           capture_output=True, text=True, timeout=timeout, stdin=stdin,
                           check=False)
        return Run(r.returncode, r.stderr, work)
    except subprocess.TimeoutExpired as e:
        err = e.stderr.decode() if isinstance(e.stderr, bytes) else (e.stderr or "")
        return Run(None, err, work)


def classify(run: Run, expect: set[int], lost: str = "") -> tuple[str, str]:
    if run.code is None:
        return "hang", "timed out"
    if "Traceback" in run.err:
        return "traceback", run.err.strip().splitlines()[-1][:100]
    if lost:
        return "lost", lost
    if run.code not in expect:
        return "silent", f"exit {run.code}, expected {sorted(expect)}"
    if run.err.strip().count("\n") > 2:
        return "silent", f"{run.err.count(chr(10))} lines on stderr"
    return "clean", f"exit {run.code}: {run.err.strip().splitlines()[-1][:90] if run.err else ''}"


def outside(work: Path, allowed: set[str]) -> str:
    extra = sorted(p.name for p in work.iterdir() if p.name not in allowed)
    return f"unexpected files in the working folder: {extra}" if extra else ""


def no_partial(out: Path) -> str:
    if not out.exists():
        return ""
    manifest = out / ".twin-outputs.json"
    if not manifest.exists():
        return f"{out.name} has no .twin-outputs.json (a partial set)"
    listed = json.loads(manifest.read_text())["files"]
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    if sorted([*listed, manifest.name]) != files:
        return f"{out.name}: files differ from its list"
    return ""


def temporaries(root: Path) -> str:
    left = [str(p.relative_to(root)) for p in root.rglob("*")
            if p.name.endswith((".part", ".staging", ".replaced", ".lock"))]
    return f"temporaries left: {left[:3]}" if left else ""


@contextlib.contextmanager
def tmpfs(work: Path, size: str = "64k", ro: bool = False):
    disk = work / "disk"
    disk.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(disk)],
                       capture_output=True, check=False)
    if r.returncode != 0:
        yield None
        return
    try:
        if ro:
            subprocess.run(["mount", "-o", "remount,ro", str(disk)], check=True)
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


# ----------------------------------------------------------------------------------------
# the attempts, by the item numbers
# ----------------------------------------------------------------------------------------
ATTEMPTS: list[tuple[int, str, Callable[[Path], tuple[str, str] | None]]] = []


def attempt(item: int, name: str):
    def deco(fn):
        ATTEMPTS.append((item, name, fn))
        return fn
    return deco


def _toml(work: Path, text: str, name: str = "s.toml") -> Path:
    p = work / name
    p.write_text(text, encoding="utf-8")
    return p


def _campaign_signal(work: Path, sig: int, group: bool = False) -> tuple[str, str]:
    import psutil

    cfg = _toml(work, 'name = "h"\nscenario = "paper-ah"\ngains = "default-ah"\n'
                'controllers = ["dobc", "pid"]\nseeds = [0, 1, 2, 3, 4, 5, 6, 7]\n'
                'batch_size = 100\n[simulation]\nduration = 3.0\n[disturbances.ah]\n'
                'kind = "ah"\n', "c.toml")
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "campaign", "--config", str(cfg),
                             "--out", str(work / "out"), "--workers", "2", "--quiet",
                             "--no-plots"], cwd=work, env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + 120
    kids = []
    while time.monotonic() < deadline and proc.poll() is None:
        kids = [k for k in parent.children(recursive=True)
                if "spawn_main" in " ".join(k.cmdline())]
        if len(kids) >= 2 and (group or all(k.cpu_times().user > 1.5 for k in kids[:2])):
            break
        time.sleep(0.1)
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        return "hang", "the campaign did not end"
    time.sleep(3.0)
    alive = [k for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]
    for k in alive:
        k.kill()
    code = proc.returncode if proc.returncode >= 0 else 128 - proc.returncode
    run = Run(code, err, work)
    expect = {130} if sig == signal.SIGINT else {143} if sig == signal.SIGTERM else {137}
    return classify(run, expect, f"{len(alive)} workers outlived the campaign" if alive else "")


@attempt(1, "campaign SIGTERM: workers")
def _a1(work):
    return _campaign_signal(work, signal.SIGTERM)


@attempt(1, "campaign SIGKILL: workers")
def _a2(work):
    return _campaign_signal(work, signal.SIGKILL)


@attempt(7, "campaign Ctrl-C to the group in its first seconds")
def _a3(work):
    return _campaign_signal(work, signal.SIGINT, group=True)


for _name in ("../../../x", "/tmp/twin-abs-target", "..", "."):
    def _trav(work, name=_name):
        cfg = _toml(work, f'extends = "paper-ah"\nname = "{name}"\n')
        run = twin(work, "simulate", "--config", str(cfg), *QUICK)
        lost = outside(work, {"s.toml", "twin-runs"})
        if Path("/tmp/twin-abs-target").exists():
            lost = "wrote to the absolute name"
            shutil.rmtree("/tmp/twin-abs-target", ignore_errors=True)
        return classify(run, {0}, lost)
    attempt(2, f"scenario name {_name!r}")(_trav)


@attempt(3, "an uninvited client of the LocalCluster")
def _a_cluster(work):
    try:
        import dask
        import distributed
    except ImportError:
        return None
    from twin.studies.campaign.executors import _NO_HTTP_ROUTES, DaskExecutor

    with dask.config.set(_NO_HTTP_ROUTES), DaskExecutor(workers=1).local_cluster() as c:
        try:
            distributed.Client(c.scheduler_address, timeout="5s").close()
        except (OSError, TypeError, ValueError) as e:
            return "clean", f"refused: {type(e).__name__}"
        return "lost", "an uninvited client connected"


def _gains(work: Path, change: Callable[[dict], None]) -> Path:
    d = json.loads((REPO / "twin" / "control" / "data" / "gains-ah.json").read_text())
    change(d)
    p = work / "g.json"
    p.write_text(json.dumps(d))
    return p


for _label, _change in (
        ("K flipped", lambda d: d.update(K_P=[-v for v in d["K_P"]])),
        ("K = 1e300", lambda d: d.update(K_P=[1e300 for _ in d["K_P"]])),
        ("K = 0", lambda d: d.update(K_P=[0.0 for _ in d["K_P"]])),
        ("P2 not positive", lambda d: d.update(P2=[[-abs(x) for x in r] for r in d["P2"]])),
        ("info a string", lambda d: d.update(info="verified")),):
    def _g(work, change=_change):
        run = twin(work, "simulate", *QUICK[:0], "--gains", str(_gains(work, change)),
                   "--duration", "0.05", "--quiet", "--no-plots", "--out", str(work / "o"))
        return classify(run, {2, 3}, no_partial(work / "o") or
                        ("outputs written" if (work / "o").exists() else ""))
    attempt(4, f"gains file: {_label}")(_g)


for _label, _args in (("--duration 1e9", ["--duration", "1e9"]),
                      ("--dt 1e-300", ["--dt", "1e-300"]),
                      ("--duration 1e308", ["--duration", "1e308"])):
    def _r(work, args=_args):
        run = twin(work, "simulate", "--gains", "paper", "--quiet", "--no-plots", *args)
        return classify(run, {2}, outside(work, set()))
    attempt(5, _label)(_r)


@attempt(5, "noise bandwidth_hz = 1e8")
def _a_bw(work):
    cfg = _toml(work, 'extends = "paper-ah"\n[simulation]\nduration = 0.3\n[disturbance]\n'
                'kind = "noise"\nstd = 0.1\nbandwidth_hz = 1e8\n')
    return classify(twin(work, "simulate", "--config", str(cfg), "--quiet"), {2})


@attempt(5, "campaign random = 1000000")
def _a_big(work):
    cfg = _toml(work, 'name = "big"\nscenario = "paper-ah"\ngains = "default-ah"\n'
                'controllers = ["dobc"]\n[parameter_errors]\nrandom = 1000000\n'
                '[disturbances.ah]\nkind = "ah"\n')
    return classify(twin(work, "campaign", "--config", str(cfg), "--out", str(work / "o"),
                         timeout=120), {2})


@attempt(5, "--config /dev/zero")
def _a_zero(work):
    return classify(twin(work, "simulate", "--config", "/dev/zero", timeout=60), {2})


@attempt(5, "--config FIFO")
def _a_fifo(work):
    os.mkfifo(work / "f.toml")
    return classify(twin(work, "simulate", "--config", str(work / "f.toml"), timeout=60), {2})


@attempt(6, "non-UTF-8 TOML")
def _a_utf(work):
    (work / "s.toml").write_bytes(b'extends = "paper-ah"\nname = "\xff\xfe"\n')
    return classify(twin(work, "simulate", "--config", str(work / "s.toml")), {2})


@attempt(6, "nesting 3000 deep")
def _a_nest(work):
    cfg = _toml(work, 'extends = "paper-ah"\n[simulation]\nx0 = ' + "[" * 3000 + "]" * 3000
                + "\n")
    return classify(twin(work, "simulate", "--config", str(cfg)), {2})


@attempt(6, "y_d = 1e308")
def _a_yd(work):
    return classify(twin(work, "simulate", *QUICK, "--y-d", "1e308"), {2})


@attempt(6, "--out is a file")
def _a_file(work):
    (work / "o").write_text("x")
    return classify(twin(work, "simulate", *QUICK, "--out", str(work / "o")), {2})


@attempt(6, "--out on a read-only filesystem")
def _a_ro(work):
    with tmpfs(work, ro=True) as disk:
        if disk is None:
            return None
        return classify(twin(work, "simulate", *QUICK, "--out", str(disk / "o")), {2})


@attempt(6, "--out on a full disk (simulate with figures)")
def _a_full(work):
    with tmpfs(work, size="64k") as disk:
        if disk is None:
            return None
        run = twin(work, "simulate", "--gains", "paper", "--duration", "0.5", "--quiet",
                   "--out", str(disk / "o"))
        return classify(run, {6}, no_partial(disk / "o") or temporaries(disk))


@attempt(6, "--rerun save on a full disk")
def _a_full_rrd(work):
    with tmpfs(work, size="64k") as disk:
        if disk is None:
            return None
        run = twin(work, "simulate", "--gains", "paper", "--duration", "0.5", "--quiet",
                   "--no-plots", "--rerun", "save", "--out", str(disk / "o"))
        return classify(run, {6}, no_partial(disk / "o") or temporaries(disk))


def _damaged_campaign(work: Path, damage: Callable[[Path], None]) -> tuple[str, str]:
    out = work / "o"
    args = ["campaign", "--config", "tiny", "--out", str(out), "--workers", "1", "--quiet",
            "--no-plots"]
    first = twin(work, *args)
    if first.code != 0:
        return classify(first, {0})
    damage(out)
    return classify(twin(work, *args), {2})


@attempt(6, "campaign.json = []")
def _a_c1(work):
    return _damaged_campaign(work, lambda o: (o / "campaign.json").write_text("[]"))


@attempt(6, "a part line {}")
def _a_c2(work):
    def dmg(o):
        p = sorted((o / "parts").glob("part-*.jsonl"))[0]
        p.write_text("{}\n" + p.read_text())
    return _damaged_campaign(work, dmg)


@attempt(6, "sessions.json an object")
def _a_c3(work):
    return _damaged_campaign(work, lambda o: (o / "sessions.json").write_text("{}"))


@attempt(9, "a tampered part row (a string metric)")
def _a_c4(work):
    def dmg(o):
        p = sorted((o / "parts").glob("part-*.jsonl"))[0]
        lines = p.read_text().splitlines()
        row = json.loads(lines[0])
        row["iae"] = "bad"
        p.write_text("\n".join([json.dumps(row), *lines[1:]]) + "\n")
    return _damaged_campaign(work, dmg)


@attempt(7, "synthesize --margin 1e20 --no-analysis --max-iter 1")
def _a_panic(work):
    return classify(twin(work, "synthesize", "--margin", "1e20", "--no-analysis", "--max-iter",
                         "1", "--quiet", "--out", str(work / "g.json")), {3})


@attempt(8, "SIGTERM of simulate while it writes")
def _a_term(work):
    out = work / "o"
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "simulate", "--gains", "paper",
                             "--duration", "1.0", "--quiet", "--out", str(out)], cwd=work,
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if any(f for d in work.glob(".o.*.staging") for f in d.iterdir()):
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    return classify(Run(proc.returncode, err, work), {143},
                    no_partial(out) or temporaries(work) or
                    ("a folder under the final name" if out.exists() else ""))


@attempt(9, "two different runs into the default folder")
def _a_mix(work):
    a = twin(work, "simulate", "--gains", "paper", "--duration", "0.05", "--quiet")
    b = twin(work, "simulate", *QUICK)
    base = work / "twin-runs" / "simulate" / "paper-ah"
    runs = [p for p in base.iterdir() if not p.is_symlink()] if base.exists() else []
    lost = "" if len(runs) == 2 else f"{len(runs)} run folders for two runs"
    lost = lost or next((m for m in map(no_partial, runs) if m), "")
    return classify(b if a.code == 0 else a, {0}, lost)


@attempt(9, "--rrd OUT/summary.json")
def _a_rrd(work):
    return classify(twin(work, "simulate", *QUICK, "--out", str(work / "o"), "--rrd",
                         str(work / "o" / "summary.json")), {2})


@attempt(9, "a second run into a folder in use")
def _a_lock(work):
    out = work / "o"
    first = subprocess.Popen([sys.executable, "-m", "twin.cli", "simulate", "--gains", "paper",
                              "--duration", "60", "--no-fast", "--quiet", "--no-plots", "--out",
                              str(out)], cwd=work, env=_env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (work / ".o.lock").exists():
        time.sleep(0.05)
    second = twin(work, "simulate", *QUICK, "--out", str(out))
    running = first.poll() is None
    first.kill()  # the attempt is the second run; the first is not needed any more
    first.wait(timeout=60)
    if not running:
        return "silent", "the first run ended before the second started (not a lock test)"
    return classify(second, {2}, "" if "locked by pid" in second.err else
                    "refused, but not for the lock")


@attempt(10, "MUJOCO_LOG.TXT in the working folder")
def _a_mjlog(work):
    run = twin(work, "simulate", *QUICK, "--engine", "mujoco", "--out", str(work / "o"))
    return classify(run, {0}, outside(work, {"o"}))


@attempt(10, "a diverging MuJoCo run on both paths")
def _a_div(work):
    d = json.loads((REPO / "twin" / "control" / "data" / "gains-ah.json").read_text())
    d["K_P"] = [-10.0 * v for v in d["K_P"]]
    (work / "g.json").write_text(json.dumps(d))
    cfg = _toml(work, 'extends = "paper-ah"\n[plant]\nvoltage_limit = 1e200\n[simulation]\n'
                'engine = "mujoco"\nduration = 0.2\ndivergence_limit = 1e300\n')
    summaries = []
    for flag in ("--fast", "--no-fast"):
        run = twin(work, "simulate", "--config", str(cfg), "--gains", str(work / "g.json"),
                   "--unverified", "--quiet", "--no-plots", flag, "--out",
                   str(work / flag.strip("-")))
        if run.code != 4:
            return classify(run, {4})
        summaries.append(json.loads((work / flag.strip("-") / "summary.json").read_text()))
    same = summaries[0]["simulated_s"] == summaries[1]["simulated_s"]
    return classify(run, {4}, "" if same else f"times {[s['simulated_s'] for s in summaries]}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="also write the results here")
    ap.add_argument("--only", help="comma-separated item numbers")
    args = ap.parse_args()
    only = {int(x) for x in args.only.split(",")} if args.only else None
    results: list[Result] = []
    for item, name, fn in ATTEMPTS:
        if only and item not in only:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            try:
                got = fn(Path(tmp))
            except Exception as e:  # the script's own failure: reported, not hidden
                got = ("traceback", f"script: {type(e).__name__}: {e}")
        if got is None:
            print(f"  skipped   item {item:2d}  {name}", flush=True)
            continue
        results.append(Result(item, name, *got))
        print(f"  {got[0]:9s} item {item:2d}  {name}: {got[1]}", flush=True)
    print("\n| item | tried | " + " | ".join(OUTCOMES) + " |")
    print("|---|---|" + "---|" * len(OUTCOMES))
    for item in sorted({r.item for r in results}):
        rs = [r for r in results if r.item == item]
        print(f"| {item} | {len(rs)} | " + " | ".join(
            str(sum(r.outcome == o for r in rs)) for o in OUTCOMES) + " |")
    print(f"| all | {len(results)} | " + " | ".join(
        str(sum(r.outcome == o for r in results)) for o in OUTCOMES) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps([r.__dict__ for r in results], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
