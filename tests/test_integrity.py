"""Gains integrity: every gains file is re-verified on load, numpy only.

A tampered copy of the shipped AH gains is refused with exit 3 and one line naming the check;
with ``--unverified`` it runs and every output that shows the label says "unverified"; the
verification claim is never copied from the file.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from importlib import resources

import pytest

from twin.cli import main
from twin.config import load_scenario
from twin.control.gains import gains_to_dict, paper_gains
from twin.control.integrity import UNVERIFIED_SUFFIX, integrity_report, load_checked_gains
from twin.errors import ConfigError, SynthesisError

#: Short runs: the checks happen before the simulation, whose length does not matter here.
RUN = ["--duration", "0.05", "--no-plots", "--quiet"]


def _shipped_ah() -> dict:
    res = resources.files("twin.control.data").joinpath("gains-ah.json")
    return json.loads(res.read_text("utf-8"))


def _unstable(d):
    d["K_P"][0] = 2000.0  # positive feedback on x1: a real eigenvalue far in the right half-plane


def _huge(d):
    d["K_P"] = [1e300] * 5


def _flipped(d):
    d["K_P"] = [-k for k in d["K_P"]]
    d["K_I"] = -d["K_I"]


def _zero(d):
    d["K_P"], d["K_I"] = [0.0] * 5, 0.0


def _p2_not_positive(d):
    d["P2"] = [[-1.0, 0.0], [0.0, 1.0]]


TAMPERED = {  # tampering -> the check that must catch it
    "unstable-K": (_unstable, "hurwitz_AK"),
    "K=1e300": (_huge, "hurwitz_AK"),  # finite entries, far from Hurwitz
    "flipped-sign": (_flipped, "hurwitz_AK"),
    "zero-K": (_zero, "hurwitz_AK"),
    "P2-not-positive": (_p2_not_positive, "P2_positive"),
}


def _write(tmp_path, name, change):
    d = _shipped_ah()
    change(d)
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps(d), encoding="utf-8")
    return p


def test_shipped_gains_pass_the_recheck_on_their_scenarios_plant():
    for case in ("ah", "itw", "wn"):
        s = load_scenario(f"paper-{case}")
        g = load_checked_gains("default", disturbance=s.disturbance.name, plant=s.plant)
        v = g.info["verification"]
        assert (v["passed"], v["checked_on_load"], v["certificate"]) == (True, True, True)
        assert g.info["claim"].startswith("(16)-verified")
        assert min(m for m in g.info["margins"].values() if m is not None) > 0.0
        assert UNVERIFIED_SUFFIX not in g.name


def test_shipped_gains_are_refused_on_a_plant_they_do_not_stabilise():
    # designed for the consistent plant; on the printed one A* + B*K has an eigenvalue in the
    # right half-plane (+0.61 for AH), so the claim would be false there
    from twin.config import PlantParams

    with pytest.raises(SynthesisError, match="hurwitz_AK") as e:
        load_checked_gains("default-ah", disturbance="ah", plant=PlantParams.for_variant("paper"))
    assert e.value.margin < 0.0
    g = load_checked_gains("default-ah", disturbance="ah", plant=PlantParams.for_variant("paper"),
                           unverified=True)
    assert g.name.endswith(UNVERIFIED_SUFFIX)


@pytest.mark.parametrize("name", list(TAMPERED))
def test_tampered_gains_are_refused_with_exit_3(tmp_path, capsys, name):
    change, check = TAMPERED[name]
    p = _write(tmp_path, name, change)
    out = tmp_path / "out"
    assert main(["simulate", "--gains", str(p), *RUN, "--out", str(out)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert check in err[0], err[0]
    assert "margin" in err[0], err[0]
    assert not out.exists()  # refused before anything was written


@pytest.mark.parametrize("name", list(TAMPERED))
def test_tampered_gains_are_refused_in_library_use(tmp_path, name):
    change, check = TAMPERED[name]
    p = _write(tmp_path, name, change)
    s = load_scenario("paper-ah")
    with pytest.raises(SynthesisError, match=check) as e:
        load_checked_gains(str(p), disturbance="ah", plant=s.plant)
    assert e.value.status == check


@pytest.mark.parametrize("name", list(TAMPERED))
def test_unverified_runs_tampered_gains_and_labels_every_output(tmp_path, capsys, name):
    change, check = TAMPERED[name]
    p = _write(tmp_path, name, change)
    out = tmp_path / "out"
    code = main(["simulate", "--gains", str(p), *RUN[:-1], "--unverified", "--out", str(out)])
    assert code in (0, 4)  # a tampered loop may diverge: exit 4 with a partial, labelled set
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["gains"].endswith(UNVERIFIED_SUFFIX)
    gains = json.loads((out / "gains.json").read_text())
    assert gains["name"].endswith(UNVERIFIED_SUFFIX)
    assert gains["info"]["claim"].startswith("unverified")
    assert check in gains["info"]["claim"]
    assert gains["info"]["verification"]["passed"] is False
    assert gains["info"]["verification"]["failed"] == check
    if code == 0:
        assert "(unverified)" in printed  # the summary table's head line carries the label


def test_the_claim_is_recomputed_not_copied(tmp_path):
    d = _shipped_ah()
    d["info"]["verification"] = {"passed": False, "note": "copied from the file"}
    d["info"]["claim"] = "whatever the file says"
    d["info"]["margins"] = {"lmi16_vertex1": 123.0}
    p = tmp_path / "relabelled.json"
    p.write_text(json.dumps(d), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["simulate", "--gains", str(p), *RUN, "--out", str(out)]) == 0
    g = json.loads((out / "gains.json").read_text())
    assert g["info"]["verification"]["passed"] is True
    assert "note" not in g["info"]["verification"]
    assert g["info"]["claim"].startswith("(16)-verified")
    assert g["info"]["margins"]["lmi16_vertex1"] != 123.0
    # and a false "passed: true" in a tampered file does not help it
    bad = copy.deepcopy(_shipped_ah())
    _unstable(bad)
    assert bad["info"]["verification"]["passed"] is True
    q = tmp_path / "claims-passed.json"
    q.write_text(json.dumps(bad), encoding="utf-8")
    assert main(["simulate", "--gains", str(q), *RUN, "--out", str(tmp_path / "o2")]) == 3


def test_a_certificate_that_does_not_satisfy_lmi16_is_refused():
    s = load_scenario("paper-ah")
    g = load_checked_gains("default-ah", disturbance="ah", plant=s.plant)
    d = gains_to_dict(g)
    d["P1"] = [[1e-3 * (i == j) for j in range(6)] for i in range(6)]  # positive, not a certificate
    from twin.control.gains import gains_from_dict

    rep = integrity_report(gains_from_dict(d), s.plant)
    assert rep["passed"] is False
    assert rep["failed"].startswith("lmi16")
    assert rep["margins"][rep["failed"]] < 0.0


def test_printed_gains_are_returned_unchanged():
    s = load_scenario("paper-ah")
    for spec in ("paper", "paper-ah"):
        g = load_checked_gains(spec, disturbance="ah", plant=s.plant)
        assert gains_to_dict(g) == gains_to_dict(paper_gains("ah"))


def test_gains_info_must_be_an_object(tmp_path, capsys):
    d = _shipped_ah()
    d["info"] = "a string"
    p = tmp_path / "info.json"
    p.write_text(json.dumps(d), encoding="utf-8")
    assert main(["simulate", "--gains", str(p), *RUN, "--out", str(tmp_path / "o")]) == 2
    assert "gains.info must be an object" in capsys.readouterr().err
    with pytest.raises(ConfigError, match=r"gains\.info"):
        load_checked_gains(str(p), disturbance="ah", plant=load_scenario("paper-ah").plant)


def test_the_recheck_on_load_does_not_import_cvxpy():
    code = ("import sys, dataclasses\n"
            "from twin.config import load_scenario\n"
            "from twin.sim.simulate import simulate\n"
            "s = load_scenario('paper-ah')\n"
            "s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, "
            "duration=0.01))\n"
            "t = simulate(s, fast=False)\n"
            "assert t.gains.info['verification']['checked_on_load']\n"
            "print('cvxpy' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       check=True, timeout=300)
    assert r.stdout.strip() == "False"
