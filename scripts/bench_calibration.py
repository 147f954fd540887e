"""Wall time of ``twin calibrate`` against the log length and the number of logs.

Logs: the consistent plant with every parameter perturbed by a seeded factor in [0.8, 1.2],
driven open loop by the documented identification voltage
(:func:`twin.studies.calibration.excitation.identification_voltage`) at 10 kHz on the reference
engine, measured with 4096-count encoders, 10 mA current noise and one sample of latency. The
fit starts from the nominal plant with the eight physical parameters free. Prints a markdown
table (log seconds, logs, samples, iterations, wall and CPU time, worst relative error) and
writes it to the file given as the first argument, if any. The CPU time is this process's
(the fit is single-threaded), the better measure on a shared machine.

    python scripts/bench_calibration.py [OUT.md] [--lengths 5,10,20] [--logs 1,2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from twin.config import PlantParams
from twin.io import write_text
from twin.plant.sensors import SensorParams
from twin.studies.calibration import calibrate, log_data
from twin.studies.calibration.excitation import identification_voltage, simulate_log
from twin.studies.calibration.parameters import PHYSICAL, from_plant, to_plant
from twin.studies.calibration.predictor import predict_batch

DT = 1e-4


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", nargs="?")
    ap.add_argument("--lengths", default="5,10,20")
    ap.add_argument("--logs", default="1,2")
    args = ap.parse_args()
    lengths = [float(x) for x in args.lengths.split(",")]
    counts = [int(x) for x in args.logs.split(",")]
    nominal = PlantParams()
    m = from_plant(nominal)
    f = np.random.default_rng(11).uniform(0.8, 1.2, len(PHYSICAL))
    tm = m._replace(**{n: getattr(m, n) * fi for n, fi in zip(PHYSICAL, f, strict=True)})
    truth = to_plant(tm, nominal)
    sensors = SensorParams(enabled=True)
    logs = {}
    for seed in range(1, max(counts) + 1):
        v = identification_voltage(max(lengths), DT, seed=seed)
        full = simulate_log(truth, v, DT, sensors=sensors, seed=seed)
        logs[seed] = log_data(full, f"log{seed}")
    # compile (or load) the predictor outside the timings
    d = logs[1]
    predict_batch([m], pole_pairs=nominal.pole_pairs, dt=DT, v=d.v[:100], x0=d.x0)
    rows = ["| log [s] | logs | samples | iterations | wall [s] | CPU [s] | worst error [%] |",
            "|---:|---:|---:|---:|---:|---:|---:|"]
    for n_logs in counts:
        for length in lengths:
            data = [logs[s].head(round(length / DT)) for s in range(1, n_logs + 1)]
            t0, c0 = time.perf_counter(), time.process_time()
            res = calibrate(data, nominal)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            worst = max(abs(res.values[n] / getattr(tm, n) - 1) for n in res.free)
            rows.append(f"| {length:g} | {n_logs} | {sum(d.v.size for d in data)} | "
                        f"{res.iterations} | {wall:.1f} | {cpu:.1f} | {100 * worst:.3f} |")
            print(rows[-1], flush=True)
    text = "\n".join(rows) + "\n"
    print(text)
    if args.out:
        write_text(args.out, text)


if __name__ == "__main__":
    main()
