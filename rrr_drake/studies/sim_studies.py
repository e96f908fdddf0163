"""Simulation studies of the verification suite: convergence, tracking, decay, loops, pulse.

Each study compares a Drake run with a prediction made without Drake:

* Convergence (feedforward, open loop, h = 1e-3, 5e-4, 2.5e-4, 1e-4). The torques are held over
  each step (zero-order hold) and SAP's time stepping is first order (implicit velocities,
  positions advanced with the new velocities), so the error is of order 1 in h. For a pure
  translation at a constant acceleration ``a`` (read from the trajectory's ``xi_dot``) the
  scheme lands at ``a t (t + h) / 2``, ``a h t / 2`` ahead of the plan (1.96 mm at t = 0.04 s
  for the paper's 10 g at h = 1e-3 s); the link dynamics change this by a few per cent.
* Tracking (computed-torque, h = 1e-4): the inverse dynamics at the measured state, the PD
  against the mean planned velocity over the step, keeps the platform within 0.1 mm. What
  it leaves is the start: the plant starts at the plan's twist xi(t0), whose mean over the
  first step is xi(t0) + a(t0) h / 2, so the error dynamics start with a velocity error
  a(t0) h / 2 and the error peaks at (a(t0) h / 2) / (e w) at t = 1 / w (zeta = 1).
  ``feedforward-pd`` compares the plant's velocity with the plan's at t_k and so sees the
  stepping offset ``a h / 2`` as a steady velocity error: it lags ``Kd / Kp * a h / 2 = a h /
  w`` behind the plan (zeta = 1).
* Decay from an offset start (computed-torque): ``e'' + 2 w e' + w^2 e = 0`` from ``e0`` at
  rest, so ``e(t) = e0 (1 + w t) exp(-w t)`` in x, y and phi. The same run logs (Drake's
  ``LogVectorOutput``) the plant state, the commanded acceleration and the applied torques at
  every step; at sampled steps the torques are compared with Drake's own inverse dynamics
  (:class:`rrr_drake.reference.drake_reference.DrakeReference`) at that state and acceleration.
* Loop gap: SAP's ball constraint has a relaxation time of one step (Drake 1.51), so the gap
  settles near ``h^2 |a_rel|``, ``a_rel`` the centripetal acceleration of the tip of link i2
  relative to the platform point.
* Disturbance (computed-torque, h = 1e-4): a wrench pulse on the platform against the linear
  error dynamics ``e'' + 2 zeta w e' + w^2 e = Lam^-1 w_pulse``; the same pulse open loop is
  reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrr_drake.allocation import PAPER_PRELOAD_MIN, sign_changes
from rrr_drake.description.mechanism import Mechanism, load_mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.description.trajectory import preset as trajectory_preset
from rrr_drake.simulation import (
    AllocationSettings,
    Disturbance,
    Gains,
    SimulationResult,
    make_plan,
    sample_trajectory,
    simulate,
    task_space_inertia,
)

#: Time steps of the convergence study, s.
CONVERGENCE_STEPS = (1.0e-3, 5.0e-4, 2.5e-4, 1.0e-4)
#: The order the ZOH sampling and SAP's first-order stepping predict.
PREDICTED_ORDER = 1.0
#: Allowed |observed - predicted| order, per halving and for the fit. The measured orders on
#: the paper trajectory are 1.00 +- 0.01; 0.15 still separates first from second order clearly.
ORDER_TOL = 0.15
#: Allowed relative distance of the feedforward error from the translation's leading term
#: a h T / 2 (the stepping's velocity offset a h / 2 carried over the run). A stated target,
#: not a derived bound: the term leaves out the links' rotation and inertia, which shift the
#: mechanism's constant by a few per cent; 10 per cent is what separates a h T / 2 from the
#: nearest wrong constants (a h T, a h T / 4: 50-100 per cent off). The order in h is held
#: separately by the halving ratio.
LEADING_TERM_TOL = 0.10
#: Tracking target: computed-torque within 0.1 mm of the plan at h = 1e-4 s.
TRACKING_TOL = 1.0e-4
TRACKING_STEP = 1.0e-4
#: feedforward-pd's lag against a h / w: the PD against the stepping's velocity offset; the
#: link dynamics and the sampled PD move it by ~0.1 per cent, 2 per cent allowed.
LAG_PREDICTION_TOL = 0.02
#: The offset start of the decay study (m, m, rad): large (20 mm, 10 mm, 0.1 rad), so that
#: the inverse dynamics at the plan's state instead of the measured one is visible; its PD
#: (16 Hz, zeta = 1) and step.
DECAY_OFFSET = (0.02, 0.01, 0.1)
DECAY_GAINS = Gains(bandwidth_hz=16.0, damping_ratio=1.0)
DECAY_STEP = 1.0e-4
#: Allowed distance of the simulated x, y and phi errors from e0 (1 + w t) exp(-w t), relative
#: to e0, at every step. The closed form is that of the continuous loop; the PD sampled at h
#: and the torques held over each step delay it by O(w h) = 0.01 at 16 Hz and h = 1e-4 s, so a
#: deviation of a fraction of w h is expected: 0.22, 0.31, 0.32 per cent measured (x, y, phi),
#: halving with h (0.11, 0.16, 0.16 per cent at 5e-5 s). The bound is w h itself: the inverse
#: dynamics at the plan's state instead of the measured one gives ~3 per cent.
DECAY_TOL = 0.01
#: Every this many steps of the decay run, the applied torques are compared with Drake's
#: inverse dynamics at the logged state and commanded acceleration (41 of 401 steps).
TORQUE_CHECK_STRIDE = 10
#: The applied torques against (J(q)^T)^+ b_Drake(x, xi, a_cmd) + mu_plan B(q), relative to the
#: sample's largest torque. Two formulations in double precision (screw theory and Drake's tree
#: with its loops closed by projection) agree to rounding amplified by the conditioning of
#: their solves: cond(J) <= 1e4 (the stop limit) times 2e-16 is 2e-12; 7.8e-16 measured on the
#: paper move. 1e-10 leaves room for that; a state other than the measured one (the plan's:
#: ~1e-2 here) or any dropped or mis-signed term is far above it.
TORQUE_CHECK_RTOL = 1.0e-10
#: Loop gap: relative distance from h^2 |a_rel| once the drift has built up (the first quarter
#: of the run is the build-up; measured within 3 per cent), and the largest gap allowed at
#: h = 1e-4 s on the paper move (1.12 um measured, the prediction 1.11 um).
LOOP_PREDICTION_TOL = 0.05
LOOP_GAP_MAX = 1.2e-6
#: Joint-reaction consistency: the applied torques against the torques rebuilt from Drake's
#: joint reactions and accelerations, N m. Both sides meet in one SAP step (the torques are
#: its input, the reactions and accelerations its output), so the difference is that solve's
#: residual (~1e-9 N m against torques of ~15 N m).
JOINT_REACTION_TOL = 1.0e-6
#: Energy: the work of the torques and of the external wrench against Drake's kinetic plus
#: potential energy change, relative. SAP's implicit stepping dissipates O(h): 0.3 per cent on
#: the paper move at h = 1e-4 s.
ENERGY_TOL = 0.01
#: The disturbance: 50 N across the motion and 0.2 N m, for 2 ms from t = 8 ms.
DEFAULT_PULSE = Disturbance(start=0.008, duration=0.002, wrench=(0.0, 50.0, 0.2))
#: The preload run: the paper's slow move (6 s) at h = 1e-3 s.
PRELOAD_STEP = 1.0e-3
#: The preload rebuilt from Drake's joint reactions, B(q)^T tau_r, against mu_plan, N m.
#: Computed-torque sets B(q)^T u = mu_plan identically, so the difference is B(q)^T (tau_r - u)
#: (|B| = 1): the SAP step's residual, bounded by the joint-reaction tolerance (2.1e-10 N m
#: measured on this run, tau_r - u 5.1e-9 N m).
PRELOAD_REACTION_TOL = JOINT_REACTION_TOL
#: Recovered = the deviation from the undisturbed run stays below this fraction of its peak.
RECOVERY_FRACTION = 0.1
#: Allowed relative distance of the measured peak deviation from the linear error dynamics
#: (the inertia varies along the move and the controller samples at h; measured ~1-3 %).
DISTURBANCE_PEAK_TOL = 0.1
#: Samples of xi_dot equal within this (relative to their largest) count as constant.
CONSTANT_RTOL = 1.0e-12


def _mech(mech: Mechanism | None) -> Mechanism:
    return load_mechanism("4rrr") if mech is None else mech


def _traj(traj: Trajectory | None) -> Trajectory:
    return trajectory_preset("paper") if traj is None else traj


def constant_acceleration(traj: Trajectory) -> float:
    """|a| of a pure translation at a constant acceleration (from ``traj.xi_dot``), else NaN."""
    a = np.asarray(traj.xi_dot, dtype=float)
    scale = float(np.abs(a).max())
    const = np.all(np.abs(a - a[0]) <= CONSTANT_RTOL * max(scale, 1e-300))
    rotating = np.any(traj.xi[:, 2] != 0.0) or np.any(a[:, 2] != 0.0)
    if scale == 0.0 or not const or rotating:
        return math.nan
    return float(np.hypot(a[0, 0], a[0, 1]))


def observed_orders(h: np.ndarray, err: np.ndarray) -> np.ndarray:
    """log(e_k / e_k+1) / log(h_k / h_k+1) for successive steps."""
    h, err = np.asarray(h, dtype=float), np.asarray(err, dtype=float)
    return np.log(err[:-1] / err[1:]) / np.log(h[:-1] / h[1:])


def fitted_order(h: np.ndarray, err: np.ndarray) -> float:
    """Least-squares slope of log e against log h."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def _completed(*runs: SimulationResult) -> None:
    for r in runs:
        if not r.completed:
            raise RuntimeError(r.stopped)


