"""Figures of a run, of the kinds in Sec. V (Figs. 2-16). Only this module imports matplotlib.

Each function takes a finished :class:`twin.sim.trajectory.Trajectory` and returns a
``matplotlib.figure.Figure`` built without pyplot (no global state, headless).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

__all__ = [
    "FIGURES",
    "bode_figure",
    "campaign_box_figure",
    "disturbance_figure",
    "figure_set",
    "input_figure",
    "output_figure",
    "overlay_figure",
    "states_figure",
    "success_grid_figure",
    "success_rate_figure",
    "weights_figure",
]

_STATE_LABELS = ("q = x1 [rad]", "q̇ = x2 [rad/s]", "q_m = x3 [rad]", "q̇_m = x4 [rad/s]",
                 "i_q = x5 [A]")


def _title(traj, what: str) -> str:
    s = traj.scenario
    return (f"{what} — {s.name}: plant {s.plant.variant}, disturbance {s.disturbance.name}, "
            f"controller {traj.controller}, engine {traj.engine}")


def states_figure(traj) -> Figure:
    """State trajectories (cf. Figs. 2, 7, 12), with the ±x_2d bound on q̇."""
    fig = Figure(figsize=(10, 9), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(traj.t, traj.x[:, i], lw=1.0)
        ax.set_ylabel(_STATE_LABELS[i])
        ax.grid(True, alpha=0.3)
    x2d = traj.scenario.reference.x2d
    axes[1].axhline(x2d, color="r", ls="--", lw=0.8, label="±x_2d")
    axes[1].axhline(-x2d, color="r", ls="--", lw=0.8)
    axes[1].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(_title(traj, "States"), fontsize=9)
    return fig


def disturbance_figure(traj) -> Figure:
    """Disturbance σ2, its estimate σ̂2 and the estimation error (cf. Figs. 3, 8, 13)."""
    fig = Figure(figsize=(10, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(traj.t, traj.sigma, lw=1.0, label="σ2")
    top.plot(traj.t, traj.sigma_hat, lw=1.0, ls="--", label="σ̂2")
    top.set_ylabel("[V]")
    top.legend(loc="upper right")
    bottom.plot(traj.t, traj.sigma - traj.sigma_hat, lw=1.0, color="C3")
    bottom.set_ylabel("σ2 - σ̂2 [V]")
    bottom.set_xlabel("t [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    fig.suptitle(_title(traj, "Disturbance and estimate"), fontsize=9)
    return fig


def input_figure(traj) -> Figure:
    """Applied (saturated) input sat(u + σ2) and the command u (cf. Figs. 4, 9, 14)."""
    limit = traj.scenario.plant.voltage_limit
    fig = Figure(figsize=(10, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(traj.t, traj.applied, lw=0.8)
    for s in (limit, -limit):
        top.axhline(s, color="r", ls="--", lw=0.8)
    top.set_ylabel("sat(u + σ2) [V]")
    bottom.plot(traj.t, traj.u, lw=0.8, color="C1")
    bottom.set_ylabel("u [V]")
    bottom.set_xlabel("t [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    fig.suptitle(_title(traj, "Saturated input"), fontsize=9)
    return fig


def output_figure(traj) -> Figure:
    """Output y = q against y_d, and the error (cf. Figs. 5, 10, 15)."""
    fig = Figure(figsize=(10, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(traj.t, traj.y, lw=1.0, label="y")
    if np.any(np.isfinite(traj.reference)) and not np.allclose(traj.reference, traj.y_d):
        top.plot(traj.t, traj.reference, lw=0.8, ls="-.", color="C2", label="r (ramp)")
    top.plot(traj.t, traj.y_d, lw=1.0, ls="--", color="k", label="y_d")
    top.set_ylabel("[rad]")
    top.legend(loc="lower right")
    bottom.plot(traj.t, traj.error, lw=1.0, color="C3")
    band = 0.01 * abs(float(traj.y_d[0]))
    if band > 0:
        bottom.axhspan(-band, band, color="g", alpha=0.15, label="±1 % of y_d")
        bottom.legend(loc="upper right")
    bottom.set_ylabel("e = y - y_d [rad]")
    bottom.set_xlabel("t [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    fig.suptitle(_title(traj, "Output and reference"), fontsize=9)
    return fig


def weights_figure(traj) -> Figure:
    """Entries of the adaptive weight ℵ̂ of (17) (cf. Figs. 6, 11, 16)."""
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax = fig.subplots()
    n = traj.aleph_hat.shape[1]
    for i in range(n):
        for j in range(n):
            ax.plot(traj.t, traj.aleph_hat[:, i, j], lw=1.0, label=f"ℵ̂[{i + 1},{j + 1}]")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ℵ̂")
    ax.grid(True, alpha=0.3)
    if n:
        ax.legend(loc="upper right", ncols=min(4, n * n))
    else:
        ax.text(0.5, 0.5, "this controller has no adaptive weight", transform=ax.transAxes,
                ha="center")
    fig.suptitle(_title(traj, "DNN weight"), fontsize=9)
    return fig


#: The standard figures of a run, by file stem.
FIGURES = {
    "states": states_figure,
    "disturbance": disturbance_figure,
    "input": input_figure,
    "output": output_figure,
    "weights": weights_figure,
}


def figure_set(traj) -> dict[str, Figure]:
    """All standard figures of ``traj`` by name (see :data:`FIGURES`)."""
    return {name: make(traj) for name, make in FIGURES.items()}


def overlay_figure(series: Mapping[str, tuple[np.ndarray, np.ndarray]], *, labels: tuple[str, ...],
                   title: str) -> Figure:
    """Overlay several runs' channels: ``series[run] = (t, Y)``, Y shaped (n, len(labels))."""
    fig = Figure(figsize=(10, 2.0 * len(labels) + 1), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(labels), 1, sharex=True))
    for k, (run, (t, Y)) in enumerate(series.items()):
        for i, ax in enumerate(axes):
            ax.plot(t, Y[:, i], lw=1.0, ls=("-", "--", ":", "-.")[k % 4], label=run)
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=9)
    return fig


