"""Reproduction audit: every printed claim of the paper, with a verdict computed here.

Source: Zhou, Lin, Yi, IEEE Access Table 1, eq. (4), (9), (16),
(29)-(30), Sec. V; the readings of ``docs/errata.md``.

:func:`reproduce` runs the model audit (printed matrices vs Table 1, physical consistency),
the gain audit (printed K, L, G1: eigenvalues, observer blindness, LMI (16)), and the
simulation audit (the paper's scenarios with the printed gains on the printed and Table-1
plants, gravity as printed and off; then the synthesized gains on the default plant on the
reference and MuJoCo engines). Each :class:`Claim` carries the paper's statement, the
measured value, a verdict and the reason; nothing is typed by hand. Rendering (markdown,
HTML) is here too; writing files is the CLI's job.

Length (about 730 lines): the audit is one table of claims in three sections (model, gains,
simulation) plus its orchestration and Markdown/HTML rendering; each claim's computation sits
next to its verdict rule on purpose. A split into audit/ and render modules is possible later.
"""

from __future__ import annotations

import dataclasses
import html
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.config import PAPER_PRESETS, ObserverParams, PlantParams, Scenario, load_scenario
from twin.control.gains import Gains, paper_gains
from twin.errors import SimulationError, TwinError
from twin.plant.model import derived_matrices, extended_system, make_plant, paper_matrices
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate
from twin.sim.trajectory import Trajectory

__all__ = [
    "CLAIM_FIGURES",
    "NOT_CHECKABLE",
    "NOT_REPRODUCED",
    "REPRODUCED",
    "Claim",
    "Reproduction",
    "RunSpec",
    "claim_figures",
    "claim_kind",
    "figure_caption",
    "gain_audit",
    "model_audit",
    "overview",
    "readme_section",
    "render_html",
    "render_markdown",
    "reproduce",
    "simulation_audit",
]

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_CHECKABLE = "not checkable"

#: Relative agreement at which a printed number counts as equal to a derived one: the paper
#: prints 3-5 significant digits.
PRINT_RTOL = 1e-3
#: Tracking criterion: |y - y_d| <= 1 % of y_d over the last 20 % of the run.
TRACKING_BAND = 0.01
#: Estimation criterion: RMS(σ2 - σ̂2) over the last 20 % below 10 % of RMS(σ2).
ESTIMATION_RATIO = 0.1
#: Below this RMS(σ2) [V] the disturbance has died out and estimation is judged absolutely.
DECAYED_SIGMA_RMS = 1e-2
#: Absolute estimation criterion for a decayed disturbance. [V]
ESTIMATION_ABSOLUTE = 1e-3
#: Real part below which an eigenvalue counts as stable (round-off of eig on 6x6 matrices).
STABLE_TOL = 1e-9
#: Sec. V, Model 2: "the system input signal fluctuates from the range of -0.4 to 0.4". [V]
ITW_INPUT_RANGE = 0.4


