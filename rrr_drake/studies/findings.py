"""The paper's four stated findings (Gao & Zhang 2014, Fig. 2-5) checked against our results.

:func:`paper_findings` turns the data of :mod:`rrr_drake.studies.figures` into one verdict per
finding ('yes', 'partly' or 'no'), with our numbers and, where it does not reproduce, the reason.
The three preload findings are judged on the Fig. 4-5 reproduction (a dead band tau_min > 0) and,
beside it, on its tau_min = 0 counterpart, whose verdicts come with the reason that a setting
without a dead band cannot give them (docs/figures.md derives it).

Internal forces are stated in the paper's orientation of B: mu' = -mu, B' = -B, where ours has
det([J B]) > 0 (an allocation with ``preload_sign='negative'`` holds mu' >= mu_min).
"""

from __future__ import annotations

import numpy as np

from rrr_drake.allocation import AllocationResult, sign_changes
from rrr_drake.text import counted, listed

#: A local extremum of mu counts as a peak or trough when its prominence exceeds this fraction
#: of the range of mu (so that rounding wiggles on a flat curve are not counted).
PEAK_PROMINENCE = 0.05

#: mu is "flat" when its range is below this (N m): the floor binds everywhere.
FLAT_MU = 1.0e-9

#: A motor "sits on the dead band" when its |tau| is within this fraction of tau_min: the
#: allocation lands on an active bound to its solver's tolerance (<= 1e-8 of the torque scale).
DEAD_BAND_TOL = 1.0e-6

#: The paper puts the trough of mu "near t = 3 s": a trough within this of 3 s counts, s.
TROUGH_T = 3.0
TROUGH_WINDOW = 0.75

#: The paper's statements (Gao & Zhang 2014, Sec. 3, Fig. 2-5), and the figures they are read off.
PAPER = {
    "peak_reduction": "the peak single-motor torque of the optimised 4-RRR is lower than that of "
    "the 3-RRR on the same trajectory (Fig. 2 vs Fig. 3)",
    "motor_signs": "power-optimal preload case: the torques of motors 1 and 3 stay negative, "
    "those of motors 2 and 4 stay positive (Fig. 5)",
    "swing": "motors 2 and 4 swing more (carry more load) than motors 1 and 3 (Fig. 5)",
    "mu_shape": "mu has two peaks (as motors 2 and 1, then 4 and 3 rise) and a trough near "
    "t = 3 s where all four torques fall (Fig. 4)",
}
PAPER_FIGURES = {
    "peak_reduction": "Fig. 2-3",
    "motor_signs": "Fig. 5",
    "swing": "Fig. 5",
    "mu_shape": "Fig. 4-5",
}


def paper_orientation(res: AllocationResult) -> float:
    """-1 where the allocation holds its preload in the paper's orientation (mu' = -mu >= mu_min,
    ``preload_sign='negative'``), else +1: the factor from our mu to the one reported."""
    return -1.0 if res.preload is not None and res.preload[1] == "negative" else 1.0


def _sign_class(x: np.ndarray) -> str:
    x = x[np.isfinite(x)]
    if x.size and np.all(x > 0):
        return "positive"
    if x.size and np.all(x < 0):
        return "negative"
    return "changes sign"


