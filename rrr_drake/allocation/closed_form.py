"""The exact closed form: on the line tau0 + mu B every bound is an interval in mu.

Since s_i = +-1, each motor's interval depends only on its own sign, so the segments of all
2^n patterns are outer max / min combinations of n x 2 intervals, batched in numpy. A quadratic
objective is a (mu - mu*)^2 + const on the line, so its optimum is mu* clamped into the segment;
min-max is a maximum of lines |tau_i(mu)|, least at a crossing of two of them or an end.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, fields

import numpy as np

from rrr_drake.allocation.problem import CHUNK, ROUND_TOL, ZERO_SLOPE, AllocationProblem


@dataclass(frozen=True)
class Segments:
    """Feasible mu-interval per (sample, pattern, branch) on the line tau0 + mu B.

    Attributes:
        lo, hi: (N, P, nb) ends of the interval, N m (lo > hi: empty).
        nviol: (N, P) bounds that do not depend on mu and fail on tau0.
        excess: (N, P) by how much in total, N m.
        slack: (N, 1, 1) rounding allowance, N m (ROUND_TOL times the torque scale).
    """

    lo: np.ndarray
    hi: np.ndarray
    nviol: np.ndarray
    excess: np.ndarray
    slack: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """(N, P, nb) the closed form's verdict: the segment is not empty."""
        return (self.nviol == 0)[..., None] & (self.lo <= self.hi + self.slack)


def motor_bounds(problem: AllocationProblem, tau0: np.ndarray, B: np.ndarray, S: np.ndarray):
    """Per motor, the interval in mu of tau_min <= s_i (tau0_i + mu B_i) <= tau_max.

    Args broadcast to (..., n), or (N, n, 1) with S = (+1, -1) for both signs of every motor
    (then the outputs are (N, n, 2)). Returns lower, upper (..., n) (the lower end comes from the
    tau_min bound where s_i B_i > 0 and from tau_max where s_i B_i < 0), the mask ``pos`` of
    s_i B_i > 0, the mask ``flat`` of |s_i B_i| <= ZERO_SLOPE, and the shortfalls of the two
    bounds on tau0 (used where flat).
    """
    alpha = tau0 * S  # s_i tau0_i
    beta = B * S  # s_i B_i
    pos = beta > ZERO_SLOPE
    neg = beta < -ZERO_SLOPE
    flat = ~(pos | neg)
    per_sign = tau0.ndim == 3  # (N, n, 1) data against S = (+1, -1): motors on axis 1
    tmin = problem.tau_min[:, None] if per_sign else problem.tau_min
    tmax = problem.tau_max[:, None] if per_sign else problem.tau_max
    short_min = tmin - alpha
    short_max = alpha - tmax
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / beta
        r_min = short_min * inv  # where s_i tau_i = tau_min
        r_max = -short_max * inv  # where s_i tau_i = tau_max
    lower = np.where(pos, r_min, np.where(neg, r_max, -np.inf))
    upper = np.where(pos, r_max, np.where(neg, r_min, np.inf))
    return lower, upper, pos, flat, short_min, short_max


def _over_patterns(X: np.ndarray, op) -> np.ndarray:
    """Combine per-motor, per-sign values X (N, n, 2) into (N, 2^n) over the sign patterns.

    Pattern p takes sign index (0 = '+', 1 = '-') of motor i from bit n - 1 - i of p, so the
    outer combination in C order is :func:`sign_patterns` order.
    """
    N, n, _ = X.shape
    out = X[:, 0, :].reshape((N, 2) + (1,) * (n - 1))
    for i in range(1, n):
        shape = [N] + [1] * n
        shape[1 + i] = 2
        out = op(out, X[:, i, :].reshape(shape))
    return out.reshape(N, 2**n)


def _segments_block(problem: AllocationProblem, sl: slice) -> Segments:
    # A motor's bound on mu depends on its own sign only: compute (N, n, 2), then combine.
    sgn = np.array([1.0, -1.0])
    lower, upper, _, flat, short_min, short_max = motor_bounds(
        problem, problem.tau0[sl, :, None], problem.B[sl, :, None], sgn
    )
    lo_m, hi_m = _over_patterns(lower, np.maximum), _over_patterns(upper, np.minimum)
    lo = np.stack([np.maximum(lo_m, mlo) for mlo, _ in problem.branches], -1)
    hi = np.stack([np.minimum(hi_m, mhi) for _, mhi in problem.branches], -1)
    slack = ROUND_TOL * problem.scale[sl, None, None]
    ex = np.where(flat, np.maximum(short_min, 0.0) + np.maximum(short_max, 0.0), 0.0)
    ex = np.where(ex > slack, ex, 0.0)  # (N, n, 2), at most one of the two bounds fails
    return Segments(
        lo=lo,
        hi=hi,
        nviol=_over_patterns((ex > 0).astype(np.int64), np.add),
        excess=_over_patterns(ex, np.add),
        slack=slack,
    )