@dataclass(frozen=True, slots=True, kw_only=True)
class Claim:
    """One statement of the paper and what `twin` measured.

    Attributes
    ----------
    id
        Stable identifier, e.g. ``"gain/ah/closed-loop-stable"``.
    section
        ``model``, ``gains``, ``synthesis`` or ``simulation``.
    statement
        What the paper says (or implies), with its location.
    measured
        What the computation gave, as text.
    verdict
        :data:`REPRODUCED`, :data:`NOT_REPRODUCED` or :data:`NOT_CHECKABLE`.
    reason
        Why that verdict.
    data
        The numbers behind ``measured`` (JSON-able).
    """

    id: str
    section: str
    statement: str
    measured: str
    verdict: str
    reason: str
    data: Mapping[str, Any] = field(default_factory=dict)
    runs: tuple[str, ...] = ()
    evidence: str = ""
    evidence_reason: str = ""

    @property
    def kind(self) -> str:
        """``paper`` (a claim of the paper) or ``correction`` (the method with the project's
        corrections, docs/errata.md): counted apart in the overview."""
        return claim_kind(self.id)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (a row of ``verdicts.json``)."""
        return {"id": self.id, "section": self.section, "kind": self.kind,
                "statement": self.statement, "measured": self.measured,
                "verdict": self.verdict, "reason": self.reason, "evidence": self.evidence,
                "evidence_reason": self.evidence_reason, "runs": list(self.runs),
                "data": _jsonable(self.data)}


#: Claims that test the method with the project's corrections, not a statement of the paper.
CORRECTION_SUFFIX = "method-works-with-corrections"


def claim_kind(claim_id: str) -> str:
    """``correction`` for the claims of the method with corrections, else ``paper``."""
    return "correction" if claim_id.endswith(CORRECTION_SUFFIX) else "paper"


#: A simulated verdict whose deciding numbers lie within this fraction of their threshold
#: is *weak* evidence: an equally defensible reading of the criterion (tail window, record
#: period, a limit 10 % looser or tighter) could flip it. E.g. AH's printed observer error
#: 0.001029 V against the 0.001 V limit (3 % over) is weak; the observer's blindness
#: (L·B* = 0, gains/ah/observer-sees-disturbance) is the strong evidence behind it.
WEAK_MARGIN = 0.1


def _evidence(pairs: list[tuple[str, float, float]], mode: str) -> tuple[str, str]:
    """(evidence, reason) of a verdict on upper bounds ``value <= threshold``.

    ``pairs`` are (run, value, threshold). ``mode`` ``all``: the claim needs every run to
    pass; ``any``: one passing run suffices. The deciding runs are those whose flip would
    flip the verdict; the evidence is weak when that flip needs only runs within
    :data:`WEAK_MARGIN` of their threshold.
    """
    pairs = [(r, v, th) for r, v, th in pairs if math.isfinite(v) and th > 0]
    if not pairs:
        return "", ""
    passed = [p for p in pairs if p[1] <= p[2]]
    failed = [p for p in pairs if p[1] > p[2]]

    def close(p: tuple[str, float, float]) -> bool:
        return abs(p[1] / p[2] - 1.0) < WEAK_MARGIN

    if mode == "all":
        ok = not failed
        flips = [p for p in passed if close(p)] if ok else (
            failed if all(close(p) for p in failed) else [])
    else:
        ok = bool(passed)
        flips = (passed if all(close(p) for p in passed) else []) if ok else [
            p for p in failed if close(p)]
    if flips:
        run, v, th = flips[0]
        return "weak", (f"{run}: {_fmt(v)} against the threshold {_fmt(th)}, within "
                        f"{100 * WEAK_MARGIN:g} %; a criterion that much looser or tighter "
                        "would flip the verdict")
    return "strong", (f"no deciding number lies within {100 * WEAK_MARGIN:g} % of its "
                      "threshold")


def _jsonable(o: Any) -> Any:
    if isinstance(o, Mapping):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _verdict(ok: bool) -> str:
    return REPRODUCED if ok else NOT_REPRODUCED


def _fmt(v: float) -> str:
    return f"{v:.4g}"


# ----------------------------------------------------------------------------------------
# model audit
# ----------------------------------------------------------------------------------------
_ENTRY_NAMES = {"A": "A", "B": "B", "C": "C"}


def model_audit(*, printed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                table1: PlantParams | None = None, y_d: float = 25.0) -> list[Claim]:
    """Printed A, B, C vs eq. (3) with Table 1, and Table 1's consistency (errata E5-E6)."""
    printed = paper_matrices() if printed is None else printed
    p = PlantParams.table1() if table1 is None else table1
    derived = derived_matrices(p)
    mismatches = []
    for name, P, D in zip("ABC", printed, derived, strict=True):
        P, D = np.atleast_2d(P), np.atleast_2d(D)
        for idx in np.ndindex(P.shape):
            a, b = float(P[idx]), float(D[idx])
            if not math.isclose(a, b, rel_tol=PRINT_RTOL, abs_tol=1e-12):
                where = f"({idx[-1] + 1})" if name != "A" else f"({idx[0] + 1},{idx[1] + 1})"
                mismatches.append({"matrix": name, "entry": where, "printed": a, "derived": b})
    listing = "; ".join(f"{m['matrix']}{m['entry']}: printed {_fmt(m['printed'])}, "
                        f"(3) gives {_fmt(m['derived'])}" for m in mismatches)
    claims = [Claim(
        id="model/printed-matrices", section="model",
        statement="Sec. V: the numeric A, B, C 'are easy to be inferred' from (4) with Table 1.",
        measured=(f"{len(mismatches)} entries differ: {listing}" if mismatches
                  else "all entries agree"),
        verdict=_verdict(not mismatches),
        reason=("printed matrices are not eq. (3) with Table 1 (docs/errata.md#e5)" if mismatches
                else f"every entry within {PRINT_RTOL:g} relative"),
        data={"mismatches": mismatches},
    )]

    A = np.asarray(printed[0])
    coupling_link = A[1, 2] * p.link_inertia  # spring torque per rad seen by the link
    coupling_rotor = -A[3, 2] * p.rotor_inertia  # ... and by the rotor
    restoring = A[1, 0] < 0 and A[3, 2] < 0
    symmetric = math.isclose(coupling_link, coupling_rotor, rel_tol=PRINT_RTOL)
    claims.append(Claim(
        id="model/printed-is-mechanical", section="model",
        statement="Sec. V: the printed A describes the spring-coupled link and rotor of (1).",
        measured=(f"spring constant seen by the link A(2,3)·F = {_fmt(coupling_link)} N·m/rad, "
                  f"by the rotor -A(4,3)·J = {_fmt(coupling_rotor)} N·m/rad; link-side "
                  f"spring {'restoring' if A[1, 0] < 0 else 'anti-restoring'} "
                  f"(A(2,1) = {_fmt(A[1, 0])})"),
        verdict=_verdict(restoring and symmetric),
        reason=("one spring must act with the same K on both bodies and restore both"
                if not (restoring and symmetric) else "consistent two-inertia spring system"),
        data={"link_side": coupling_link, "rotor_side": coupling_rotor,
              "restoring": bool(restoring)},
    ))

    point = p.link_mass * p.link_com**2
    claims.append(Claim(
        id="model/table1-inertia", section="model",
        statement=(f"Table 1: a link of M = {p.link_mass:g} kg, l = {p.link_com:g} m has moment "
                   f"of inertia F = {p.link_inertia:g} kg·m²."),
        measured=f"M·l² = {_fmt(point)} kg·m² against F = {_fmt(p.link_inertia)} kg·m²",
        verdict=_verdict(point <= p.link_inertia * (1 + PRINT_RTOL)),
        reason="the parallel-axis theorem needs F >= M·l² (docs/errata.md#e6)",
        data={"M_l2": point, "F": p.link_inertia},
    ))
    hold = p.link_mass * p.gravity_accel * p.link_com * abs(math.sin(y_d))
    stall = p.stall_torque
    claims.append(Claim(
        id="model/table1-holdable", section="model",
        statement=(f"Sec. V: the link can be held at y_d = {y_d:g} under the input saturation "
                   "|u| <= 1."),
        measured=(f"gravity torque at y_d M·g·l·|sin y_d| = {_fmt(hold)} N·m, largest steady "
                  f"motor torque l_p·ψ·u_max/R_s = {_fmt(stall)} N·m (amplitude M·g·l = "
                  f"{_fmt(p.link_mass * p.gravity_accel * p.link_com)} N·m)"),
        verdict=_verdict(hold <= stall),
        reason="the motor must supply the gravity torque at the target (docs/errata.md#e6)",
        data={"hold_torque": hold, "stall_torque": stall},
    ))
    return claims


