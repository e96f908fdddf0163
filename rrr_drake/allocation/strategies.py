"""The choice among sign patterns and preload branches, and how ties are broken.

Each backend ranks its own sub-problem optima with its own key: the closed form by the first
order distance |mu - mu*| (quadratic objectives) or max_i |tau_i| (min-max), exact to rounding;
the MathematicalProgram by the objective of the solver's own torques, known to the solver's
tolerance. Keys within a tie tolerance of the least are tied and the first in pattern order
(then branch order: positive before negative) wins; preload sign 'either' continues the branch
of the nearest untied sample through a tie (see :func:`continue_ties`).
"""

from __future__ import annotations

import numpy as np

from rrr_drake.allocation.mp import SOLVER_TOL
from rrr_drake.allocation.problem import (
    AllocationProblem,
    expand,
    objective,
    objective_scale,
    on_line,
)

#: Closed form: patterns (and preload branches) whose keys differ by less than TIE_RTOL times
#: the sample's torque scale are tied. The keys are exact to rounding (~1e-15 relative), so
#: 1e-9 only merges choices that are the same point (e.g. the 16 patterns that all contain
#: tau = 0 at rest) or are symmetric (mu = +0.2 and -0.2 at rest with preload sign 'either');
#: the cost of a tie is below 1e-9 relative in mu.
TIE_RTOL = 1.0e-9

#: MathematicalProgram: costs within MP_TIE_REL times the objective's scale (see
#: ``problem.objective_scale``) of the least are tied. The solver's cost is known to about
#: SOLVER_TOL in those units (duality gap and feasibility tolerance; measured against the exact
#: optima: at most 8e-10, at the degenerate optimum tau = 0 at rest), so ten times that keeps
#: solver noise from choosing between equal optima. It is as fine as the solver allows: on the
#: symmetric tie of preload sign 'either' near rest (mu = +-mu_min, mu* ~ 0) the costs differ by
#: 4 |mu*| / s relative and the closed form's key by 2 |mu*| / s, so the two backends' tie
#: thresholds nearly coincide; optima whose costs differ by less than this can still be up to
#: sqrt(MP_TIE_REL) ~ 3e-5 of the scale apart in mu (the certificate reports such a choice).
MP_TIE_REL = 10.0 * SOLVER_TOL


def closed_form_key(problem: AllocationProblem, mu: np.ndarray) -> np.ndarray:
    """What the closed form's choice minimises, for mu (N, ...) on the exact segments.

    On the line every quadratic objective is a (mu - mu*)^2 + const with the same a and mu*, so
    ordering by cost is ordering by |mu - mu*|, which is first order in mu (cost differences
    are second order and would resolve torques only to sqrt(rounding)). For min-max the key
    is the cost itself, max_i |tau0_i + mu B_i| (first order already).
    """
    if not problem.minmax:
        return np.abs(mu - expand(problem.mu_star, mu.ndim))
    return np.abs(on_line(problem, mu)).max(axis=-1)


def closed_form_tie_tol(problem: AllocationProblem) -> np.ndarray:
    """(N,) tie tolerance of :func:`closed_form_key`, N m."""
    return TIE_RTOL * problem.scale


def mp_key(problem: AllocationProblem, tau: np.ndarray) -> np.ndarray:
    """What the MathematicalProgram's choice minimises: the objective of its torques."""
    return objective(problem, tau)


def mp_tie_tol(problem: AllocationProblem) -> np.ndarray:
    """(N,) tie tolerance of :func:`mp_key`, in the objective's unit."""
    return MP_TIE_REL * objective_scale(problem)


def candidates(key: np.ndarray, ok: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Mask of the best entries along the last axis: least key, keys within ``tol`` (N,)."""
    key = np.where(ok, key, np.inf)
    kmin = key.min(axis=-1, keepdims=True)
    return ok & (key <= kmin + expand(tol, key.ndim))


def select(key: np.ndarray, ok: np.ndarray, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best index along the last axis (:func:`candidates`; among ties the first wins) and
    whether any entry is feasible."""
    cand = candidates(key, ok, tol)
    return np.argmax(cand, axis=-1), cand.any(axis=-1)


def continue_ties(cand: np.ndarray, br: np.ndarray) -> np.ndarray:
    """Preload sign 'either': where both branches tie (mu* = 0 at rest), take the branch of
    the nearest sample without a tie, so that mu does not jump from +mu_min to -mu_min between
    a rest sample and its neighbour.

    Args:
        cand: (N, P, nb) tied best branches (:func:`candidates`).
        br: (N, P) branch chosen per pattern.

    Returns:
        (N, P) branch indices.
    """
    tie = cand.sum(axis=-1) > 1
    if not tie.any() or tie.all():
        return br
    N = br.shape[0]
    idx = np.where(~tie, np.arange(N)[:, None], -1)
    prev = np.maximum.accumulate(idx, axis=0)  # last untied sample at or before k
    nxt = np.where(~tie, np.arange(N)[:, None], N)
    nxt = np.minimum.accumulate(nxt[::-1], axis=0)[::-1]  # first untied at or after k
    k = np.arange(N)[:, None]
    use_prev = (prev >= 0) & ((nxt >= N) | (k - prev <= nxt - k))
    src = np.where(use_prev, prev, np.where(nxt < N, nxt, k))
    cols = np.arange(br.shape[1])[None, :]
    filled = br[src, cols]
    # keep a filled branch only where it is one of the tied candidates of this sample
    usable_fill = np.take_along_axis(cand, filled[..., None], -1)[..., 0]
    return np.where(tie & usable_fill, filled, br)


def choose_branch(key: np.ndarray, ok: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """(N, P) preload branch per pattern from keys and verdicts (N, P, nb)."""
    br, _ = select(key, ok, tol)
    if key.shape[-1] > 1:
        br = continue_ties(candidates(key, ok, tol), br)
    return br
