"""The verdict of a run: PASS/FAIL against the scenario's own limits (pure numpy, no I/O).

A run passes when

* tracking: the tail (last :data:`twin.sim.metrics.TAIL_FRACTION` of the run) stays within
  :data:`TRACKING_BAND` (1 %) of |y_d| -- the tracking requirement of Sec. V;
* velocity: |x2| = |q̇| never exceeds the scenario's bound x_2d (the constraint of the title);
* settled: the error enters the 2 % band (:data:`twin.sim.metrics.SETTLING_BAND`) and stays
  there before the tail window begins, so the tail is steady state, not the end of a transient.

A run that ends before its reference r(t) has reached y_d cannot settle; the verdict then
carries a one-line hint (a longer ``--duration``). :func:`run_verdict` serves ``twin
simulate`` and any study that judges runs (campaigns, reports). Layer: sim.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.sim.metrics import SETTLING_BAND, TAIL_FRACTION, settling_time

__all__ = ["TRACKING_BAND", "Check", "Verdict", "run_verdict", "verdict_lines"]

#: Tail tracking band, fraction of |y_d| (the 1 % the issue of a "tracked" run asks for).
TRACKING_BAND = 0.01
#: r(t) counts as arrived at y_d within this fraction of max(|y_d|, 1 rad): the ramp lands on
#: y_d exactly (it is clipped there), so this only absorbs round-off of a planned reference.
_ARRIVED_TOL = 1e-9


@dataclass(frozen=True, slots=True, kw_only=True)
class Check:
    """One criterion of a verdict.

    ``value`` and ``limit`` are in ``unit`` (None where the criterion has no number, e.g. a
    run that never settled).
    """

    name: str
    passed: bool
    value: float | None
    limit: float | None
    unit: str
    text: str

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "passed": self.passed, "value": self.value,
                "limit": self.limit, "unit": self.unit, "text": self.text}


@dataclass(frozen=True, slots=True, kw_only=True)
class Verdict:
    """PASS when every check passes; ``hint`` says why a run could not have passed."""

    checks: tuple[Check, ...]
    hint: str | None = None

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def word(self) -> str:
        return "PASS" if self.passed else "FAIL"

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (the ``verdict`` entry of ``summary.json``)."""
        return {"result": self.word, "passed": self.passed,
                "checks": [c.to_dict() for c in self.checks], "hint": self.hint}

    def lines(self) -> list[str]:
        """The block printed at the end of ``twin simulate``."""
        return verdict_lines(self.to_dict())


def verdict_lines(v: dict[str, Any]) -> list[str]:
    """The printed block of a verdict in its JSON form (:meth:`Verdict.to_dict`)."""
    out = [f"verdict: {v['result']}"]
    out += [f"  {'ok  ' if c['passed'] else 'FAIL'} {c['name']:9s} {c['text']}"
            for c in v["checks"]]
    if v.get("hint"):
        out.append(f"  hint: {v['hint']}")
    return out


def _reference_hint(traj, t_tail: float) -> str | None:
    """A hint when r(t) reached y_d late or not at all; None when it arrived before the tail."""
    t, r = traj.t, traj.reference
    y_d = float(traj.y_d[-1])
    arrived = np.abs(r - y_d) <= _ARRIVED_TOL * max(abs(y_d), 1.0)
    if arrived[-1] and arrived.any():
        first = int(np.argmax(arrived))
        t_arrive = float(t[first])
        if t_arrive <= t_tail:
            return None
        need = t_arrive / (1.0 - TAIL_FRACTION)
        return (f"the reference reached y_d only at t = {t_arrive:.3g} s, inside the tail "
                f"window: give --duration > {need:.3g} s plus the settling time")
    rate = getattr(traj.scenario.reference, "ramp_rate", 0.0)
    when = ""
    if rate > 0:
        t_arrive = float(t[0]) + abs(y_d - float(r[0])) / rate
        when = (f"; at {rate:g} rad/s it gets there at t = {t_arrive:.3g} s: give --duration "
                f"> {t_arrive / (1.0 - TAIL_FRACTION):.3g} s plus the settling time")
    return (f"the run ended before the reference reached y_d (r = {float(r[-1]):.4g} rad of "
            f"y_d = {y_d:g} rad at t = {float(t[-1]):.3g} s){when}")


def run_verdict(traj, *, diverged: bool = False) -> Verdict:
    """Judge a :class:`twin.sim.trajectory.Trajectory` against its scenario's limits.

    Parameters
    ----------
    traj
        The recorded run (at least two samples).
    diverged
        The run stopped as diverged (``traj`` is the partial record): a failing check of its
        own, whatever the other checks say.
    """
    t, e = traj.t, traj.error
    y_d = float(traj.y_d[-1])
    x2d = float(traj.scenario.reference.x2d)
    scale = abs(y_d) if y_d != 0 else 1.0  # y_d = 0: bands in rad instead of fractions
    t_tail = float(t[0] + (1.0 - TAIL_FRACTION) * (t[-1] - t[0]))
    tail = t >= t_tail
    tail_err = float(np.max(np.abs(e[tail])))
    band = TRACKING_BAND * scale
    max_x2 = float(np.max(np.abs(traj.x[:, 1])))
    settle_band = SETTLING_BAND * scale
    t_settle = settling_time(t, e, settle_band)
    checks = []
    if diverged:
        checks.append(Check(name="diverged", passed=False, value=float(t[-1]), limit=None,
                            unit="s", text=f"the run diverged at t = {float(t[-1]):.4g} s"))
    checks += [
        Check(name="tracking", passed=tail_err <= band, value=tail_err, limit=band, unit="rad",
              text=f"max |e| over the last {TAIL_FRACTION:.0%} of the run = {tail_err:.3g} rad "
                   f"{'<=' if tail_err <= band else '>'} {band:.3g} rad "
                   f"({TRACKING_BAND:.0%} of |y_d|)"),
        Check(name="velocity", passed=max_x2 <= x2d, value=max_x2, limit=x2d, unit="rad/s",
              text=f"max |x2| = {max_x2:.4g} rad/s {'<=' if max_x2 <= x2d else '>'} "
                   f"x_2d = {x2d:g} rad/s"),
    ]
    settled = t_settle is not None and t_settle <= t_tail
    if t_settle is None:
        text = f"never within {SETTLING_BAND:.0%} of y_d ({settle_band:.3g} rad) to the end"
    else:
        text = (f"within {SETTLING_BAND:.0%} of y_d from t = {t_settle:.4g} s on"
                + ("" if settled else f", after the tail window began ({t_tail:.4g} s)"))
    checks.append(Check(name="settled", passed=settled,
                        value=None if t_settle is None else float(t_settle),
                        limit=t_tail, unit="s", text=text))
    hint = None if diverged else _reference_hint(traj, t_tail)
    return Verdict(checks=tuple(checks), hint=hint)