# ----------------------------------------------------------------------------------------
# gain audit
# ----------------------------------------------------------------------------------------
def _max_real(M: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(M).real))


def gain_audit(case: str, gains: Gains | None = None,
               synthesis_checks: Callable[[str, Gains], list[Claim]] | None = None
               ) -> list[Claim]:
    """Printed gains of ``case``: closed-loop and observer eigenvalues, L·B*, and (16).

    ``synthesis_checks(case, gains)`` adds the LMI claims when the synthesis module is
    available (see :func:`reproduce`).
    """
    g = paper_gains(case) if gains is None else gains
    K = g.K
    G1 = np.asarray(g.G1) if g.G1 is not None else None
    M1, M2 = np.asarray(g.design_model.M1), np.asarray(g.design_model.M2)
    rows = {}
    for variant in ("paper", "table1"):
        ext = extended_system(make_plant(PlantParams.for_variant(variant)))
        LB = g.L_matrix @ ext.B
        rows[variant] = {
            "max_re_AK": _max_real(ext.A + np.outer(ext.B, K)),
            "max_re_AG1": None if G1 is None else _max_real(ext.A + np.outer(ext.B, G1)),
            "LB": LB.tolist(),
            "max_re_observer": _max_real(M1 + np.outer(LB, M2)),
        }
    pa, tb = rows["paper"], rows["table1"]
    claims = [
        Claim(id=f"gains/{case}/closed-loop-stable", section="gains",
              statement=(f"Sec. V, {case.upper()}: the printed K_P, K_I give 'favorable "
                         "stability' (A* + B*K Hurwitz in the linear region)."),
              measured=(f"max Re eig(A*+B*K) = {_fmt(pa['max_re_AK'])} on the printed "
                        f"matrices, {_fmt(tb['max_re_AK'])} on Table 1's"),
              verdict=_verdict(pa["max_re_AK"] < -STABLE_TOL),
              reason=("judged on the printed matrices (the paper's own model); Table 1's "
                      "shown for reference; docs/errata.md#e21"),
              data=rows),
        Claim(id=f"gains/{case}/observer-sees-disturbance", section="gains",
              statement=(f"Sec. V, {case.upper()}: the DO (9) with the printed L estimates σ2 "
                         "(Figs. 3, 8, 13)."),
              measured=(f"L·B* = {np.round(pa['LB'], 12).tolist()} (printed matrices), "
                        f"{np.round(tb['LB'], 12).tolist()} (Table 1)"),
              verdict=_verdict(any(abs(v) > 0 for v in pa["LB"] + tb["LB"])),
              reason=("with L·B* = 0 the estimate obeys ε̂' = M1 ε̂ - ℵ̂Ψ(ε̂) from ε̂(0) = 0: "
                      "σ̂2 ≡ 0, the observer is blind (docs/errata.md#e12)"
                      if not any(abs(v) > 0 for v in pa["LB"] + tb["LB"])
                      else "L·B* ≠ 0: the innovation reaches the estimate"),
              data={"LB_paper": pa["LB"], "LB_table1": tb["LB"]}),
    ]
    if G1 is not None:
        claims.append(Claim(
            id=f"gains/{case}/auxiliary-feedback-stable", section="gains",
            statement=(f"Sec. V, {case.upper()}: G1 from (16) (the polytopic auxiliary "
                       "feedback, which (16) makes stabilising at its vertex)."),
            measured=(f"max Re eig(A*+B*G1) = {_fmt(pa['max_re_AG1'])} (printed matrices), "
                      f"{_fmt(tb['max_re_AG1'])} (Table 1)"),
            verdict=_verdict(pa["max_re_AG1"] < -STABLE_TOL),
            reason=("vertex 2 of (16) contains sym(A* Q1 + B* V2) + Q1 < 0, i.e. A*+B*G1 "
                    "Hurwitz; docs/errata.md#e21"),
            data={"paper": pa["max_re_AG1"], "table1": tb["max_re_AG1"]}))
    if synthesis_checks is not None:
        claims.extend(synthesis_checks(case, g))
    else:
        claims.append(Claim(
            id=f"gains/{case}/lmi16", section="synthesis",
            statement=f"Sec. V, {case.upper()}: the printed gains solve BLMI (16).",
            measured="the synthesis module is not installed", verdict=NOT_CHECKABLE,
            reason="needs twin.control.synthesis (cvxpy)"))
    return claims


# ----------------------------------------------------------------------------------------
# simulation audit
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class RunSpec:
    """One simulation of the audit."""

    key: str
    case: str
    plant: str
    gravity: bool
    gains: str
    engine: str
    duration: float
    printed_form: bool

    def scenario(self) -> Scenario:
        """The scenario this spec runs."""
        s = load_scenario(f"paper-{self.case}")
        plant = PlantParams.for_variant(self.plant, gravity=self.gravity)
        controller = dataclasses.replace(s.controller, gains=self.gains, anti_windup="none")
        # the report's runs track the 1 rad/s ramp (its numbers predate the planned reference,
        # the shipped scenarios' default)
        reference = dataclasses.replace(s.reference, kind="ramp")
        if self.printed_form:
            # as printed: step reference, observer input u, raw coordinates of the gains
            reference = dataclasses.replace(reference, kind="step", ramp_rate=0.0)
            controller = dataclasses.replace(controller, observer=ObserverParams(
                variant="printed", aleph_sign="printed",
                adaptation_rate=s.controller.observer.adaptation_rate))
        sim = dataclasses.replace(s.simulation, duration=self.duration, engine=self.engine)
        return dataclasses.replace(s, name=self.key, plant=plant, controller=controller,
                                   reference=reference, simulation=sim)


