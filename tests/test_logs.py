"""Log format: every loader refusal with its message, units, resampling, round trips."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.errors import ConfigError
from twin.io.logs import (
    COLUMNS,
    REQUIRED,
    Log,
    log_from_trajectory,
    read_log,
    resample_log,
    sidecar_path,
    write_log,
    write_trajectory_log,
)

DOCS = Path(__file__).resolve().parents[1] / "docs"
UNITS_LINE = "# units: t=s, v=V, q=rad, q_m=rad"
ROWS = ["0.000,0.10,1.0,1.1", "0.001,0.20,1.1,1.2", "0.002,-0.30,1.2,1.3",
        "0.003,0.40,1.3,1.4", "0.004,0.50,1.4,1.5"]


def _csv(tmp_path: Path, rows=ROWS, header="t,v,q,q_m", meta=(UNITS_LINE,),
         name="bench.csv") -> Path:
    p = tmp_path / name
    p.write_text("\n".join([*meta, header, *rows]) + "\n", encoding="utf-8")
    return p


def _replace(rows, i, cell, value):
    cells = rows[i].split(",")
    cells[cell] = value
    return [*rows[:i], ",".join(cells), *rows[i + 1:]]


def test_a_hand_written_csv_loads_in_si_units(tmp_path):
    log = read_log(_csv(tmp_path))
    assert log.columns == REQUIRED
    assert len(log) == 5
    np.testing.assert_array_equal(log.v, [0.1, 0.2, -0.3, 0.4, 0.5])
    assert log.voltage_limit is None
    assert log.i_q is None


# --------------------------------------------------------------- every refusal, by message
REFUSALS = [
    ("duplicated time", dict(rows=_replace(ROWS, 2, 0, "0.001")),
     r"bench.csv: column 't' row 3 must not repeat the time of row 2 \(duplicated time\); "
     r"got 0.001 twice \[s\]"),
    ("non-monotonic time", dict(rows=_replace(ROWS, 3, 0, "0.0015")),
     r"bench.csv: column 't' row 4 must be later than row 3 \(non-monotonic time\); "
     r"got 0.0015 after 0.002 \[s\]"),
    ("gap", dict(rows=[*ROWS, "0.010,0.1,1.5,1.6"]),
     r"bench.csv: column 't' row 6 must follow row 5 within \(1 \+ gap_tolerance\)·dt = "
     r"0.0015 s \(a gap\); got a step of 0.006 \[s\]"),
    ("NaN", dict(rows=_replace(ROWS, 1, 2, "nan")),
     r"bench.csv: column 'q' row 2 must be finite; got nan \[rad\]"),
    ("inf", dict(rows=_replace(ROWS, 4, 3, "-inf")),
     r"bench.csv: column 'q_m' row 5 must be finite; got -inf \[rad\]"),
    ("not a number", dict(rows=_replace(ROWS, 2, 1, "1,2V")),
     r"bench.csv: row 3 must have 4 fields \(one per header column\); got 5"),
    ("text cell", dict(rows=_replace(ROWS, 2, 1, "high")),
     r"bench.csv: column 'v' row 3 must be a number; got 'high'"),
    ("missing column", dict(header="t,v,q", rows=[r.rsplit(",", 1)[0] for r in ROWS],
                            meta=("# units: t=s, v=V, q=rad",)),
     r"bench.csv: column 'q_m' must be present \(required: t, v, q, q_m\); got columns t, v, q"),
    ("unknown column", dict(header="t,v,q,q_m,torque", rows=[r + ",0" for r in ROWS]),
     r"bench.csv: column 'torque' must be one of t, v, q, q_m, i_q, q_dot, q_m_dot, u, "
     r"sigma_ref \(unknown column\); got 'torque'"),
    ("repeated column", dict(header="t,v,q,q", meta=("# units: t=s, v=V, q=rad",)),
     r"bench.csv: column 'q' must appear once; got it twice"),
    ("unknown unit", dict(meta=("# units: t=s, v=V, q=furlong, q_m=rad",)),
     r"bench.csv: unit of column 'q' must be one of rad, deg \(angle; unknown unit\); "
     r"got 'furlong'"),
    ("undeclared unit", dict(meta=("# units: t=s, v=V, q=rad",)),
     r"bench.csv: unit of column 'q_m' must be declared \(a '# units:' line, the Parquet "
     r"metadata or bench.csv.json\); got none"),
    ("unit of an unknown column", dict(meta=(UNITS_LINE + ", tau=N",)),
     r"bench.csv: units must name known columns .*; got 'tau'"),
    ("voltage beyond the declared limit", dict(meta=(UNITS_LINE, "# voltage_limit: 0.45 V")),
     r"bench.csv: column 'v' row 5 must satisfy \|v\| <= 0.45 V \(voltage_limit declared in "
     r"the '# ' header lines of bench.csv\); got 0.5 \[V\]"),
    ("one row", dict(rows=ROWS[:1]), r"bench.csv: the log must have at least 2 rows; got 1"),
    ("no header", dict(header="", rows=[], meta=("# only a comment",)),
     r"bench.csv: the log must have a header row of column names; got none"),
]


@pytest.mark.parametrize(("case", "kw", "message"), REFUSALS, ids=[r[0] for r in REFUSALS])
def test_loader_refuses_with_one_line_naming_column_row_and_rule(tmp_path, case, kw, message):
    p = _csv(tmp_path, **kw)
    with pytest.raises(ConfigError, match=f"^{message}$") as info:
        read_log(p)
    assert "\n" not in str(info.value)


def test_loader_refuses_a_voltage_beyond_the_limit_it_is_given(tmp_path):
    p = _csv(tmp_path)
    read_log(p, voltage_limit=0.5)  # at the limit: accepted
    with pytest.raises(ConfigError, match=r"column 'v' row 4 must satisfy \|v\| <= 0.35 V "
                                          r"\(voltage_limit given to the loader\); got 0.4"):
        read_log(p, voltage_limit=0.35)


def test_gap_tolerance_is_the_documented_relative_step(tmp_path):
    p = _csv(tmp_path, rows=[*ROWS, "0.0064,0.1,1.5,1.6"])  # a step of 2.4 dt
    with pytest.raises(ConfigError, match="a gap"):
        read_log(p)
    assert len(read_log(p, gap_tolerance=1.5)) == 6  # 2.4 dt <= 2.5 dt: accepted


def test_declared_dt_is_the_nominal_step_of_the_gap_check(tmp_path):
    # every step is 1 ms; a declared dt of 0.5 ms makes each one a gap of 2 dt
    with pytest.raises(ConfigError, match=r"row 2 must follow row 1 within .* = 0.00075 s"):
        read_log(_csv(tmp_path, meta=(UNITS_LINE, "# dt: 0.0005 s")))


def test_sidecar_and_header_units_must_agree(tmp_path):
    p = _csv(tmp_path)
    sidecar_path(p).write_text(json.dumps({"units": {"q": "deg"}}))
    with pytest.raises(ConfigError, match=r"^unit of column 'q' must agree between the '# ' "
                                          r"header lines of bench.csv and bench.csv.json; "
                                          r"got 'rad' and 'deg'$"):
        read_log(p)


def test_sidecar_alone_can_declare_the_units(tmp_path):
    p = _csv(tmp_path, meta=())
    sidecar_path(p).write_text(json.dumps({"format": "twin-log", "version": 1, "units": {
        "t": "ms", "v": "mV", "q": "deg", "q_m": "rad"}, "voltage_limit": 1000}))
    with pytest.raises(ConfigError, match="must satisfy"):  # the limit is in V: 1000 V
        read_log(p, voltage_limit=1e-4)
    log = read_log(p)
    np.testing.assert_allclose(log.t, [0.0, 1e-6, 2e-6, 3e-6, 4e-6], rtol=1e-15)
    np.testing.assert_allclose(log.v, [1e-4, 2e-4, -3e-4, 4e-4, 5e-4], rtol=1e-15)
    np.testing.assert_allclose(log.q, np.deg2rad([1.0, 1.1, 1.2, 1.3, 1.4]), rtol=1e-15)


@pytest.mark.parametrize(("side", "message"), [
    ({"units": {}, "voltage_limt": 1.0},
     r"^bench.csv.json: keys must be among format, version, units, voltage_limit, dt, "
     r"source; got 'voltage_limt'$"),
    ({"format": "csv-log"}, r"^bench.csv.json: format must be 'twin-log'; got 'csv-log'$"),
    ({"version": 2}, r"^bench.csv.json: version must be 1; got 2$"),
    ({"voltage_limit": -1}, r"must be a positive number; got -1 \[V\]$"),
])
def test_sidecar_content_is_checked(tmp_path, side, message):
    p = _csv(tmp_path)
    sidecar_path(p).write_text(json.dumps(side))
    with pytest.raises(ConfigError, match=message):
        read_log(p)


def test_rpm_and_milliamps_are_converted(tmp_path):
    p = _csv(tmp_path, header="t,v,q,q_m,q_m_dot,i_q", rows=[r + ",60,250" for r in ROWS],
             meta=(UNITS_LINE + ", q_m_dot=rpm, i_q=mA",))
    log = read_log(p)
    np.testing.assert_allclose(log.q_m_dot, 2 * math.pi, rtol=1e-15)  # 60 rpm = 2π rad/s
    np.testing.assert_allclose(log.i_q, 0.25, rtol=1e-15)


@pytest.mark.parametrize(("name", "message"), [
    ("bench.txt", r"^log 'bench.txt' must end in .csv or .parquet; got '.txt'$"),
    ("absent.csv", r"must be an existing file; got none$"),
])
def test_loader_refuses_other_files(tmp_path, name, message):
    if name != "absent.csv":
        (tmp_path / name).write_text("t,v,q,q_m\n")
    with pytest.raises(ConfigError, match=message):
        read_log(tmp_path / name)


# --------------------------------------------------------------------------- resampling
def test_resampling_happens_only_when_asked(tmp_path):
    jitter = [0.0, 0.0011, 0.0019, 0.0031, 0.0040]
    rows = [f"{t},{v},{2.0 * t},{-t}" for t, v in zip(jitter, [0.1, 0.2, 0.3, 0.4, 0.5],
                                                     strict=True)]
    p = _csv(tmp_path, rows=rows)
    as_is = read_log(p)
    np.testing.assert_array_equal(as_is.t, jitter)  # never resampled silently
    log = read_log(p, resample=0.001)
    np.testing.assert_allclose(log.t, [0.0, 0.001, 0.002, 0.003, 0.004], rtol=0, atol=1e-15)
    # v is a held command: zero-order hold (the latest sample at or before each time)
    np.testing.assert_array_equal(log.v, [0.1, 0.1, 0.3, 0.3, 0.5])
    # q is linear in t: linear interpolation is exact up to rounding
    np.testing.assert_allclose(log.q, 2.0 * log.t, rtol=0, atol=1e-15)
    assert log.dt == 0.001
    assert log.source["resampled"]["to_dt"] == 0.001


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, 1.0])
def test_resampling_refuses_a_bad_period(tmp_path, dt):
    with pytest.raises(ConfigError, match=r"^resample must be"):
        read_log(_csv(tmp_path), resample=dt)


# --------------------------------------------------------------------------- round trips
def _log(n=200, **kw):
    rng = np.random.default_rng(2)
    t = np.arange(n) * 1e-3
    base = dict(t=t, v=np.clip(rng.normal(0, 0.6, n), -1, 1), q=np.cumsum(rng.normal(0, .1, n)),
                q_m=rng.normal(0, 1, n), i_q=rng.normal(0, 1, n) / 3.0,
                q_dot=rng.normal(0, 1, n) * 1e-17, q_m_dot=rng.normal(0, 5, n),
                u=rng.normal(0, 3, n), sigma_ref=rng.normal(0, 0.1, n), voltage_limit=1.0,
                dt=1e-3, source={"producer": "test"})
    base.update(kw)
    return Log(**base)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_write_then_read_is_exact(tmp_path, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow", reason="Parquet logs need pyarrow (twin[parquet])")
    log = _log()
    p = write_log(tmp_path / f"run{suffix}", log)
    back = read_log(p, voltage_limit=1.0)
    for c in COLUMNS:
        np.testing.assert_array_equal(getattr(back, c), getattr(log, c), err_msg=c)
    assert (back.voltage_limit, back.dt, back.source) == (1.0, 1e-3, {"producer": "test"})
    assert json.loads(sidecar_path(p).read_text()) == log.metadata()
    sidecar_path(p).unlink()  # the file alone carries its units
    assert np.array_equal(read_log(p).q, log.q)


def test_parquet_without_pyarrow_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(ConfigError, match=r"^Parquet logs must have pyarrow installed \(pip "
                                          r"install 'twin\[parquet\]'\); got no pyarrow "
                                          r"module$"):
        write_log(tmp_path / "run.parquet", _log())
    assert not (tmp_path / "run.parquet").exists()


def test_csv_logs_need_neither_pandas_nor_pyarrow(tmp_path):
    code = ("import sys; sys.modules['pandas'] = None; sys.modules['pyarrow'] = None\n"
            "import numpy as np\n"
            "from twin.io.logs import Log, read_log, write_log\n"
            "t = np.arange(5) * 1e-3\n"
            f"p = write_log({str(tmp_path / 'a.csv')!r}, Log(t=t, v=t, q=t, q_m=t))\n"
            "print(len(read_log(p)))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "5"


def test_log_value_refuses_bad_columns():
    with pytest.raises(ConfigError, match=r"^log: column 'q' must have 200 rows \(as 't'\); "
                                          r"got 3$"):
        _log(q=[1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match=r"^log: column 't' row 3 must not repeat"):
        _log(t=np.r_[0.0, 1.0, 1.0, np.arange(3, 200)])


@pytest.fixture
def short_run(short_scenario):
    from twin.sim.simulate import simulate

    sc = dataclasses.replace(short_scenario, simulation=dataclasses.replace(
        short_scenario.simulation, duration=0.2))
    return simulate(sc, fast=False)


def test_a_trajectory_written_as_a_log_reads_back_exactly(tmp_path, short_run):
    traj = short_run
    p = write_trajectory_log(tmp_path / "run.csv", traj)
    back = read_log(p, voltage_limit=traj.scenario.plant.voltage_limit)
    np.testing.assert_array_equal(back.t, traj.t)
    np.testing.assert_array_equal(back.v, traj.applied)
    np.testing.assert_array_equal(back.u, traj.u)
    np.testing.assert_array_equal(back.sigma_ref, traj.sigma)
    np.testing.assert_array_equal(np.column_stack([back.q, back.q_dot, back.q_m, back.q_m_dot,
                                                   back.i_q]), traj.x)
    assert back.source["signals"] == "true"
    assert back.dt == traj.scenario.simulation.record_period


def test_a_trajectory_with_measured_signals_logs_the_measured_ones(short_run):
    traj = short_run
    measured = np.round(traj.x, 2)  # a stand-in for the sensor model's output
    traj.extras["measured"] = measured
    log = log_from_trajectory(traj)
    assert log.source["signals"] == "measured"
    np.testing.assert_array_equal(log.q, measured[:, 0])
    np.testing.assert_array_equal(log.i_q, measured[:, 4])
    assert not np.array_equal(log.q, traj.x[:, 0])  # negative control: not the true state


def test_resample_log_keeps_a_uniform_log_unchanged():
    log = _log()
    same = resample_log(log, 1e-3)
    np.testing.assert_allclose(same.t, log.t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(same.q, log.q, rtol=0, atol=1e-12)


def test_the_documented_example_log_loads():
    log = read_log(DOCS / "examples" / "log-example.csv")
    assert set(REQUIRED) <= set(log.columns)
    assert log.voltage_limit is not None
    assert np.all(np.abs(log.v) <= log.voltage_limit)
    text = (DOCS / "log-format.md").read_text(encoding="utf-8")
    for c in COLUMNS:  # every column is documented
        assert f"`{c}`" in text
