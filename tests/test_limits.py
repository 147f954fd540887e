"""Resource caps: refused before allocating, one line, exit 2, overridable.
"""

from __future__ import annotations

import os

import pytest

import twin.sim.simulate
from twin.cli import main
from twin.config.limits import DEFAULT_LIMITS, Limits, read_config_text
from twin.errors import ConfigError

QUICK = ["--gains", "paper", "--no-plots", "--quiet"]


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.fixture
def no_simulation(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the run started although a cap was exceeded")

    monkeypatch.setattr(twin.sim.simulate, "simulate", refuse)


def test_a_run_past_the_step_cap_is_refused_before_it_starts(tmp_path, capsys, no_simulation):
    # 1e9 s at 0.1 ms: a 1e13-step grid (72.8 TiB) was allocated before
    assert main(["simulate", *QUICK, "--duration", "1e9", "--out", str(tmp_path / "o")]) == 2
    assert "--max-steps" in _one_line(capsys)


def test_the_step_cap_is_overridable(tmp_path, capsys):
    args = ["simulate", *QUICK, "--duration", "0.05", "--out", str(tmp_path / "o")]
    assert main([*args, "--max-steps", "500"]) == 2  # 0.05 s / 0.1 ms + 1 = 501 steps
    assert "at most 500 physics steps" in _one_line(capsys)
    assert main([*args, "--max-steps", "501"]) == 0


def _noise_config(tmp_path, bandwidth):
    p = tmp_path / "noise.toml"
    p.write_text(f'extends = "paper-ah"\n[disturbance]\nkind = "noise"\nstd = 0.1\n'
                 f"bandwidth_hz = {bandwidth}\n", encoding="utf-8")
    return ["simulate", "--config", str(p), "--gains", "paper-ah", "--no-plots", "--quiet",
            "--out", str(tmp_path / "o")]


def test_noise_past_the_sample_cap_is_refused(tmp_path, capsys, no_simulation):
    # 1e8 Hz on 0.3 s: 6e8 samples (4.47 GiB) before
    assert main([*_noise_config(tmp_path, 1e8), "--duration", "0.3"]) == 2
    assert "--max-noise-samples" in _one_line(capsys)


def test_the_noise_cap_is_overridable(tmp_path, capsys):
    args = [*_noise_config(tmp_path, 1e3), "--duration", "0.05"]
    # 400 warm-up + 0.05 s · 2e4 Hz + 2 = 1402 samples
    assert main([*args, "--max-noise-samples", "1401"]) == 2
    assert "at most 1401 noise samples" in _one_line(capsys)
    assert main([*args, "--max-noise-samples", "1402"]) == 0


@pytest.mark.parametrize("kind", ["dev-zero", "fifo", "folder"])
def test_config_must_be_a_regular_file(tmp_path, capsys, kind):
    if kind == "dev-zero":
        path = "/dev/zero"
    elif kind == "fifo":
        path = str(tmp_path / "c.toml")
        os.mkfifo(path)  # reading it would block for ever
    else:
        path = str(tmp_path / "c.toml")
        os.mkdir(path)
    assert main(["simulate", "--config", path, *QUICK, "--out", str(tmp_path / "o")]) == 2
    assert "must be a regular file" in _one_line(capsys)


def test_a_config_past_the_size_cap_is_refused_and_overridable(tmp_path, capsys):
    p = tmp_path / "big.toml"
    # a 2 MB x0 (the 48 MB list took 35 s to reject before)
    p.write_text('extends = "paper-ah"\n[simulation]\nx0 = [' + "0.0, " * 400_000 + "0.0]\n",
                 encoding="utf-8")
    args = ["simulate", "--config", str(p), *QUICK, "--out", str(tmp_path / "o")]
    assert main(args) == 2
    assert "--max-config-bytes" in _one_line(capsys)
    assert main([*args, "--max-config-bytes", str(p.stat().st_size)]) == 2
    assert "simulation.x0 must" in _one_line(capsys)  # read, parsed, then the field rule


def test_campaign_size_is_counted_before_expansion(tmp_path, capsys):
    p = tmp_path / "huge.toml"
    p.write_text('name = "huge"\nscenario = "paper-ah"\ngains = "paper-ah"\n'
                 'controllers = ["dobc"]\n[disturbances.ah]\nkind = "ah"\n'
                 '[parameter_errors]\nparameters = ["link_inertia"]\nrandom = 1000000\n',
                 encoding="utf-8")
    assert main(["campaign", "--config", str(p), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "--max-runs" in _one_line(capsys)
    # tiny has 2 controllers x 2 disturbances x 2 seeds = 8 runs
    assert main(["campaign", "--config", "tiny", "--out", str(tmp_path / "t"), "--quiet",
                 "--max-runs", "7"]) == 2
    assert "at most 7 runs" in _one_line(capsys)


def test_caps_must_be_positive_integers(tmp_path, capsys):
    with pytest.raises(ConfigError, match=r"limits\.steps"):
        Limits(steps=0)
    assert main(["simulate", *QUICK, "--max-steps", "-1", "--out", str(tmp_path / "o")]) == 2
    assert "limits.steps must be an integer >= 1" in _one_line(capsys)


def test_read_config_text_reads_at_most_the_cap(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text("x = 1\n", encoding="utf-8")
    assert read_config_text(p, max_bytes=6) == "x = 1\n"
    with pytest.raises(ConfigError, match="at most 5 bytes"):
        read_config_text(p, max_bytes=5)
    assert DEFAULT_LIMITS.config_bytes >= 10_000  # the shipped files must fit