def run_specs(*, quick: bool, engines: tuple[str, ...] = ("reference", "mujoco"),
              cases: tuple[str, ...] = PAPER_PRESETS) -> list[RunSpec]:
    """The audit's runs: printed gains × {paper, table1} × gravity {on, off}, then synthesized."""
    printed_t = 5.0 if quick else 60.0
    design_t = 30.0 if quick else 60.0
    specs = []
    for case in cases:
        for plant in ("paper", "table1"):
            for gravity in (True, False):
                specs.append(RunSpec(
                    key=f"{case}-printed-{plant}-{'gravity' if gravity else 'nogravity'}",
                    case=case, plant=plant, gravity=gravity, gains=f"paper-{case}",
                    engine="reference", duration=printed_t, printed_form=True))
        for engine in engines:
            specs.append(RunSpec(key=f"{case}-synthesized-consistent-{engine}", case=case,
                                 plant="consistent", gravity=True, gains=f"default-{case}",
                                 engine=engine, duration=design_t, printed_form=False))
    return specs


@dataclass(frozen=True, slots=True, kw_only=True)
class RunResult:
    """Outcome of one audit run."""

    spec: RunSpec
    metrics: dict[str, Any]
    diverged: bool
    error: str | None
    trajectory: Trajectory | None


def _run(spec: RunSpec, gains_override: Mapping[str, Gains] | None) -> RunResult:
    s = spec.scenario()
    gains = None
    if gains_override is not None and spec.gains in gains_override:
        gains = gains_override[spec.gains]
    try:
        traj = simulate(s, gains=gains)
    except SimulationError as e:
        traj = e.trajectory
        m = summarize(traj) if traj is not None and traj.t.size > 1 else {}
        return RunResult(spec=spec, metrics=m, diverged=True, error=str(e), trajectory=traj)
    return RunResult(spec=spec, metrics=summarize(traj), diverged=False, error=None,
                     trajectory=traj)


def _tracks(r: RunResult, y_d: float) -> bool:
    return (not r.diverged and bool(r.metrics)
            and r.metrics["tail_max_abs_error"] <= TRACKING_BAND * abs(y_d))


def _estimates(r: RunResult) -> bool:
    m = r.metrics
    if r.diverged or not m:
        return False
    if m["tail_sigma_rms"] < DECAYED_SIGMA_RMS:
        return m["tail_sigma_est_rms_error"] < ESTIMATION_ABSOLUTE
    return m["tail_sigma_est_rms_error"] < ESTIMATION_RATIO * m["tail_sigma_rms"]


def _estimation_threshold(r: RunResult) -> float:
    """The limit :func:`_estimates` holds RMS(σ2 - σ̂2) to for this run. [V]"""
    m = r.metrics
    if not m:
        return math.nan
    if m["tail_sigma_rms"] < DECAYED_SIGMA_RMS:
        return ESTIMATION_ABSOLUTE
    return ESTIMATION_RATIO * m["tail_sigma_rms"]


def _ev(pairs: list[tuple[str, float, float]], mode: str) -> dict[str, str]:
    evidence, reason = _evidence(pairs, mode)
    return {"evidence": evidence, "evidence_reason": reason}


def _run_line(r: RunResult) -> str:
    s = r.spec
    label = f"{s.plant}{'' if s.gravity else ' no-gravity'} {s.engine}"
    if r.diverged:
        return f"{label}: diverged ({r.error})"
    m = r.metrics
    return (f"{label}: tail max|e| {_fmt(m['tail_max_abs_error'])} rad, max|x2| "
            f"{_fmt(m['max_abs_x2'])} rad/s, saturated {100 * m['saturated_fraction']:.1f} %, "
            f"tail RMS(σ2-σ̂2) {_fmt(m['tail_sigma_est_rms_error'])} V")


