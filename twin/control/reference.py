"""The reference the controller tracks, sampled at the control ticks before the run.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access, eq. (6) (e = y - y_d) and (10). As printed the reference is the constant y_d (a
step); the other kinds are documented departures (``docs/errata.md`` E22).

Like the disturbance realisation, the reference is computed once before the run
(:func:`sample_reference`) and read by the controller at each control sample j (t_j =
j·T): a :class:`SampledReference` holds, per sample, the link-angle reference r and its
derivatives ṙ, r̈, the state reference of the feedback x_ref (5) and a feedforward voltage
v_ff. After its last row a reference holds that row (a step is one row; a ramp ends when it
reaches y_d), so tables stay as short as the move.

The controller reads a row through :meth:`SampledReference.table` (shape (n, REF_WIDTH),
columns ``REF_*``); both loops (:mod:`twin.sim.loop` and the compiled kernels) pass the same
table to :func:`twin.control.controller.dobc_sample`.

Adding a kind: add its name to ``ReferenceKind`` (and its options to
:class:`twin.config.ReferenceParams`), write a builder ``(params, context) ->
SampledReference`` and register it in :data:`REFERENCE_BUILDERS`. Layer 3 (control).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from twin.config import ReferenceParams, Scenario
from twin.errors import ConfigError, ParameterError, PlanningError
from twin.plant.model import Plant, make_plant

__all__ = [
    "REFERENCE_BUILDERS",
    "REF_FF",
    "REF_R",
    "REF_R_DDOT",
    "REF_R_DOT",
    "REF_STATE",
    "REF_WIDTH",
    "ReferenceContext",
    "SampledReference",
    "planned_reference",
    "ramp_reference",
    "reference_value",
    "sample_reference",
    "scenario_reference",
    "shipped_bound",
    "step_reference",
]

# Columns of a reference table row.
REF_R = 0  # r [rad]
REF_R_DOT = 1  # ṙ [rad/s]
REF_R_DDOT = 2  # r̈ [rad/s²]
REF_STATE = 3  # x_ref (5 columns, 3..7): the state reference of the feedback
REF_FF = 8  # feedforward voltage v_ff [V]
REF_WIDTH = 9


def reference_value(t: float, start: float, target: float, rate: float) -> float:
    """Reference r(t): ``target`` for ``rate`` <= 0, else a ramp from ``start`` at ``rate``.

    The ramp moves towards ``target`` at ``rate`` [rad/s] and stays there once reached.
    """
    if rate <= 0.0:
        return target
    distance = target - start
    travelled = rate * t
    if travelled >= abs(distance):
        return target
    return start + math.copysign(travelled, distance)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class SampledReference:
    """The reference at control samples j = 0..n-1 (t_j = j·period), held after row n-1.

    Attributes
    ----------
    kind
        Which builder made it (``step``, ``ramp``, ...).
    period
        Control period T. [s]
    r, r_dot, r_ddot : ndarray, shape (n,)
        Link-angle reference and its first two derivatives. [rad, rad/s, rad/s²]
    state : ndarray, shape (n, 5)
        State reference x_ref of the feedback u = K (χ̄ - χ̄_ref) of (10); for step and
        ramp [r, 0, r, 0, 0] (the error coordinates of :mod:`twin.control.gains`).
        [rad, rad/s, rad, rad/s, A]
    feedforward : ndarray, shape (n,)
        Voltage added to u (0 for step and ramp). [V]
    info
        Builder-specific facts (e.g. the planned move's horizon), JSON-able.
    """

    kind: str
    period: float
    r: np.ndarray
    r_dot: np.ndarray
    r_ddot: np.ndarray
    state: np.ndarray
    feedforward: np.ndarray
    info: dict = field(default_factory=dict)
    _table: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = self.r.shape[0]
        if n < 1:
            raise ConfigError(f"a sampled reference must have at least one sample; got {n}")
        shapes = {"r_dot": self.r_dot.shape, "r_ddot": self.r_ddot.shape,
                  "feedforward": self.feedforward.shape, "state": self.state.shape}
        want = {"r_dot": (n,), "r_ddot": (n,), "feedforward": (n,), "state": (n, 5)}
        for name, shape in shapes.items():
            if shape != want[name]:
                raise ConfigError(f"sampled reference {name} must have shape {want[name]}; "
                                  f"got {shape}")

    @property
    def n_samples(self) -> int:
        """Rows of the table (the reference holds the last one afterwards)."""
        return int(self.r.shape[0])

    def table(self) -> np.ndarray:
        """The rows as one C-contiguous (n, :data:`REF_WIDTH`) array (columns ``REF_*``).

        Built once and kept (read-only: every consumer only reads it). A planned move's table
        is ~200,000 rows (15 MB); a campaign asks for it twice a run, and rebuilding it was a
        tenth of the robustness campaign's time.
        """
        if self._table is not None:
            return self._table
        out = np.empty((self.n_samples, REF_WIDTH))
        out[:, REF_R] = self.r
        out[:, REF_R_DOT] = self.r_dot
        out[:, REF_R_DDOT] = self.r_ddot
        out[:, REF_STATE:REF_STATE + 5] = self.state
        out[:, REF_FF] = self.feedforward
        out.setflags(write=False)
        object.__setattr__(self, "_table", out)
        return out

    def at(self, t: np.ndarray) -> np.ndarray:
        """r at times ``t`` (the sample at or before each t, held after the table). [rad]"""
        j = np.clip(np.floor(np.asarray(t) / self.period + 1e-9).astype(int), 0,
                    self.n_samples - 1)
        return self.r[j]


def _tracking(kind: str, period: float, r: np.ndarray, r_dot: np.ndarray,
              info: dict | None = None) -> SampledReference:
    """A reference tracked in error coordinates: x_ref = [r, 0, r, 0, 0], no feedforward."""
    n = r.shape[0]
    state = np.zeros((n, 5))
    state[:, 0] = r
    state[:, 2] = r
    return SampledReference(kind=kind, period=period, r=r, r_dot=r_dot, r_ddot=np.zeros(n),
                            state=state, feedforward=np.zeros(n), info=info or {})


def step_reference(y_d: float, period: float) -> SampledReference:
    """The printed reference: r = y_d from the first sample (one row, held). Eq. (6)."""
    return _tracking("step", float(period), np.array([float(y_d)]), np.zeros(1))


def ramp_reference(start: float, y_d: float, rate: float, period: float,
                   n_max: int | None = None) -> SampledReference:
    """A ramp from ``start`` to ``y_d`` at ``rate`` [rad/s], sampled at j·period; ends at y_d.

    Sample j is :func:`reference_value` (j·T, start, y_d, rate), computed vectorised with the
    same IEEE operations (so equal to it bit for bit); ṙ is ±rate while moving and 0 from the
    first sample at y_d on (r̈ = 0: its impulses at the corners are not sampled). A rate <= 0
    is the step. ``n_max`` (the run's control samples) caps the rows: a ramp that ends after
    the run is sampled only while the run lasts (a slow ramp to a far y_d would otherwise be
    billions of rows); ``info["end_time"]`` is the ramp's own end either way.
    """
    start, y_d, rate, period = float(start), float(y_d), float(rate), float(period)
    if rate <= 0.0:
        return step_reference(y_d, period)
    distance = y_d - start
    n = math.ceil(abs(distance) / (rate * period)) + 2
    if n_max is not None:
        n = min(n, max(int(n_max), 1))
    travelled = rate * (np.arange(n, dtype=float) * period)
    done = travelled >= abs(distance)
    reached = bool(done.any())
    last = int(np.argmax(done)) if reached else n - 1  # the first sample at y_d
    r = start + np.copysign(travelled[:last + 1], distance)
    r_dot = np.full(last + 1, math.copysign(rate, distance))
    if reached:
        r[last] = y_d
        r_dot[last] = 0.0
        end = last
    else:  # the first j with rate·(j·T) >= |distance|, as the vectorised test decides it
        end = math.ceil(abs(distance) / (rate * period))
        while end > 0 and rate * ((end - 1) * period) >= abs(distance):
            end -= 1
        while rate * (end * period) < abs(distance):
            end += 1
    return _tracking("ramp", period, r, r_dot, {"start": start, "rate": rate,
                                                "end_time": end * period})


@dataclass(frozen=True, slots=True, kw_only=True)
class ReferenceContext:
    """What a reference builder may read besides the ``[reference]`` table.

    Attributes
    ----------
    x0 : (5,)
        Initial plant state of the run. [rad, rad/s, rad, rad/s, A]
    period
        Control period T. [s]
    n_samples
        Control samples of the run (a builder may return fewer rows; the last is held).
    plant
        The plant the controller is designed for (the nominal one).
    """

    x0: tuple[float, ...]
    period: float
    n_samples: int
    plant: Plant


ReferenceBuilder = Callable[[ReferenceParams, ReferenceContext], SampledReference]


#: Planned references kept in this process, by request (a plan costs seconds of convex
#: solves; campaigns and tests run the same nominal scenario many times).
_PLAN_CACHE: dict[tuple, SampledReference] = {}
#: Plans kept at most (each holds ~10 arrays of one row per control sample).
_PLAN_CACHE_SIZE = 8
#: Format tag of a shipped plan file (``twin/control/data/plans/*.json``).
PLAN_FORMAT = "twin-plan-1"


def plan_request(plant: Plant, x0: Sequence[float], y_d: float, *, x2_max: float,
                 voltage_margin: float, velocity_margin: float, horizon_factor: float,
                 planning_dt: float) -> dict:
    """The request a plan answers, as JSON-able data (what a shipped plan is matched on)."""
    return json.loads(json.dumps({
        "plant": dataclasses.asdict(plant.params), "x0": [float(v) for v in x0],
        "y_d": float(y_d), "x2_max": float(x2_max), "voltage_margin": float(voltage_margin),
        "velocity_margin": float(velocity_margin), "horizon_factor": float(horizon_factor),
        "planning_dt": float(planning_dt)}))


def plan_record(plan, request: dict) -> dict:
    """A solved plan (:class:`twin.control.planning.PlannedReference`) as a shippable record.

    The knots, their voltage and held gravity are what :func:`_from_record` samples again on
    any control grid; floats are written with ``repr`` precision, so they load back exactly.
    """
    return {
        "format": PLAN_FORMAT, "request": request,
        "knots": plan.knots.tolist(), "voltage": plan.knot_voltage.tolist(),
        "gravity": plan.knot_gravity.tolist(), "v_final": float(plan.v_final),
        "h_rest": float(plan.rest_gravity),
        "info": _plan_info(plan),
    }


def _plan_info(plan) -> dict:
    from twin.control.planning import check_reference

    check = check_reference(plan)
    return {"min_time_bound": plan.bound.time, "min_time_bound_gravity": plan.bound.gravity,
            "horizon": plan.horizon, "planning_dt": plan.dt, "v_limit": plan.v_limit,
            "x2_limit": plan.x2_limit, "horizon_factor": plan.horizon_factor,
            "scp_iterations": plan.iterations,
            "max_abs_jerk": float(np.max(np.abs(plan.jerk))),
            "voltage_excess": check.voltage_excess, "velocity_excess": check.velocity_excess,
            "terminal_error": check.terminal_error}


def _shipped_plans() -> list[dict]:
    from importlib import resources

    out = []
    folder = resources.files("twin.control.data").joinpath("plans")
    if folder.is_dir():
        for f in sorted(folder.iterdir(), key=lambda f: f.name):
            if f.name.endswith(".json"):
                out.append(json.loads(f.read_text(encoding="utf-8")))
    return out


def _from_record(plant: Plant, rec: dict, period: float, source: str) -> SampledReference:
    from twin.control.planning.sampling import sample_knots

    info = dict(rec["info"])
    states, volts, r_ddot, _ = sample_knots(
        plant, np.asarray(rec["knots"], dtype=float), np.asarray(rec["voltage"], dtype=float),
        np.asarray(rec["gravity"], dtype=float), dt=info["planning_dt"], control_period=period,
        v_final=rec["v_final"], h_rest=rec["h_rest"])
    info["source"] = source
    return SampledReference(kind="planned", period=float(period), r=states[:, 0].copy(),
                            r_dot=states[:, 1].copy(), r_ddot=r_ddot, state=states,
                            feedforward=volts, info=info)


def shipped_bound(plant: Plant, x0: Sequence[float], y_d: float, x2_max: float
                  ) -> float | None:
    """The minimum-time bound of a shipped plan for this move, if one was shipped. [s]

    Matches plant parameters, x0, y_d and x2_max (the bound does not depend on the plan's
    margins); None when no shipped plan has this move.
    """
    want = plan_request(plant, x0, y_d, x2_max=x2_max, voltage_margin=1.0,
                        velocity_margin=1.0, horizon_factor=1.0, planning_dt=1.0)
    keys = ("plant", "x0", "y_d", "x2_max")
    for rec in _shipped_plans():
        req = rec.get("request", {})
        if rec.get("format") == PLAN_FORMAT and all(req.get(k) == want[k] for k in keys):
            return float(rec["info"]["min_time_bound"])
    return None


def planned_reference(plant: Plant, x0: Sequence[float], y_d: float, *, x2_max: float,
                      period: float, voltage_margin: float, velocity_margin: float,
                      horizon_factor: float, planning_dt: float) -> SampledReference:
    """The planned move of :func:`twin.control.planning.plan_reference` as a reference.

    The plan (least squared jerk inside |v| <= voltage_margin·v_max and |x2| <=
    velocity_margin·x2_max, on horizon_factor times the minimum-time bound under the full
    limits) gives r = x1, ṙ = x2, r̈, the state reference x_ref = the planned state and the
    feedforward v_ff = the planned voltage at every control sample; after the horizon it
    holds the rest state at y_d and its holding voltage. ``info`` carries the bound
    (``min_time_bound`` [s]), the horizon [s], the margined limits and ``source``
    (``shipped`` when the request is one of ``twin/control/data/plans/*.json``, written by
    ``scripts/ship_plans.py``; ``solved`` otherwise). Cached per request in the process.

    Raises
    ------
    PlanningError
        The plan (or its bound) could not be solved (exit code 3).
    """
    request = plan_request(plant, x0, y_d, x2_max=x2_max, voltage_margin=voltage_margin,
                           velocity_margin=velocity_margin, horizon_factor=horizon_factor,
                           planning_dt=planning_dt)
    key = (json.dumps(request, sort_keys=True), float(period))
    hit = _PLAN_CACHE.get(key)
    if hit is not None:
        return hit
    shipped = next((r for r in _shipped_plans() if r.get("format") == PLAN_FORMAT
                    and r["request"] == request), None)
    if shipped is not None:
        ref = _from_record(plant, shipped, period, "shipped")
    else:
        from twin.control.planning import plan_reference

        plan = plan_reference(plant, x0, y_d, v_max=plant.voltage_limit, x2_max=x2_max,
                              dt=planning_dt, control_period=period,
                              voltage_margin=voltage_margin, velocity_margin=velocity_margin,
                              horizon_factor=horizon_factor)
        ref = SampledReference(kind="planned", period=float(period), r=plan.r,
                               r_dot=plan.r_dot, r_ddot=plan.r_ddot, state=plan.states,
                               feedforward=plan.voltage,
                               info={**_plan_info(plan), "source": "solved"})
    if len(_PLAN_CACHE) >= _PLAN_CACHE_SIZE:
        _PLAN_CACHE.pop(next(iter(_PLAN_CACHE)))
    _PLAN_CACHE[key] = ref
    return ref


def _build_step(params: ReferenceParams, ctx: ReferenceContext) -> SampledReference:
    return step_reference(params.y_d, ctx.period)


def _build_ramp(params: ReferenceParams, ctx: ReferenceContext) -> SampledReference:
    # Departs from (6) as printed when ramp_rate > 0: a ramp from x1(0) to y_d instead of the
    # step y_d, so that ∫e does not wind up in the long saturated transient (errata E22)
    return ramp_reference(ctx.x0[0], params.y_d, params.ramp_rate, ctx.period, ctx.n_samples)


def _build_planned(params: ReferenceParams, ctx: ReferenceContext) -> SampledReference:
    # Departs from (6) and (10) as printed: the reference is a planned move inside margined
    # limits and u gains its voltage as feedforward, so that the loop is not saturated for
    # most of the move and ∫e does not wind up (errata E24)
    hint = "(reference.kind = \"planned\"; --reference ramp or step run without a plan)"
    sub = round(params.planning_dt / ctx.period)
    if sub < 1 or abs(sub * ctx.period - params.planning_dt) > 1e-9 * params.planning_dt:
        # the plan's knots must fall on control samples (a shipped plan is resampled there)
        raise ConfigError(f"reference.planning_dt must be an integer multiple of "
                          f"simulation.control_period = {ctx.period:g} s; got "
                          f"{params.planning_dt:g} s {hint}")
    try:
        return planned_reference(ctx.plant, ctx.x0, params.y_d, x2_max=params.x2d,
                                 period=ctx.period, voltage_margin=params.voltage_margin,
                                 velocity_margin=params.velocity_margin,
                                 horizon_factor=params.horizon_factor,
                                 planning_dt=params.planning_dt)
    except ParameterError as e:
        raise ConfigError(f"{e} {hint}") from e
    except PlanningError as e:
        raise PlanningError(f"{e} {hint}", status=e.status) from e


#: Builders by ``reference.kind``.
REFERENCE_BUILDERS: dict[str, ReferenceBuilder] = {
    "step": _build_step,
    "ramp": _build_ramp,
    "planned": _build_planned,
}


def sample_reference(params: ReferenceParams, *, x0: Sequence[float], period: float,
                     n_samples: int, plant: Plant) -> SampledReference:
    """The reference of ``params`` at the control samples of a run (see the module)."""
    try:
        build = REFERENCE_BUILDERS[params.kind]
    except KeyError:
        raise ConfigError(f"reference.kind must be one of {', '.join(REFERENCE_BUILDERS)}; "
                          f"got {params.kind!r}") from None
    ctx = ReferenceContext(x0=tuple(float(v) for v in x0), period=float(period),
                           n_samples=int(n_samples), plant=plant)
    return build(params, ctx)


def _kind(name: str) -> ReferenceBuilder:
    """A builder of :mod:`twin.control.reference_kinds` (imported when first used)."""

    def build(params: ReferenceParams, ctx: ReferenceContext) -> SampledReference:
        from twin.control import reference_kinds

        return reference_kinds.BUILDERS[name](params, ctx)

    return build


# sine, trajectory and multi_step (twin.control.reference_kinds; docs/references.md)
REFERENCE_BUILDERS.update({name: _kind(name) for name in ("sine", "trajectory", "multi_step")})


def scenario_reference(scenario: Scenario, plant: Plant | None = None) -> SampledReference:
    """The reference of ``scenario`` at its control samples j·control_period, j = 0..n.

    ``plant`` is the model a planned reference is designed on (default: the scenario's; a
    controller built for a nominal plant passes that one). The ramp starts at
    ``simulation.x0[0]``.
    """
    sim = scenario.simulation
    return sample_reference(scenario.reference, x0=sim.x0, period=sim.control_period,
                            n_samples=sim.n_steps // sim.control_steps + 1,
                            plant=make_plant(scenario.plant) if plant is None else plant)
