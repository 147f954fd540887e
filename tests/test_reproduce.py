"""Reproduction audit: verdicts follow their inputs; report numbers equal direct runs."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from twin.cli import README_END, README_START, main
from twin.config import PlantParams
from twin.control.gains import paper_gains
from twin.plant.model import derived_matrices, paper_matrices
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate
from twin.studies.reproduce import (
    NOT_REPRODUCED,
    REPRODUCED,
    RunSpec,
    gain_audit,
    model_audit,
    readme_section,
    reproduce,
)


def _by_id(claims):
    return {c.id: c for c in claims}


def test_model_audit_flags_the_printed_matrices_and_accepts_derived_ones():
    printed = _by_id(model_audit())
    assert printed["model/printed-matrices"].verdict == NOT_REPRODUCED
    entries = {(m["matrix"], m["entry"]) for m in
               printed["model/printed-matrices"].data["mismatches"]}
    # errata E5's table: sign flips, H not divided by F, 150, -0.486, B = 40, C = e2
    assert {("A", "(2,1)"), ("A", "(2,2)"), ("A", "(4,1)"), ("A", "(5,4)"), ("B", "(5)"),
            ("C", "(2)")} <= entries
    assert ("A", "(4,5)") not in entries
    assert ("A", "(5,5)") not in entries
    # negative control: feeding the matrices eq. (3) derives turns the verdict around
    fixed = _by_id(model_audit(printed=derived_matrices(PlantParams.table1())))
    assert fixed["model/printed-matrices"].verdict == REPRODUCED
    assert fixed["model/printed-is-mechanical"].verdict == REPRODUCED
    consistent = _by_id(model_audit(table1=PlantParams.consistent()))
    assert consistent["model/table1-inertia"].verdict == REPRODUCED
    assert consistent["model/table1-holdable"].verdict == REPRODUCED


def test_changing_a_printed_gain_changes_its_verdict():
    blind = _by_id(gain_audit("ah"))
    assert blind["gains/ah/observer-sees-disturbance"].verdict == NOT_REPRODUCED
    g = paper_gains("ah")
    L = [list(r) for r in g.L]
    L[0][4] = 1e-3  # give the observer a view of the input channel
    seeing = _by_id(gain_audit("ah", dataclasses.replace(g, L=L)))
    assert seeing["gains/ah/observer-sees-disturbance"].verdict == REPRODUCED
    # and a stabilising K turns the stability verdict: WN's printed K is stable on the
    # printed matrices, AH's is not
    assert blind["gains/ah/closed-loop-stable"].verdict == NOT_REPRODUCED
    wn_k = paper_gains("wn")
    swapped = dataclasses.replace(g, K_P=wn_k.K_P, K_I=wn_k.K_I)
    assert _by_id(gain_audit("ah", swapped))["gains/ah/closed-loop-stable"].verdict == REPRODUCED


def test_report_numbers_equal_a_direct_simulation():
    rep = reproduce(quick=True, engines=(), cases=("itw",))
    claim = _by_id(rep.claims)["simulation/itw/printed-gains-track"]
    spec = RunSpec(key="itw-printed-table1-gravity", case="itw", plant="table1", gravity=True,
                   gains="paper-itw", engine="reference", duration=5.0, printed_form=True)
    direct = summarize(simulate(spec.scenario()))
    reported = claim.data[spec.key]
    for key in ("tail_max_abs_error", "max_abs_x2", "saturated_fraction", "iae"):
        assert reported[key] == pytest.approx(direct[key], rel=1e-12)


@pytest.mark.slow  # 15-40 s: keeps the default suite near 5 min; CI runs it (pytest -m slow)
def test_cli_writes_report_verdicts_and_readme_section(tmp_path):
    readme = tmp_path / "README.md"
    stale = f"# x\n\n{README_START}\nSTALE-SECTION\n{README_END}\n\ntail\n"
    readme.write_text(stale, encoding="utf-8")
    out = tmp_path / "rep"
    assert main(["reproduce", "--quick", "--engines", "", "--no-plots", "--quiet",
                 "--out", str(out), "--readme", str(readme)]) == 0
    verdicts = json.loads((out / "verdicts.json").read_text())
    assert verdicts["quick"] is True
    assert sum(verdicts["counts"].values()) == len(verdicts["claims"])
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    for c in verdicts["claims"]:
        assert f"`{c['id']}`" in md
        assert c["id"] in html
    text = readme.read_text()
    assert "STALE-SECTION" not in text
    assert text.endswith("tail\n")
    assert readme_section(verdicts) in text


@pytest.mark.slow  # 15-40 s: keeps the default suite near 5 min; CI runs it (pytest -m slow)
def test_readme_markers_are_required(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("no markers\n", encoding="utf-8")
    assert main(["reproduce", "--quick", "--engines", "", "--no-plots", "--quiet",
                 "--out", str(tmp_path / "r"), "--readme", str(readme)]) == 2
    assert "must contain the markers" in capsys.readouterr().err


def test_printed_runs_use_the_printed_controller_form():
    s = RunSpec(key="k", case="ah", plant="paper", gravity=True, gains="paper-ah",
                engine="reference", duration=1.0, printed_form=True).scenario()
    assert s.reference.ramp_rate == 0.0
    assert s.controller.observer.variant == "printed"
    np.testing.assert_array_equal(s.plant.variant, "paper")
    assert paper_matrices()[0][1, 0] == 50.0


ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def test_readme_section_is_generated_from_the_committed_verdicts():
    verdicts = json.loads((ROOT / "docs" / "reproduction" / "verdicts.json").read_text())
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split(README_START, 1)[1].split(README_END, 1)[0]
    assert section == "\n" + readme_section(verdicts)
    assert verdicts["quick"] is False  # the README reports the full run


@pytest.mark.slow
def test_quick_verdicts_agree_with_the_committed_full_report():
    full = json.loads((ROOT / "docs" / "reproduction" / "verdicts.json").read_text())
    quick = reproduce(quick=True).verdicts()
    assert {c["id"]: c["verdict"] for c in quick["claims"]} == {
        c["id"]: c["verdict"] for c in full["claims"]}


def test_unknown_engine_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["reproduce", "--quick", "--engines", "warp", "--no-plots", "--quiet",
                 "--out", str(tmp_path)]) == 2
    assert "--engines must be a comma-separated subset" in capsys.readouterr().err