def simulation_audit(results: list[RunResult], *, y_d: float, x2d: float) -> list[Claim]:
    """Claims about the simulated behaviour, from the finished runs."""
    claims: list[Claim] = []
    cases = sorted({r.spec.case for r in results}, key=PAPER_PRESETS.index)
    for case in cases:
        printed = [r for r in results if r.spec.case == case and r.spec.printed_form]
        design = [r for r in results if r.spec.case == case and not r.spec.printed_form]
        up = case.upper()
        if printed:
            n_track = sum(_tracks(r, y_d) for r in printed)
            claims.append(Claim(
                id=f"simulation/{case}/printed-gains-track", section="simulation",
                statement=(f"Sec. V, {up}, Figs. 5/10/15: with the printed gains y(t) tracks "
                           f"y_d = {y_d:g}."),
                measured=f"{n_track} of {len(printed)} runs track: " + "; ".join(
                    _run_line(r) for r in printed),
                verdict=_verdict(n_track > 0),
                reason=(f"criterion |y - y_d| <= {100 * TRACKING_BAND:g} % of y_d over the last "
                        "20 %; runs as printed: step y_d, observer input u, printed plant "
                        "and Table 1's, gravity as printed and off; docs/errata.md#e21, "
                        "#e22"),
                data={r.spec.key: {"diverged": r.diverged, **r.metrics} for r in printed},
                runs=tuple(r.spec.key for r in printed),
                **_ev([(r.spec.key, r.metrics.get("tail_max_abs_error", math.nan),
                        TRACKING_BAND * abs(y_d)) for r in printed if not r.diverged], "any")))
            ok_x2 = [not r.diverged and r.metrics.get("max_abs_x2", math.inf) <= x2d
                     for r in printed]
            claims.append(Claim(
                id=f"simulation/{case}/printed-gains-velocity-bound", section="simulation",
                statement=f"Theorem 2 / Sec. V, {up}: |x2(t)| <= x_2d = {x2d:g} rad/s.",
                measured="max|x2| = " + ", ".join(
                    f"{_fmt(r.metrics.get('max_abs_x2', math.nan))} ({r.spec.plant}"
                    f"{'' if r.spec.gravity else ' no-g'})" for r in printed),
                verdict=_verdict(all(ok_x2)),
                reason="every printed-gain run must respect the bound Theorem 2 guarantees",
                data={r.spec.key: r.metrics.get("max_abs_x2") for r in printed},
                runs=tuple(r.spec.key for r in printed),
                **_ev([(r.spec.key, r.metrics.get("max_abs_x2", math.nan), x2d)
                       for r in printed if not r.diverged], "all")))
            n_est = sum(_estimates(r) for r in printed)
            claims.append(Claim(
                id=f"simulation/{case}/printed-gains-estimate", section="simulation",
                statement=(f"Sec. V, {up}, Figs. 3/8/13: the DO estimate σ̂2 follows σ2 "
                           "'after a period of time'."),
                measured=f"{n_est} of {len(printed)} runs estimate: " + ", ".join(
                    f"{_fmt(r.metrics.get('tail_sigma_est_rms_error', math.nan))} V vs RMS(σ2) "
                    f"{_fmt(r.metrics.get('tail_sigma_rms', math.nan))} V" for r in printed),
                verdict=_verdict(n_est > 0),
                reason=(f"criterion RMS(σ2-σ̂2) < {ESTIMATION_RATIO:g}·RMS(σ2) over the last "
                        f"20 % (< {ESTIMATION_ABSOLUTE:g} V once RMS(σ2) < "
                        f"{DECAYED_SIGMA_RMS:g} V); the printed L is blind, "
                        "docs/errata.md#e12"),
                data={r.spec.key: {"value": r.metrics.get("tail_sigma_est_rms_error"),
                                   "threshold": _estimation_threshold(r)} for r in printed},
                runs=tuple(r.spec.key for r in printed),
                **_ev([(r.spec.key, r.metrics.get("tail_sigma_est_rms_error", math.nan),
                        _estimation_threshold(r)) for r in printed if r.metrics], "any")))
            if case == "itw":
                paper_runs = [r for r in printed if r.spec.plant == "paper" and r.spec.gravity]
                if paper_runs and paper_runs[0].trajectory is not None:
                    r = paper_runs[0]
                    v = r.trajectory.applied
                    tail = r.trajectory.t >= 0.8 * r.trajectory.t[-1]
                    lo, hi = float(np.min(v[tail])), float(np.max(v[tail]))
                    claims.append(Claim(
                        id="simulation/itw/input-range", section="simulation",
                        statement=("Sec. V, Model 2, Fig. 9: 'the system input signal "
                                   f"fluctuates from the range of -{ITW_INPUT_RANGE:g} to "
                                   f"{ITW_INPUT_RANGE:g}'."),
                        measured=(("applied input over the last 20 % constant at "
                                   f"{_fmt(lo)} V, saturated throughout" if lo == hi else
                                   f"applied input over the last 20 % between {_fmt(lo)} "
                                   f"and {_fmt(hi)} V")
                                  + " (printed matrices, gravity on)"),
                        verdict=_verdict(lo >= -ITW_INPUT_RANGE and hi <= ITW_INPUT_RANGE),
                        reason="range of sat(u + σ2) in the settled part of the printed run",
                        data={"min": lo, "max": hi}, runs=(r.spec.key,),
                        **_ev([(r.spec.key, max(abs(lo), abs(hi)), ITW_INPUT_RANGE)],
                              "all")))
        if design:
            n_track = sum(_tracks(r, y_d) and r.metrics["max_abs_x2"] <= x2d
                          and _estimates(r) for r in design)
            claims.append(Claim(
                id=f"simulation/{case}/method-works-with-corrections", section="simulation",
                statement=(f"Sec. V / VI, {up}: the DOBC method achieves tracking, |x2| <= "
                           f"x_2d and disturbance estimation (here: gains synthesized by "
                           f"`twin synthesize`, on the physically consistent plant)."),
                measured=f"{n_track} of {len(design)} runs meet all three: " + "; ".join(
                    _run_line(r) for r in design),
                verdict=_verdict(n_track == len(design)),
                reason=("with the documented departures: V3 free in (16), error "
                        "coordinates, ramp reference, saturation-aware observer; on both "
                        "engines; docs/errata.md#e14, #e18, #e22, #e23"),
                data={r.spec.key: {"diverged": r.diverged, **r.metrics} for r in design},
                runs=tuple(r.spec.key for r in design),
                **_ev([p for r in design if r.metrics for p in (
                    (r.spec.key, r.metrics["tail_max_abs_error"], TRACKING_BAND * abs(y_d)),
                    (r.spec.key, r.metrics["max_abs_x2"], x2d),
                    (r.spec.key, r.metrics["tail_sigma_est_rms_error"],
                     _estimation_threshold(r)))], "all")))
    return claims


# ----------------------------------------------------------------------------------------
# orchestration and rendering
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True)
class Reproduction:
    """Result of :func:`reproduce`."""

    claims: list[Claim]
    runs: list[RunResult]
    quick: bool

    def counts(self) -> dict[str, int]:
        """Number of claims per verdict (the paper's and the corrections' together)."""
        out = {REPRODUCED: 0, NOT_REPRODUCED: 0, NOT_CHECKABLE: 0}
        for c in self.claims:
            out[c.verdict] += 1
        return out

    def overview(self) -> dict[str, dict[str, int]]:
        """Counts per verdict of the paper's claims and, apart, of the method with corrections."""
        return overview([c.to_dict() for c in self.claims])

    def verdicts(self) -> dict[str, Any]:
        """``verdicts.json`` content."""
        return {"quick": self.quick, "counts": self.counts(), "overview": self.overview(),
                "claims": [c.to_dict() for c in self.claims]}


def overview(claims: list[Mapping[str, Any]]) -> dict[str, dict[str, int]]:
    """``{"paper": counts, "corrections": counts}`` of claim dicts (kind read from the id)."""
    out = {k: {REPRODUCED: 0, NOT_REPRODUCED: 0, NOT_CHECKABLE: 0}
           for k in ("paper", "corrections")}
    for c in claims:
        key = "corrections" if claim_kind(c["id"]) == "correction" else "paper"
        out[key][c["verdict"]] += 1
    return out


