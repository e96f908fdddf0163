"""The simulation studies as check rows for ``rrr-drake verify`` and as data for the report.

Every row sets its kind (``independent``: a Drake run against a prediction made without Drake;
``residual``: the residual of a solve that produced one of its sides; ``expectation``: a
figure of a run against a stated target, such as a tracking target or an observed order) and
the unit of max_abs; max_rel is always dimensionless (rows that bound metres or N m say
``tol_on="abs"``).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from rrr_drake.checks import CheckResult
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset as trajectory_preset
from rrr_drake.studies.sim_studies import (
    DECAY_GAINS,
    DECAY_STEP,
    DECAY_TOL,
    DISTURBANCE_PEAK_TOL,
    ENERGY_TOL,
    JOINT_REACTION_TOL,
    LAG_PREDICTION_TOL,
    LEADING_TERM_TOL,
    LOOP_GAP_MAX,
    LOOP_PREDICTION_TOL,
    ORDER_TOL,
    PRELOAD_REACTION_TOL,
    PRELOAD_STEP,
    RECOVERY_FRACTION,
    TORQUE_CHECK_RTOL,
    TRACKING_STEP,
    TRACKING_TOL,
    ConvergenceStudy,
    DisturbanceStudy,
    PreloadStudy,
    TorqueCheck,
    TrackingStudy,
    convergence_study,
    disturbance_study,
    offset_decay_study,
    preload_study,
    tracking_study,
)

# --------------------------------------------------------------------------- suite rows


def _row(
    check: str,
    max_abs: float,
    max_rel: float,
    tol: float,
    passed: bool,
    note: str,
    *,
    unit: str,
    tol_on: str = "rel",
    kind: str = "independent",
    case: str = "4rrr-paper",
) -> CheckResult:
    return CheckResult(
        case,
        check,
        float(max_abs),
        float(max_rel),
        tol,
        bool(passed),
        note,
        kind=kind,
        unit=unit,
        tol_on=tol_on,
    )


def _conv_rows(cs: ConvergenceStudy) -> list[CheckResult]:
    dev = np.abs(np.r_[cs.orders, cs.order] - cs.predicted_order)
    errs = ", ".join(f"{e * 1e3:.4g}" for e in cs.max_error)
    hs = ", ".join(f"{h:g}" for h in cs.h)
    rows = [
        _row(
            "sim-ff-order",
            cs.max_error[-1],
            dev.max(),
            ORDER_TOL,
            dev.max() <= ORDER_TOL,
            f"feedforward max |p - p_ref| at h = {hs} s: {errs} mm; observed orders "
            f"{', '.join(f'{o:.3f}' for o in cs.orders)}, fit {cs.order:.3f}; predicted "
            f"{cs.predicted_order:g} (torques held over each step + SAP's first-order "
            "stepping); max_abs = the error at the finest h, max_rel = largest |order - 1| / 1; "
            "the observed order against the stated one",
            unit="m",
            kind="expectation",
        )
    ]
    if np.all(np.isfinite(cs.leading_term)):
        ratio = cs.max_error / cs.leading_term
        rel = np.abs(ratio - 1.0)
        rows.append(
            _row(
                "sim-ff-leading-term",
                np.abs(cs.max_error - cs.leading_term).max(),
                rel.max(),
                LEADING_TERM_TOL,
                rel.max() <= LEADING_TERM_TOL,
                "feedforward error against a h T / 2 (a pure translation at the trajectory's "
                f"constant acceleration stepped the same way): ratios "
                f"{', '.join(f'{v:.4f}' for v in ratio)}; the translation's term is not the "
                "mechanism's (its rotating links move the constant by a few per cent), so this "
                "is a figure against a stated band",
                unit="m",
                kind="expectation",
            )
        )
    return rows


def _tracking_rows(tr: TrackingStudy) -> list[CheckResult]:
    r, pd = tr.result, tr.pd_result
    err = r.max_position_error
    rel = abs(err / tr.predicted_peak - 1.0) if tr.predicted_peak > 0 else math.nan
    rows = [
        _row(
            "sim-ct-tracking",
            err,
            rel,
            TRACKING_TOL,
            r.completed and err <= TRACKING_TOL,
            f"computed-torque, h = {TRACKING_STEP:g} s: max |p - p_ref| {err * 1e3:.4g} mm at t = "
            f"{r.summary.t_max_position_error:.4g} s (the start transient (|a(t0)| h / 2) / (e w) "
            f"= {tr.predicted_peak * 1e3:.4g} mm; max_rel = distance from it), max |phi - "
            f"phi_ref| {r.max_orientation_error:.3g} rad; the target "
            f"{TRACKING_TOL * 1e3:g} mm bounds max_abs",
            unit="m",
            tol_on="abs",
            kind="expectation",
        )
    ]
    if math.isfinite(tr.predicted_error):
        rel = abs(pd.position_error[-1] / tr.predicted_error - 1.0)
        rows.append(
            _row(
                "sim-ffpd-lag",
                abs(pd.position_error[-1] - tr.predicted_error),
                rel,
                LAG_PREDICTION_TOL,
                pd.completed and rel <= LAG_PREDICTION_TOL,
                f"feedforward-pd at h = {TRACKING_STEP:g} s ends {pd.position_error[-1] * 1e3:.4g}"
                f" mm behind the plan against the predicted lag a h / w = "
                f"{tr.predicted_error * 1e3:.4g} mm (its PD sees the stepping's velocity offset "
                "a h / 2)",
                unit="m",
            )
        )
    gap, pred = r.loop_gap[1:], tr.predicted_gap[1 : r.rows]
    settled = slice(len(gap) // 4, None)  # after the first quarter the drift has built up
    rel = max(
        float(np.abs(gap[settled] / pred[settled] - 1.0).max()),
        abs(r.max_loop_gap / float(pred.max()) - 1.0),
    )
    rows.append(
        _row(
            "sim-ct-loop-gap",
            r.max_loop_gap,
            rel,
            LOOP_PREDICTION_TOL,
            rel <= LOOP_PREDICTION_TOL and r.max_loop_gap <= LOOP_GAP_MAX,
            f"largest loop gap {r.max_loop_gap * 1e6:.4g} um at h = {TRACKING_STEP:g} s (from "
            f"Drake's frame poses) against SAP's h^2 |a_rel| = {pred.max() * 1e6:.4g} um; max_rel "
            "= the larger of the per-step distance over the settled steps and the distance of "
            f"the largest gap; also bounded by {LOOP_GAP_MAX * 1e6:g} um",
            unit="m",
        )
    )
    mis = r.max_reaction_mismatch
    u_max = float(np.abs(r.tau).max())
    rows.append(
        _row(
            "sim-joint-reaction",
            mis,
            mis / u_max,
            JOINT_REACTION_TOL,
            mis <= JOINT_REACTION_TOL,
            "joint-reaction consistency: the applied motor torques u against the torques rebuilt "
            "from Drake's joint reactions and accelerations (link i1 about O_i), every motor and "
            "step; both sides meet in one SAP step (u its input, the reactions its output), so "
            "this is that solve's residual; tolerance on max_abs (N m), max_rel = / max |u|",
            unit="N m",
            tol_on="abs",
            kind="residual",
        )
    )
    stored = r.energy_stored
    rel_e = abs(r.energy_supplied - stored) / abs(stored)
    s = r.summary
    rows.append(
        _row(
            "sim-energy",
            abs(r.energy_supplied - stored),
            rel_e,
            ENERGY_TOL,
            rel_e <= ENERGY_TOL,
            f"work of the applied torques sum u . dtheta = {s.motor_work:.6g} J plus the "
            f"external wrench's {s.external_work:.6g} J against Drake's kinetic plus potential "
            f"energy change {stored:.6g} J (SAP dissipates O(h))",
            unit="J",
        )
    )
    return rows


def _decay_row(dec: dict) -> CheckResult:
    ct, pd = dec["computed-torque"], dec["feedforward-pd"]
    dev = max(ct["deviation"].values())
    e0 = dec["e0"]
    return _row(
        "sim-ct-decay",
        ct["max_abs"],
        dev,
        DECAY_TOL,
        dev <= DECAY_TOL,
        f"computed-torque from the plan's start offset by {tuple(float(v) for v in e0)} (m, m, "
        f"rad), {DECAY_GAINS.bandwidth_hz:g} Hz, h = {DECAY_STEP:g} s: x, y and phi errors "
        f"against e0 (1 + w t) exp(-w t), largest distance / e0: "
        + ", ".join(f"{k} {v:.3g}" for k, v in ct["deviation"].items())
        + "; feedforward-pd, same start (not checked: its feedback is scaled by the planned "
        "inertia): "
        + ", ".join(f"{k} {v:.3g}" for k, v in pd["deviation"].items())
        + "; max_abs = the largest distance of x and y (m)",
        unit="m",
    )


def _torque_row(tc: TorqueCheck) -> CheckResult:
    return _row(
        "sim-ct-inverse-dynamics",
        tc.max_abs,
        tc.max_rel,
        TORQUE_CHECK_RTOL,
        tc.max_rel <= TORQUE_CHECK_RTOL,
        f"the decay run's applied torques at {len(tc.t)} sampled steps (t = {tc.t[0]:g} .. "
        f"{tc.t[-1]:g} s) against torques rebuilt from Drake's inverse dynamics at the logged "
        "plant state and commanded acceleration (LogVectorOutput): the wrench b is "
        "DrakeReference's (the tree's, loops closed by projection; it shares only the "
        "closed-form IK that seeds the positions), the rest is shared with the controller: "
        "its J(q) and B(q) (the screw Jacobian and its null direction at Drake's joint "
        "angles) and the plan's mu, combined as (J(q)^T)^+ b + mu_plan B(q) by normal "
        "equations here; so the independent part is b. max_rel = / the sample's largest "
        "torque",
        unit="N m",
    )


def _disturbance_row(ds: DisturbanceStudy) -> CheckResult:
    rel_p = abs(ds.peak / ds.predicted_peak - 1.0)
    ok = (
        math.isfinite(ds.recovery_time)
        and ds.final_deviation <= RECOVERY_FRACTION * ds.peak
        and rel_p <= DISTURBANCE_PEAK_TOL
    )
    p = ds.pulse
    return _row(
        "sim-disturbance",
        ds.peak,
        rel_p,
        DISTURBANCE_PEAK_TOL,
        ok,
        f"pulse {p.wrench} (N, N, N m) for {p.duration * 1e3:g} ms at t = {p.start:g} s, "
        f"computed-torque: peak deviation {ds.peak * 1e3:.4g} mm at t = {ds.t_peak:.4g} s "
        f"(linear error dynamics {ds.predicted_peak * 1e3:.4g} mm), below "
        f"{RECOVERY_FRACTION:g} of the peak {ds.recovery_time * 1e3:.3g} ms after the "
        f"pulse, {ds.final_deviation * 1e6:.3g} um at the end; open loop the same pulse "
        f"leaves {ds.open_loop_final * 1e3:.4g} mm",
        unit="m",
    )


def _preload_rows(ps: PreloadStudy) -> list[CheckResult]:
    r = ps.result
    mis = float(np.max(np.abs(r.mu_reaction - r.mu_plan)))
    reaction = _row(
        "sim-preload-reaction",
        mis,
        mis / ps.preload_min,
        PRELOAD_REACTION_TOL,
        r.completed and mis <= PRELOAD_REACTION_TOL,
        f"power allocation (mu >= {ps.preload_min:g} N m), computed-torque at h = "
        f"{PRELOAD_STEP:g} s over the {r.simulated_time:g} s move: the preload Drake's "
        "mechanism carries, mu_r = B(q)^T tau_r with tau_r the motor torques rebuilt from "
        "Drake's joint reactions and accelerations, against the plan's mu_plan at every step. "
        "The controller sets B(q)^T u = mu_plan (an identity), so mu_r - mu_plan = B(q)^T "
        "(tau_r - u): the SAP step's residual along the internal direction; tolerance on "
        "max_abs (N m), max_rel = / mu_min",
        unit="N m",
        tol_on="abs",
        kind="residual",
        case="4rrr-preload",
    )
    extra = int(np.abs(ps.reaction_sign_changes - ps.plan_sign_changes).sum())
    held = _row(
        "sim-preload-sign",
        extra,
        extra,
        0.0,
        r.completed and extra == 0,
        f"the same run: sign changes of the rebuilt motor torques tau_r "
        f"{[int(v) for v in ps.reaction_sign_changes]} against the plan's "
        f"{[int(v) for v in ps.plan_sign_changes]}; max_abs = max_rel = the count by which "
        "they differ from the plan's, summed over the motors (tolerance 0). The floor "
        f"mu_r >= {ps.preload_min:g} N m is not measured here: mu_r = mu_plan + "
        "B(q)^T (tau_r - u) and mu_plan >= mu_min is the allocation's own constraint, so "
        "the floor follows from that identity and the residual of sim-preload-reaction "
        f"(mu_r in [{np.min(r.mu_reaction):.6g}, {np.max(r.mu_reaction):.6g}] N m)",
        unit="count",
        tol_on="abs",
        kind="expectation",
        case="4rrr-preload",
    )
    return [reaction, held]


@lru_cache(maxsize=1)
def _paper_studies() -> tuple[ConvergenceStudy, TrackingStudy, DisturbanceStudy, dict, TorqueCheck]:
    """The 4rrr / paper-trajectory studies, run once per process: ``verify`` and the report's
    plots (:func:`study_data`) read the same deterministic runs."""
    mech, traj = load_mechanism("4rrr"), trajectory_preset("paper")
    tr = tracking_study(mech, traj)
    dec, torques = offset_decay_study(mech, traj)
    return (
        convergence_study(mech, traj),
        tr,
        disturbance_study(mech, traj, baseline=tr.result),
        dec,
        torques,
    )


@lru_cache(maxsize=1)
def _preload_study() -> PreloadStudy:
    """The 6 s preload run of the 4rrr, once per process."""
    return preload_study(load_mechanism("4rrr"))


def verification_rows(quick: bool = False) -> list[CheckResult]:
    """Rows for ``rrr-drake verify``: convergence, tracking, decay, the applied torques against
    Drake's inverse dynamics, loops, reactions, energy, pulse and, unless ``quick``, the 6 s
    preload run (6000 steps, a few s)."""
    cs, tr, ds, dec, torques = _paper_studies()
    rows = _conv_rows(cs) + _tracking_rows(tr)
    rows += [_decay_row(dec), _torque_row(torques), _disturbance_row(ds)]
    if not quick:
        rows += _preload_rows(_preload_study())
    return rows


# --------------------------------------------------------------------------- report data

#: How the report's preload curves are obtained (for captions and legends).
MU_PRESENT_HOW = "B(x)^T u: the applied torques on the null direction of J^T at Drake's pose"
MU_REACTION_HOW = (
    "B(x)^T tau_r, tau_r the motor torques rebuilt from Drake's joint reactions and accelerations"
)


def report_data(quick: bool = False) -> dict:
    """The studies' numbers and time series for the report (plain arrays and floats).

    Keys: ``convergence`` (h, max_error, final_error, leading_term, orders, order,
    max_loop_gap, and per-h time series t / error), ``tracking`` (t, error, loop_gap,
    predicted_gap, mu, tau, realtime_factor, predicted_peak: computed-torque's start transient,
    pd_error: feedforward-pd's error and predicted_error: its lag a h / w), ``decay`` (see
    :func:`offset_decay_histories`), ``disturbance`` (t, deviation, predicted,
    open_loop_error, peak, recovery_time, pulse), and unless ``quick``, ``preload`` (t, mu,
    mu_plan, mu_reaction, tau, sign changes, and ``mu_how`` / ``mu_reaction_how``).
    """
    cs, tr, ds, dec, _ = _paper_studies()
    r = tr.result
    out = {
        "convergence": {
            "h": cs.h,
            "max_error": cs.max_error,
            "final_error": cs.final_error,
            "leading_term": cs.leading_term,
            "orders": cs.orders,
            "order": cs.order,
            "predicted_order": cs.predicted_order,
            "max_loop_gap": cs.max_loop_gap,
            "series": [{"h": x.time_step, "t": x.t, "error": x.position_error} for x in cs.results],
        },
        "tracking": {
            "h": r.time_step,
            "t": r.t,
            "error": r.position_error,
            "orientation_error": r.orientation_error,
            "pd_error": tr.pd_result.position_error,
            "loop_gap": r.loop_gap,
            "predicted_gap": tr.predicted_gap[: r.rows],
            "predicted_error": tr.predicted_error,
            "predicted_peak": tr.predicted_peak,
            "mu": r.mu,
            "tau": r.tau,
            "realtime_factor": r.realtime_factor,
        },
        "decay": dec,
        "disturbance": {
            "pulse": {
                "start": ds.pulse.start,
                "duration": ds.pulse.duration,
                "wrench": ds.pulse.wrench,
            },
            "t": ds.disturbed.t,
            "deviation": ds.deviation,
            "predicted": ds.predicted,
            "open_loop_error": ds.open_loop.position_error,
            "peak": ds.peak,
            "predicted_peak": ds.predicted_peak,
            "recovery_time": ds.recovery_time,
            "final_deviation": ds.final_deviation,
        },
    }
    if not quick:
        ps = _preload_study()
        out["preload"] = {
            "t": ps.result.t,
            "mu": ps.result.mu,
            "mu_plan": ps.result.mu_plan,
            "mu_reaction": ps.result.mu_reaction,
            "tau": ps.result.tau,
            "sign_changes": ps.sign_changes,
            "plan_sign_changes": ps.plan_sign_changes,
            "mu_how": MU_PRESENT_HOW,
            "mu_reaction_how": MU_REACTION_HOW,
        }
    return out


# --------------------------------------------------------------------------- entry points


def verification_checks(quick: bool = False) -> list[CheckResult]:
    """Rows for ``rrr-drake verify`` (see :func:`verification_rows`)."""
    from rrr_drake.studies import drive_studies

    return list(verification_rows(quick)) + drive_studies.verification_checks()


def study_data(quick: bool = False) -> dict:
    """The studies' series for the report (see :func:`report_data`)."""
    return report_data(quick)
