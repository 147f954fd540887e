"""Parameters of the gain synthesis and of the certification analysis.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access; readings of its misprints follow the project's ``docs/errata.md`` (cited as
"errata E<n>").

Read by :mod:`twin.control.synthesis`; frozen dataclasses validated in ``__post_init__``.
Layer: config.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from twin.config.schema import _choice, _matrix, _nonnegative, _positive, _set, _vector
from twin.errors import ConfigError, ParameterError

__all__ = [
    "CBAR_COLUMNS",
    "ROBUST_PARAMETERS",
    "SET_CONDITIONS",
    "SOLVERS",
    "SOLVER_SCALINGS",
    "SYNTHESIS_MODES",
    "CertificationParams",
    "RobustBox",
    "SynthesisParams",
]


# ----------------------------------------------------------------------------------------
# gain synthesis (twin.control.synthesis)
# ----------------------------------------------------------------------------------------
SYNTHESIS_MODES = ("paper-v3", "v3", "blmi")
#: Column of (16) weighted by ϖ1 (see :class:`SynthesisParams`).
CBAR_COLUMNS = ("paper", "none", "ramp")
SOLVER_SCALINGS = ("balance", "physical", "none")
#: Set conditions of Theorem 2 that can be imposed on the synthesis.
SET_CONDITIONS = ("29", "30", "ellipsoid", "rho0")
SOLVERS = ("CLARABEL", "SCS")


def _optional_positive(name: str, value: Any, unit: str = "") -> float | None:
    return None if value is None else _positive(name, value, unit)


@dataclass(frozen=True, slots=True, kw_only=True)
class CertificationParams:
    """Constants of the certification analysis of given gains (twin.control.synthesis.analyse).

    The analysis writes the closed loop of the recommended design (error coordinates about
    the ramp r(t), saturation-aware observer, ℵ̂ ≡ 0) with the polytopic model of both
    saturations (4 vertices) and asks, with P1, P2 free, for the smallest values of the set
    conditions of Theorem 2 on an invariant ellipsoid E = {ρᵀP*ρ <= 1}:
    V' <= -β V + c with c = w1 s_max² + w2 (Mgl)² + λ sup|Ψ|² <= β.

    Attributes
    ----------
    beta
        Decay rate β of the analysis; 0.5, the design's (16) decay. [1/s]
    ramp_rate_bound
        s_max, bound of the reference rate r' that enters as a bounded input; None: the
        scenario's ``reference.ramp_rate``. [rad/s]
    g2_scale
        G2 = g·M2 in G = [G1, G2]; 1 is the paper's G = [G1, M2] of (11).
    margin
        Strictness margin of the vertex LMIs, 1e-5: their entries reach 1e4 in the
        solver coordinates, so 1e-5 is 1000x Clarabel's 1e-8 tolerance at that scale.
    var_max
        Upper bound on P1, P2 (solver coordinates), 1e4: keeps the search set compact so an
        infeasible request ends ``optimal`` with t > 0 instead of drifting to
        ``optimal_inaccurate`` (measured while the analysis was developed).
    """

    beta: float = 0.5
    ramp_rate_bound: float | None = None
    g2_scale: float = 1.0
    margin: float = 1e-5
    var_max: float = 1e4

    def __post_init__(self) -> None:
        _set(self, "beta", _positive("certification.beta", self.beta, "1/s"))
        if self.ramp_rate_bound is not None:
            _set(self, "ramp_rate_bound", _nonnegative(
                "certification.ramp_rate_bound", self.ramp_rate_bound, "rad/s"))
        _set(self, "g2_scale", _nonnegative("certification.g2_scale", self.g2_scale))
        _set(self, "margin", _positive("certification.margin", self.margin))
        _set(self, "var_max", _positive("certification.var_max", self.var_max))


@dataclass(frozen=True, slots=True, kw_only=True)
class SynthesisParams:
    """Every constant of LMI (16), (29), (30) and of the solve (errata E17: the paper leaves
    most unspecified). Defaults are the working design of docs/synthesis.md;
    :meth:`printed` gives the faithful reading of the paper.

    Attributes
    ----------
    mode
        ``"blmi"`` (default): V3 free, (16) solved by the alternating scheme;
        ``"paper-v3"``: V3 fixed to the printed :data:`twin.control.gains.PAPER_V3` (Model 1's; used
        for every case, the paper prints no other); ``"v3"``: V3 fixed to :attr:`v3`.
    beta
        Decay rate β in Φ11 = sym(…) + β Q1 and Φ22 = sym(…) + β P2. Printed: 1 (the "+Q1",
        "+P2" of (16), errata E19). Default 0.5: at β = 1 a necessary condition of (16) fails
        for WN for every V3 (twin.control.synthesis.necessary_conditions). [1/s]
    varpi
        (ϖ1, ϖ2, ϖ3). None: the printed values of the case (AH 0.8, 0.8, 0.8; ITW 1, 1, 1;
        WN 1, 1, 0.8); a non-preset disturbance model needs them given.
    varpi4
        ϖ4 of Φ22's ϖ4⁻² I, never printed. Default 1e3: the term is only a penalty and 1e3
        makes it negligible (needed for WN); the printed reading uses 1.
    pi_eps
        Π_ε = pi_eps·I of Assumption 1. None: the Lipschitz constant of the model's Ψ
        (ah 1, wn 0.2, itw 0.05 on its smooth branch only: ITW's Ψ jumps at 0, so
        Assumption 1 cannot hold there; identity 1).
    aleph_bar
        ℵ̄ = aleph_bar·I. None: ‖ℵ*‖₂², the bound of ℵ*ℵ*ᵀ that the proof uses.
    vertex_weights
        None (default): one LMI per saturation vertex (ϑ_i are unknown state-dependent
        weights, errata E17). A pair (ϑ1, ϑ2): the literal "known constants" reading, one
        LMI with those weights.
    cbar
        Column weighted by ϖ1 in (16): ``"paper"`` = C̄ (input y_d, raw coordinates);
        ``"none"`` (error coordinates about a fixed y_d: C̄ y_d vanishes); ``"ramp"``
        (default) = -[1, 0, 1, 0, 0, 0]ᵀ, error coordinates about a reference ramping at
        rate s (x̃1' = x2 - s, x̃3' = x4 - s), input s. ``paper`` gives ``raw`` gains, the
        others ``error`` gains.
    structured_L
        V3 restricted to its 5th column (default True), the only one that enters the exact
        observer error dynamics (errata E12); False: a full n_ε × 6 V3.
    v3
        V3 for mode ``v3`` (n_ε rows of 6), in physical units.
    lipschitz_lambda
        None (default, as printed): (16) has no Π term. A value λ1 adds the proof's
        (1/λ1²) ΠᵀΠ term (lost in (16)) as an extra block, with Π = Mgl·[1, 0, 0, 0, 0, 0]
        the Lipschitz row of h = -Mgl sin(x1).
    mu_K, mu_G
        Gain bounds [[μ, V], [Vᵀ, Q1]] >= 0 for V = V1, V2 in solver coordinates (with
        Q1 >= q_min I this bounds the solver-coordinate gain norms by sqrt(μ/q_min)).
        Default 100 each; None: no bound (the printed reading; the unbounded optimum has
        gains of 1e5-1e6).
    q_min, p_min
        Q1 >= q_min I and P2 >= p_min I. Default 1 and 0.1: normalise the scale of Q1 for
        the gain bounds and keep P2⁻¹ (hence L = P2⁻¹V3) bounded.
    margin
        Strictness margin of (16): LMI <= -margin·I; 1e-6 = 100x Clarabel's 1e-8
        tolerance (strict LMIs need a margin above the solver tolerance).
    scaling
        Solver coordinates χ = T χ̄ (an exact congruence): ``"balance"`` (default, scipy
        ``matrix_balance`` of [A*, B*, C*]), ``"physical"`` (T = [5 rad, 25 rad/s, 5 rad,
        25 rad/s, 20 A, 20 rad·s]) or ``"none"``. Physical units can give
        inaccurate solves; the balanced scaling was measured to end ``optimal`` for
        every case.
    max_iter
        Alternating steps allowed in ``blmi`` mode (default 30).
    stall_tol
        ``blmi`` stops as stalled when t changes by less than stall_tol·max(1, |t|) over a
        step pair (default 1e-4).
    conditions
        Set conditions of Theorem 2 imposed on the synthesis, any of ``"29"`` (|y| <= y_bound
        on E; in error coordinates |y - r|), ``"30"`` (|x2| <= x_2d on E), ``"ellipsoid"``
        (E inside L(G), the validity condition of the polytopic model the paper never
        imposes, errata E16) and ``"rho0"`` (ρ(0) in E). Default none: docs/synthesis.md measures
        them infeasible together with (16) on the default plant.
    level
        π of E = {ρᵀP*ρ <= π} for the imposed conditions; fixed, so they stay LMIs
        (errata E19). None: Theorem 2's ϖ1²ū² + ϖ2² + ϖ3² with κ := 0 (κ is infinite as
        printed), ū = y_d (cbar paper), s (ramp) or 0 (none).
    y_bound
        Bound of (29); None: the reference's y_d. [rad]
    g2_scale
        G2 = g·M2 in G = [G1, G2] of the ellipsoid condition; 1 (default) is the paper's.
    solver
        ``"CLARABEL"`` (default) or ``"SCS"``; only status ``optimal`` is accepted and every
        solution is re-verified with numpy.
    certification
        Constants of the certification analysis run on the result; None skips it.
    """

    mode: str = "blmi"
    beta: float = 0.5
    varpi: tuple[float, float, float] | None = None
    varpi4: float = 1e3
    pi_eps: float | None = None
    aleph_bar: float | None = None
    vertex_weights: tuple[float, float] | None = None
    cbar: str = "ramp"
    structured_L: bool = True
    v3: tuple[tuple[float, ...], ...] | None = None
    lipschitz_lambda: float | None = None
    mu_K: float | None = 100.0
    mu_G: float | None = 100.0
    q_min: float = 1.0
    p_min: float = 0.1
    margin: float = 1e-6
    scaling: str = "balance"
    max_iter: int = 30
    stall_tol: float = 1e-4
    conditions: tuple[str, ...] = ()
    level: float | None = None
    y_bound: float | None = None
    g2_scale: float = 1.0
    solver: str = "CLARABEL"
    certification: CertificationParams | None = field(default_factory=CertificationParams)

    def __post_init__(self) -> None:
        _choice("synthesis.mode", self.mode, SYNTHESIS_MODES)
        _set(self, "beta", _nonnegative("synthesis.beta", self.beta, "1/s"))
        if self.varpi is not None:
            varpi = _vector("synthesis.varpi", self.varpi, 3)
            for i, w in enumerate(varpi):
                _positive(f"synthesis.varpi[{i}]", w)
            _set(self, "varpi", varpi)
        _set(self, "varpi4", _positive("synthesis.varpi4", self.varpi4))
        _set(self, "pi_eps", None if self.pi_eps is None
             else _nonnegative("synthesis.pi_eps", self.pi_eps))
        _set(self, "aleph_bar", _optional_positive("synthesis.aleph_bar", self.aleph_bar))
        if self.vertex_weights is not None:
            w = _vector("synthesis.vertex_weights", self.vertex_weights, 2)
            if min(w) < 0.0 or abs(sum(w) - 1.0) > 1e-12:
                raise ParameterError(
                    f"synthesis.vertex_weights must be >= 0 and sum to 1; got {list(w)}")
            _set(self, "vertex_weights", w)
        _choice("synthesis.cbar", self.cbar, CBAR_COLUMNS)
        if not isinstance(self.structured_L, bool):
            raise ParameterError(
                f"synthesis.structured_L must be true or false; got {self.structured_L!r}")
        if self.v3 is not None:
            _set(self, "v3", _matrix("synthesis.v3", self.v3, (None, 6)))
        if self.mode == "v3" and self.v3 is None:
            raise ConfigError("synthesis.v3 must be given for mode 'v3'; it is missing")
        _set(self, "lipschitz_lambda",
             _optional_positive("synthesis.lipschitz_lambda", self.lipschitz_lambda))
        _set(self, "mu_K", _optional_positive("synthesis.mu_K", self.mu_K))
        _set(self, "mu_G", _optional_positive("synthesis.mu_G", self.mu_G))
        _set(self, "q_min", _positive("synthesis.q_min", self.q_min))
        _set(self, "p_min", _positive("synthesis.p_min", self.p_min))
        _set(self, "margin", _positive("synthesis.margin", self.margin))
        _choice("synthesis.scaling", self.scaling, SOLVER_SCALINGS)
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) \
                or self.max_iter < 1:
            raise ParameterError(
                f"synthesis.max_iter must be an integer >= 1; got {self.max_iter!r}")
        _set(self, "stall_tol", _positive("synthesis.stall_tol", self.stall_tol))
        if isinstance(self.conditions, str):
            raise ParameterError(
                f"synthesis.conditions must be a list of names; got {self.conditions!r}")
        conditions = tuple(self.conditions)
        for c in conditions:
            _choice("synthesis.conditions", c, SET_CONDITIONS)
        _set(self, "conditions", conditions)
        _set(self, "level", _optional_positive("synthesis.level", self.level))
        _set(self, "y_bound", _optional_positive("synthesis.y_bound", self.y_bound, "rad"))
        _set(self, "g2_scale", _nonnegative("synthesis.g2_scale", self.g2_scale))
        _choice("synthesis.solver", self.solver, SOLVERS)
        if self.certification is not None and not isinstance(self.certification,
                                                             CertificationParams):
            raise ConfigError("synthesis.certification must be CertificationParams or None; "
                              f"got {self.certification!r}")

    @classmethod
    def printed(cls, **overrides: Any) -> SynthesisParams:
        """The faithful reading of (16): V3 printed, β = 1, ϖ4 = 1, C̄ y_d column, no gain
        bounds (Q1, P2 only kept >= margin·I)."""
        base = {"mode": "paper-v3", "beta": 1.0, "varpi4": 1.0, "cbar": "paper",
                "structured_L": False, "mu_K": None, "mu_G": None, "q_min": 1e-6,
                "p_min": 1e-6}
        return cls(**{**base, **overrides})

    @property
    def coordinates(self) -> str:
        """Coordinates of the resulting gains: ``raw`` for cbar ``paper``, else ``error``."""
        return "raw" if self.cbar == "paper" else "error"

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (stored with synthesized gains)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SynthesisParams:
        """Inverse of :meth:`to_dict`; unknown keys raise ConfigError."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"synthesis parameters must be a mapping; got {data!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"synthesis.{unknown[0]} is not a known field")
        values = dict(data)
        cert = values.get("certification")
        if isinstance(cert, Mapping):
            values["certification"] = CertificationParams(**cert)
        for key in ("varpi", "vertex_weights", "conditions"):
            if isinstance(values.get(key), list):
                values[key] = tuple(values[key])
        return cls(**values)