# --------------------------------------------------------------------------- convergence


@dataclass(frozen=True)
class ConvergenceStudy:
    """Feedforward tracking error against the time step.

    Attributes:
        h: time steps, (k,).
        max_error, final_error: largest and last |p - p_ref| of each run, (k,), m.
        leading_term: a h T / 2 for a constant-acceleration translation, (k,), m (NaN for
            another trajectory).
        orders: observed orders between successive steps, (k-1,); order: least-squares order.
        max_loop_gap: (k,), m.
        results: the runs.
    """

    h: np.ndarray
    max_error: np.ndarray
    final_error: np.ndarray
    leading_term: np.ndarray
    orders: np.ndarray
    order: float
    max_loop_gap: np.ndarray
    results: tuple[SimulationResult, ...]
    predicted_order: float = PREDICTED_ORDER


def convergence_study(
    mech: Mechanism | None = None,
    traj: Trajectory | None = None,
    *,
    steps=CONVERGENCE_STEPS,
    controller: str = "feedforward",
) -> ConvergenceStudy:
    """Run ``controller`` (open loop by default) at every step of ``steps``."""
    mech, traj = _mech(mech), _traj(traj)
    results = tuple(simulate(mech, traj, controller=controller, time_step=h) for h in steps)
    _completed(*results)
    h = np.array(steps, dtype=float)
    max_err = np.array([r.max_position_error for r in results])
    T = np.array([r.simulated_time for r in results])
    return ConvergenceStudy(
        h=h,
        max_error=max_err,
        final_error=np.array([r.position_error[-1] for r in results]),
        leading_term=constant_acceleration(traj) * h * T / 2.0,
        orders=observed_orders(h, max_err),
        order=fitted_order(h, max_err),
        max_loop_gap=np.array([r.max_loop_gap for r in results]),
        results=results,
    )