def segments(problem: AllocationProblem) -> Segments:
    """The exact segments of every (sample, pattern, branch), in blocks of CHUNK samples."""
    N = problem.N
    parts = [_segments_block(problem, slice(k, min(k + CHUNK, N))) for k in range(0, N, CHUNK)]
    if len(parts) == 1:
        return parts[0]
    return Segments(
        *(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(Segments))
    )


def constraint_ids(problem: AllocationProblem, k: np.ndarray, p: np.ndarray, br: np.ndarray):
    """Which constraint sets each end of the segment of (sample k, pattern p, branch br).

    Ids: i < n the tau_min bound of motor i + 1, n + i its tau_max bound, 2n mu >= lower end of
    the preload branch, 2n + 1 mu <= its upper end. Returns (lo_id, hi_id), arrays like k.
    """
    n = problem.n
    lower, upper, pos, _, _, _ = motor_bounds(problem, problem.tau0[k], problem.B[k], problem.S[p])
    i_lo, i_hi = np.argmax(lower, -1), np.argmin(upper, -1)
    lo_m = np.take_along_axis(lower, i_lo[..., None], -1)[..., 0]
    hi_m = np.take_along_axis(upper, i_hi[..., None], -1)[..., 0]
    pos_lo = np.take_along_axis(pos, i_lo[..., None], -1)[..., 0]
    pos_hi = np.take_along_axis(pos, i_hi[..., None], -1)[..., 0]
    br_b = np.array(problem.branches)[br]  # (..., 2)
    lo_id = np.where(br_b[..., 0] > lo_m, 2 * n, np.where(pos_lo, i_lo, n + i_lo))
    hi_id = np.where(br_b[..., 1] < hi_m, 2 * n + 1, np.where(pos_hi, n + i_hi, i_hi))
    return lo_id, hi_id


def _optimum_block(problem: AllocationProblem, seg: Segments, sl: slice) -> np.ndarray:
    """Closed-form optimal mu of every (sample, pattern, branch) for the samples ``sl``."""
    lo, hi = seg.lo[sl], seg.hi[sl]
    if problem.minmax:
        # In pattern s, |tau_i| = s_i tau_i = alpha_i + beta_i mu on the segment (tau_min >= 0);
        # the minimum of this max of lines over [lo, hi] is at a crossing of two lines or an end.
        alpha = problem.tau0[sl, None, :] * problem.S[None]
        beta = problem.B[sl, None, :] * problem.S[None]
        cands = [np.zeros(alpha.shape[:2])]
        for i, j in itertools.combinations(range(problem.n), 2):
            d = beta[..., i] - beta[..., j]
            with np.errstate(divide="ignore", invalid="ignore"):
                cands.append(
                    np.where(np.abs(d) > ZERO_SLOPE, (alpha[..., j] - alpha[..., i]) / d, 0.0)
                )
        C = np.stack(cands, -1)[:, :, None, :]  # (N, P, 1, c)
        ends = [np.where(np.isfinite(x), x, 0.0)[..., None] for x in (lo, hi)]
        C = np.concatenate([np.broadcast_to(C, lo.shape + C.shape[-1:])] + ends, -1)
        with np.errstate(invalid="ignore"):
            C = np.clip(C, lo[..., None], hi[..., None])  # (N, P, nb, c), all on the segment
        g = (alpha[:, :, None, None, :] + beta[:, :, None, None, :] * C[..., None]).max(-1)
        return np.take_along_axis(C, np.argmin(g, axis=-1)[..., None], -1)[..., 0]
    with np.errstate(invalid="ignore"):
        return np.clip(problem.mu_star[sl, None, None], lo, hi)


def closed_form_mu(problem: AllocationProblem, seg: Segments) -> np.ndarray:
    """mu (N, P, nb) of the optimum of every sub-problem (NaN where the segment is empty)."""
    N = problem.N
    mu = np.concatenate(
        [_optimum_block(problem, seg, slice(k, min(k + CHUNK, N))) for k in range(0, N, CHUNK)]
    )
    return np.where(seg.ok, mu, np.nan)
