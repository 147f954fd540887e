"""Summaries of campaign rows: median tables, success rates, the Markdown report, results files.

Source: Zhou, Lin, Yi, IEEE Access; see :mod:`twin.studies.campaign`.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.studies.campaign.spec import (
    COLUMN_NAMES,
    COLUMNS,
    PERTURBABLE,
    STATUS_DIVERGED,
    STATUS_FAILED,
    STATUS_OK,
    STATUS_REJECTED,
)
from twin.studies.campaign.store import CampaignResult

__all__ = [
    "SUMMARY_METRICS",
    "acceptance_failures",
    "render_summary",
    "success_by_error",
    "success_by_error_set",
    "summary_table",
    "write_results",
]


# ----------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------
#: Medians reported in the summary: (column, header).
SUMMARY_METRICS = (
    ("iae", "IAE [rad·s]"),
    ("tail_max_abs_error", "tail max|e| [rad]"),
    ("settling_time", "settling [s]"),
    ("overshoot", "overshoot [rad]"),
    ("max_abs_x2", "max|x2| [rad/s]"),
    ("saturated_fraction", "saturated"),
    ("control_energy", "energy [V²·s]"),
    ("sigma_est_rms_error", "σ est. RMS err. [V]"),
    ("tail_sigma_est_rms_error", "tail σ est. RMS err. [V]"),
    ("tracking_rms_error", "RMS(y - r) [rad]"),
    ("tail_max_abs_tracking_error", "tail max|y - r| [rad]"),
    ("max_abs_u_command", "peak u [V]"),
    ("max_abs_integral", "peak ∫ [rad·s]"),
    ("max_abs_error_to_reference", "max|y-r| t>2 s [rad]"),
    ("settling_ratio", "settling ratio"),
)


def _median(rows: Sequence[Mapping[str, Any]], column: str) -> float | None:
    """Median over finished runs; a settling time of None (never settled) counts as +inf."""
    values = [r.get(column) for r in rows if r["status"] == STATUS_OK]
    if column in ("settling_time", "settling_ratio"):
        values = [math.inf if v is None else v for v in values]
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def summary_table(rows: Sequence[Mapping[str, Any]], by: Sequence[str]) -> list[dict[str, Any]]:
    """Groups of ``rows`` by the columns ``by`` (first-appearance order) with counts and medians.

    Each entry: the group's values of ``by``, ``runs``, ``success`` (count), ``success_rate``,
    ``diverged``, ``rejected``, ``failed`` and the medians of :data:`SUMMARY_METRICS` over
    the group's finished runs.
    """
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(c) for c in by), []).append(r)
    table = []
    for key, group in groups.items():
        n = len(group)
        entry: dict[str, Any] = dict(zip(by, key, strict=True))
        entry.update(
            runs=n, success=sum(bool(r["success"]) for r in group),
            diverged=sum(r["status"] == STATUS_DIVERGED for r in group),
            rejected=sum(r["status"] == STATUS_REJECTED for r in group),
            failed=sum(r["status"] == STATUS_FAILED for r in group))
        entry["success_rate"] = entry["success"] / n
        for column, _ in SUMMARY_METRICS:
            entry[column] = _median(group, column)
        table.append(entry)
    return table


def success_by_error(rows: Sequence[Mapping[str, Any]], n_bins: int = 4
                     ) -> tuple[list[str], dict[str, list[tuple[int, int]]]]:
    """Success counts per controller against the parameter error max |δ|.

    Bins: the nominal plant (δ = 0), then the distinct nonzero values of max |δ| in
    increasing order split into at most ``n_bins`` groups of nearly equal size (a campaign
    has few distinct plants, so equal-width bins would mostly be empty). A bin is labelled
    by the range of max |δ| it holds.

    Returns
    -------
    labels
        Bin labels.
    counts
        ``counts[controller][bin] = (successes, runs)``.
    """
    values = sorted({r["error_max_abs"] for r in rows if r["error_max_abs"] > 0.0})
    groups = [g.tolist() for g in np.array_split(np.array(values), min(n_bins, len(values)))
              ] if values else []
    labels = ["nominal"]
    where = {0.0: 0}
    for i, g in enumerate(groups, 1):
        lo, hi = 100 * g[0], 100 * g[-1]
        labels.append(f"{lo:.3g} %" if lo == hi else f"{lo:.3g}-{hi:.3g} %")
        where.update(dict.fromkeys(g, i))
    counts: dict[str, list[list[int]]] = {}
    for r in rows:
        c = counts.setdefault(r["controller"], [[0, 0] for _ in labels])
        i = where[r["error_max_abs"]]
        c[i][0] += bool(r["success"])
        c[i][1] += 1
    return labels, {k: [(s, n) for s, n in v] for k, v in counts.items()}


def success_by_error_set(rows: Sequence[Mapping[str, Any]]
                         ) -> tuple[list[str], dict[str, list[tuple[int, int]]]]:
    """(successes, runs) per controller and parameter-error set, sets in first-seen order.

    Returns ``(sets, grid)`` with ``grid[controller][i]`` for ``sets[i]``: the view that
    traces a failure to the parameter that causes it (one-at-a-time levels).
    """
    sets = list(dict.fromkeys(r["error_set"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    grid = {c: [(sum(bool(r["success"]) for r in rows
                     if r["controller"] == c and r["error_set"] == e),
                 sum(r["controller"] == c and r["error_set"] == e for r in rows))
                for e in sets] for c in controllers}
    return sets, grid


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if math.isinf(v):
            return "never"
        return f"{v:.3g}"
    return str(v)


def _markdown(header: Sequence[str], body: Iterable[Sequence[Any]], *, keys: int = 1) -> str:
    """A markdown table; the first ``keys`` columns left-aligned, the others right-aligned."""

    def cell(v: Any) -> str:
        return _fmt(v).replace("|", "\\|")  # a bare | would end the cell

    lines = ["| " + " | ".join(cell(h) for h in header) + " |",
             "|" + "|".join("---" if i < keys else "---:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in body]
    return "\n".join(lines)


def render_summary(result: CampaignResult) -> str:
    """The campaign summary as markdown: counts, per controller × disturbance class ×
    channel, per controller, and success rate against the parameter error."""
    spec, rows = result.spec, result.rows
    status = {s: sum(r["status"] == s for r in rows)
              for s in (STATUS_OK, STATUS_DIVERGED, STATUS_REJECTED, STATUS_FAILED)}
    error_labels = list(dict.fromkeys(r["error_set"] for r in rows))
    cpu = sum(r["wall_time_s"] or 0.0 for r in rows)
    head = [
        f"# Campaign `{spec.name}`",
        "",
        *([spec.description, ""] if spec.description else []),
        f"- runs: {len(rows)} (ok {status[STATUS_OK]}, diverged {status[STATUS_DIVERGED]}, "
        f"rejected plants {status[STATUS_REJECTED]}, failed {status[STATUS_FAILED]}); "
        f"executed now {result.executed}, resumed {len(rows) - result.executed}",
        f"- controllers: {', '.join(spec.controllers)}; gains `{spec.gains.name}` "
        f"(designed for the nominal plant)",
        "- disturbances: " + ", ".join(f"{lab} ({cls})" for lab, cls, _ in spec.disturbances)
        + (f"; on channels {', '.join(spec.channels)}" if spec.channels else ""),
        *(["- references: " + ", ".join(f"{lab} ({getattr(ref, 'kind', '-')})"
                                          for lab, ref in spec.references)]
          if spec.references else []),
        f"- plants: {len(error_labels)} parameter-error "
        f"set{'' if len(error_labels) == 1 else 's'} ({', '.join(error_labels[:6])}"
        f"{', …' if len(error_labels) > 6 else ''}); perturbed: "
        + ", ".join(PERTURBABLE[p] for p in spec.errors.parameters),
        f"- engines: {', '.join(spec.engines)}; seeds: {', '.join(map(str, spec.seeds))}; "
        f"base scenario `{spec.base.name}`, {spec.base.simulation.duration:g} s runs",
        f"- success: finished, max |e| over the last 20 % <= {100 * spec.success_band:g} % "
        f"of |y_d| and max |x2| <= x_2d",
        f"- wall time: {result.wall_time:.1f} s for this call on {result.executor}"
        + (f"; {result.total_wall_time:.1f} s over all {len(result.sessions)} calls on this "
           f"folder" if len(result.sessions) > 1 else "")
        + f"; sum of the runs' own times {cpu:.1f} s",
        "",
        "Medians are over finished runs; a settling time of 'never' counts as +inf.",
        "",
    ]
    metric_headers = [h for _, h in SUMMARY_METRICS]

    def body(table, keys):
        for e in table:
            yield [*(e[k] for k in keys), e["runs"], f"{100 * e['success_rate']:.0f} %",
                   e["diverged"] + e["failed"], *(e[c] for c, _ in SUMMARY_METRICS)]

    by_class = summary_table(rows, ("controller", "disturbance_class", "disturbance_channel"))
    by_ctl = summary_table(rows, ("controller",))
    by_ref = summary_table(rows, ("controller", "reference", "reference_kind"))
    ref_section = [] if all(r.get("reference", "base") == "base" for r in rows) else [
        "## Per controller × reference",
        "",
        _markdown(["controller", "reference", "kind", "runs", "success", "diverged/failed",
                   *metric_headers],
                  body(by_ref, ("controller", "reference", "reference_kind")), keys=3),
        "",
    ]
    labels, counts = success_by_error(rows)
    err_rows = [[c, *(f"{100 * s / n:.0f} % ({n})" if n else "–" for s, n in counts[c])]
                for c in counts]
    sets, grid = success_by_error_set(rows)
    set_rows = [[c, *(f"{100 * s / n:.0f} % ({n})" if n else "–" for s, n in cells)]
                for c, cells in grid.items()]
    return "\n".join([
        *head,
        "## Per controller × disturbance class × channel",
        "",
        _markdown(["controller", "disturbance", "channel", "runs", "success",
                   "diverged/failed", *metric_headers],
                  body(by_class, ("controller", "disturbance_class", "disturbance_channel")),
                  keys=3),
        "",
        *ref_section,
        "## Per controller",
        "",
        _markdown(["controller", "runs", "success", "diverged/failed", *metric_headers],
                  body(by_ctl, ("controller",))),
        "",
        "## Success rate against the parameter error max |δ| (runs)",
        "",
        _markdown(["controller", *labels], err_rows),
        "",
        "## Success rate per parameter-error set (runs)",
        "",
        _markdown(["controller", *sets], set_rows),
        "",
    ])


def acceptance_failures(result: CampaignResult) -> list[str]:
    """Controllers whose success rate is below the campaign's ``min_success_rate``."""
    rates = {e["controller"]: e["success_rate"]
             for e in summary_table(result.rows, ("controller",))}
    return [f"{c} success rate {rates[c]:.3g} < {least:g}"
            for c, least in result.spec.min_success_rate if rates[c] < least]


