"""A failing machine (full disk, read-only filesystem) is exit 6 in one line, no partial set.

The real cases mount a small tmpfs (root with CAP_SYS_ADMIN; skipped elsewhere); the
injected cases make the trajectory's write raise ENOSPC/EROFS and run everywhere. A folder
found unwritable before the run starts stays exit 2 (tests/test_containment.py).
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main

REPO = Path(__file__).resolve().parents[1]
QUICK = ["--gains", "paper", "--duration", "0.05", "--quiet"]


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS])
def test_a_write_failing_mid_run_is_exit_6_in_one_line_and_no_set(tmp_path, monkeypatch,
                                                                   capsys, code):
    def savez(*_a, **_k):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(np, "savez_compressed", savez)  # the trajectory, after summary.json
    out = tmp_path / "out"
    assert main(["simulate", *QUICK, "--out", str(out)]) == 6
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("twin: error: the environment failed: " + os.strerror(code))
    assert list(tmp_path.iterdir()) == []  # no folder, staging, lock or temporary


def test_a_bug_raising_oserror_stays_an_internal_error(tmp_path, monkeypatch, capsys):
    def savez(*_a, **_k):
        raise FileNotFoundError(errno.ENOENT, "gone")  # not the machine: a bug

    monkeypatch.setattr(np, "savez_compressed", savez)
    assert main(["simulate", *QUICK, "--out", str(tmp_path / "out")]) == 1
    assert "internal error" in capsys.readouterr().err


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 64 KiB tmpfs at ``tmp_path / "disk"`` (unmounted afterwards)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get(
        "PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "twin.cli", *args], env=env,
                          capture_output=True, text=True, timeout=300, check=False)


def test_rerun_save_on_a_full_disk_is_exit_6_and_leaves_nothing(small_tmpfs):
    r = _cli("simulate", "--gains", "paper", "--duration", "0.5", "--quiet", "--no-plots",
             "--rerun", "save", "--out", str(small_tmpfs / "o"))
    assert r.returncode == 6, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "No space left on device" in lines[0]
    assert list(small_tmpfs.iterdir()) == []


def test_a_read_only_filesystem_is_refused_before_the_run(small_tmpfs):
    subprocess.run(["mount", "-o", "remount,ro", str(small_tmpfs)], check=True)
    r = _cli("simulate", *QUICK, "--out", str(small_tmpfs / "o"))
    assert r.returncode == 2, r.stderr
    assert "Read-only file system" in r.stderr
    assert r.stderr.count("\n") == 1
