"""Expansion of a campaign: parameter-error sets, perturbed plants, run ids, the run list.

Source: Zhou, Lin, Yi, IEEE Access; see :mod:`twin.studies.campaign`.
Pure functions of the :class:`CampaignSpec` (randomness from its seeded generator).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from twin.config import (
    PlantParams,
    Scenario,
)
from twin.control.gains import Gains, gains_to_dict
from twin.errors import ConfigError, ParameterError
from twin.studies.campaign.spec import (
    PERTURBABLE,
    RUN_ID_FORMAT,
    RUN_ID_LENGTH,
    CampaignSpec,
    ErrorSet,
    ParameterErrors,
    RunSpec,
)

__all__ = [
    "error_sets",
    "expand",
    "perturbed_plant",
    "run_id",
]


# ----------------------------------------------------------------------------------------
# expansion
# ----------------------------------------------------------------------------------------
def error_sets(errors: ParameterErrors, rng: np.random.Generator) -> tuple[ErrorSet, ...]:
    """The plants of a campaign: nominal, the one-at-a-time levels, then the random draws.

    Random draw i perturbs every parameter at once, δ ~ U(-magnitude, magnitude), drawn
    from ``rng`` (one row of a (random, n_parameters) array, so the draws do not depend on
    the other axes of the campaign).
    """
    out = []
    if errors.nominal:
        out.append(ErrorSet(label="nominal"))
    for p in errors.parameters:
        for lv in errors.levels:
            out.append(ErrorSet(label=f"{PERTURBABLE[p]}{lv * 100:+g}%", errors=((p, lv),)))
    m = errors.magnitude
    draws = rng.uniform(-m, m, size=(errors.random, len(errors.parameters)))
    for i, row in enumerate(draws):
        out.append(ErrorSet(label=f"random-{i}", errors=tuple(
            zip(errors.parameters, row.tolist(), strict=True))))
    return tuple(out)


def perturbed_plant(nominal: PlantParams, errors: ErrorSet) -> PlantParams:
    """``nominal`` with each perturbed field multiplied by (1 + δ).

    Raises
    ------
    ParameterError
        The perturbed plant violates a rule of :class:`PlantParams` (e.g. the ``consistent``
        motor can no longer hold the link).
    """
    changes = {p: getattr(nominal, p) * (1.0 + d) for p, d in errors.errors}
    return dataclasses.replace(nominal, **changes)


def _canonical(value: Any) -> Any:
    """JSON-able, order-stable form of parameter values (floats by repr, tuples as lists)."""
    if dataclasses.is_dataclass(value):
        return {"type": type(value).__name__,
                **{f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    return value


#: Options of the reference kinds sine, trajectory and multi_step, with their defaults (as
#: canonical JSON values): left out of run ids at these values.
_REFERENCE_OPTION_DEFAULTS = {
    "amplitude": 0.5, "frequency_hz": 0.1, "offset": 0.0, "path": "", "trajectory_t": [],
    "trajectory_r": [], "trajectory_r_dot": [], "trajectory_r_ddot": [], "set_points": [],
    "step_times": [], "feedforward": "none",
}


def run_id(controller: str, design: Scenario, errors: ErrorSet, gains: Gains) -> str:
    """Stable hash of everything that determines a run's result.

    The controller name, the nominal design scenario (plant, disturbance, reference, observer
    options, simulation incl. engine and seed), the parameter errors (the simulated plant is
    a function of them and the nominal plant) and the numbers of the gains. Not hashed:
    labels (campaign, scenario, disturbance and gains names), batch size, executor.

    The hash is of the JSON text of ``{"controller", "design", "errors", "format", "gains"}``
    with sorted keys (:func:`_payload_text`); :func:`expand` serialises each design and the
    gains once and reuses the text for every run that shares them.
    """
    return _id_of(controller, _design_text(design), errors, _gains_text(gains))


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _gains_text(gains: Gains) -> str:
    g = gains_to_dict(gains)
    g.pop("name")
    g.pop("info")
    return _json(_canonical(g))


def _design_text(design: Scenario) -> str:
    """The design scenario's part of a run id, as JSON text."""
    # labels (scenario and disturbance names) do not change results
    design_record = _canonical(dataclasses.replace(
        design, name="-", description="",
        disturbance=dataclasses.replace(design.disturbance, name="-")))
    if design_record["disturbance"].get("channel") == "voltage":
        # the default channel is left out, so ids of runs from before channels existed stay
        del design_record["disturbance"]["channel"]
    # likewise the options of the sine, trajectory and multi_step references at defaults
    ref = design_record["reference"]
    for name, default in _REFERENCE_OPTION_DEFAULTS.items():
        if name in ref and ref[name] == default:
            del ref[name]
    # step_transition is left out where it cannot matter (kinds other than multi_step) and at
    # "jump", which gives the results of before the option, so those ids stay; multi_step's
    # default "ramp" changes results and is hashed, so a resumed campaign does not reuse a
    # jump's row for it
    if ref.get("kind") != "multi_step" or ref.get("step_transition") == "jump":
        ref.pop("step_transition", None)
    return _json(design_record)