# --------------------------------------------------------------------------- tracking


def relative_tip_acceleration(mech: Mechanism, plan) -> np.ndarray:
    """|a_rel| (N,): the largest centripetal acceleration of a link-i2 tip along the plan.

    The tip is O_i + l1 e1 + l2 u; its acceleration at fixed joint accelerations is
    -l1 w1^2 e1 - l2 w2^2 u. The platform point's is -w_p^2 s_i. Their difference is what a
    constraint linearised at the step start misses per step (times h^2 / 2).
    """
    e1 = np.stack((np.cos(plan.theta1), np.sin(plan.theta1)), -1)
    u = np.stack((np.cos(plan.theta2), np.sin(plan.theta2)), -1)
    a_tip = (
        -(mech.l1 * plan.theta_dot**2)[..., None] * e1 - (mech.l2 * plan.omega2**2)[..., None] * u
    )
    c, s = np.cos(plan.x[:, 2]), np.sin(plan.x[:, 2])
    ax, ay = mech.attach[:, 0], mech.attach[:, 1]
    s_W = np.stack((c[:, None] * ax - s[:, None] * ay, s[:, None] * ax + c[:, None] * ay), -1)
    a_C = -(plan.xi[:, 2] ** 2)[:, None, None] * s_W
    return np.linalg.norm(a_tip - a_C, axis=-1).max(axis=1)


