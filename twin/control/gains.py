"""Controller and observer gains as an immutable value: printed gains, JSON round trip.

Source: Zhou, Lin, Yi, IEEE Access, eq. (10) and Sec. V.
K = [K_P, K_I] (K_P on x, K_I on ∫e; errata E15), L is n_ε × 6 (errata E11), G1 is 1 × 6
(errata E16). Gains carry the exogenous design model (M1, M2, Ψ) the observer is built on,
because L only makes sense with it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from twin.config import PAPER_PRESETS, ExogenousParams, paper_exogenous
from twin.config.limits import DEFAULT_LIMITS, read_config_json
from twin.errors import ConfigError

__all__ = [
    "COORDINATES",
    "PAPER_V3",
    "Gains",
    "gains_from_dict",
    "gains_to_dict",
    "load_gains",
    "paper_gains",
    "resolve_gains",
]

GAINS_FORMAT = "twin-gains/1"
#: ``raw``: u = K χ̄ - σ̂2 exactly as (10). ``error``: u = K (χ̄ - χ̄_ref) - σ̂2 with
#: χ̄_ref = [y_d, 0, y_d, 0, 0, 0], the same law about the target equilibrium.
COORDINATES = ("raw", "error")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Gains:
    """Gains of the composite controller (10) and the disturbance observer (9).

    Attributes
    ----------
    name
        Label, e.g. ``"paper-ah"``.
    K_P : tuple of 5 floats
        State-feedback gain on x. [V per state unit]
    K_I
        Gain on ∫e. [V/(rad·s)]
    L : tuple of n_ε rows of 6 floats
        Observer gain of (9).
    G1 : tuple of 6 floats or None
        Auxiliary feedback of the polytopic saturation model (11).
    design_model
        Exogenous model (M1, M2, Ψ) the observer is built on.
    coordinates
        ``"raw"`` or ``"error"`` (see :data:`COORDINATES`).
    P1, P2, pi
        Lyapunov certificate when the gains come from synthesis (P1 = Q1⁻¹, 6 × 6;
        P2 n_ε × n_ε; π of Theorem 2), else None.
    info
        JSON-able provenance: solver status, margins, verification, timings.
    """

    name: str
    K_P: tuple[float, ...]
    K_I: float
    L: tuple[tuple[float, ...], ...]
    G1: tuple[float, ...] | None = None
    design_model: ExogenousParams
    coordinates: str = "raw"
    P1: tuple[tuple[float, ...], ...] | None = None
    P2: tuple[tuple[float, ...], ...] | None = None
    pi: float | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.design_model.order
        object.__setattr__(self, "K_P", _row("gains.K_P", self.K_P, 5))
        object.__setattr__(self, "K_I", _num("gains.K_I", self.K_I))
        object.__setattr__(self, "L", _mat("gains.L", self.L, (n, 6)))
        if self.G1 is not None:
            object.__setattr__(self, "G1", _row("gains.G1", self.G1, 6))
        if self.coordinates not in COORDINATES:
            raise ConfigError(
                f"gains.coordinates must be one of {', '.join(COORDINATES)}; "
                f"got {self.coordinates!r}"
            )
        if self.P1 is not None:
            object.__setattr__(self, "P1", _mat("gains.P1", self.P1, (6, 6)))
        if self.P2 is not None:
            object.__setattr__(self, "P2", _mat("gains.P2", self.P2, (n, n)))
        if self.pi is not None:
            object.__setattr__(self, "pi", _num("gains.pi", self.pi))
        if not isinstance(self.info, Mapping):
            raise ConfigError(f"gains.info must be an object (a table of provenance); "
                              f"got {type(self.info).__name__} {self.info!r:.60}")

    @property
    def K(self) -> np.ndarray:
        """K = [K_P, K_I], shape (6,)."""
        return np.array([*self.K_P, self.K_I])

    @property
    def L_matrix(self) -> np.ndarray:
        """L as an array, shape (n_ε, 6)."""
        return np.array(self.L, dtype=float)


def _num(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number; got {value!r}")
    return float(value)


def _row(name: str, value: Any, n: int) -> tuple[float, ...]:
    if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != n:
        raise ConfigError(f"{name} must be a list of {n} numbers; got {value!r}")
    return tuple(_num(f"{name}[{i}]", v) for i, v in enumerate(value))


def _mat(name: str, value: Any, shape: tuple[int, int]) -> tuple[tuple[float, ...], ...]:
    rows, cols = shape
    if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != rows:
        raise ConfigError(f"{name} must have {rows} rows of {cols} numbers; got {value!r}")
    return tuple(_row(f"{name}[{i}]", r, cols) for i, r in enumerate(value))


# ----------------------------------------------------------------------------------------
# the gains printed in Sec. V
# ----------------------------------------------------------------------------------------
_PRINTED = {
    "ah": {  # Model 1, varpi1 = varpi2 = varpi3 = 0.8
        "K_I": 1.0412,
        "K_P": (11.8058, 6.3810, 8.4406, -2.1992, 5.4268),
        "L": ((0.0, 0.0076e-4, 0.0789e-4, 0.0375e-4, 0.0, 0.0),
              (0.0, -0.0038e-4, -0.1802e-4, -0.04721e-4, 0.0, 0.0)),
        "G1": (-0.3095, 0.2943, 0.2068, -0.1175, 0.0274, -0.0871),
        "varpi": (0.8, 0.8, 0.8),
    },
    "itw": {  # Model 2, varpi1 = varpi2 = varpi3 = 1
        "K_I": 0.2118,
        "K_P": (2.9548, 1.7032, -2.2306, -0.7244, 0.4502),
        "L": ((0.0, 0.0889e-5, 0.3847e-5, 0.7526e-5, 0.0, 0.0),
              (0.0, -0.4894e-5, -0.3337e-5, -0.5529e-5, 0.0, 0.0)),
        "G1": (-0.0112, 0.0438, 0.0105, -0.0198, 0.0046, -0.0110),
        "varpi": (1.0, 1.0, 1.0),
    },
    "wn": {  # Model 3, varpi1 = varpi2 = 1, varpi3 = 0.8
        "K_I": 0.4813,
        "K_P": (11.5539, 6.2645, -8.3510, -2.1939, 0.9476),
        "L": ((0.0, 0.0012e-3, 0.0036e-3, 0.0034e-3, 0.0, 0.0),
              (0.0, -0.0011e-3, -0.1008e-3, -0.0730e-3, 0.0, 0.0)),
        "G1": (-0.0422, 0.1506, 0.0664, -0.0687, 0.0019, -0.0361),
        "varpi": (1.0, 1.0, 0.8),
    },
}

#: The V3 "preselected" for Model 1 (AH), Sec. V; its 5th column is zero (errata E18).
PAPER_V3 = ((0.0, 1.3547, 11.2113, 45.1257, 0.0, 0.0),
            (0.0, 0.0325, -43.4435, -30.2578, 0.0, 0.0))


def paper_gains(case: str) -> Gains:
    """The K_P, K_I, L, G1 printed in Sec. V for ``ah``, ``itw`` or ``wn``."""
    if case not in PAPER_PRESETS:
        raise ConfigError(f"paper gains case must be one of {', '.join(PAPER_PRESETS)}; "
                          f"got {case!r}")
    g = _PRINTED[case]
    return Gains(
        name=f"paper-{case}", K_P=g["K_P"], K_I=g["K_I"], L=g["L"], G1=g["G1"],
        design_model=paper_exogenous(case), coordinates="raw",
        info={"source": "printed in Sec. V", "varpi": list(g["varpi"])},
    )


# ----------------------------------------------------------------------------------------
# JSON
# ----------------------------------------------------------------------------------------
def gains_to_dict(g: Gains) -> dict[str, Any]:
    """A JSON-able dict of ``g`` (format ``twin-gains/1``)."""
    m = g.design_model
    return {
        "format": GAINS_FORMAT,
        "name": g.name,
        "K_P": list(g.K_P),
        "K_I": g.K_I,
        "L": [list(r) for r in g.L],
        "G1": None if g.G1 is None else list(g.G1),
        "coordinates": g.coordinates,
        "design_model": {"name": m.name, "M1": [list(r) for r in m.M1], "M2": list(m.M2),
                         "aleph": [list(r) for r in m.aleph], "activation": m.activation,
                         "eps0": list(m.eps0)},
        "P1": None if g.P1 is None else [list(r) for r in g.P1],
        "P2": None if g.P2 is None else [list(r) for r in g.P2],
        "pi": g.pi,
        "info": dict(g.info),
    }


def gains_from_dict(d: Mapping[str, Any], *, label: str = "gains") -> Gains:
    """Inverse of :func:`gains_to_dict`; raises ConfigError naming a missing or bad field."""
    if not isinstance(d, Mapping):
        raise ConfigError(f"{label} must be a JSON object; got {type(d).__name__}")
    if d.get("format") != GAINS_FORMAT:
        raise ConfigError(f"{label}.format must be {GAINS_FORMAT!r}; got {d.get('format')!r}")
    for key in ("name", "K_P", "K_I", "L", "design_model"):
        if key not in d:
            raise ConfigError(f"{label}.{key} must be given; it is missing")
    m = d["design_model"]
    if not isinstance(m, Mapping):
        raise ConfigError(f"{label}.design_model must be an object; got {m!r}")
    try:
        model = ExogenousParams(name=m.get("name", "exogenous"), M1=m["M1"], M2=m["M2"],
                                aleph=m["aleph"], activation=m["activation"], eps0=m["eps0"])
    except KeyError as e:
        raise ConfigError(f"{label}.design_model.{e.args[0]} must be given; it is missing") from e
    return Gains(
        name=d["name"], K_P=d["K_P"], K_I=d["K_I"], L=d["L"], G1=d.get("G1"),
        design_model=model, coordinates=d.get("coordinates", "raw"), P1=d.get("P1"),
        P2=d.get("P2"), pi=d.get("pi"), info=d.get("info", {}),
    )


def load_gains(path: str | Path, *, max_bytes: int = DEFAULT_LIMITS.config_bytes) -> Gains:
    """Read gains from a JSON file written by ``twin synthesize`` (a regular file, capped)."""
    path = Path(path)
    data = read_config_json(path, label="gains file", max_bytes=max_bytes)
    return gains_from_dict(data, label=str(path))


def _shipped_gains(case: str) -> Gains:
    res = resources.files("twin.control.data").joinpath(f"gains-{case}.json")
    if not res.is_file():
        raise ConfigError(f"default gains for {case!r} must be shipped as twin/control/data/"
                          f"gains-{case}.json; it is missing (run `twin synthesize`)")
    return gains_from_dict(json.loads(res.read_text("utf-8")), label=f"gains-{case}.json")


def resolve_gains(spec: str, disturbance_name: str) -> Gains:
    """Turn a gains spec (``paper``, ``paper-itw``, ``default``, ``default-wn``, a path) into Gains.

    ``paper`` and ``default`` pick the case of the scenario's disturbance preset.
    """
    for prefix, make in (("paper", paper_gains), ("default", _shipped_gains)):
        if spec == prefix:
            if disturbance_name not in PAPER_PRESETS:
                raise ConfigError(
                    f"controller.gains {spec!r} needs a disturbance preset "
                    f"({', '.join(PAPER_PRESETS)}) to pick its case; got disturbance "
                    f"{disturbance_name!r} (use {prefix}-ah, {prefix}-itw or {prefix}-wn)"
                )
            return make(disturbance_name)
        if spec.startswith(prefix + "-") and spec[len(prefix) + 1:] in PAPER_PRESETS:
            return make(spec[len(prefix) + 1:])
    if spec.endswith(".json") or Path(spec).exists():
        return load_gains(spec)
    raise ConfigError(
        "controller.gains must be paper, paper-ah|itw|wn, default, default-ah|itw|wn or a "
        f".json file; got {spec!r}"
    )