def _payload_text(controller: str, design_text: str, errors: ErrorSet, gains_text: str) -> str:
    """``_json(payload)`` of the run-id payload, from its parts' JSON texts.

    JSON with sorted keys and these separators is the concatenation of its members in key
    order, so this is the same text as serialising the whole payload (a test holds the two
    equal) without serialising a design once per run: for a 1000-run campaign the repeated
    serialisation was 0.25 s of the parent's time before the first run could start.
    """
    return ('{"controller":' + _json(controller) + ',"design":' + design_text
            + ',"errors":' + _json(sorted([p, d] for p, d in errors.errors if d != 0.0))
            + ',"format":' + _json(RUN_ID_FORMAT) + ',"gains":' + gains_text + "}")


def _id_of(controller: str, design_text: str, errors: ErrorSet, gains_text: str) -> str:
    text = _payload_text(controller, design_text, errors, gains_text)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:RUN_ID_LENGTH]


def reference_kind(ref: Any) -> str:
    """The kind of a reference: its ``kind``, or step / ramp by ``ramp_rate``."""
    kind = getattr(ref, "kind", None)
    if kind is not None:
        return kind
    return "ramp" if ref.ramp_rate > 0.0 else "step"


def _on_channels(spec: CampaignSpec) -> list[tuple[str, str, Any, str]]:
    """(label, class, params, channel) of every disturbance on the campaign's channels.

    Without ``channels`` each disturbance keeps its own; with them a disturbance that has a
    channel runs on each (labelled ``<label>@<channel>`` unless on its own), one without
    (payload, none) once. A payload's channel is ``payload``.
    """
    out = []
    for dlabel, dclass, dparams in spec.disturbances:
        own = "payload" if dclass == "payload" else getattr(dparams, "channel", "voltage")
        if not spec.channels or not hasattr(dparams, "channel"):
            out.append((dlabel, dclass, dparams, own))
            continue
        for ch in spec.channels:
            label = dlabel if ch == own else f"{dlabel}@{ch}"
            out.append((label, dclass, dataclasses.replace(dparams, channel=ch), ch))
    return out


def expand(spec: CampaignSpec) -> tuple[RunSpec, ...]:
    """All runs of ``spec`` in campaign order (see :class:`CampaignSpec`; the references
    axis nests inside the disturbances).

    Raises
    ------
    ConfigError
        Two runs of the campaign have the same inputs (e.g. two identical disturbances).
    """
    errors_seq, sample_seq = np.random.SeedSequence(spec.seed).spawn(2)
    sets = error_sets(spec.errors, np.random.default_rng(errors_seq))
    base = spec.base
    gains_text = _gains_text(spec.gains)
    designs: dict[tuple, tuple[Scenario, str]] = {}  # one design per combination, not per run
    runs: list[RunSpec] = []
    for es in sets:
        try:
            plant, rejection = perturbed_plant(base.plant, es), None
        except ParameterError as e:
            plant, rejection = None, f"perturbed plant rejected: {e}"
        references = spec.references or (("base", base.reference),)
        for (di, (dlabel, dclass, dparams, channel)), (ri, (rlabel, ref)), controller, \
                engine, seed in itertools.product(enumerate(_on_channels(spec)),
                                                  enumerate(references), spec.controllers,
                                                  spec.engines, spec.seeds):
            key = (di, ri, engine, seed)  # positions: labels may coincide (a@b and "a@b")
            if key not in designs:
                design = dataclasses.replace(
                    base, disturbance=dparams, reference=ref,
                    simulation=dataclasses.replace(base.simulation, engine=engine, seed=seed))
                designs[key] = (design, _design_text(design))
            design, design_text = designs[key]
            runs.append(RunSpec(
                run_id=_id_of(controller, design_text, es, gains_text), index=0,
                campaign=spec.name, controller=controller, disturbance=dlabel,
                disturbance_class=dclass, engine=engine, seed=seed,
                error_set=es, design=design, plant=plant, rejection=rejection,
                gains=spec.gains, success_band=spec.success_band,
                channel=channel, reference=rlabel, reference_kind=reference_kind(ref)))
    if spec.sample is not None and spec.sample < len(runs):
        rng = np.random.default_rng(sample_seq)
        keep = np.sort(rng.choice(len(runs), size=spec.sample, replace=False))
        runs = [runs[i] for i in keep.tolist()]
    seen: dict[str, RunSpec] = {}
    for r in runs:
        if r.run_id in seen:
            o = seen[r.run_id]
            raise ConfigError(
                f"campaign runs must differ in their inputs; got two identical runs: "
                f"{o.controller}/{o.disturbance}/{o.error_set.label} and "
                f"{r.controller}/{r.disturbance}/{r.error_set.label}")
        seen[r.run_id] = r
    return tuple(dataclasses.replace(r, index=i) for i, r in enumerate(runs))