@dataclass(frozen=True)
class TrackingStudy:
    """Computed-torque and feedforward-pd on the paper move at h = 1e-4 s.

    Attributes:
        result: the computed-torque run.
        pd_result: the feedforward-pd run.
        predicted_error: feedforward-pd's lag a h / w, m (NaN unless a constant translation).
        predicted_peak: computed-torque's start transient (|a(t0)| h / 2) / (e w), m.
        predicted_gap: h^2 |a_rel| per step, m.
    """

    result: SimulationResult
    pd_result: SimulationResult
    predicted_error: float
    predicted_peak: float
    predicted_gap: np.ndarray


def tracking_study(
    mech: Mechanism | None = None,
    traj: Trajectory | None = None,
    *,
    time_step: float = TRACKING_STEP,
    allocation: AllocationSettings | None = None,
    gains: Gains | None = None,
) -> TrackingStudy:
    mech, traj = _mech(mech), _traj(traj)
    gains = gains or Gains()
    kw = dict(time_step=time_step, allocation=allocation, gains=gains)
    ct = simulate(mech, traj, controller="computed-torque", **kw)
    pd = simulate(mech, traj, controller="feedforward-pd", **kw)
    plan = make_plan(mech, traj, time_step=time_step, allocation=allocation, with_inertia=False)
    gap = time_step**2 * relative_tip_acceleration(mech, plan)
    lag = constant_acceleration(traj) * time_step / gains.w
    a0 = float(np.hypot(*plan.xi_dot[0, :2]))
    peak = a0 * time_step / 2 / (math.e * gains.w)
    return TrackingStudy(
        result=ct, pd_result=pd, predicted_error=lag, predicted_peak=peak, predicted_gap=gap
    )


# --------------------------------------------------------------------------- decay


def critically_damped_decay(t: np.ndarray, w: float) -> np.ndarray:
    """(1 + w t) exp(-w t): e(t) / e0 of e'' + 2 w e' + w^2 e = 0 from rest."""
    t = np.asarray(t, dtype=float)
    return (1.0 + w * t) * np.exp(-w * t)


