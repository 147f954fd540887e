"""Figures of a run, of the kinds in Sec. V (Figs. 2-16). Only this module imports matplotlib.

Each function takes a finished :class:`twin.sim.trajectory.Trajectory` and returns a
``matplotlib.figure.Figure`` built without pyplot (no global state, headless).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

__all__ = [
    "ALEPH_NOISE_FLOOR",
    "FIGURES",
    "TRACKING_BAND",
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

#: Tracking band of the verdict (:data:`twin.sim.verdict.TRACKING_BAND`; io sits below sim,
#: so the number is repeated here and a test keeps the two equal), fraction of |y_d|.
TRACKING_BAND = 0.01
#: |ℵ̂| below this is drawn as "not excited", not as data: the weights start at 0, and with
#: the printed gains (L·B* = 0, errata E12) ε̂ stays ~1e-21, round-off many orders below any
#: weight that changes σ̂2 (ℵ* entries are 0.004-8).
ALEPH_NOISE_FLOOR = 1e-12
#: |applied| >= limit·(1 - 1e-9) counts as saturated (as in twin.sim.metrics.SAT_TOL).
_SAT_TOL = 1e-9

_OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0,
            "fontsize": 8}


#: How the figures name a disturbance channel (Trajectory.channel).
_CHANNEL_NAMES = {"voltage": "voltage σ2", "link_torque": "link torque",
                  "rotor_torque": "rotor torque", "payload": "payload (F, M g l)"}


def _channel(traj) -> str:
    channel = getattr(traj, "channel", "voltage")
    return _CHANNEL_NAMES.get(channel, channel)


def _title(traj, what: str) -> str:
    """Two lines: what and which run (its reference), then how it was built."""
    s = traj.scenario
    gains = "" if traj.gains is None else f", gains {traj.gains.name}"
    reference = getattr(s.reference, "kind", "step")
    anti_windup = getattr(s.controller, "anti_windup", "none")
    return (f"{what} — {s.name}: reference {reference}, anti-windup {anti_windup}\n"
            f"plant {s.plant.variant}, disturbance {s.disturbance.name} on {_channel(traj)}, "
            f"controller {traj.controller}{gains}, observer {s.controller.observer.variant}, "
            f"engine {traj.engine}")


def _saturated(traj) -> np.ndarray:
    limit = traj.scenario.plant.voltage_limit
    return np.abs(traj.applied) >= limit * (1.0 - _SAT_TOL)


def _shade_saturation(axes, traj, *, label: bool = True) -> None:
    """Grey bands over the intervals where the applied voltage sits at the limit."""
    mask = _saturated(traj)
    if not mask.any():
        return
    # intervals [t_start, t_end) of consecutive saturated samples, as one bar collection
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.view(np.int8), [0]))))
    starts, ends = edges[::2], edges[1::2]
    t = traj.t
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    spans = [(float(t[a]), float(t[min(b, t.size - 1)] - t[a]) if b < t.size else
              float(t[-1] - t[a]) + dt) for a, b in zip(starts, ends, strict=True)]
    for k, ax in enumerate(axes):
        ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), color="0.6",
                       alpha=0.18, lw=0, label="input saturated" if (label and k == 0) else None)


def states_figure(traj) -> Figure:
    """States (cf. Figs. 2, 7, 12): q against r, q̇ against ±x_2d, the spring deflection
    q - q_m, q̇_m and i_q; saturated intervals shaded."""
    fig = Figure(figsize=(11, 9.5), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    x = traj.x
    axes[0].plot(traj.t, x[:, 0], lw=1.0, label="q = x1")
    if not np.allclose(traj.reference, traj.y_d):
        axes[0].plot(traj.t, traj.reference, lw=0.8, ls="-.", color="C2", label="r")
    axes[0].plot(traj.t, traj.y_d, lw=0.8, ls="--", color="k", label="y_d")
    axes[0].set_ylabel("q [rad]")
    axes[1].plot(traj.t, x[:, 1], lw=1.0, label="q̇ = x2")
    x2d = traj.scenario.reference.x2d
    axes[1].axhline(x2d, color="C3", ls="--", lw=0.8, label="±x_2d")
    axes[1].axhline(-x2d, color="C3", ls="--", lw=0.8)
    axes[1].set_ylabel("q̇ [rad/s]")
    axes[2].plot(traj.t, x[:, 0] - x[:, 2], lw=1.0, color="C4", label="q - q_m")
    axes[2].set_ylabel("q - q_m [rad]")
    axes[3].plot(traj.t, x[:, 3], lw=1.0, color="C1", label="q̇_m = x4")
    axes[3].set_ylabel("q̇_m [rad/s]")
    axes[4].plot(traj.t, x[:, 4], lw=1.0, color="C5", label="i_q = x5")
    axes[4].set_ylabel("i_q [A]")
    _shade_saturation(axes, traj)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(**_OUTSIDE)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(_title(traj, "States"), fontsize=9)
    return fig


def disturbance_figure(traj) -> Figure:
    """Disturbance σ2, its estimate σ̂2 and |σ2 - σ̂2| on a log scale (cf. Figs. 3, 8, 13)."""
    fig = Figure(figsize=(11, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    torque = getattr(traj, "disturbance_torque", None)
    if torque is not None:
        # an unmatched torque: σ̂2 is the observer's voltage estimate, no error to σ2 exists
        top.plot(traj.t, torque, lw=1.0, label=f"τ_d ({_channel(traj)})")
        top.set_ylabel("[N·m]")
        top.legend(loc="upper right")
        bottom.plot(traj.t, traj.sigma_hat, lw=1.0, ls="--", color="C1",
                    label="σ̂2 (the observer's voltage estimate)")
        bottom.set_ylabel("σ̂2 [V]")
        bottom.legend(loc="upper right")
    else:
        top.plot(traj.t, traj.sigma, lw=1.0, label="σ2")
        top.plot(traj.t, traj.sigma_hat, lw=1.0, ls="--", label="σ̂2")
        top.set_ylabel("[V]")
        err = np.abs(traj.sigma - traj.sigma_hat)
        bottom.plot(traj.t, np.where(err > 0, err, np.nan), lw=0.8, color="C3",
                    label="|σ2 - σ̂2|")
        if np.any(err > 0):
            bottom.set_yscale("log")
        bottom.set_ylabel("|σ2 - σ̂2| [V]")
    bottom.set_xlabel("t [s]")
    _shade_saturation((top, bottom), traj)
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(**_OUTSIDE)
    fig.suptitle(_title(traj, "Disturbance and estimate"), fontsize=9)
    return fig


def input_figure(traj) -> Figure:
    """Command u and applied sat(u + σ2) on the same axes against ±u_max (cf. Figs. 4, 9, 14).

    Saturated intervals are shaded. When u winds up far beyond the limit the axis is
    symmetric-logarithmic, linear within ±u_max, so the limit and the windup both show.
    """
    limit = traj.scenario.plant.voltage_limit
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    ax = fig.subplots()
    ax.plot(traj.t, traj.u, lw=0.8, color="C1", label="u (command)")
    ax.plot(traj.t, traj.applied, lw=1.0, color="C0", label="sat(u + σ2) (applied)")
    ax.axhline(limit, color="C3", ls="--", lw=0.8, label=f"±u_max = ±{limit:g} V")
    ax.axhline(-limit, color="C3", ls="--", lw=0.8)
    if np.nanmax(np.abs(traj.u), initial=0.0) > 5 * limit:
        from matplotlib.ticker import FuncFormatter

        ax.set_yscale("symlog", linthresh=limit)
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
        ax.set_ylabel("[V] (symmetric log: linear within ±u_max)")
    else:
        ax.set_ylabel("[V]")
    ax.set_xlabel("t [s]")
    _shade_saturation((ax,), traj)
    ax.grid(True, alpha=0.3)
    ax.legend(**_OUTSIDE)
    fig.suptitle(_title(traj, "Input and saturation"), fontsize=9)
    return fig


def output_figure(traj) -> Figure:
    """Output y = q against r and y_d, y - r, and |e| = |y - y_d| on a log scale against the
    1 % tracking band (cf. Figs. 5, 10, 15); saturated intervals shaded."""
    fig = Figure(figsize=(11, 8), layout="constrained")
    top, mid, bottom = fig.subplots(3, 1, sharex=True)
    top.plot(traj.t, traj.y, lw=1.0, label="y = q")
    ramp = bool(np.any(np.isfinite(traj.reference))
                and not np.allclose(traj.reference, traj.y_d))
    if ramp:
        kind = getattr(traj.scenario.reference, "kind", "ramp")
        top.plot(traj.t, traj.reference, lw=0.8, ls="-.", color="C2", label=f"r ({kind})")
    top.plot(traj.t, traj.y_d, lw=1.0, ls="--", color="k", label="y_d")
    top.set_ylabel("[rad]")
    mid.plot(traj.t, traj.y - traj.reference, lw=0.8, color="C4", label="y - r")
    mid.set_ylabel("y - r [rad]")
    e = np.abs(traj.error)
    bottom.plot(traj.t, np.where(e > 0, e, np.nan), lw=0.8, color="C3", label="|e| = |y - y_d|")
    band = TRACKING_BAND * abs(float(traj.y_d[0]))
    if band > 0:
        bottom.axhline(band, color="k", ls="--", lw=0.8,
                       label=f"{100 * TRACKING_BAND:g} % of |y_d| = {band:.3g} rad")
    if np.any(e > 0):
        bottom.set_yscale("log")
    bottom.set_ylabel("|e| [rad]")
    bottom.set_xlabel("t [s]")
    _shade_saturation((top, mid, bottom), traj)
    for ax in (top, mid, bottom):
        ax.grid(True, alpha=0.3, which="both" if ax is bottom else "major")
        ax.legend(**_OUTSIDE)
    fig.suptitle(_title(traj, "Output and reference"), fontsize=9)
    return fig


def weights_figure(traj) -> Figure:
    """Entries of the adaptive weight ℵ̂ of (17) (cf. Figs. 6, 11, 16).

    Weights that stay below :data:`ALEPH_NOISE_FLOOR` are not drawn as data: the panel says
    the law was not excited and gives the largest value.
    """
    fig = Figure(figsize=(11, 4), layout="constrained")
    ax = fig.subplots()
    n = traj.aleph_hat.shape[1]
    peak = float(np.max(np.abs(traj.aleph_hat))) if n and traj.aleph_hat.size else 0.0
    if n and peak >= ALEPH_NOISE_FLOOR:
        for i in range(n):
            for j in range(n):
                ax.plot(traj.t, traj.aleph_hat[:, i, j], lw=1.0, label=f"ℵ̂[{i + 1},{j + 1}]")
        ax.legend(**_OUTSIDE)
    elif n:
        ax.text(0.5, 0.5, f"ℵ̂ not excited: max |ℵ̂| = {peak:.2g}, below {ALEPH_NOISE_FLOOR:g}\n"
                "(the observer's ε̂ stays at round-off; errata E12 for the printed gains)",
                transform=ax.transAxes, ha="center", va="center")
    else:
        ax.text(0.5, 0.5, "this controller has no adaptive weight", transform=ax.transAxes,
                ha="center")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ℵ̂")
    ax.grid(True, alpha=0.3)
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
                   title: str, tolerances: Mapping[str, Sequence[float | None]] | None = None
                   ) -> Figure:
    """Overlay several runs' channels: ``series[run] = (t, Y)``, Y shaped (n, len(labels)).

    With ``tolerances`` (``{run: one tolerance per channel}``, for difference series) each
    panel shows |Y| on a log scale with each run's tolerance as a dotted line of its colour.
    """
    fig = Figure(figsize=(11, 2.0 * len(labels) + 1), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(labels), 1, sharex=True))
    shown: list[list[float]] = [[] for _ in labels]  # positive values of each log panel
    for k, (run, (t, Y)) in enumerate(series.items()):
        for i, ax in enumerate(axes):
            y = Y[:, i]
            if tolerances is not None:
                y = np.abs(y)
                y = np.where(y > 0, y, np.nan)  # exact agreement has no place on a log axis
                if np.isfinite(y).any():
                    shown[i] += [float(np.nanmin(y)), float(np.nanmax(y))]
            ls = "-" if tolerances is not None else ("-", "--", ":", "-.")[k % 4]
            ax.plot(t, y, lw=0.9, ls=ls, color=f"C{k}", label=run)
            tol = None if tolerances is None else tolerances.get(run, [None] * len(labels))[i]
            if tol is not None:
                ax.axhline(tol, color=f"C{k}", ls=":", lw=1.2,
                           label=f"tolerance {run}" if i == 0 else None)
                if tol > 0:
                    shown[i].append(float(tol))
    for ax, label, values in zip(axes, labels, shown, strict=True):
        ax.set_ylabel(f"|Δ{label}|" if tolerances is not None else label)
        if tolerances is not None:
            if values and min(values) == max(values):
                # one value only (the runs agree exactly and the tolerances are equal): a
                # decade either side, set before the log scale autoscales to singular limits
                ax.set_ylim(values[0] / 10.0, values[0] * 10.0)
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    axes[0].legend(**_OUTSIDE)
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


def campaign_box_figure(rows, *, controllers, title: str,
                        thresholds: Mapping[str, float] | None = None) -> Figure:
    """Box plots per controller of the finished runs of a campaign (one panel a metric).

    ``rows`` are result rows of :func:`twin.studies.campaign.run_campaign` (dicts); runs that
    did not finish are left out of the boxes and counted in the x labels. ``thresholds``
    (metric -> value, e.g. the success band of ``tail_max_abs_error`` and x_2d of
    ``max_abs_x2``) are drawn as dashed lines. A panel is logarithmic only when its values
    span more than two decades; its ticks are then labelled at whole decades only.
    """
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator, NullFormatter

    fig = Figure(figsize=(12, 7.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(2, 3)).ravel()
    ok = {c: [r for r in rows if r["controller"] == c and r["status"] == "ok"]
          for c in controllers}
    total = {c: sum(r["controller"] == c for r in rows) for c in controllers}
    labels = [f"{c}\n{len(ok[c])}/{total[c]} ran" for c in controllers]
    thresholds = thresholds or {}
    for ax, (column, label, log) in zip(axes, CAMPAIGN_BOX_METRICS, strict=True):
        data = [[r[column] for r in ok[c] if r[column] is not None] for c in controllers]
        positive = [v for d in data for v in d if v > 0]
        if log and positive and max(positive) > 100 * min(positive):
            floor = min(positive)
            data = [[max(v, floor) for v in d] for d in data]  # a 0 cannot sit on a log axis
            ax.set_yscale("log")
            ax.yaxis.set_major_locator(LogLocator(base=10, numticks=6))
            ax.yaxis.set_major_formatter(LogFormatterSciNotation())
            ax.yaxis.set_minor_formatter(NullFormatter())
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=labels)
        if column in thresholds:
            ax.axhline(thresholds[column], color="C3", ls="--", lw=1.0,
                       label=f"success threshold {thresholds[column]:.3g}")
            ax.legend(loc="best", fontsize=7)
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
    # cividis: perceptually uniform and readable with red-green colour blindness
    im = ax.imshow(100 * rate, cmap="cividis", vmin=0, vmax=100, aspect="auto")
    for i, c in enumerate(controllers):
        for j, (s, n) in enumerate(grid[c]):
            dark = n and s / n < 0.5  # cividis is dark blue at 0 %, light yellow at 100 %
            ax.text(j, i, f"{s}/{n}" if n else "–", ha="center", va="center", fontsize=8,
                    color="white" if dark else "black")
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
