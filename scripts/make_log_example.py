"""Regenerate docs/examples/log-example.csv (+ .csv.json): the first 50 ms of paper-ah.

A twin run with the default sensor model on (4096-count encoders, 10 mA current noise, one
period of latency), written with the twin's own log writer: the measured signals, exactly what
``twin.io.logs.write_trajectory_log`` writes.

    python scripts/make_log_example.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from twin.config import load_scenario
from twin.io.logs import read_log, write_trajectory_log
from twin.plant.sensors import SensorParams
from twin.sim.simulate import simulate

OUT = Path(__file__).resolve().parents[1] / "docs" / "examples" / "log-example.csv"


def main() -> None:
    sc = load_scenario("paper-ah")
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration=0.05))
    traj = simulate(sc, fast=False, sensors=SensorParams(enabled=True))
    write_trajectory_log(OUT, traj)
    log = read_log(OUT)  # what the twin writes reads back
    print(f"wrote {OUT} ({len(log)} rows, columns {', '.join(log.columns)})")


if __name__ == "__main__":
    main()