@dataclass(frozen=True)
class TorqueCheck:
    """The applied torques of a computed-torque run against Drake's inverse dynamics.

    At sampled steps k: the logged plant state gives the platform pose x and twist xi (its
    planar joint) and Drake's joint angles q; the logged commanded acceleration a_cmd;
    :meth:`DrakeReference.solve` gives b_Drake(x, xi, a_cmd) (and the planned wrench, if any);
    the expected torques are ``(J(q)^T)^+ b_Drake + mu_plan B(q)``, J and B at Drake's joint
    angles (the controller's allocation, :class:`ActualKinematics`).

    Attributes:
        t: the sampled step times from the plan's start, (N,), s.
        tau: the applied output-side torques logged there (the controller's ``tau``: at joints
            i1; with drives the motor-side actuation is
            :func:`rrr_drake.dynamics.drives.motor_torques` of it, not checked here), (N, n), N m.
        tau_reference: the expected torques, (N, n), N m.
        max_abs: max |tau - tau_reference|, N m; max_rel: max over samples of that sample's
            largest difference over its largest |tau_reference|.
    """

    t: np.ndarray
    tau: np.ndarray
    tau_reference: np.ndarray
    max_abs: float
    max_rel: float


def applied_torque_check(setup, *, stride: int = TORQUE_CHECK_STRIDE) -> TorqueCheck:
    """:class:`TorqueCheck` of a run built with ``log_steps=True`` (computed-torque), run."""
    from rrr_drake.dynamics.drives import without_drives
    from rrr_drake.reference.drake_reference import DrakeReference

    t, state = setup.logged("plant_state")
    _, a_cmd = setup.logged("a_cmd")
    _, tau = setup.logged("tau")
    sel = np.arange(0, len(t), stride)
    s, plan, kin = setup.smap, setup.plan, setup.kinematics
    q, v = state[sel, : s.nq], state[sel, s.nq :]
    x = np.array([s.pose(qk) for qk in q])
    xi = np.array([s.twist(vk) for vk in v])
    k = np.rint(t[sel] / plan.h).astype(int)
    wrench = None if plan.wrench is None else plan.wrench[k]
    # The torques at joints i1 (output side): the links' and the platform's, not the rotors'.
    model = without_drives(setup.controller_system.mech)
    b = DrakeReference(model).solve(x, xi, a_cmd[sel], wrench).b
    ref = np.empty((len(sel), plan.n))
    for j, qk in enumerate(q):
        J, _, B = kin(qk)
        ref[j] = J @ np.linalg.solve(J.T @ J, b[j])
        if B is not None:
            ref[j] += plan.mu[k[j]] * B
    err = np.abs(tau[sel] - ref).max(axis=1)
    return TorqueCheck(
        t=t[sel],
        tau=tau[sel],
        tau_reference=ref,
        max_abs=float(err.max()),
        max_rel=float((err / np.abs(ref).max(axis=1)).max()),
    )


def offset_decay_study(
    mech: Mechanism | None = None,
    traj: Trajectory | None = None,
    *,
    offset=DECAY_OFFSET,
    gains: Gains = DECAY_GAINS,
    time_step: float = DECAY_STEP,
) -> tuple[dict, TorqueCheck]:
    """The error histories of computed-torque and feedforward-pd from an offset start, and
    the computed-torque run's :class:`TorqueCheck`.

    Returns:
        (histories, torque check); histories: dict with ``t`` (s from the start), ``e0`` (the
        offset), ``w`` (rad/s), ``closed_form`` ((1 + w t) exp(-w t)), and per controller
        (``computed-torque``, ``feedforward-pd``) the simulated x - x_ref, y - y_ref,
        phi - phi_ref as ``(K, 3)`` ``error``, ``deviation`` = max over steps of
        |error - e0 * closed_form| / |e0| for each axis with e0 != 0, and ``max_abs`` = the
        largest |error - e0 * closed_form| of x and y, m.
    """
    from rrr_drake.simulation import build_simulation, run

    mech, traj = _mech(mech), _traj(traj)
    e0 = np.asarray(offset, dtype=float)
    out: dict = {"e0": e0, "w": gains.w}
    check = None
    for ctrl in ("computed-torque", "feedforward-pd"):
        plan = make_plan(mech, traj, time_step=time_step, with_inertia=ctrl == "feedforward-pd")
        setup = build_simulation(
            mech, plan, controller=ctrl, gains=gains, offset=e0,
            log_steps=ctrl == "computed-torque",
        )  # fmt: skip
        r = run(setup)
        _completed(r)
        if ctrl == "computed-torque":
            check = applied_torque_check(setup)
        t = r.t - r.t[0]
        out.update(t=t, closed_form=critically_damped_decay(t, gains.w))
        out[ctrl] = decay_deviation(r, e0, gains.w)
    return out, check


