"""Campaign TOML: shipped campaigns (``twin/studies/campaigns/*.toml``) and :func:`load_campaign`.

Source: Zhou, Lin, Yi, IEEE Access; see :mod:`twin.studies.campaign`. A campaign file names its
base scenario, controllers, disturbances, parameter errors and engines; every key is checked
(one-line :class:`ConfigError` naming the key, the value and the rule).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from twin.config import (
    SimulationParams,
    load_scenario,
)
from twin.config.limits import DEFAULT_LIMITS, Limits, read_config_text
from twin.config.loading import _Table, read_disturbance, read_reference_over
from twin.control.integrity import load_checked_gains
from twin.errors import ConfigError
from twin.studies.campaign.expansion import expand
from twin.studies.campaign.spec import (
    DEFAULT_BATCH_SIZE,
    DEFAULT_PERTURBED,
    DEFAULT_SUCCESS_BAND,
    CampaignSpec,
    ParameterErrors,
)

__all__ = [
    "available_campaigns",
    "load_campaign",
]


#: Package holding the shipped campaign TOMLs.
_CAMPAIGN_PACKAGE = "twin.studies.campaigns"


# ----------------------------------------------------------------------------------------
# config
# ----------------------------------------------------------------------------------------
def available_campaigns() -> tuple[str, ...]:
    """Names of the campaigns shipped with the package (``twin/studies/campaigns/*.toml``)."""
    root = resources.files(_CAMPAIGN_PACKAGE)
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))


def _read(source: str | Path,
          max_bytes: int = DEFAULT_LIMITS.config_bytes) -> tuple[dict[str, Any], str, Path | None]:
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        # a regular file of at most max_bytes, UTF-8 (no FIFO, /dev/zero or a 48 MB file)
        text = read_config_text(path, label="campaign config", max_bytes=max_bytes)
        label, base_dir = str(path), path.parent
    else:
        name = str(source)
        if name not in available_campaigns():
            raise ConfigError(f"campaign must be one of {', '.join(available_campaigns())} or "
                              f"a .toml file; got {name!r}")
        text = resources.files(_CAMPAIGN_PACKAGE).joinpath(f"{name}.toml").read_text("utf-8")
        label, base_dir = name, None
    try:
        return tomllib.loads(text), label, base_dir
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"campaign config {label} must be valid TOML; {e}") from e
    except RecursionError as e:  # tomllib recurses per nesting level (> ~3000 overflows)
        raise ConfigError(f"campaign config {label} must nest tables and arrays at most a "
                          "few hundred levels deep; got deeper nesting") from e


def _relative(spec: str, suffix: str, base_dir: Path | None) -> str:
    """A file spec relative to the config file's folder (names of shipped items unchanged)."""
    if base_dir is not None and spec.endswith(suffix) and not Path(spec).is_absolute():
        return str(base_dir / spec)
    return spec


def _str(name: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{name} must be a non-empty string; got {value!r}")
    return value


def _int(name: str, value: Any, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigError(f"{name} must be an integer >= {least}; got {value!r}")
    return value


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number; got {value!r}")
    return float(value)


def _list(name: str, value: Any) -> list[Any]:
    if not isinstance(value, list):
        raise ConfigError(f"{name} must be a list; got {value!r}")
    return value


def _simulation_overrides(t: _Table, base: SimulationParams) -> SimulationParams:
    # engine and seed are axes of the campaign (engines, seeds), not overrides
    allowed = [f.name for f in dataclasses.fields(SimulationParams)
               if f.name not in ("engine", "seed")]
    changes = {n: t.optional(n) for n in allowed if n in t.data}
    t.finish()
    if "x0" in changes:
        changes["x0"] = tuple(_list("simulation.x0", changes["x0"]))
    return dataclasses.replace(base, **changes)


def _errors_from(t: _Table) -> ParameterErrors:
    out = ParameterErrors(
        parameters=tuple(_str("parameter_errors.parameters[]", p) for p in _list(
            "parameter_errors.parameters", t.optional("parameters", list(DEFAULT_PERTURBED)))),
        nominal=t.optional("nominal", True),
        levels=tuple(_number("parameter_errors.levels[]", v)
                     for v in _list("parameter_errors.levels", t.optional("levels", []))),
        random=_int("parameter_errors.random", t.optional("random", 0), 0),
        magnitude=_number("parameter_errors.magnitude", t.optional("magnitude", 0.2)),
    )
    if not isinstance(out.nominal, bool):
        raise ConfigError(f"parameter_errors.nominal must be true or false; got {out.nominal!r}")
    t.finish()
    return out


def load_campaign(source: str | Path, *, gains: str | None = None,
                  unverified: bool = False, limits: Limits = DEFAULT_LIMITS) -> CampaignSpec:
    """Load a campaign by shipped name (``robustness``) or from a TOML file.

    Fields (top level unless stated): ``name``; ``description``; ``scenario`` (shipped
    name or .toml path, relative to the config's folder); ``gains`` (a spec of
    :func:`twin.control.gains.resolve_gains` or a .json path; the ``gains`` argument overrides it;
    re-verified on the base plant by :func:`twin.control.integrity.load_checked_gains`, which
    ``unverified`` relaxes);
    ``controllers``; ``engines`` [reference]; ``seeds`` [[0]]; ``channels`` [each
    disturbance's own: the disturbance channels every disturbance runs on]; ``seed`` [0];
    ``sample``; ``[references.<label>]`` (keys of a scenario's ``[reference]`` over the base
    scenario's reference; every run is repeated per reference);
    ``success_band`` [0.01]; ``batch_size`` [8]; tables ``[simulation]`` (overrides of the
    base scenario's simulation, except engine and seed), ``[disturbances.<label>]`` (``kind``
    and that kind's fields, as in a scenario's ``[disturbance]``), ``[parameter_errors]``
    (``parameters``, ``nominal``, ``levels``, ``random``, ``magnitude``; absent: nominal
    plant only) and ``[acceptance.min_success_rate]`` (controller = least success rate).

    Raises
    ------
    ConfigError
        Unreadable or malformed file, unknown or missing field, invalid value (the message
        names the field).
    """
    data, label, base_dir = _read(source, limits.config_bytes)
    top = _Table(data, "", label)
    name = _str("name", top.required("name"))
    description = top.optional("description", "")
    base = load_scenario(_relative(_str("scenario", top.required("scenario")), ".toml",
                                   base_dir), max_bytes=limits.config_bytes)
    if gains is None:
        gains_spec = _relative(_str("gains", top.required("gains")), ".json", base_dir)
    else:  # the override replaces the file's gains, which need not be valid then
        top.optional("gains")
        gains_spec = gains
    resolved = load_checked_gains(gains_spec, disturbance=base.disturbance.name,
                                  plant=base.plant, unverified=unverified)
    controllers = tuple(_str("controllers[]", c) for c in _list(
        "controllers", top.required("controllers")))
    engines = tuple(_str("engines[]", e) for e in _list(
        "engines", top.optional("engines", ["reference"])))
    seeds = tuple(_int("seeds[]", s, 0) for s in _list("seeds", top.optional("seeds", [0])))
    channels = tuple(_str("channels[]", c) for c in _list(
        "channels", top.optional("channels", [])))
    seed = _int("seed", top.optional("seed", 0), 0)
    sample = top.optional("sample")
    sample = None if sample is None else _int("sample", sample, 1)
    success_band = _number("success_band", top.optional("success_band", DEFAULT_SUCCESS_BAND))
    batch_size = _int("batch_size", top.optional("batch_size", DEFAULT_BATCH_SIZE), 1)

    simulation = base.simulation
    if "simulation" in top.data:
        simulation = _simulation_overrides(top.table("simulation"), simulation)
    base = dataclasses.replace(base, simulation=simulation)

    dt = top.table("disturbances")
    disturbances = []
    for dlabel in dt.data:
        sub = _Table(dt.optional(dlabel), f"disturbances.{dlabel}", label)
        kind = sub.data.get("kind")
        params = read_disturbance(sub)
        disturbances.append((dlabel, kind, dataclasses.replace(params, name=dlabel)))
    dt.finish()
    if not disturbances:
        raise ConfigError(f"disturbances must define at least one [disturbances.<label>] "
                          f"table; got none in {label}")

    references = []
    if "references" in top.data:
        rt = top.table("references")
        for rlabel in rt.data:
            sub = _Table(rt.optional(rlabel), f"references.{rlabel}", label)
            references.append((rlabel, read_reference_over(base.reference, sub)))
        rt.finish()
        if not references:
            raise ConfigError(f"references must define at least one [references.<label>] "
                              f"table when given; got none in {label}")

    errors = ParameterErrors(nominal=True)
    if "parameter_errors" in top.data:
        errors = _errors_from(top.table("parameter_errors"))

    min_success: list[tuple[str, float]] = []
    if "acceptance" in top.data:
        acc = top.table("acceptance")
        if "min_success_rate" in acc.data:
            rates = acc.table("min_success_rate")
            for c in rates.data:
                min_success.append((c, _number(f"acceptance.min_success_rate.{c}",
                                               rates.optional(c))))
            rates.finish()
        acc.finish()
    top.finish()
    spec = CampaignSpec(
        name=name, description=description, base=base, gains=resolved,
        controllers=controllers, disturbances=tuple(disturbances), engines=engines,
        seeds=seeds, channels=channels, references=tuple(references), errors=errors,
        seed=seed, sample=sample,
        success_band=success_band, min_success_rate=tuple(min_success),
        batch_size=batch_size, source=label,
    )
    # the size is counted before the expansion allocates (random = 1000000 must not allocate)
    n_sets = int(errors.nominal) + len(errors.parameters) * len(errors.levels) + errors.random
    n_runs = n_sets * len(disturbances) * max(1, len(channels)) * max(1, len(references)) \
        * len(controllers) * len(engines) * len(seeds)
    if n_runs > limits.campaign_runs:
        raise ConfigError(f"the campaign must have at most {limits.campaign_runs} runs before "
                          f"sampling (raise the cap with --max-runs); got {n_runs} = {n_sets} "
                          f"plants x {len(disturbances)} disturbances x {len(controllers)} "
                          f"controllers x {len(engines)} engines x {len(seeds)} seeds in {label}")
    from twin.sim.limits import check_run

    for run in expand(spec):  # validates what only the expansion can tell (identical runs)
        check_run(run.design, limits)
    return spec
