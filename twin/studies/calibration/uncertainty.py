"""Standard errors, correlations and the identifiability check of a least-squares fit.

At the optimum z* of the weighted residual r(z) (N rows, p parameters, Jacobian J):

- the residual variance s² = r·r / (N - p) and the white-noise covariance
  Σ_w = s² (JᵀJ)⁻¹ (pseudo-inverse over the singular values above round-off);
- a covariance robust to residuals that are not white (model error, and above all the
  encoder's quantisation error, a deterministic function of the position that stays put while
  the link turns slowly): the sandwich (JᵀJ)⁻¹ S (JᵀJ)⁻¹ with S = Σ_b g_b g_bᵀ over
  contiguous time blocks, g_b = J_bᵀ r_b (batch means); computed for
  :data:`BLOCK_COUNTS` blocks per log and the largest variance kept, so that correlations
  as long as a fifth of a log are covered (measured on 3 s logs with 4096-count encoders: the
  white-noise errors of the mechanical parameters are 3-5 times too small, and 20 blocks
  alone still left H 3.9 of them off);
- the reported standard error of each z_j is the larger of the two (never optimistic when
  the residuals are coloured); θ's is |dθ/dz| times it (delta method; for the log-scaled
  parameters that is θ·SE(ln θ), a relative error);
- the correlation matrix of Σ_w.

Identifiability: the Jacobian of the physical parameters, with the nuisance offsets projected
out, is factored J_p = U diag(σ) Vᵀ. Along the direction V_i the data pin the combination
Σ_j V_ij z_j with standard error s/σ_i. A direction is *unidentified* when that error exceeds
``rse_max`` (default :data:`RSE_MAX`) or σ_i/σ_1 < :data:`RANK_TOL` (numerically flat); every
parameter with a loading |V_ij| >= :data:`LOADING_MIN` on such a direction is reported as not
identified, together with the combination (e.g. "K^0.71 J^0.70": K and J can move together like
this without changing the outputs). A parameter whose own relative standard error exceeds
``rse_max`` is not identified either. Such parameters keep a value (the fit needs one) but are
never reported as identified.
Layer: studies (6).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["BLOCK_COUNTS", "LOADING_MIN", "N_BLOCKS", "RANK_TOL", "RSE_MAX", "Uncertainty",
           "uncertainty"]

#: Largest relative standard error (1 %) of a parameter or combination called identified. A
#: calibrated twin is meant to be within a few % of its joint; 3 standard errors then stay
#: within 3 %.
RSE_MAX = 0.01
#: Singular values below this fraction of the largest are flat directions whatever the noise
#: (float round-off of a forward difference is ~1e-8 relative).
RANK_TOL = 1e-7
#: Loading from which a parameter takes part in an unidentified combination.
LOADING_MIN = 0.2
#: Time blocks per log of the robust covariance: the finest; :data:`BLOCK_COUNTS` are tried.
N_BLOCKS = 40
#: Block counts per log tried by the robust covariance (each divides :data:`N_BLOCKS`).
BLOCK_COUNTS = (5, 10, 20, 40)


@dataclass(frozen=True, slots=True, kw_only=True)
class Uncertainty:
    """The result of :func:`uncertainty` (z coordinates; shapes (p,), (p, p)).

    Attributes
    ----------
    residual_variance
        s². [-] (weighted residuals)
    se_white, se_robust, se
        Standard errors of z: white-noise, block-robust, and the larger of the two.
    correlation
        Correlation matrix of the white-noise covariance.
    singular_values
        σ_i of the physical block (offsets projected out), largest first.
    condition
        σ_1 / σ_min of that block.
    directions
        Right singular vectors V (rows = directions, columns = physical parameters).
    direction_se
        s / σ_i.
    unidentified
        Indices of the unidentified directions.
    identified
        Per physical parameter: identified or not.
    reasons
        Per physical parameter: why not ("" when identified).
    combinations
        One text per unidentified direction.
    """

    residual_variance: float
    se_white: np.ndarray
    se_robust: np.ndarray
    se: np.ndarray
    correlation: np.ndarray
    singular_values: np.ndarray
    condition: float
    directions: np.ndarray
    direction_se: np.ndarray
    unidentified: tuple[int, ...]
    identified: tuple[bool, ...]
    reasons: tuple[str, ...]
    combinations: tuple[str, ...]


def _pinv_sym(s: np.ndarray, Vt: np.ndarray) -> np.ndarray:
    keep = s > s[0] * 1e-12
    inv = np.zeros_like(s)
    inv[keep] = 1.0 / s[keep] ** 2
    return (Vt.T * inv) @ Vt


def uncertainty(J: np.ndarray, r: np.ndarray, blocks: np.ndarray, *, n_physical: int,
                names: Sequence[str], relative_scale: Sequence[float],
                rse_max: float = RSE_MAX) -> Uncertainty:
    """Standard errors, correlations and identifiability (module docstring).

    Parameters
    ----------
    J : ndarray, shape (N, p)
        Jacobian of the weighted residuals in z; the first ``n_physical`` columns are the
        physical parameters, the rest nuisance offsets.
    r : ndarray, shape (N,)
        Weighted residuals at the optimum.
    blocks : ndarray, shape (N,)
        Time-block index of each row, :data:`N_BLOCKS` per log numbered log by log (block
        b of log l is l·N_BLOCKS + b); coarser blocks merge neighbours.
    names
        Names of the physical parameters.
    relative_scale
        Per physical parameter, the z-step that is a 100 % change: 1 for log-scaled ones,
        |value| in z units for the frictions (their z is linear).
    rse_max
        Largest relative standard error called identified.
    """
    N, p = J.shape
    s2 = float(r @ r) / max(N - p, 1)
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    Hinv = _pinv_sym(s, Vt)
    cov_w = s2 * Hinv
    n_logs = int(blocks.max()) // N_BLOCKS + 1
    g = np.zeros((n_logs * N_BLOCKS, p))
    np.add.at(g, blocks, J * r[:, None])
    se_w = np.sqrt(np.clip(np.diag(cov_w), 0.0, None))
    se_r = np.zeros(p)
    for count in BLOCK_COUNTS:
        gc = g.reshape(n_logs, count, N_BLOCKS // count, p).sum(axis=2).reshape(-1, p)
        cov_r = Hinv @ (gc.T @ gc) @ Hinv
        se_r = np.maximum(se_r, np.sqrt(np.clip(np.diag(cov_r), 0.0, None)))
    se = np.maximum(se_w, se_r)
    d = np.where(se_w > 0, se_w, 1.0)
    corr = cov_w / np.outer(d, d)

    # the physical block with the nuisance columns projected out
    Jp, Jo = J[:, :n_physical], J[:, n_physical:]
    if Jo.shape[1]:
        coef, *_ = np.linalg.lstsq(Jo, Jp, rcond=None)
        Jp = Jp - Jo @ coef
    _, sp, Vp = np.linalg.svd(Jp, full_matrices=False)
    sp_safe = np.where(sp > 0, sp, np.finfo(float).tiny)
    dir_se = np.sqrt(s2) / sp_safe
    scale = np.asarray(relative_scale, dtype=float)
    unidentified = []
    combos = []
    reasons = [""] * n_physical
    for i in range(sp.size):
        # the direction's error as a relative change: loadings measured per unit of 100 %
        rel = dir_se[i] * np.linalg.norm(Vp[i] / scale) / np.linalg.norm(Vp[i])
        if rel > rse_max or sp[i] < RANK_TOL * sp[0]:
            unidentified.append(i)
            order = np.argsort(-np.abs(Vp[i]))
            parts = [f"{names[j]}^{Vp[i, j] * np.sign(Vp[i, order[0]]):+.2f}"
                     for j in order if abs(Vp[i, j]) >= LOADING_MIN]
            text = " · ".join(parts)
            combos.append(f"{text} (relative standard error {rel:.3g})")
            for j in order:
                if abs(Vp[i, j]) >= LOADING_MIN and not reasons[j]:
                    reasons[j] = (f"in the unidentified combination {text}: the data see "
                                  "only combinations orthogonal to it")
    for j in range(n_physical):
        rel = se[j] / scale[j]
        if not reasons[j] and rel > rse_max:
            reasons[j] = f"relative standard error {rel:.3g} > {rse_max:g}"
    cond = float(sp[0] / sp[-1]) if sp[-1] > 0 else float("inf")
    return Uncertainty(residual_variance=s2, se_white=se_w, se_robust=se_r, se=se,
                       correlation=corr, singular_values=sp, condition=cond, directions=Vp,
                       direction_se=dir_se, unidentified=tuple(unidentified),
                       identified=tuple(not x for x in reasons), reasons=tuple(reasons),
                       combinations=tuple(combos))