def decay_deviation(r: SimulationResult, e0: np.ndarray, w: float) -> dict:
    """A run's pose error x - x_ref (phi wrapped) against e0 (1 + w t) exp(-w t).

    Returns:
        dict with ``error`` (K, 3), ``deviation`` (per axis ``x``, ``y``, ``phi`` with
        e0 != 0: max over steps of |error - e0 (1 + w t) exp(-w t)| / |e0|) and ``max_abs``
        (the largest such distance of x and y, m).
    """
    cf = critically_damped_decay(r.t - r.t[0], w)
    err = r.x - r.x_ref
    err[:, 2] = np.angle(np.exp(1j * err[:, 2]))
    dist = np.abs(err - e0 * cf[:, None])
    dev = {
        axis: float(dist[:, j].max() / abs(e0[j]))
        for j, axis in enumerate(("x", "y", "phi"))
        if e0[j] != 0.0
    }
    return {"error": err, "deviation": dev, "max_abs": float(dist[:, :2].max())}


def offset_decay_histories(
    mech: Mechanism | None = None,
    traj: Trajectory | None = None,
    *,
    offset=DECAY_OFFSET,
    gains: Gains = DECAY_GAINS,
    time_step: float = DECAY_STEP,
) -> dict:
    """The histories of :func:`offset_decay_study`."""
    return offset_decay_study(mech, traj, offset=offset, gains=gains, time_step=time_step)[0]


# --------------------------------------------------------------------------- disturbance


def step_response(tau: np.ndarray, w: float, zeta: float) -> np.ndarray:
    """Response from rest of e'' + 2 zeta w e' + w^2 e = 1 (a unit step at tau = 0)."""
    tau = np.maximum(np.asarray(tau, dtype=float), 0.0)
    if zeta < 1.0:
        wd = w * math.sqrt(1.0 - zeta**2)
        r = np.exp(-zeta * w * tau) * (
            np.cos(wd * tau) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * tau)
        )
    elif zeta == 1.0:
        r = critically_damped_decay(tau, w)
    else:
        q = math.sqrt(zeta**2 - 1.0)
        r1, r2 = -w * (zeta - q), -w * (zeta + q)
        r = (r2 * np.exp(r1 * tau) - r1 * np.exp(r2 * tau)) / (r2 - r1)
    return (1.0 - r) / w**2


def linear_error_response(
    t: np.ndarray, pulse: Disturbance, Lam: np.ndarray, gains: Gains
) -> np.ndarray:
    """Deviation (N, 3) of e'' + 2 zeta w e' + w^2 e = Lam^-1 w_pulse from rest.

    The pulse is a step up at its start and a step down at its end: the closed-form step
    response twice, per axis.
    """
    w, z = gains.w, gains.damping_ratio
    acc = np.linalg.solve(Lam, np.asarray(pulse.wrench, dtype=float))
    t = np.asarray(t, dtype=float)
    s = step_response(t - pulse.start, w, z) - step_response(t - pulse.start - pulse.duration, w, z)
    return s[:, None] * acc[None, :]


@dataclass(frozen=True)
class DisturbanceStudy:
    """A wrench pulse during a computed-torque run, and the same pulse open loop.

    Attributes:
        pulse: the disturbance.
        disturbed, baseline: computed-torque runs with and without the pulse.
        open_loop: the feedforward run with the pulse.
        deviation: |p_disturbed - p_baseline| per step, m; predicted: the same from the
            linear error dynamics, m.
        peak, t_peak: largest deviation and its time; predicted_peak: largest predicted, m.
        recovery_time: time after the pulse's end from which the deviation stays below
            RECOVERY_FRACTION of the peak (NaN if never), s.
        final_deviation: deviation at the end, m; open_loop_final: open-loop deviation from
            the plan at the end, m.
    """

    pulse: Disturbance
    disturbed: SimulationResult
    baseline: SimulationResult
    open_loop: SimulationResult
    deviation: np.ndarray
    predicted: np.ndarray
    peak: float
    t_peak: float
    predicted_peak: float
    recovery_time: float
    final_deviation: float
    open_loop_final: float