# ----------------------------------------------------------------------------------------
# robust synthesis over a parameter box (twin.control.synthesis.robust)
# ----------------------------------------------------------------------------------------
#: Paper symbol -> :class:`twin.config.PlantParams` field of the parameters a robust box may
#: hold; the order is the order of the box's vertices.
ROBUST_PARAMETERS = {
    "K": "spring_stiffness",
    "F": "link_inertia",
    "J": "rotor_inertia",
    "H": "link_friction",
    "R_s": "resistance",
    "L_s": "inductance",
    "psi": "flux_linkage",
}


@dataclass(frozen=True, slots=True, kw_only=True)
class RobustBox:
    """A box of plant parameters: each chosen parameter p in [p0 (1 - f), p0 (1 + f)].

    LMI (16) is imposed at every vertex of the box (docs/synthesis.md, robust synthesis: the
    matrices of (16) are multilinear in (K, H, ψ, R_s, 1/F, 1/J, 1/L_s), so the vertices
    cover the whole box).

    Attributes
    ----------
    fraction
        Relative half-width f of the box, 0 < f < 1 (0.2: each parameter ±20 %).
    parameters
        Symbols of the uncertain parameters, a non-empty subset of
        :data:`ROBUST_PARAMETERS` (K, F, J, H, R_s, L_s, psi); default all seven.
    """

    fraction: float
    parameters: tuple[str, ...] = tuple(ROBUST_PARAMETERS)

    def __post_init__(self) -> None:
        f = _positive("robust.fraction", self.fraction)
        if not f < 1.0:
            raise ParameterError(f"robust.fraction must be < 1 (a parameter stays positive); "
                                 f"got {f}")
        _set(self, "fraction", f)
        if isinstance(self.parameters, str):
            raise ParameterError(
                f"robust.parameters must be a list of names; got {self.parameters!r}")
        names = tuple(self.parameters)
        if not names:
            raise ParameterError("robust.parameters must name at least one of "
                                 f"{', '.join(ROBUST_PARAMETERS)}; got none")
        for n in names:
            _choice("robust.parameters", n, tuple(ROBUST_PARAMETERS))
        if len(set(names)) != len(names):
            raise ParameterError(f"robust.parameters must not repeat a name; got {list(names)}")
        # canonical order, so that a box has one spelling (and one vertex order)
        _set(self, "parameters", tuple(n for n in ROBUST_PARAMETERS if n in names))

    @property
    def fields(self) -> tuple[str, ...]:
        """The :class:`twin.config.PlantParams` fields of :attr:`parameters`."""
        return tuple(ROBUST_PARAMETERS[n] for n in self.parameters)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (stored with robust gains)."""
        return {"fraction": self.fraction, "parameters": list(self.parameters)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobustBox:
        """Inverse of :meth:`to_dict`; unknown keys raise ConfigError."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"robust box must be a mapping; got {data!r}")
        unknown = sorted(set(data) - {"fraction", "parameters"})
        if unknown:
            raise ConfigError(f"robust.{unknown[0]} is not a known field")
        return cls(fraction=data.get("fraction"),
                   parameters=tuple(data.get("parameters", ROBUST_PARAMETERS)))
