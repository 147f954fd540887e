"""What a calibration writes: ``calibration.json``, ``plant.toml`` and a markdown report.

Pure functions from a :class:`.fit.CalibrationResult` (and a :class:`.validation.Validation`) to
a JSON-ready dict and to texts; :mod:`twin.cli.calibrate` writes them atomically.

``plant.toml`` is a scenario file: ``extends = "paper-ah"`` plus a complete ``[plant]`` table,
so ``twin simulate --config plant.toml`` runs the calibrated plant in the default scenario and
``twin synthesize --config plant.toml`` designs gains for it. Parameters that were not
identified keep their fitted value (the fit needs one) and are marked in a comment.
Layer: studies (6).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

from twin.config import PlantParams
from twin.studies.calibration.fit import CHANNELS, CalibrationResult
from twin.studies.calibration.parameters import FRICTION, PHYSICAL
from twin.studies.calibration.predictor import FRICTION_SMOOTHING
from twin.studies.calibration.validation import Validation

__all__ = ["FORMAT", "calibration_record", "plant_toml", "report_markdown"]

FORMAT = "twin-calibration"
_UNITS = {**{k: v[0] for k, v in PHYSICAL.items()}, **{k: v[0] for k, v in FRICTION.items()}}


def calibration_record(result: CalibrationResult, validation: Validation | None = None,
                       *, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The content of ``calibration.json``."""
    params = {}
    for n in result.free:
        v, se = result.values[n], result.std_errors[n]
        params[n] = {"value": v, "std_error": se,
                     "relative_std_error": se / abs(v) if v else None,
                     "unit": _UNITS[n], "start": float(getattr(result.start, n)),
                     "initial": float(getattr(result.initial, n)),
                     "identified": result.identified[n], "reason": result.reasons[n] or None}
    rec: dict[str, Any] = {
        "format": FORMAT, "version": 1,
        "logs": list(result.logs),
        "latency_samples": dict(result.latency),
        "free": list(result.free),
        "fixed": {n: float(getattr(result.start, n)) for n in result.fixed
                  if n in PHYSICAL or n in FRICTION},
        "parameters": params,
        "identified": [n for n in result.free if result.identified[n]],
        "not_identified": [n for n in result.free if not result.identified[n]],
        "unidentified_combinations": list(result.combinations),
        "correlation": {"names": list(result.free), "matrix": result.correlation.tolist()},
        "singular_values": result.singular_values.tolist(),
        "condition": result.condition,
        "offsets": {c: {"value": v, "std_error": result.offset_errors[c],
                        "unit": "A" if c == "i_q" else "rad"}
                    for c, v in result.offsets.items()},
        "channel_sigma": dict(result.sigma),
        "cost": result.cost,
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "stages": list(result.stages),
        "fit_nrmse": result.nrmse,
        "friction_smoothing_rad_s": FRICTION_SMOOTHING,
        "plant": dataclasses.asdict(result.plant),
        "notes": list(result.notes),
        "wall_time_s": result.wall_time,
    }
    if validation is not None:
        rec["validation"] = {"nrmse": validation.nrmse, "fit_percent": validation.fit_percent,
                             "flagged": validation.flagged, "reasons": list(validation.reasons)}
    if extra:
        rec.update(extra)
    return rec


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        return repr(v)
    return str(v)


#: PlantParams field -> calibration parameter (for the "not identified" comments).
_FIELD_OF = {"spring_stiffness": "K", "link_inertia": "F", "link_friction": "H",
             "rotor_inertia": "J", "resistance": "R_s", "inductance": "L_s",
             "flux_linkage": "psi", "link_mass": "mgl", "link_com": "mgl"}