def extrema(t: np.ndarray, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times of the prominent peaks and troughs of mu(t) (none on a flat curve), s."""
    from scipy.signal import find_peaks

    ok = np.isfinite(mu)
    t, mu = t[ok], mu[ok]
    rng = float(np.ptp(mu)) if mu.size else 0.0
    if rng <= FLAT_MU:
        return np.array([]), np.array([])
    pk, _ = find_peaks(mu, prominence=PEAK_PROMINENCE * rng)
    tr, _ = find_peaks(-mu, prominence=PEAK_PROMINENCE * rng)
    return t[pk], t[tr]


def _peak_reduction(tau_4rrr: np.ndarray, tau_3rrr: np.ndarray) -> dict:
    p4, p3 = float(np.nanmax(np.abs(tau_4rrr))), float(np.nanmax(np.abs(tau_3rrr)))
    red = 100.0 * (p3 - p4) / p3
    m4 = int(np.nanargmax(np.nanmax(np.abs(tau_4rrr), axis=0))) + 1
    m3 = int(np.nanargmax(np.nanmax(np.abs(tau_3rrr), axis=0))) + 1
    return {
        "id": "peak_reduction",
        "ours": f"peak |tau| 4-RRR {p4:.4g} N m (motor {m4}) vs 3-RRR {p3:.4g} N m "
        f"(motor {m3}): {red:.1f} % lower",
        "reproduced": "yes" if red > 0 else "no",
        "why": "" if red > 0 else "the 4-RRR peak is not lower with our geometry",
        "value": red,
    }


def _motor_signs(res: AllocationResult) -> dict:
    tau = res.tau[res.ok]
    classes = [_sign_class(tau[:, i]) for i in range(tau.shape[1])]
    desc = ", ".join(f"motor {i + 1} {c}" for i, c in enumerate(classes))
    if classes == ["negative", "positive", "negative", "positive"]:
        rep, why = "yes", ""
    elif classes == ["positive", "negative", "positive", "negative"]:
        rep = "partly"
        why = (
            "same grouping, mirrored: the preload is held in our orientation of B "
            "(det([J B]) > 0, B = (+, -, +, -)/2 at home); the paper's is B' = -B "
            "(preload_sign='negative')"
        )
    else:
        rep, why = "no", "our chain placement and numbering differ from the paper's (not given)"
    return {
        "id": "motor_signs",
        "ours": desc + f"; sign changes per motor {listed(sign_changes(tau))}",
        "reproduced": rep,
        "why": why,
        "value": classes,
    }


def _swing(res: AllocationResult) -> dict:
    tau = res.tau[res.ok]
    swing = np.ptp(tau, axis=0)
    sw = ", ".join(f"{i + 1}: {v:.3g}" for i, v in enumerate(swing))
    more = bool(min(swing[1], swing[3]) > max(swing[0], swing[2]))
    big = [int(i) + 1 for i in np.argsort(-swing)[:2]]
    # Split tau = tau0 + mu B: the load part tau0 (Eq. 19) and the internal-force part mu B.
    mu_B = res.mu[res.ok, None] * res.B[res.ok]
    sw_load, sw_int = np.ptp(tau - mu_B, axis=0), np.ptp(mu_B, axis=0)
    if more:
        why = ""
    elif np.all(sw_int > sw_load):
        why = (
            f"the internal-force part mu B swings more ({listed(np.round(sw_int, 3))} N m) "
            f"than the load part tau0 ({listed(np.round(sw_load, 4))} N m): with mu on its "
            "floor the swing is set by how B turns along this move"
        )
    else:
        why = "a different load distribution: the paper's chain placement is not given"
    return {
        "id": "swing",
        "ours": f"swing max - min per motor (N m): {sw}; largest: motors {big[0]} and {big[1]}",
        "reproduced": "yes" if more else "no",
        "why": why,
        "value": swing.tolist(),
        "load_swing": sw_load.tolist(),
        "internal_swing": sw_int.tolist(),
    }


def _rising(tau_k: np.ndarray) -> list[int]:
    """The two motors of largest |tau| at one sample, largest first (1-based)."""
    return [int(i) + 1 for i in np.argsort(-np.abs(tau_k))[:2]]


def _mu_shape(res: AllocationResult, unbounded: AllocationResult | None) -> dict:
    sgn = paper_orientation(res)
    mu, t = sgn * res.mu, res.t
    rng = float(np.nanmax(mu) - np.nanmin(mu))
    pk, tr = extrema(t, mu)
    floor = res.preload[0] if res.preload else None
    name = "mu'" if sgn < 0 else "mu"
    value = {"peaks_t": pk.tolist(), "troughs_t": tr.tolist(), "range": rng}
    if rng <= FLAT_MU and floor is not None:
        at_floor = int(np.count_nonzero(np.char.find(res.binding.astype(str), "mu") >= 0))
        ours = (
            f"{name} = {np.nanmin(mu):.6g} N m flat: the floor {name} >= {floor:g} binds at "
            f"{at_floor} of {counted(mu.size, 'sample')}"
        )
        tau0 = res.tau - res.mu[:, None] * res.B
        s_tau, s_B = np.sign(res.tau), np.sign(res.B)
        along_B = int(np.count_nonzero(np.all(s_tau == s_B, 1) | np.all(s_tau == -s_B, 1)))
        why = (
            f"with tau_min = 0 the optimum is {name} = max(floor, {name}*), {name}* the mean "
            "of -tau0_i / B_i weighted by thetadot_i^2 B_i^2; above the floor sum_i "
            "thetadot_i^2 B_i tau_i = 0, so sign(tau) is never +-sign(B); here sign(tau) = "
            f"+-sign(B) at {along_B} of {counted(mu.size, 'sample')}, so {name} must sit on the "
            f"floor (and this move's load torques peak at {float(np.nanmax(np.abs(tau0))):.3g} "
            f"N m, far below {floor:g} N m)"
        )
        rep = "no"
    else:
        two = pk.size == 2 and any(
            abs(x - TROUGH_T) < TROUGH_WINDOW and pk[0] < x < pk[-1] for x in tr
        )
        ours = (
            f"{name} in [{np.nanmin(mu):.4g}, {np.nanmax(mu):.4g}] N m, peaks at t = "
            f"{listed(np.round(pk, 3), last=' and ')} s, troughs at t = "
            f"{listed(np.round(tr, 3), last=' and ')} s"
        )
        rep, why = ("yes" if two else "no"), ("" if two else "a different load history")
        if two and res.tau.shape[1] == 4:
            k = [int(np.argmin(np.abs(t - x))) for x in (pk[0], pk[-1])]
            kt = [int(np.argmin(np.abs(t - x))) for x in tr if pk[0] < x < pk[-1]][0]
            first, second = _rising(res.tau[k[0]]), _rising(res.tau[k[1]])
            fall = float(np.abs(res.tau[kt]).max()) < min(
                float(np.abs(res.tau[k[0]]).max()), float(np.abs(res.tau[k[1]]).max())
            )
            ours += (
                f"; largest |tau| at the first peak: motors {first[0]} and {first[1]}, at the "
                f"second: {second[0]} and {second[1]}; at the trough all |tau| <= "
                f"{float(np.abs(res.tau[kt]).max()):.3g} N m"
            )
            value |= {"first_peak_motors": first, "second_peak_motors": second}
            band = float(np.max(res.tau_min))
            if band > 0:
                on = np.abs(np.abs(res.tau).min(axis=1) - band) <= DEAD_BAND_TOL * band
                ours += (
                    f"; a motor sits on the dead band |tau| = {band:g} N m at "
                    f"{int(np.count_nonzero(on))} of {counted(mu.size, 'sample')}"
                )
            if not (set(first) == {1, 2} and set(second) == {3, 4} and fall):
                rep = "partly"
                why = "the shape holds, but other motors rise at the peaks than the paper names"
    if unbounded is not None:
        u = sgn * unbounded.mu
        upk, utr = extrema(unbounded.t, u)
        ours += (
            f"; the unconstrained optimum {name}* spans [{np.nanmin(u):.3g}, {np.nanmax(u):.3g}] "
            f"N m with peaks at t = {listed(np.round(upk, 2), last=' and ')} s and troughs at "
            f"t = {listed(np.round(utr, 2), last=' and ')} s"
        )
    return {"id": "mu_shape", "ours": ours, "reproduced": rep, "why": why, "value": value}


def paper_findings(
    *,
    tau_4rrr: np.ndarray,
    tau_3rrr: np.ndarray,
    reproduction: AllocationResult,
    counterpart: AllocationResult | None = None,
    unbounded: AllocationResult | None = None,
) -> list[dict]:
    """The paper's findings against ours.

    Args:
        tau_4rrr, tau_3rrr: min-norm torques of the two mechanisms on one trajectory (Fig. 2-3).
        reproduction: the power-optimal allocation with preload and dead band (Fig. 4-5).
        counterpart: optionally, a power-optimal allocation with tau_min = 0 (judged alike).
        unbounded: optionally, the counterpart's move without bounds (its unconstrained mu*).

    Returns:
        One dict per finding: id, paper (the claim), figures (the paper's), ours (with numbers),
        reproduced ('yes', 'partly' or 'no'), why (the reason where it does not reproduce),
        value; with ``counterpart``, the three preload findings also carry ``counterpart``: the
        same dict for it (id, ours, reproduced, why, value).
    """
    found = [
        _peak_reduction(tau_4rrr, tau_3rrr),
        _motor_signs(reproduction),
        _swing(reproduction),
        _mu_shape(reproduction, None),
    ]
    if counterpart is not None:
        cp = {
            "motor_signs": _motor_signs(counterpart),
            "swing": _swing(counterpart),
            "mu_shape": _mu_shape(counterpart, unbounded),
        }
        flat = cp["mu_shape"]["value"]["range"] <= FLAT_MU
        if flat and cp["motor_signs"]["reproduced"] == "yes":
            cp["motor_signs"]["why"] = (
                "holds only with the preload on its floor at every sample (see mu_shape)"
            )
        for f in found[1:]:
            f["counterpart"] = cp[f["id"]]
    for f in found:
        f["paper"], f["figures"] = PAPER[f["id"]], PAPER_FIGURES[f["id"]]
    return found