#: Figures shown next to each kind of simulation claim (by the claim id's last part).
CLAIM_FIGURES = {
    "printed-gains-track": ("output",),
    "printed-gains-velocity-bound": ("states",),
    "printed-gains-estimate": ("disturbance",),
    "input-range": ("input",),
    CORRECTION_SUFFIX: ("output", "disturbance"),
}


def claim_figures(claim: Claim | Mapping[str, Any]) -> list[tuple[str, str]]:
    """(run key, figure name) pairs shown with ``claim`` (see :data:`CLAIM_FIGURES`)."""
    cid = claim.id if isinstance(claim, Claim) else claim["id"]
    runs = claim.runs if isinstance(claim, Claim) else claim.get("runs", ())
    names = CLAIM_FIGURES.get(cid.rsplit("/", 1)[-1], ())
    return [(run, name) for run in runs for name in names]


_FIGURE_WHAT = {"output": "output y against r and y_d, and |e| on a log scale",
                "states": "states, |q̇| against ±x_2d",
                "disturbance": "σ2, its estimate σ̂2 and |σ2 - σ̂2|",
                "input": "command u and applied sat(u + σ2) against ±u_max"}


def figure_caption(run: str, name: str) -> str:
    """Caption of figure ``name`` of run ``run`` (the run key says case, gains, plant)."""
    return f"{_FIGURE_WHAT.get(name, name)} — run `{run}`"


def _synthesis_checks() -> Callable[[str, Gains], list[Claim]] | None:
    """The LMI claims of the gain audit, or None without the synthesis module (cvxpy)."""
    try:
        from twin.control import synthesis
    except ImportError:
        return None
    from twin.config import SynthesisParams
    from twin.control.integrity import load_checked_gains
    from twin.errors import SynthesisError

    def checks(case: str, g: Gains) -> list[Claim]:
        up = case.upper()
        out = []
        if case == "ah":
            verdicts = {}
            for variant in ("paper", "table1"):
                try:
                    synthesis.synthesize(PlantParams.for_variant(variant), g.design_model,
                                         SynthesisParams.printed(certification=None))
                    verdicts[variant] = {"status": "optimal", "feasible": True}
                except SynthesisError as e:
                    verdicts[variant] = {"status": e.status, "feasible": False,
                                         "min_t": None if e.margin is None else -e.margin}
            feasible = all(v["feasible"] for v in verdicts.values())
            out.append(Claim(
                id="synthesis/ah/printed-v3-lmi16", section="synthesis",
                statement=("Sec. V, Model 1: with the 'preselected' V3, BLMI (16) gives the "
                           "printed K_P, K_I, L, G1."),
                measured="; ".join(
                    f"{k}: status {v['status']}" + (f", min t = {v['min_t']:+.4g}"
                                                    if v.get("min_t") is not None else "")
                    for k, v in verdicts.items()),
                verdict=_verdict(feasible),
                reason=("(16) with V3 fixed is an LMI; min t > 0 means no Q1, P2, V1, V2 "
                        "exist (the printed V3 makes V3 B* = 0; docs/errata.md#e18 to #e20)"),
                data=verdicts))
        else:
            out.append(Claim(
                id=f"synthesis/{case}/printed-v3-lmi16", section="synthesis",
                statement=f"Sec. V, {up}: the gains come from (16) with a preselected V3.",
                measured="V3 is printed only for Model 1 (AH)", verdict=NOT_CHECKABLE,
                reason="no V3 to fix"))
        res = synthesis.fixed_gains_lmi16(g, PlantParams.paper(), SynthesisParams.printed())
        tb = synthesis.fixed_gains_lmi16(g, PlantParams.table1(), SynthesisParams.printed())
        if not res.get("applicable", False):
            out.append(Claim(
                id=f"synthesis/{case}/printed-gains-satisfy-16", section="synthesis",
                statement=f"Sec. V, {up}: the printed K, L, G1 satisfy (16).",
                measured=res.get("reason", ""), verdict=NOT_CHECKABLE,
                reason="(16) is bilinear for these gains"))
        else:
            def line(r):
                return f"status {r['status']}" + (f", min t = {r['t']:+.4g}"
                                                  if r.get("t") is not None else "")

            out.append(Claim(
                id=f"synthesis/{case}/printed-gains-satisfy-16", section="synthesis",
                statement=(f"Sec. V, {up}: the printed K, L, G1 satisfy (16) (Theorem 1) for "
                           "some P1 = Q1⁻¹ > 0, P2 > 0."),
                measured=f"printed matrices: {line(res)}; Table 1: {line(tb)}",
                verdict=_verdict(res["holds"]),
                reason=("min t s.t. every vertex of (16) ⪯ t I with V1 = K Q1, V2 = G1 Q1, "
                        "V3 = P2 L (an LMI since L B* = 0), printed ϖ's, decay 1; judged on "
                        "the printed matrices"),
                data={"paper": res, "table1": tb}))
        s = load_scenario(f"paper-{case}")
        try:
            design = load_checked_gains(f"default-{case}", disturbance=case, plant=s.plant)
        except TwinError as e:
            out.append(Claim(
                id=f"synthesis/{case}/theorem2-certificate", section="synthesis",
                statement=f"Theorem 2, {up}: |x2| <= x_2d is guaranteed by (16), (29), (30).",
                measured=str(e), verdict=NOT_CHECKABLE, reason="no synthesized gains"))
            return out
        a = synthesis.analyse(design, s.plant, reference=s.reference, x0=s.simulation.x0)
        summ = a.get("summary", {})
        slab, x2b = summ.get("max_abs_G_rho_on_E"), summ.get("x2_bound_on_E")
        out.append(Claim(
            id=f"synthesis/{case}/theorem2-certificate", section="synthesis",
            statement=(f"Theorem 2, {up}: the design guarantees |x2(t)| <= x_2d = "
                       f"{s.reference.x2d:g} rad/s and convergence, the polytopic model "
                       "being valid on the invariant ellipsoid."),
            measured=(f"synthesized gains {design.name}: Lyapunov LMIs of all 4 vertices "
                      f"{'hold' if summ.get('lyapunov_4_vertices') else 'fail'}; smallest "
                      f"max|Gρ| on an invariant E = "
                      f"{'n/a' if slab is None else _fmt(slab)} (<= 1 needed); smallest "
                      f"|x2| bound on E containing ρ0 = {'n/a' if x2b is None else _fmt(x2b)}"),
            verdict=_verdict(bool(summ.get("theorem2_certificate"))),
            reason=("full certificate = 4 vertices + E in L(G) + ρ0 in E; with G = [G1, M2] "
                    "it needs |M2 ε0| <= 1 (Cauchy-Schwarz), but |M2 ε0| = "
                    f"{abs(float(np.dot(s.disturbance.M2, s.disturbance.eps0))):.3g} "
                    "(docs/errata.md#e16)"),
            data=_jsonable(a.get("summary", {}))))
        return out

    return checks


