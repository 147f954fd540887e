"""Outputs of ``twin replay``: figures (measured vs twin, residuals with their bands) and a Rerun
recording with the measured and the twin's signals on one timeline.

matplotlib and rerun are imported inside the functions only (heavy dependencies at the edge).
Layer: io; reads a :class:`twin.studies.replay.ReplayResult`-shaped object (duck-typed: ``t``,
``measured``, ``predicted``, ``sigma_hat``, ``v``, ``channels``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["RRD_NAME", "replay_figures", "write_replay_recording"]

#: Recording file written into the replay's folder.
RRD_NAME = "replay.rrd"
#: Index of each log channel in x = [q, q̇, q_m, q̇_m, i_q] (as twin.studies.replay.CHANNELS).
_INDEX = {"q": 0, "q_dot": 1, "q_m": 2, "q_m_dot": 3, "i_q": 4}
#: Points per plotted line at most (a 60 s log at 10 kHz has 600 001): evenly decimated.
_MAX_POINTS = 20_000


def _every(n: int) -> int:
    return max(1, n // _MAX_POINTS)


def replay_figures(result) -> dict:
    """``{"replay-signals": Figure, "replay-residuals": Figure}`` of a replay."""
    from matplotlib.figure import Figure

    names = list(result.channels)
    s = slice(None, None, _every(result.t.size))
    t = result.t[s]
    signals = Figure(figsize=(10, 1.8 * (len(names) + 2) + 1), layout="constrained")
    axes = np.atleast_1d(signals.subplots(len(names) + 2, 1, sharex=True))
    for ax, c in zip(axes, names, strict=False):
        i = _INDEX[c]
        ax.plot(t, result.measured[s, i], lw=0.8, label="measured")
        ax.plot(t, result.predicted[s, i], lw=0.8, ls="--", label="twin (open loop)")
        ax.set_ylabel(f"{c} [{result.channels[c]['unit']}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-2].plot(t, result.v[s], lw=0.8)
    axes[-2].set_ylabel("v [V]")
    axes[-1].plot(t, result.sigma_hat[s], lw=0.8, label="σ̂2 (logged i_q)")
    axes[-1].plot(t, result.sigma_hat_twin_current[s], lw=0.8, label="σ̂2 (twin's i_q)")
    axes[-1].set_ylabel("σ̂2 [V]")
    axes[-1].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    signals.suptitle("replay: measured vs twin", fontsize=9)
    residuals = Figure(figsize=(10, 1.8 * len(names) + 1), layout="constrained")
    raxes = np.atleast_1d(residuals.subplots(len(names), 1, sharex=True))
    for ax, c in zip(raxes, names, strict=True):
        i = _INDEX[c]
        band = 2.0 * result.channels[c]["noise_level"]
        ax.plot(t, result.measured[s, i] - result.predicted[s, i], lw=0.6)
        ax.axhline(band, color="k", lw=0.6, ls=":")
        ax.axhline(-band, color="k", lw=0.6, ls=":")
        ax.set_ylabel(f"r {c} [{result.channels[c]['unit']}]")
        ax.grid(True, alpha=0.3)
    raxes[-1].set_xlabel("t [s]")
    residuals.suptitle("residual measured - twin, with the band ±2σ (dotted)", fontsize=9)
    return {"replay-signals": signals, "replay-residuals": residuals}


def write_replay_recording(path: Path, result, *, recording_id: str = "twin-replay") -> Path:
    """A Rerun recording: ``/measured/<c>``, ``/twin/<c>``, ``/residual/<c>``, ``/measured/v``,
    ``/twin/sigma_hat`` on the timeline ``log_time``; written to a temporary name and renamed
    when complete (twin.io.files.atomic_path)."""
    import rerun as rr

    from twin.io.files import atomic_path

    with atomic_path(path) as tmp:
        stream = rr.RecordingStream("twin-replay", recording_id=recording_id)
        try:
            stream.save(tmp)
            index = [rr.TimeColumn("log_time", duration=result.t)]

            def send(entity: str, values: np.ndarray) -> None:
                stream.send_columns(entity, indexes=index,
                                    columns=rr.Scalars.columns(scalars=values))

            for c in result.channels:
                i = _INDEX[c]
                send(f"/measured/{c}", result.measured[:, i])
                send(f"/twin/{c}", result.predicted[:, i])
                send(f"/residual/{c}", result.measured[:, i] - result.predicted[:, i])
            send("/measured/v", result.v)
            send("/twin/sigma_hat", result.sigma_hat)
            send("/twin/sigma_hat_twin_current", result.sigma_hat_twin_current)
            stream.flush()
        finally:
            stream.disconnect()
    return path
