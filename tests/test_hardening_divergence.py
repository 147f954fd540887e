"""A MuJoCo run that blows up stops at the same time with the same partial outputs on the
Python loop and on the compiled path.

The case: the shipped AH gains with K flipped and scaled (unstable), the saturation lifted
(1e200 V) so that nothing bounds the input: MuJoCo warns (BADCTRL) at t = 0.0435 s, before the
state leaves the divergence limit. The compiled path sees MuJoCo's warning only after a
segment (or after its own non-finite check) and is replayed on the Python loop for the
warning's exact time and the rows before it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import load_npz

pytest.importorskip("mujoco")
pytest.importorskip("numba")

from twin.cli import main
from twin.config import load_scenario
from twin.control.integrity import load_checked_gains
from twin.errors import PhysicsError
from twin.sim.simulate import simulate

pytestmark = pytest.mark.mujoco

#: Oracle tolerance of the two paths' recorded rows: as tests/test_fast.py (the compiled
#: path repeats the Python arithmetic; differences are rounding only).
ORACLE_RTOL = 1e-12

# the ramp, explicitly: no move can be planned under a 1e200 V limit (the problem's scales
# are meaningless); the test is about the two paths, not the reference
TOML = """extends = "paper-ah"
[plant]
voltage_limit = 1e200
[reference]
kind = "ramp"
[simulation]
engine = "mujoco"
duration = 0.2
divergence_limit = 1e300
"""


@pytest.fixture(scope="module")
def unstable_gains(tmp_path_factory):
    from importlib.resources import files

    d = json.loads((files("twin.control") / "data" / "gains-ah.json").read_text())
    d["K_P"] = [-10.0 * v for v in d["K_P"]]  # the flipped sign of the hardening attempts
    path = tmp_path_factory.mktemp("g") / "flipped.json"
    path.write_text(json.dumps(d))
    return path


def _scenario(tmp_path):
    p = tmp_path / "blowup.toml"
    p.write_text(TOML, encoding="utf-8")
    return load_scenario(str(p)), p


def test_both_paths_stop_at_the_warning_with_the_same_rows(tmp_path, unstable_gains):
    s, _ = _scenario(tmp_path)
    g = load_checked_gains(str(unstable_gains), disturbance=s.disturbance.name, plant=s.plant,
                           unverified=True)
    errors = {}
    for fast in (False, True):
        with pytest.raises(PhysicsError) as e:
            simulate(s, gains=g, fast=fast)
        errors[fast] = e.value
    py, comp = errors[False], errors[True]
    assert py.time == comp.time
    assert 0.0 < py.time < s.simulation.duration / 2  # mid-run, not at the first step
    a, b = py.trajectory.arrays(), comp.trajectory.arrays()
    assert a.keys() == b.keys()
    assert a["t"].size == b["t"].size > 10
    for k in a:
        scale = 1.0 + np.max(np.abs(a[k])) if a[k].size else 1.0
        assert np.max(np.abs(a[k] - b[k]), initial=0.0) <= ORACLE_RTOL * scale, k
    assert "replayed on the Python loop" in comp.trajectory.extras["path_reason"]


def test_the_cli_writes_the_same_partial_set_on_both_paths(tmp_path, unstable_gains, capfd):
    _, cfg = _scenario(tmp_path)
    summaries = {}
    for flag in ("--fast", "--no-fast"):
        out = tmp_path / flag.strip("-")
        code = main(["simulate", "--config", str(cfg), "--gains", str(unstable_gains),
                     "--unverified", "--no-plots", "--quiet", flag, "--out", str(out)])
        assert code == 4
        err = capfd.readouterr().err.strip().splitlines()  # fd level: MuJoCo's own prints too
        # the unstable gains' fast pole is also named by the sample-rate warning
        err = [line for line in err if not line.startswith("twin: warning:")]
        assert len(err) == 2, err  # "partial results ... written to" and the error line
        assert err[0].startswith("partial results of the diverged run written to")
        assert err[1].startswith("twin: error: MuJoCo warned BADCTRL")
        summaries[flag] = json.loads((out / "summary.json").read_text())
        assert sorted(p.name for p in out.iterdir()) == [
            ".twin-outputs.json", "gains.json", "scenario.json", "summary.json",
            "trajectory.npz"]
    fast, slow = summaries["--fast"], summaries["--no-fast"]
    assert fast["diverged"] is slow["diverged"] is True
    assert fast["error"] == slow["error"]
    assert fast["simulated_s"] == slow["simulated_s"]
    t_fast = load_npz(tmp_path / "fast" / "trajectory.npz")["t"]
    t_slow = load_npz(tmp_path / "no-fast" / "trajectory.npz")["t"]
    assert np.array_equal(t_fast, t_slow)