def reproduce(*, quick: bool = False, printed_gains: Mapping[str, Gains] | None = None,
              engines: tuple[str, ...] = ("reference", "mujoco"),
              cases: tuple[str, ...] = PAPER_PRESETS,
              progress: Callable[[str, float], None] | None = None) -> Reproduction:
    """Run the whole audit.

    Parameters
    ----------
    quick
        Shorter runs (printed-gain runs 5 s, synthesized runs 30 s) so that the command is
        usable in tests; verdicts keep their criteria.
    printed_gains
        Replacement for the printed gains by case (``{"ah": Gains}``), e.g. to show that a
        verdict follows its input.
    engines
        Engines of the synthesized-gain runs.
    cases
        Paper cases to audit.
    progress
        ``progress(label, fraction)`` after each step.
    """
    printed_gains = dict(printed_gains or {})
    claims = model_audit()
    checks = _synthesis_checks()
    for case in cases:
        claims.extend(gain_audit(case, printed_gains.get(case), checks))
    specs = run_specs(quick=quick, engines=engines, cases=cases)
    override = {f"paper-{c}": g for c, g in printed_gains.items()}
    results = []
    for i, spec in enumerate(specs):
        if progress is not None:
            progress(spec.key, i / len(specs))
        try:
            results.append(_run(spec, override))
        except TwinError as e:  # e.g. default gains missing, engine refused
            results.append(RunResult(spec=spec, metrics={}, diverged=False, error=str(e),
                                     trajectory=None))
    if progress is not None:
        progress("done", 1.0)
    ref = load_scenario("paper-ah").reference
    claims.extend(simulation_audit([r for r in results if r.trajectory is not None],
                                   y_d=ref.y_d, x2d=ref.x2d))
    failed = [r for r in results if r.trajectory is None]
    for r in failed:
        claims.append(Claim(
            id=f"simulation/{r.spec.key}/run", section="simulation",
            statement=f"run {r.spec.key}", measured=r.error or "no trajectory",
            verdict=NOT_CHECKABLE, reason="the run could not be made"))
    return Reproduction(claims=claims, runs=results, quick=quick)


_BADGE = {REPRODUCED: "✅ reproduced", NOT_REPRODUCED: "❌ not reproduced",
          NOT_CHECKABLE: "➖ not checkable"}


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


_SECTIONS = (("model", "The model (Table 1, eq. (4))"),
             ("gains", "The printed gains"),
             ("synthesis", "The LMIs (16), (29), (30)"),
             ("simulation", "The simulations of Sec. V"))


def _overview_lines(ov: Mapping[str, Mapping[str, int]]) -> list[str]:
    p, k = ov["paper"], ov["corrections"]
    return [
        "| | reproduced | not reproduced | not checkable |",
        "|---|---:|---:|---:|",
        f"| the paper's claims | {p[REPRODUCED]} | {p[NOT_REPRODUCED]} | {p[NOT_CHECKABLE]} |",
        f"| the method with corrections (the project's readings, docs/errata.md) | "
        f"{k[REPRODUCED]} | {k[NOT_REPRODUCED]} | {k[NOT_CHECKABLE]} |",
    ]


def render_markdown(rep: Reproduction,
                    figures: Mapping[str, list[tuple[str, str]]] | None = None) -> str:
    """``report.md``: the overview, then one section per claim with its figures.

    ``figures`` maps a claim id to ``(relative PNG path, caption)`` pairs.
    """
    figures = figures or {}
    ov = rep.overview()
    weak = [c for c in rep.claims if c.evidence == "weak"]
    lines = [
        "# Does the paper reproduce?",
        "",
        "Zhou, Lin, Yi, *Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based "
        "Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint*, "
        "IEEE Access. Every verdict below was computed by `twin reproduce`"
        + (" in --quick mode (shortened runs; figures of the shortened runs)."
           if rep.quick else "."),
        "",
        "## Overview",
        "",
        f"**The paper's claims: {ov['paper'][REPRODUCED]} reproduced, "
        f"{ov['paper'][NOT_REPRODUCED]} not reproduced, {ov['paper'][NOT_CHECKABLE]} not "
        f"checkable.** The method with the project's corrections, counted apart: "
        f"{ov['corrections'][REPRODUCED]} of {sum(ov['corrections'].values())} reproduced.",
        "",
        *_overview_lines(ov),
        "",
        f"Evidence: a simulated verdict that would flip if its deciding numbers moved by "
        f"{100 * WEAK_MARGIN:g} % against their thresholds is marked *weak* (an equally "
        f"defensible criterion could flip it): {len(weak)} of the verdicts"
        + (": " + ", ".join(f"`{c.id}`" for c in weak) if weak else "") + ". Claims of "
        "the model, gains and LMIs are exact computations and are not graded.",
        "",
    ]
    fig_no = 0
    for section, title in _SECTIONS:
        claims = [c for c in rep.claims if c.section == section and c.kind == "paper"]
        if not claims:
            continue
        lines += [f"## {title}", ""]
        for cl in claims:
            fig_no = _claim_md(lines, cl, figures.get(cl.id, []), fig_no)
    corrections = [c for c in rep.claims if c.kind == "correction"]
    if corrections:
        lines += ["## The method with corrections", "",
                  "Not claims of the paper: the same method with the departures documented in "
                  "docs/errata.md, checked the same way.", ""]
        for cl in corrections:
            fig_no = _claim_md(lines, cl, figures.get(cl.id, []), fig_no)
    return "\n".join(lines).rstrip("\n") + "\n"