def plant_toml(result: CalibrationResult, *, base: str = "paper-ah") -> str:
    """``plant.toml`` (module docstring)."""
    lines = [f"# Calibrated plant ({FORMAT}), from {', '.join(result.logs)}.",
             f"# Free: {', '.join(result.free)}; every field below is given.",
             "# Only M g l is seen, not M and l: the link is the uniform rod of inertia F",
             "# with that gravity torque (l = 3 F g / (4 M g l)).",
             f'extends = "{base}"', "", "[plant]"]
    p: PlantParams = result.plant
    for f in dataclasses.fields(PlantParams):
        value = getattr(p, f.name)
        note = ""
        name = _FIELD_OF.get(f.name)
        if name in result.free and not result.identified[name]:
            note = f"  # {name} NOT identified: {result.reasons[name]}"
        elif name in result.free:
            note = f"  # {name} fitted"
        lines.append(f"{f.name} = {_toml(value)}{note}")
    fr = [n for n in result.free if n in FRICTION]
    if fr:
        keys = {"Fc_link": "link_coulomb_friction", "Fc_rotor": "rotor_coulomb_friction"}
        lines.append("# Coulomb friction fitted (smoothed tanh model), left out of the table "
                     "because the reference engine refuses it; for the MuJoCo engine:")
        lines += [f"# {keys[n]} = {result.values[n]!r}" for n in fr]
    return "\n".join(lines) + "\n"


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def report_markdown(result: CalibrationResult, validation: Validation | None,
                    figures: Sequence[str], *, truth: Mapping[str, float] | None = None) -> str:
    """The markdown report: parameters, identifiability, fit, validation, figures."""
    L = [f"# Calibration of the plant from {', '.join(result.logs)}", "",
         f"Output-error fit of {', '.join(result.free)} on the channels "
         f"{', '.join(result.sigma)}; {result.iterations} iterations, {result.evaluations} "
         f"evaluations, {result.wall_time:.1f} s; cost {result.cost:.6g}. Latency "
         + ", ".join(f"{k}: {v} samples" for k, v in result.latency.items()) + ".", "",
         "## Parameters", "",
         "| parameter | unit | start | initial (equation error) | fitted | std error | "
         "rel. | identified |" + (" truth |" if truth else ""),
         "|---|---|---|---|---|---|---|---|" + ("---|" if truth else "")]
    for n in result.free:
        v, se = result.values[n], result.std_errors[n]
        rel = f"{100 * se / abs(v):.3g} %" if v else "-"
        ident = "yes" if result.identified[n] else f"**no**: {result.reasons[n]}"
        row = (f"| {n} | {_UNITS[n]} | {_fmt(getattr(result.start, n))} | "
               f"{_fmt(getattr(result.initial, n))} | {_fmt(v)} | {_fmt(se)} | {rel} | {ident} |")
        if truth:
            row += f" {_fmt(truth[n])} |" if n in truth else " - |"
        L.append(row)
    L += ["", f"Fixed: {', '.join(result.fixed) or 'none'}. Offsets: "
          + ", ".join(f"{c} {_fmt(v)} ± {_fmt(result.offset_errors[c])}"
                      for c, v in result.offsets.items()) + ".", "",
          "## Identifiability", "",
          f"Condition of the scaled Jacobian (offsets projected out): {result.condition:.4g}; "
          "singular values " + ", ".join(f"{s:.4g}" for s in result.singular_values) + ".", ""]
    if result.combinations:
        L.append("Unidentified combinations (the data cannot move these):")
        L += [f"- {c}" for c in result.combinations]
    else:
        L.append("Every free parameter is identified by these logs.")
    L += ["", "Correlations above 0.9 in magnitude:", ""]
    high = [(result.free[i], result.free[j], result.correlation[i, j])
            for i in range(len(result.free)) for j in range(i + 1, len(result.free))
            if abs(result.correlation[i, j]) > 0.9]
    L += [f"- {a}-{b}: {c:+.3f}" for a, b, c in high] or ["- none"]
    L += ["", "## Fit on the fitted logs (NRMSE, fit %)", "", "| log | " +
          " | ".join(CHANNELS) + " |", "|---|" + "---|" * len(CHANNELS)]
    for log, ch in result.nrmse.items():
        L.append(f"| {log} | " + " | ".join(
            f"{ch[c]:.4g} ({100 * (1 - ch[c]):.2f} %)" if c in ch else "-" for c in CHANNELS)
            + " |")
    if validation is not None:
        L += ["", "## Validation on held-out logs (NRMSE, fit %)", "", "| log | " +
              " | ".join(CHANNELS) + " |", "|---|" + "---|" * len(CHANNELS)]
        for log, ch in validation.nrmse.items():
            L.append(f"| {log} | " + " | ".join(
                f"{ch[c]:.4g} ({validation.fit_percent[log][c]:.2f} %)" if c in ch else "-"
                for c in CHANNELS) + " |")
        L += ["", "**Flagged: good on its own data, bad on held-out data.**" if validation.flagged
              else "Not flagged: the held-out logs fit about as well as the fitted ones."]
        L += [f"- {r}" for r in validation.reasons]
    if result.notes:
        L += ["", "## Notes", ""] + [f"- {n}" for n in result.notes]
    if figures:
        L += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(L) + "\n"