#: Metrics of the campaign box plots: (row column, axis label, log scale).
CAMPAIGN_BOX_METRICS = (
    ("iae", "IAE [rad·s]", True),
    ("tail_max_abs_error", "max |e| over the last 20 % [rad]", True),
    ("max_abs_x2", "max |x2| [rad/s]", False),
    ("control_energy", "control energy [V²·s]", False),
    ("saturated_fraction", "saturated fraction", False),
    ("sigma_est_rms_error", "RMS(σ2 - σ̂2) [V]", True),
)


def campaign_box_figure(rows, *, controllers, title: str) -> Figure:
    """Box plots per controller of the finished runs of a campaign (one panel a metric).

    ``rows`` are result rows of :func:`twin.studies.campaign.run_campaign` (dicts); runs that
    did not finish are left out of the boxes and counted in the x labels.
    """
    fig = Figure(figsize=(12, 7), layout="constrained")
    axes = np.atleast_1d(fig.subplots(2, 3)).ravel()
    ok = {c: [r for r in rows if r["controller"] == c and r["status"] == "ok"]
          for c in controllers}
    total = {c: sum(r["controller"] == c for r in rows) for c in controllers}
    labels = [f"{c}\n{len(ok[c])}/{total[c]} ran" for c in controllers]
    for ax, (column, label, log) in zip(axes, CAMPAIGN_BOX_METRICS, strict=True):
        data = [[r[column] for r in ok[c] if r[column] is not None] for c in controllers]
        positive = [v for d in data for v in d if v > 0]
        if log and positive:
            floor = min(positive)
            data = [[max(v, floor) for v in d] for d in data]  # a 0 cannot sit on a log axis
            ax.set_yscale("log")
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=labels)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.tick_params(axis="x", labelsize=8)
    fig.suptitle(title, fontsize=9)
    return fig


def success_rate_figure(labels, counts, *, title: str) -> Figure:
    """Success rate per controller against parameter-error bins.

    ``labels`` and ``counts`` as returned by :func:`twin.studies.campaign.success_by_error`
    (``counts[controller][bin] = (successes, runs)``); empty bins are not drawn.
    """
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(labels))
    for k, (controller, cells) in enumerate(counts.items()):
        rate = np.array([s / n if n else np.nan for s, n in cells])
        ax.plot(x, 100 * rate, marker="os^vD"[k % 5], lw=1.2, label=controller)
    ax.set_xticks(x, labels)
    ax.set_xlabel("parameter error max |δ|")
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(-5, 105)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left")
    fig.suptitle(title, fontsize=9)
    return fig


def success_grid_figure(sets, grid, *, title: str) -> Figure:
    """Success rate per controller (rows) and parameter-error set (columns), as a heat map.

    ``sets`` and ``grid`` as returned by :func:`twin.studies.campaign.success_by_error_set`;
    each cell is annotated with successes/runs.
    """
    controllers = list(grid)
    rate = np.array([[s / n if n else np.nan for s, n in grid[c]] for c in controllers])
    fig = Figure(figsize=(max(6.0, 0.7 * len(sets) + 2), 0.5 * len(controllers) + 2),
                 layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(100 * rate, cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
    for i, c in enumerate(controllers):
        for j, (s, n) in enumerate(grid[c]):
            ax.text(j, i, f"{s}/{n}" if n else "–", ha="center", va="center", fontsize=8)
    ax.set_xticks(np.arange(len(sets)), sets, rotation=45, ha="right")
    ax.set_yticks(np.arange(len(controllers)), controllers)
    fig.colorbar(im, ax=ax, label="success rate [%]")
    fig.suptitle(title, fontsize=9)
    return fig


def bode_figure(curves: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]], *,
                title: str, nyquist: float | None = None) -> Figure:
    """Bode plot: ``curves[label] = (omega [rad/s], |G| [-], phase [deg])``, shapes (n,).

    ``nyquist`` [rad/s] marks the Nyquist frequency π/T of a sampled system.
    """
    fig = Figure(figsize=(9, 7), layout="constrained")
    ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
    for label, (w, mag, phase) in curves.items():
        ax_mag.loglog(w, mag, lw=1.0, label=label)
        ax_ph.semilogx(w, phase, lw=1.0, label=label)
    ax_mag.axhline(1.0, color="k", lw=0.6, ls=":")
    ax_ph.axhline(-180.0, color="k", lw=0.6, ls=":")
    if nyquist is not None:
        for ax in (ax_mag, ax_ph):
            ax.axvline(nyquist, color="r", lw=0.6, ls="--", label="Nyquist π/T")
    ax_mag.set_ylabel("|G(jω)| [-]")
    ax_ph.set_ylabel("phase [deg]")
    ax_ph.set_xlabel("ω [rad/s]")
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which="both", alpha=0.3)
    ax_mag.legend(loc="best", fontsize=8)
    fig.suptitle(title, fontsize=9)
    return fig
