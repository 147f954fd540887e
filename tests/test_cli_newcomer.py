"""Small CLI items a newcomer hits: --debug anywhere, one error prefix, help lists, notes."""

from __future__ import annotations

import io

import pytest

from twin.cli import main
from twin.errors import ConfigError


def test_debug_works_after_the_subcommand_too():
    # with --debug the error propagates (a traceback) instead of the one-line message
    with pytest.raises(ConfigError, match="scenario must be one of"):
        main(["simulate", "--scenario", "nope", "--debug"])
    with pytest.raises(ConfigError, match="scenario must be one of"):
        main(["--debug", "simulate", "--scenario", "nope"])


@pytest.mark.parametrize("argv", [["simulate", "--frobnicate"], ["scenario"],
                                  ["simulate", "--rerun", "stream"]])
def test_usage_errors_carry_one_prefix(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("twin: error: ")
    assert err.count("twin: error") == 1
    assert "error: twin " not in err  # not "twin: error: twin simulate: ..."
    assert "--help)" in err


def test_campaign_help_lists_every_shipped_campaign(capsys):
    from importlib import resources

    shipped = sorted(p.name[:-5] for p in resources.files("twin.studies").joinpath(
        "campaigns").iterdir() if p.name.endswith(".toml"))
    assert "sensitivity" in shipped
    with pytest.raises(SystemExit):
        main(["campaign", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in shipped:
        assert name in text, name


def test_disturbance_exogenous_alone_is_refused(tmp_path, capsys):
    assert main(["simulate", "--disturbance", "exogenous", "--out", str(tmp_path)]) == 2
    assert "--disturbance exogenous must come with its model" in capsys.readouterr().err


def test_the_first_compiled_run_says_it_compiles(short_scenario, monkeypatch):
    from twin.io.progress import Progress
    from twin.sim import fast
    from twin.sim.simulate import simulate

    if not fast.numba_available():
        pytest.skip("numba (extra 'fast') is not installed")
    stream = io.StringIO()
    monkeypatch.setattr(fast, "jit_seconds", dict)  # as if no kernel were loaded yet
    simulate(short_scenario, progress=Progress("run", stream=stream), fast=True)
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("run: compiling the loop with numba")
    assert lines[1].startswith("run: ")  # the progress lines follow it
