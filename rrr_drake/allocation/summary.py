"""Figures of merit of an allocation, sign changes and infeasible runs."""

from __future__ import annotations

import numpy as np

from rrr_drake.allocation.problem import FEAS_TOL, trapezoid_weights
from rrr_drake.allocation.result import AllocationResult

#: |tau| at or below this (N m) counts as zero when counting sign changes (the closed form's
#: contract tolerance: a torque that small is a bound touched, not a crossing).
SIGN_ZERO = FEAS_TOL

#: Disagreements listed in the summary dict (all of them are in ``result.certificate``).
MAX_LISTED = 100


def sign_changes(tau: np.ndarray) -> np.ndarray:
    """Sign changes per motor along the samples, (n,) ints; zeros (|tau| <= SIGN_ZERO) and
    NaN skipped, so a torque that touches zero and comes back is not a change."""
    out = []
    for col in np.asarray(tau, dtype=float).T:
        s = np.sign(col[np.isfinite(col) & (np.abs(col) > SIGN_ZERO)])
        out.append(int(np.count_nonzero(s[1:] != s[:-1])))
    return np.array(out, dtype=int)


def summarize(result: AllocationResult, theta_dot: np.ndarray, t: np.ndarray | None = None) -> dict:
    """Figures of merit of an allocation, over its feasible samples.

    Integrals use the trapezoid rule over the feasible samples. ``energy_J`` is the mechanical
    energy at the motor shafts with no credit for regeneration, sum_i of the integral of
    |tau_i thetadot_i| dt (J); ``rms_tau`` is sqrt(integral tau^2 dt / duration).

    Returns:
        A dict of plain Python values: peak_abs_tau, t_peak, rms_tau, energy_J (total and
        energy_per_motor_J), min_abs_tau (the smallest |tau|, the backlash margin), limit_margin
        (smallest tau_max - |tau|), sign_changes, mu_min / mu_max, n_samples, n_infeasible,
        infeasible_t, n_switches, patterns (counts of each chosen pattern), and for the 'mp'
        backend ``certificate`` (:meth:`Certificate.as_dict`, at most MAX_LISTED disagreements
        listed).
    """
    t = result.t if t is None else np.asarray(t, dtype=float)
    theta_dot = np.asarray(theta_dot, dtype=float)
    ok = result.ok
    tau, thd, tt = result.tau[ok], theta_dot[ok], t[ok]
    n = result.n
    out: dict = {
        "method": result.method,
        "solver": result.solver,
        "hold_pattern": result.hold_pattern,
        "n_samples": int(ok.size),
        "n_infeasible": int(np.count_nonzero(~ok)),
        "infeasible_t": [float(x) for x in t[~ok]],
        "n_switches": len(result.switches),
    }
    if result.certificate is not None:
        out["certificate"] = result.certificate.as_dict(MAX_LISTED)
    if tau.shape[0] == 0:
        out.update({k: None for k in ("peak_abs_tau", "rms_tau", "energy_J", "mu_min", "mu_max")})
        return out
    a = np.abs(tau)
    kp = np.argmax(a, axis=0)
    w = trapezoid_weights(tt)
    duration = float(w.sum())
    rms = np.sqrt((w[:, None] * tau**2).sum(0) / duration) if duration > 0 else a[0]
    e = (w[:, None] * np.abs(tau * thd)).sum(0)
    lim = result.tau_max if result.tau_max is not None else np.full(n, np.inf)
    vals, counts = np.unique(result.pattern[ok], return_counts=True)
    out.update(
        {
            "peak_abs_tau": a.max(0).tolist(),
            "t_peak": [float(tt[k]) for k in kp],
            "rms_tau": rms.tolist(),
            "energy_J": float(e.sum()),
            "energy_per_motor_J": e.tolist(),
            "min_abs_tau": a.min(0).tolist(),
            "limit_margin": (lim - a.max(0)).tolist(),
            "sign_changes": sign_changes(tau).tolist(),
            "mu_min": float(np.min(result.mu[ok])),
            "mu_max": float(np.max(result.mu[ok])),
            "patterns": {str(v): int(c) for v, c in zip(vals, counts)},
        }
    )
    return out


def infeasible_ranges(result: AllocationResult) -> list[tuple[float, float, int, str]]:
    """Runs of consecutive infeasible samples: (t_first, t_last, count, binding of the first)."""
    bad = np.flatnonzero(~result.ok)
    runs = []
    if bad.size == 0:
        return runs
    start = prev = int(bad[0])
    for k in list(bad[1:]) + [None]:
        if k is not None and k == prev + 1:
            prev = int(k)
            continue
        runs.append(
            (float(result.t[start]), float(result.t[prev]), prev - start + 1, result.binding[start])
        )
        if k is not None:
            start = prev = int(k)
    return runs
