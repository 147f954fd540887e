"""The reproduction report: overview counts, corrections apart, evidence grades, figures."""

from __future__ import annotations

import pytest

from twin.studies import reproduce as rp


def _claim(cid, verdict, section="simulation", **kw):
    return rp.Claim(id=cid, section=section, statement="s", measured="m", verdict=verdict,
                    reason="r", **kw)


def _rep(claims):
    return rp.Reproduction(claims=claims, runs=[], quick=False)


def test_overview_counts_the_corrections_apart():
    rep = _rep([_claim("model/a", rp.NOT_REPRODUCED, "model"),
                _claim("gains/ah/b", rp.REPRODUCED, "gains"),
                _claim("synthesis/itw/c", rp.NOT_CHECKABLE, "synthesis"),
                _claim("simulation/ah/method-works-with-corrections", rp.REPRODUCED),
                _claim("simulation/wn/method-works-with-corrections", rp.NOT_REPRODUCED)])
    ov = rep.overview()
    assert ov["paper"] == {rp.REPRODUCED: 1, rp.NOT_REPRODUCED: 1, rp.NOT_CHECKABLE: 1}
    assert ov["corrections"] == {rp.REPRODUCED: 1, rp.NOT_REPRODUCED: 1, rp.NOT_CHECKABLE: 0}
    md = rp.render_markdown(rep)
    overview = md.split("## Overview", 1)[1].split("\n## ", 1)[0]
    assert "The paper's claims: 1 reproduced, 1 not reproduced, 1 not checkable" in overview
    assert "| the method with corrections" in overview
    # the overview comes before any claim; the corrections get a section of their own
    assert md.index("## Overview") < md.index("### `model/a`")
    tail = md.split("## The method with corrections", 1)[1]
    assert "simulation/ah/method-works-with-corrections" in tail
    assert "`model/a`" not in tail


def test_the_committed_headline_no_longer_counts_corrections_as_the_papers():
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    verdicts = json.loads((root / "docs" / "reproduction" / "verdicts.json").read_text())
    ov = rp.overview(verdicts["claims"])
    n_corr = sum(c["id"].endswith("method-works-with-corrections") for c in verdicts["claims"])
    assert sum(ov["corrections"].values()) == n_corr > 0
    assert sum(ov["paper"].values()) + n_corr == len(verdicts["claims"])
    assert ov["paper"][rp.REPRODUCED] == sum(
        c["verdict"] == rp.REPRODUCED for c in verdicts["claims"]) - ov["corrections"][
        rp.REPRODUCED]


@pytest.mark.parametrize(("pairs", "mode", "grade"), [
    # AH's printed observer: 0.001029 V against 0.001 V, 3 % over: weak
    ([("ah", 0.001029, 0.001)], "any", "weak"),
    ([("ah", 1.786, 0.1786)], "any", "strong"),  # ten times over
    # "all must pass", failed: weak only if every failing run is close
    ([("a", 431.0, 30.0), ("b", 31.0, 30.0)], "all", "strong"),
    ([("a", 31.0, 30.0), ("b", 10.0, 30.0)], "all", "weak"),
    # "all must pass", passed: weak if any passing run is close
    ([("a", 28.5, 30.0), ("b", 10.0, 30.0)], "all", "weak"),
    ([("a", 24.6, 30.0)], "all", "strong"),  # 18 % inside the bound
    # "one run suffices", passed: weak only if every passing run is close
    ([("a", 0.0001, 0.25), ("b", 0.24, 0.25)], "any", "strong"),
])
def test_evidence_grades_follow_the_deciding_runs(pairs, mode, grade):
    evidence, reason = rp._evidence(pairs, mode)
    assert evidence == grade
    assert reason


def test_claims_get_captioned_figures_of_their_own_runs():
    cl = _claim("simulation/ah/printed-gains-estimate", rp.NOT_REPRODUCED,
                runs=("ah-printed-paper-gravity", "ah-printed-table1-gravity"))
    figs = rp.claim_figures(cl)
    assert figs == [("ah-printed-paper-gravity", "disturbance"),
                    ("ah-printed-table1-gravity", "disturbance")]
    assert "ah-printed-paper-gravity" in rp.figure_caption(*figs[0])
    md = rp.render_markdown(_rep([cl]), {cl.id: [("figures/x.png", "cap one")]})
    block = md.split("### `simulation/ah/printed-gains-estimate`", 1)[1]
    assert "![Figure 1](figures/x.png)" in block
    assert "*Figure 1. cap one.*" in block
    assert rp.claim_figures(_claim("model/printed-matrices", rp.NOT_REPRODUCED)) == []
