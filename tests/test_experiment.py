"""``twin experiment``: an identification log from the twin, with the truth that produced it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from twin.studies.experiment import Excitation, multisine

pytestmark = pytest.mark.mujoco


def test_multisine_keeps_its_peak_holds_per_period_and_has_its_lines():
    ex = Excitation(amplitude=0.3)
    hold = 1e-4
    t = np.arange(0, 20.0, hold / 2)  # a grid finer than the hold: the value is held
    e = multisine(ex, t, hold)
    # the peak is normalised over one full period; 1e-12 covers the rounding of the scale
    assert np.abs(e).max() <= 0.3 * (1 + 1e-12)
    assert np.abs(e).max() >= 0.3 * (1 - 1e-3)  # 20 s = two periods: the peak is reached
    assert np.array_equal(e[0::2], e[1::2])  # held over each control period
    # its spectrum over whole periods (10 s) has energy only at the lines
    one = multisine(ex, np.arange(0, 10.0, hold), hold)
    spectrum = np.abs(np.fft.rfft(one))
    freqs = np.fft.rfftfreq(one.size, hold)
    lines = np.isin(np.round(freqs / 0.1), np.round(ex.frequencies() / 0.1))
    assert lines.sum() == ex.frequencies().size
    # the hold leaks a little energy to the images above 5 kHz: 1e-3 of the lines' share is
    # far above that leakage in band and far below a line
    in_band = freqs <= 50.0
    assert spectrum[in_band & ~lines].max() < 1e-3 * spectrum[lines].min()


@pytest.mark.parametrize(("field", "value", "message"), [
    ("amplitude", 0.0, r"excitation.amplitude must be a positive number; got 0.0 \[V\]"),
    ("lines", 0, "excitation.lines must be an integer >= 1; got 0"),
    ("f_max", 0.1, "excitation.f_max must be > f_min = 0.5 Hz; got 0.1"),
])
def test_bad_excitation_is_one_line(field, value, message):
    from twin.errors import ConfigError

    with pytest.raises(ConfigError, match=message):
        Excitation(**{field: value})


def test_twin_experiment_writes_a_loadable_log_and_the_truth(tmp_path):
    pytest.importorskip("mujoco")
    from twin.cli import main
    from twin.io.logs import read_log

    cfg = tmp_path / "true.toml"
    cfg.write_text('extends = "paper-ah"\n[plant]\nvariant = "consistent"\n'
                   'spring_stiffness = 1.265\nrotor_coulomb_friction = 0.01\n'
                   '[sensors]\nlink_counts = 2048\n', encoding="utf-8")
    out = tmp_path / "exp"
    assert main(["experiment", "--config", str(cfg), "--out", str(out), "--duration", "2",
                 "--log-format", "csv", "--quiet"]) == 0
    truth = json.loads((out / "truth.json").read_text())
    assert truth["plant"]["spring_stiffness"] == 1.265  # the hidden true plant
    assert truth["plant"]["rotor_coulomb_friction"] == 0.01
    assert truth["controller_plant"]["spring_stiffness"] == 1.15  # the bench's nominal one
    assert truth["sensors"]["enabled"] is True  # turned on although the table did not say
    assert truth["sensors"]["link_counts"] == 2048
    assert truth["engine"] == "mujoco"
    log = read_log(out / "experiment.csv", voltage_limit=1.0)  # every loader check passes
    assert log.source["signals"] == "measured"
    assert len(log) == 20001  # every control period of 2 s
    delta = 2 * math.pi / 2048
    np.testing.assert_allclose(log.q / delta, np.round(log.q / delta), atol=1e-9)  # counts
    assert np.abs(log.v).max() <= 1.0
    assert truth["envelope"]["ok"] is True
    assert truth["envelope"]["max_abs_x2"] <= 30.0
    # the excitation reaches the plant: v varies at the multisine's rate, not only the sweep
    assert np.std(np.diff(log.v)) > 0.01
    # the sweep: the link climbs from hanging rest behind the 0.5 rad/s ramp (1 rad after
    # 2 s); the bench's nominal controller lags on this stiffer, frictional plant (measured
    # 0.74 rad), so half the ramp is the bar, and it does not overshoot the ramp by > 0.05
    assert 0.5 < log.q[-1] < 1.05


def test_twin_experiment_fails_with_exit_5_when_it_leaves_the_velocity_envelope(tmp_path,
                                                                              capsys):
    from twin.cli import main

    cfg = tmp_path / "tight.toml"
    cfg.write_text('extends = "paper-ah"\n[reference]\nx2d = 0.2\n', encoding="utf-8")
    out = tmp_path / "exp"
    assert main(["experiment", "--config", str(cfg), "--out", str(out), "--duration", "0.5",
                 "--log-format", "csv", "--quiet"]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("twin: error: the experiment must keep |x2| <= x_2d = 0.2 rad/s")
    assert json.loads((out / "truth.json").read_text())["envelope"]["ok"] is False
