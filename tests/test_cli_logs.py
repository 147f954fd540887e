"""``twin simulate --log-out``: every log the twin writes reads back through the loader."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import load_npz

from twin.cli import main
from twin.io.logs import read_log

QUICK = ["--gains", "paper", "--duration", "0.2", "--quiet", "--no-plots"]


def _config(tmp_path, sensors: bool):
    p = tmp_path / "s.toml"
    p.write_text('extends = "paper-ah"\n' + ("[sensors]\nenabled = true\n" if sensors else ""),
                 encoding="utf-8")
    return str(p)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_log_out_writes_the_measured_signals_and_reads_back(tmp_path, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    log_path = tmp_path / "logs" / f"run{suffix}"
    out = tmp_path / "out"
    assert main(["simulate", "--config", _config(tmp_path, True), *QUICK, "--out", str(out),
                 "--log-out", str(log_path)]) == 0
    log = read_log(log_path)
    data = load_npz(out / "trajectory.npz")
    assert log.source["signals"] == "measured"
    np.testing.assert_array_equal(log.t, data["t"])
    np.testing.assert_array_equal(log.v, data["applied"])
    np.testing.assert_array_equal(log.q, data["measured"][:, 0])
    np.testing.assert_array_equal(log.i_q, data["measured"][:, 4])
    assert not np.array_equal(log.q, data["x"][:, 0])  # negative control: not the true q
    assert log.voltage_limit == 1.0


def test_log_out_without_sensors_logs_the_true_state(tmp_path):
    log_path = tmp_path / "run.csv"
    out = tmp_path / "out"
    assert main(["simulate", *QUICK, "--out", str(out), "--log-out", str(log_path)]) == 0
    log = read_log(log_path)
    assert log.source["signals"] == "true"
    np.testing.assert_array_equal(log.q, load_npz(out / "trajectory.npz")["x"][:, 0])


@pytest.mark.parametrize(("name", "match"), [
    ("run.txt", "--log-out must end in .csv or .parquet; got '.*run.txt'"),
    ("out/summary.json", "--log-out must end in .csv or .parquet"),
    ("folder.csv", "--log-out must name a file, not a folder"),
])
def test_a_bad_log_out_is_one_line_exit_2_before_the_run(tmp_path, capsys, name, match):
    (tmp_path / "folder.csv").mkdir()
    out = tmp_path / "out"
    code = main(["simulate", *QUICK, "--out", str(out), "--log-out", str(tmp_path / name)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("twin: error: ")
    import re

    assert re.search(match, err[0])
    assert not (out / "summary.json").exists()  # refused before the run
