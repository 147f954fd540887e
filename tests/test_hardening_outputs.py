"""Output folders: one folder per run, committed as a set, one run at a time (twin.io.outputs).

A folder under its final name is always one run's complete set (its files are exactly the
list in ``.twin-outputs.json``); two runs never share one; a second run into a folder in use
is refused naming the holder; a killed or interrupted run leaves nothing under the final
name and no temporary behind.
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

from twin.cli import main
from twin.io.outputs import LATEST, MANIFEST, folder_lock, staged_folder

REPO = Path(__file__).resolve().parents[1]
QUICK = ["--gains", "paper", "--duration", "0.05", "--quiet"]


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def _is_one_set(folder: Path) -> bool:
    listed = json.loads((folder / MANIFEST).read_text())["files"]
    return sorted([*listed, MANIFEST]) == _files(folder)


def _leftovers(parent: Path) -> list[str]:
    """Staging folders, replaced folders, lock files and temporaries under ``parent``."""
    return sorted(str(p.relative_to(parent)) for p in parent.rglob(".*")
                  if p.name != MANIFEST)


def test_two_different_runs_into_the_default_folder_do_not_mix(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *QUICK]) == 0  # with figures
    assert main(["simulate", *QUICK, "--no-plots", "--duration", "0.04"]) == 0
    base = tmp_path / "twin-runs" / "simulate" / "paper-ah"
    runs = sorted(p for p in base.iterdir() if not p.is_symlink())
    assert len(runs) == 2  # one folder per run
    first, second = (json.loads((r / "summary.json").read_text()) for r in runs)
    assert (first["duration_s"], second["duration_s"]) == (0.05, 0.04)
    assert any(f.endswith(".png") for f in _files(runs[0]))
    assert not any(f.endswith(".png") for f in _files(runs[1]))  # no figure of run 1
    assert all(_is_one_set(r) for r in runs)
    assert (base / LATEST).resolve() == runs[1].resolve()
    assert _leftovers(tmp_path) == []


def test_an_explicit_out_is_refused_when_it_holds_a_run_and_replaced_with_force(
        tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", *QUICK, "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["simulate", *QUICK, "--no-plots", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "must be a new or empty folder" in err[0]
    assert "--force" in err[0]
    assert any(f.endswith(".png") for f in _files(out))  # the refused run changed nothing
    assert main(["simulate", *QUICK, "--no-plots", "--out", str(out), "--force"]) == 0
    assert not any(f.endswith(".png") for f in _files(out))  # replaced as a whole
    assert _is_one_set(out)
    assert _leftovers(tmp_path) == []


def test_force_refuses_a_folder_with_files_twin_did_not_write(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["simulate", *QUICK, "--out", str(out), "--force"]) == 2
    assert "'notes.txt', which twin did not write" in capsys.readouterr().err
    assert _files(out) == ["notes.txt"]


def test_a_second_run_into_a_folder_in_use_is_refused_naming_the_holder(tmp_path, capsys):
    out = tmp_path / "out"
    with folder_lock(out):  # what a running `twin simulate --out out` holds
        assert main(["simulate", *QUICK, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert f"locked by pid {os.getpid()}" in err[0]
    assert not out.exists()
    # the lock is gone with its holder: the same run now goes through
    assert main(["simulate", *QUICK, "--no-plots", "--out", str(out)]) == 0


def test_a_second_campaign_on_one_out_is_refused(tmp_path, capsys):
    out = tmp_path / "camp"
    out.mkdir()
    with folder_lock(out):
        assert main(["campaign", "--config", "tiny", "--out", str(out), "--workers", "1",
                     "--quiet", "--no-plots"]) == 2
    assert "must not be in use by another run" in capsys.readouterr().err
    assert not (out / "parts").exists()  # it executed nothing


def test_a_failed_write_leaves_no_folder_and_no_staging(tmp_path):
    out = tmp_path / "out"
    def interrupted_run() -> None:
        with staged_folder(out) as folder:
            (folder.path / "summary.json").write_text("{}")
            raise KeyboardInterrupt  # Ctrl-C between two files of the set

    with pytest.raises(KeyboardInterrupt):
        interrupted_run()
    assert not out.exists()
    assert _leftovers(tmp_path) == []


def test_sigterm_of_simulate_leaves_no_partial_set_and_no_temporary(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get(
        "PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "simulate", "--gains", "paper",
                             "--duration", "1.0", "--quiet", "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120.0  # imports and a 1 s run on a shared machine
    staged = []
    while time.monotonic() < deadline and proc.poll() is None and not staged:
        staged = [f for d in tmp_path.glob(".out.*.staging") for f in d.iterdir()]
        time.sleep(0.005)
    assert staged, f"the run never started writing (rc {proc.poll()})"
    proc.send_signal(signal.SIGTERM)  # while the set is being written (figures take ~1 s)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no staging, .part or lock file


def test_tampered_part_rows_are_refused_or_rebuilt_never_stale(tmp_path, capsys):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "camp"
    args = ["campaign", "--config", "tiny", "--out", str(out), "--workers", "1", "--quiet",
            "--no-plots"]
    assert main(args) == 0
    part = sorted((out / "parts").glob("part-*.jsonl"))[0]
    lines = part.read_text().splitlines()
    row = json.loads(lines[0])
    before = {n: (out / n).read_bytes() for n in ("results.csv", "results.parquet",
                                                  "summary.md")}
    part.write_text("\n".join([json.dumps({**row, "iae": "bad"}), *lines[1:]]) + "\n")
    capsys.readouterr()
    assert main(args) == 2  # a wrong type: refused with one line before anything is written
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "column 'iae' must be a float or null" in err[0]
    assert before == {n: (out / n).read_bytes() for n in before}
    part.write_text("\n".join([json.dumps({**row, "iae": 123.0}), *lines[1:]]) + "\n")
    assert main(args) == 0  # a valid value: every result file rebuilt from the parts
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["iae"] for r in table if r["run_id"] == row["run_id"]] == [123.0]
    csv_line = [line for line in (out / "results.csv").read_text().splitlines()
                if line.startswith(row["run_id"] + ",")]
    assert len(csv_line) == 1
    assert ",123.0," in csv_line[0]
    assert (out / "summary.md").read_bytes() != before["summary.md"]


def test_a_log_and_its_side_car_are_written_as_one_set(tmp_path, monkeypatch):
    import numpy as np

    from twin.io import logs

    t = np.arange(50) * 1e-3
    path = tmp_path / "run.csv"
    logs.write_log(path, logs.Log(t=t, v=0 * t, q=t, q_m=t, source={"n": 1}))
    before = (path.read_bytes(), logs.sidecar_path(path).read_bytes())

    real = Path.write_text

    def write_text(self, *a, **kw):
        if self.name.startswith(".run.csv.json."):  # the side-car's temporary: a full disk
            raise OSError(28, "No space left on device")
        return real(self, *a, **kw)

    monkeypatch.setattr(Path, "write_text", write_text)
    with pytest.raises(OSError, match="No space"):
        logs.write_log(path, logs.Log(t=t, v=0 * t, q=2 * t, q_m=t, source={"n": 2}))
    # neither file changed: not a new log beside the old side-car
    assert (path.read_bytes(), logs.sidecar_path(path).read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.csv.json"]


def test_the_commands_added_later_commit_their_folder_as_a_set(tmp_path, capsys):
    # linearize (like experiment, replay and calibrate) stages its folder: a second run into
    # the same --out is refused without --force and replaces the first as a whole with it
    pytest.importorskip("control")
    out = tmp_path / "lin"
    assert main(["linearize", "--out", str(out), "--no-plots", "--quiet"]) == 0
    assert (out / ".twin-outputs.json").is_file()
    assert (out / "linear.json").is_file()
    capsys.readouterr()
    assert main(["linearize", "--out", str(out), "--no-plots", "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["linearize", "--out", str(out), "--no-plots", "--quiet", "--force"]) == 0
    assert not list(tmp_path.glob(".lin.*"))  # no staging folder left beside it
