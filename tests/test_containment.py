"""Output containment and early folder checks.

Run names become one path component of the default folder; every write stays inside the
chosen folder (resolved); ``--rrd`` may not name another output of the run; the output folder
is created and proved writable before any work; MuJoCo writes no MUJOCO_LOG.TXT.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import pytest

import twin.sim.simulate
from twin.cli import main
from twin.cli.common import default_out, write_run
from twin.config import load_scenario
from twin.errors import ConfigError
from twin.io.files import inside, path_component

QUICK = ["--gains", "paper", "--duration", "0.05", "--no-plots", "--quiet"]


def _files(root):
    return sorted(p for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("name", ["../../../x", "ABSOLUTE", "..", "a/../../b", "."])
def test_run_names_become_one_path_component(tmp_path, monkeypatch, name):
    if name == "ABSOLUTE":
        name = str(tmp_path / "abs-target")
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    cfg = work / "s.toml"
    cfg.write_text(f'extends = "paper-ah"\nname = "{name}"\n', encoding="utf-8")
    assert main(["simulate", "--config", str(cfg), *QUICK]) == 0
    root = (work / "twin-runs" / "simulate").resolve()
    written = [p for p in _files(tmp_path) if p != cfg]
    assert written, "the run wrote nothing"
    for p in written:  # every file under twin-runs/simulate/<one component>/<run id>/
        assert p.resolve().parent.parent.parent == root, p
    assert not (tmp_path / "abs-target").exists()
    assert not (tmp_path / "x").exists()


def test_path_component_keeps_plain_names_and_defuses_the_rest():
    assert path_component("paper-ah") == "paper-ah"
    for bad in ("../../../x", "/etc/passwd", "..", ".", "", "a\\..\\b", "x\x00y"):
        c = path_component(bad)
        assert c not in ("", ".", "..")
        assert "/" not in c
        assert "\\" not in c
        assert "\x00" not in c
    s = load_scenario("paper-ah")
    evil = dataclasses.replace(s, name="../../../x")
    for kind in ("simulate", "crosscheck"):
        assert len(default_out(kind, evil).parts) == 3


def test_inside_refuses_a_symlink_out_of_the_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.json"
    victim.write_text("keep", encoding="utf-8")
    (out / "summary.json").symlink_to(victim)
    with pytest.raises(ConfigError, match="must stay inside the output folder"):
        inside(out, out / "summary.json")
    assert inside(out, out / "gains.json") == out / "gains.json"


def test_write_run_refuses_a_planted_symlink(tmp_path):
    from twin.sim.simulate import simulate

    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=0.01))
    traj = simulate(s, fast=False)
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.npz"
    victim.write_text("keep", encoding="utf-8")
    (out / "trajectory.npz").symlink_to(victim)
    with pytest.raises(ConfigError, match=r"trajectory\.npz"):
        write_run(out, traj, {"ok": True}, plots=False)
    assert victim.read_text(encoding="utf-8") == "keep"


def test_rrd_may_not_name_another_output_of_the_run(tmp_path, capsys):
    out = tmp_path / "out"
    for target in (out / "summary.json", out / "gains.json", out / "states.png", out):
        code = main(["simulate", *QUICK, "--out", str(out), "--rrd", str(target)])
        assert code == 2, target
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert "--rrd must" in err[0]
    assert not (out / "summary.json").exists()


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if a simulation starts: the folder checks must come first."""
    def refuse(*args, **kwargs):
        raise AssertionError("the simulation started before the output folder was checked")

    monkeypatch.setattr(twin.sim.simulate, "simulate", refuse)


def test_a_file_as_out_fails_before_any_work(tmp_path, capsys, no_simulation):
    f = tmp_path / "a-file"
    f.write_text("x", encoding="utf-8")
    assert main(["simulate", *QUICK, "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "--out must be a folder" in err[0]
    assert main(["simulate", *QUICK, "--out", str(f / "below")]) == 2  # a file as parent
    assert "--out must be a folder twin can create" in capsys.readouterr().err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_out_fails_before_any_work(tmp_path, capsys, no_simulation):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["simulate", *QUICK, "--out", str(ro / "run")]) == 2
        assert main(["simulate", *QUICK, "--out", str(ro)]) == 2
    finally:
        ro.chmod(0o700)
    assert "must be a folder twin can create and write" in capsys.readouterr().err


def test_an_unwritable_out_fails_before_any_work_even_as_root(capsys, no_simulation):
    # /proc refuses new entries whatever the user (root included)
    assert main(["simulate", *QUICK, "--out", "/proc/twin-cannot-create-this"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "must be a folder twin can create and write" in err[0]


def test_campaign_and_synthesize_check_their_folder_first(tmp_path, capsys):
    f = tmp_path / "a-file"
    f.write_text("x", encoding="utf-8")
    assert main(["campaign", "--config", "tiny", "--out", str(f), "--quiet"]) == 2
    assert "--out must be a folder" in capsys.readouterr().err
    assert main(["synthesize", "--out", str(f / "gains.json"), "--quiet"]) == 2
    assert "must be a folder" in capsys.readouterr().err
    assert main(["synthesize", "--out", str(tmp_path), "--quiet"]) == 2
    assert "--out must name a .json file" in capsys.readouterr().err


@pytest.mark.mujoco
def test_mujoco_writes_no_log_file_into_the_working_directory(tmp_path):
    pytest.importorskip("mujoco")
    code = ("from twin.config import PlantParams\n"
            "from twin.plant.model import make_plant\n"
            "from twin.plant.engines import make_engine\n"
            "from twin.errors import PhysicsError\n"
            "e = make_engine('mujoco', make_plant(PlantParams()), 1e-4)\n"
            "try:\n"
            "    e.reset((0.0, 1e300, 0.0, -1e300, 0.0))\n"  # MuJoCo warns: huge QVEL
            "    e.step(1.0)\n"
            "    e.state()\n"  # the warning is raised when the state is read
            "except PhysicsError as err:\n"
            "    print('warned:', err)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    # MuJoCo did warn (twin's PhysicsError names it; MuJoCo's own console copy is off)
    assert r.stdout.startswith("warned:")
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