def disturbance_study(
    mech: Mechanism | None = None,
    traj: Trajectory | None = None,
    *,
    time_step: float = TRACKING_STEP,
    pulse: Disturbance = DEFAULT_PULSE,
    gains: Gains | None = None,
    baseline: SimulationResult | None = None,
) -> DisturbanceStudy:
    """``baseline``: the undisturbed computed-torque run, if already made."""
    mech, traj = _mech(mech), _traj(traj)
    gains = gains or Gains()
    kw = dict(time_step=time_step, gains=gains)
    dist = simulate(mech, traj, controller="computed-torque", disturbance=pulse, **kw)
    base = baseline or simulate(mech, traj, controller="computed-torque", **kw)
    ol = simulate(mech, traj, controller="feedforward", disturbance=pulse, **kw)
    _completed(dist, base, ol)
    dev = np.hypot(*(dist.x[:, :2] - base.x[:, :2]).T)
    x_p, xi_p, _, _ = sample_trajectory(traj, np.array([pulse.start]))
    Lam = task_space_inertia(mech, x_p, xi_p)[0]  # the planned inertia at the pulse
    pred = np.hypot(*linear_error_response(dist.t, pulse, Lam, gains)[:, :2].T)
    k = int(np.argmax(dev))
    t_off = pulse.start + pulse.duration
    above = (dev > RECOVERY_FRACTION * dev[k]) & (dist.t >= t_off)
    if not np.any(above):
        rec = 0.0
    else:
        last = int(np.flatnonzero(above)[-1])
        rec = float(dist.t[last + 1] - t_off) if last + 1 < dist.rows else math.nan
    return DisturbanceStudy(
        pulse=pulse,
        disturbed=dist,
        baseline=base,
        open_loop=ol,
        deviation=dev,
        predicted=pred,
        peak=float(dev[k]),
        t_peak=float(dist.t[k]),
        predicted_peak=float(pred.max()),
        recovery_time=rec,
        final_deviation=float(dev[-1]),
        open_loop_final=float(ol.position_error[-1]),
    )


# --------------------------------------------------------------------------- preload


@dataclass(frozen=True)
class PreloadStudy:
    """Computed-torque with the paper's power allocation (mu >= 0.2 N m) on its preload move.

    Attributes:
        result: the run.
        preload_min: the planned lower bound on mu, N m.
        sign_changes: applied motor torque sign changes along the run, per motor.
        reaction_sign_changes: the same of the torques rebuilt from Drake's joint reactions.
        plan_sign_changes: the same along the plan (the allocation's own pattern switches).
    """

    result: SimulationResult
    preload_min: float
    sign_changes: np.ndarray
    reaction_sign_changes: np.ndarray
    plan_sign_changes: np.ndarray


def preload_study(
    mech: Mechanism | None = None,
    traj: Trajectory | None = None,
    *,
    time_step: float = PRELOAD_STEP,
    t_end: float | None = None,
) -> PreloadStudy:
    mech = _mech(mech)
    traj = trajectory_preset("preload") if traj is None else traj
    settings = AllocationSettings(method="power")
    kw = dict(time_step=time_step, allocation=settings, t_end=t_end)
    res = simulate(mech, traj, controller="computed-torque", **kw)
    plan = make_plan(mech, traj, with_inertia=False, **kw)
    return PreloadStudy(
        result=res,
        preload_min=PAPER_PRELOAD_MIN,
        sign_changes=sign_changes(res.tau),
        reaction_sign_changes=sign_changes(res.tau_reaction),
        plan_sign_changes=sign_changes(plan.tau),
    )