def _claim_md(lines: list[str], cl: Claim, figs: list[tuple[str, str]], fig_no: int) -> int:
    lines += [f"### `{cl.id}` — {_BADGE[cl.verdict]}", "",
              f"- **Paper:** {cl.statement}",
              f"- **Measured:** {cl.measured}",
              f"- **Why this verdict:** {cl.reason}"]
    if cl.evidence:
        lines.append(f"- **Evidence:** {cl.evidence} — {cl.evidence_reason}")
    lines.append("")
    for path, caption in figs:
        fig_no += 1
        lines += [f"![Figure {fig_no}]({path})", "", f"*Figure {fig_no}. {caption}.*", ""]
    return fig_no


def render_html(rep: Reproduction, figures: Mapping[str, list[tuple[str, str, str]]] | None = None
                ) -> str:
    """``report.html``: the overview, then each claim with its figures embedded.

    ``figures`` maps a claim id to ``(name, base64 PNG, caption)`` triples.
    """
    figures = figures or {}
    ov = rep.overview()
    overview_rows = "".join(
        f"<tr><td>{label}</td><td>{ov[k][REPRODUCED]}</td><td>{ov[k][NOT_REPRODUCED]}</td>"
        f"<td>{ov[k][NOT_CHECKABLE]}</td></tr>"
        for k, label in (("paper", "the paper's claims"),
                         ("corrections", "the method with corrections")))
    parts = []
    fig_no = 0
    for cl in sorted(rep.claims, key=lambda c: c.kind == "correction"):
        imgs = ""
        for name, b64, caption in figures.get(cl.id, []):
            fig_no += 1
            imgs += (f"<figure><img src='data:image/png;base64,{b64}' alt='{html.escape(name)}'>"
                     f"<figcaption>Figure {fig_no}. {html.escape(caption)}</figcaption>"
                     "</figure>")
        ev = (f"<p><b>Evidence:</b> {html.escape(cl.evidence)} — "
              f"{html.escape(cl.evidence_reason)}</p>" if cl.evidence else "")
        parts.append(
            f"<section class='{cl.verdict.replace(' ', '-')}'>"
            f"<h3><code>{html.escape(cl.id)}</code> — {html.escape(_BADGE[cl.verdict])}"
            f"{' (the method with corrections)' if cl.kind == 'correction' else ''}</h3>"
            f"<p><b>Paper:</b> {html.escape(cl.statement)}</p>"
            f"<p><b>Measured:</b> {html.escape(cl.measured)}</p>"
            f"<p><b>Why this verdict:</b> {html.escape(cl.reason)}</p>{ev}{imgs}</section>")
    body = "\n".join(parts)
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>twin: does the paper reproduce?</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 1200px; }}
table {{ border-collapse: collapse; }}
td, th {{ border: 1px solid #ccc; padding: 4px 6px; font-size: 13px; }}
section {{ border-left: 6px solid #ccc; padding-left: 10px; margin: 1.2em 0; }}
section.reproduced {{ border-color: #3a7; }} section.not-reproduced {{ border-color: #c55; }}
figure {{ display: inline-block; margin: 4px; }} img {{ max-width: 560px; }}
</style></head><body>
<h1>Does the paper reproduce?</h1>
<p>{'--quick: shortened runs. ' if rep.quick else ''}Counts of the paper's claims, and apart
those of the method with the project's corrections (docs/errata.md):</p>
<table><tr><th></th><th>reproduced</th><th>not reproduced</th><th>not checkable</th></tr>
{overview_rows}</table>
<p>A simulated verdict that would flip if its deciding numbers moved by
{100 * WEAK_MARGIN:g} % against their thresholds is marked weak.</p>
{body}
</body></html>
"""


def readme_section(verdicts: Mapping[str, Any]) -> str:
    """The README's "Does the paper reproduce?" summary, generated from ``verdicts.json``."""
    ov = overview(verdicts["claims"])
    p, k = ov["paper"], ov["corrections"]
    lines = [
        f"The paper's claims: {p[REPRODUCED]} reproduced, {p[NOT_REPRODUCED]} not reproduced, "
        f"{p[NOT_CHECKABLE]} not checkable"
        + (" (quick run)" if verdicts.get("quick") else "")
        + f". The method with the project's corrections, counted apart: {k[REPRODUCED]} of "
        f"{sum(k.values())} reproduced. Full report with figures: "
        "[docs/reproduction/report.md](docs/reproduction/report.md).",
        "",
        "| claim | verdict | measured |",
        "|---|---|---|",
    ]
    for cl in verdicts["claims"]:
        measured = cl["measured"]
        if len(measured) > 160:
            measured = measured[:157] + "..."
        lines.append(f"| `{cl['id']}` | {_BADGE[cl['verdict']]} | {_md_cell(measured)} |")
    return "\n".join(lines) + "\n"