def _csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMN_NAMES)
    for r in rows:
        w.writerow(["" if r.get(c) is None else repr(r[c]) if isinstance(r[c], float)
                    else str(r[c]).lower() if isinstance(r[c], bool) else r[c]
                    for c in COLUMN_NAMES])
    return buf.getvalue()


def _write_parquet(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path | None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    types = {"str": pa.string(), "int": pa.int64(), "float": pa.float64(), "bool": pa.bool_()}
    schema = pa.schema([(name, types[kind]) for name, kind, _ in COLUMNS])
    table = pa.Table.from_pylist([{c: r.get(c) for c in COLUMN_NAMES} for r in rows],
                                 schema=schema)
    pq.write_table(table, path)
    return path


def write_results(out: str | Path, result: CampaignResult) -> list[Path]:
    """Write ``results.csv``, ``results.parquet`` (when pyarrow is installed) and
    ``summary.md`` into ``out`` as one set.

    All three are rendered into temporary files first and renamed into place only when each
    is complete, so the three always describe the same rows (never a new CSV beside a stale
    summary).
    """
    import contextlib

    from twin.io.files import atomic_path

    out = Path(out)
    written: list[Path] = []
    with contextlib.ExitStack() as stack:  # renames happen at exit, after every render
        csv = stack.enter_context(atomic_path(out / "results.csv"))
        csv.write_text(_csv_text(result.rows), encoding="utf-8")
        written.append(out / "results.csv")
        pq_tmp = stack.enter_context(atomic_path(out / "results.parquet"))
        if _write_parquet(pq_tmp, result.rows) is not None:
            written.append(out / "results.parquet")
        md = stack.enter_context(atomic_path(out / "summary.md"))
        md.write_text(render_summary(result), encoding="utf-8")
        written.append(out / "summary.md")
    if out / "results.parquet" not in written:  # no pyarrow: the empty temporary was renamed
        (out / "results.parquet").unlink(missing_ok=True)
    return written
