"""Gains integrity: every gains file is re-verified on load, with numpy only.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access: the closed loop A* + B*K of (10), the auxiliary loop A* + B*G1 of (11), the observer
error dynamics M1 + L B* M2 of (9) and LMI (16) of Theorem 1.

A gains file (a path or the shipped ``default-*``) is trusted only after these checks, in
this order, on the plant of the scenario that runs it:

1. ``finite_*``: A* + B*K, A* + B*G1 and M1 + L B* M2 have finite entries (the file's numbers
   are finite by :class:`twin.control.gains.Gains`, their products need not be, e.g. K = 1e300);
2. ``hurwitz_AK``, ``hurwitz_AG`` (when G1 is given), ``hurwitz_observer``: -max Re eig > 0;
3. ``P1_positive``, ``P2_positive`` (where given): λ_min > 0;
4. with both P1 and P2: every vertex of (16) negative definite and the imposed set conditions,
   by :func:`twin.control.synthesis.verification.verify` (the numpy re-check of
   ``twin synthesize``; its strict and non-strict tolerances).

A file that fails is refused with :class:`twin.errors.SynthesisError` (exit 3) naming the check
and the measured margin, unless ``unverified=True``: its name then ends in
:data:`UNVERIFIED_SUFFIX` and its ``info.claim`` says so, so every output that shows the label
says "unverified". The verification claim is never copied from the file: ``info.verification``,
``info.margins`` and ``info.claim`` are replaced by what was measured here.

The gains printed in Sec. V (``paper``, ``paper-ah|itw|wn``) are built in, not loaded: they do
not verify (docs/errata.md), carry no claim (``info.source = "printed in Sec. V"``) and are
returned unchanged, so that the paper's reproduction stays bit for bit.

Layer 3 (control); numpy only at import and at run time (no cvxpy on the simulate path).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from twin.config import PAPER_PRESETS, PlantParams
from twin.control.gains import Gains, resolve_gains
from twin.errors import ConfigError, SynthesisError, TwinError
from twin.plant.model import extended_system, make_plant

__all__ = [
    "HURWITZ_CLAIM",
    "UNVERIFIED_CLAIM",
    "UNVERIFIED_SUFFIX",
    "integrity_report",
    "load_checked_gains",
]

#: Appended to the name of gains that failed a check and run with ``--unverified``.
UNVERIFIED_SUFFIX = " (unverified)"
UNVERIFIED_CLAIM = ("unverified: the re-check on load failed ({check} margin {value}); run "
                    "anyway because --unverified was given")
HURWITZ_CLAIM = ("Hurwitz-checked on load: A* + B*K, A* + B*G1 and M1 + L B* M2 are Hurwitz "
                 "on this plant; no Lyapunov certificate (P1, P2) to re-check (16) with")
#: Keys of ``info`` that state a verification; never copied from a file.
_CLAIM_KEYS = ("claim", "verification", "margins")


def _max_re_eig(M: np.ndarray) -> float:
    return float(np.linalg.eigvals(M).real.max())


def integrity_report(gains: Gains, plant: PlantParams) -> dict[str, Any]:
    """Run the checks of the module docstring on ``gains`` against ``plant``.

    Returns
    -------
    dict
        ``margins`` (check -> margin, positive when satisfied, in the order checked),
        ``passed``, ``failed`` (the first failed check or None), ``certificate`` (True when
        (16) was re-checked with the file's P1, P2) and ``plant`` (the variant checked on).
    """
    ext = extended_system(make_plant(plant))
    m = gains.design_model
    loops = {"AK": ext.A + np.outer(ext.B, gains.K),
             "observer": np.asarray(m.M1) + np.outer(gains.L_matrix @ ext.B, np.asarray(m.M2))}
    if gains.G1 is not None:
        loops["AG"] = ext.A + np.outer(ext.B, np.asarray(gains.G1))
    margins: dict[str, float] = {}
    out = {"margins": margins, "passed": False, "failed": None, "certificate": False,
           "plant": plant.variant}

    def fail(name: str) -> dict[str, Any]:
        out["failed"] = name
        return out

    # overflow in a product (K = 1e300) is a finding here, not a warning
    with np.errstate(all="ignore"):
        for key in ("AK", "AG", "observer"):
            if key in loops:
                M = loops[key]
                margins[f"finite_{key}"] = -math.inf if not np.isfinite(M).all() else 1.0
                if margins[f"finite_{key}"] <= 0.0:
                    return fail(f"finite_{key}")
        for key in ("AK", "AG", "observer"):
            if key in loops:
                margins[f"hurwitz_{key}"] = -_max_re_eig(loops[key])
                if not margins[f"hurwitz_{key}"] > 0.0:  # strict; NaN fails too
                    return fail(f"hurwitz_{key}")
        for key in ("P1", "P2"):
            P = getattr(gains, key)
            if P is not None:
                P = np.asarray(P, dtype=float)
                margins[f"{key}_positive"] = float(np.linalg.eigvalsh(0.5 * (P + P.T)).min())
                if not margins[f"{key}_positive"] > 0.0:
                    return fail(f"{key}_positive")
        if gains.P1 is not None and gains.P2 is not None:
            if "synthesis_params" not in gains.info:
                margins["lmi16"] = math.nan
                return fail("lmi16")  # a certificate that names no LMI cannot be checked
            from twin.control.synthesis.verification import verify  # numpy only

            try:
                res = verify(gains, plant)
            except np.linalg.LinAlgError:
                margins["lmi16"] = math.nan
                return fail("lmi16")
            except (TypeError, KeyError, ValueError) as e:
                if isinstance(e, TwinError):
                    raise
                raise ConfigError(f"gains {gains.name!r} info.synthesis_params and "
                                  f"info.reference must be those written by twin synthesize; "
                                  f"got {type(e).__name__}: {e}") from e
            out["certificate"] = True
            out["measured"] = res["measured"]
            for name, value in res["margins"].items():
                margins.setdefault(name, value)
            if not res["passed"]:
                return fail(res["failed"])
    out["passed"] = True
    return out


def _relabel(gains: Gains, report: dict[str, Any], claim: str, *, suffix: str = "") -> Gains:
    info = {k: v for k, v in gains.info.items() if k not in _CLAIM_KEYS}
    info["claim"] = claim
    # JSON has no inf or NaN: a non-finite margin is stored as null (the check failed)
    info["margins"] = {k: (v if math.isfinite(v) else None)
                       for k, v in report["margins"].items()}
    info["verification"] = {
        "passed": report["passed"], "failed": report["failed"],
        "checked_on_load": True, "plant": report["plant"],
        "certificate": report["certificate"],
        **({"measured": report["measured"]} if "measured" in report else {}),
    }
    return dataclasses.replace(gains, name=gains.name + suffix, info=info)


def _is_printed(spec: str) -> bool:
    return spec == "paper" or (spec.startswith("paper-") and spec[6:] in PAPER_PRESETS)


def load_checked_gains(spec: str, *, disturbance: str, plant: PlantParams,
                       unverified: bool = False) -> Gains:
    """:func:`twin.control.gains.resolve_gains`, then the checks of the module docstring.

    Parameters
    ----------
    spec
        ``paper[-case]`` (returned unchanged), ``default[-case]`` or a .json path.
    disturbance
        Name of the scenario's disturbance (picks the case of ``paper``/``default``).
    plant
        Plant of the scenario the gains will run on.
    unverified
        Run gains that fail a check, labelled :data:`UNVERIFIED_SUFFIX`, instead of refusing.

    Raises
    ------
    SynthesisError
        A check failed (``.status`` is its name, ``.margin`` the measured margin).
    ConfigError
        The spec or the file is malformed.
    """
    gains = resolve_gains(spec, disturbance)
    if _is_printed(spec):
        return gains  # built in, labelled "printed in Sec. V", no claim (module docstring)
    report = integrity_report(gains, plant)
    if report["passed"]:
        from twin.control.synthesis.problem import CLAIM  # numpy only

        return _relabel(gains, report, CLAIM if report["certificate"] else HURWITZ_CLAIM)
    name = report["failed"]
    value = report["margins"][name]
    if not unverified:
        raise SynthesisError(
            f"gains {gains.name!r} must pass the re-check on load on the {plant.variant} "
            f"plant; {name} margin is {value:.4g} (must be > 0; --unverified runs them "
            "anyway, labelled unverified)", status=name, margin=value)
    return _relabel(gains, report, UNVERIFIED_CLAIM.format(check=name, value=f"{value:.4g}"),
                    suffix=UNVERIFIED_SUFFIX)
