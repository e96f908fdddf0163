"""The plan: the planned motion and allocated torques at the controller's sample times.

The plant is discrete with step ``h`` and evaluates its actuation input once per step, at the
step's start ``t_k = t0 + k h``; the controllers are direct-feedthrough, so they run exactly
there. The plan is therefore computed, batched, at the sample times themselves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rrr_drake import allocation as _allocation
from rrr_drake.allocation.motor import apply_motor_torque_limits
from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.dynamics.kinematics import DEFAULT_COND_LIMIT, check_conditioning
from rrr_drake.dynamics.screw import inverse_dynamics
from rrr_drake.errors import SimulationError, TrajectoryError
from rrr_drake.simulation.settings import (
    DEFAULT_MAX_STEPS,
    DEFAULT_TIME_STEP,
    AllocationSettings,
    InfeasiblePlanError,
    step_count,
)

#: Samples per block when the plan's inverse dynamics is evaluated: bounds the temporaries of a
#: long plan (the kernel's outputs are ~90 floats per sample) to a few MB.
PLAN_BLOCK = 16384


@dataclass(frozen=True)
class Plan:
    """The planned motion and torques at the sample times ``t0 + k h``, k = 0..K.

    Attributes:
        h: time step, s.
        t: sample times (trajectory time), (K+1,).
        x, xi, xi_dot: planned pose, twist, acceleration, (K+1, 3).
        xi_step: mean planned twist over the step that ends at t_k, (x[k] - x[k-1]) / h
            (xi[0] at k = 0), (K+1, 3): what the plant's velocity state stands for (positions
            advance with the new velocities).
        wrench: planned external wrench on the platform at O' (world), (K+1, 3), or None.
        tau: planned (allocated) motor torques, (K+1, n).
        mu: planned preload B^T tau, (K+1,) (0 for n = 3: no internal force exists); for
            n > 4 its coordinates N^+ tau in the null basis, (K+1, n - 3).
        J: screw Jacobian of the plan, (K+1, n, 3).
        Lam: task-space inertia along the plan (b = Lam xi_dot + velocity and gravity terms),
            (K+1, 3, 3), or None when not asked for (only ``feedforward-pd`` needs it).
        theta1, theta2: absolute link angles of the plan, (K+1, n), rad (continuous).
        theta_dot, omega2: rates of links i1 and i2, (K+1, n), rad/s.
        theta_ddot: acceleration of link i1, (K+1, n), rad/s^2 (for the drives' motor torques).
        allocation: a label of the allocation used.
        name: the trajectory's name.
        reference: n > 4: the three chains (0-based) the null basis of mu is measured against.
    """

    h: float
    t: np.ndarray
    x: np.ndarray
    xi: np.ndarray
    xi_dot: np.ndarray
    xi_step: np.ndarray
    wrench: np.ndarray | None
    tau: np.ndarray
    mu: np.ndarray
    J: np.ndarray
    Lam: np.ndarray | None
    theta1: np.ndarray
    theta2: np.ndarray
    theta_dot: np.ndarray
    omega2: np.ndarray
    allocation: str
    name: str = "plan"
    theta_ddot: np.ndarray | None = None
    reference: tuple[int, int, int] = (0, 1, 2)

    @property
    def steps(self) -> int:
        return int(self.t.shape[0] - 1)

    @property
    def duration(self) -> float:
        return float(self.steps * self.h)

    @property
    def n(self) -> int:
        return int(self.tau.shape[1])


def _allocation_result(
    mech,
    J,
    b,
    theta_dot,
    settings: AllocationSettings,
    t,
    tiebreak=None,
    theta_ddot=None,
    reference=None,
):
    """The allocation of the samples; with ``theta_ddot`` (and drives), a sample whose motor
    torques exceed ``motor_torque_limit`` counts as infeasible."""
    res = _allocation.allocate(
        mech,
        J,
        b,
        theta_dot,
        method=settings.method,
        tau_min=settings.tau_min,
        tau_max=settings.tau_max,
        preload_min=settings.preload_min,
        preload_sign=settings.preload_sign,
        weights=None if settings.weights is None else np.asarray(settings.weights, dtype=float),
        hold_pattern=settings.hold_pattern,
        backend=settings.backend,
        t=t,
        tiebreak=tiebreak,
        reference=reference,
    )
    if theta_ddot is None:
        return res
    return apply_motor_torque_limits(res, mech, theta_dot, theta_ddot)


def _refuse_infeasible(settings: AllocationSettings, t, bad: np.ndarray, first: str) -> None:
    if np.any(bad):
        k = int(np.argmax(bad))
        where = f"sample {k}" if t is None else f"t = {t[k]:.6g} s"
        raise InfeasiblePlanError(
            f"allocation {settings.describe()} is infeasible at {where} "
            f"({int(bad.sum())} of {bad.size} plan samples; {first}): nothing simulated"
        )


def allocate_torques(
    mech: Mechanism,
    J: np.ndarray,
    b: np.ndarray,
    theta_dot: np.ndarray,
    settings: AllocationSettings,
    *,
    t: np.ndarray | None = None,
    theta_ddot: np.ndarray | None = None,
    reference: tuple[int, int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Planned motor torques (N, n) and preload mu (N,) from :func:`rrr_drake.allocation.allocate`
    ((N, n - 3) for n > 4).

    Args:
        theta_ddot: the actuated accelerations (N, n), rad/s^2: with drives, the motor torques
            of the allocation are checked against ``motor_torque_limit`` (None: not checked).
        reference: n > 4: the reference chains of the null basis (default: the batch's best).

    Raises:
        AllocationError: bad settings (from the allocation).
        InfeasiblePlanError: no allocation at some sample, or one over a motor's torque limit
            (named by its time, and the motor with its torque and limit).
    """
    res = _allocation_result(
        mech, J, b, theta_dot, settings, t, theta_ddot=theta_ddot, reference=reference
    )
    bad = res.status != "ok"
    _refuse_infeasible(settings, t, bad, str(res.binding[int(np.argmax(bad))]))
    return np.asarray(res.tau, dtype=float), np.asarray(res.mu, dtype=float)


#: Methods whose cost carries the allocation's power tie-break (relative to the batch).
_TIEBREAK_METHODS = ("power", "power-unbounded")


def allocate_plan(
    mech: Mechanism,
    J: np.ndarray,
    b: np.ndarray,
    theta_dot: np.ndarray,
    settings: AllocationSettings,
    *,
    t: np.ndarray,
    theta_ddot: np.ndarray | None = None,
    reference: tuple[int, int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`allocate_torques` of a whole plan, in blocks of :data:`PLAN_BLOCK` samples.

    Per sample the allocation does not depend on the others, except for a held pattern (one
    call then) and the power tie-break, whose eps is relative to the whole batch: it is
    computed once for the batch (:func:`rrr_drake.allocation.power_tiebreak`) and passed to
    every block, so the blocks give the one-call answer; so is, for n > 4, the null basis'
    reference triple (:func:`rrr_drake.allocation.reference_chains`, unless ``reference``).
    The blocks bound the allocation's per-pattern temporaries on a long plan.
    """
    N = J.shape[0]
    if mech.n > 4 and reference is None:
        reference = _allocation.reference_chains(J)
    if settings.hold_pattern or N <= PLAN_BLOCK:
        return allocate_torques(
            mech, J, b, theta_dot, settings, t=t, theta_ddot=theta_ddot, reference=reference
        )
    tiebreak = None
    if settings.method in _TIEBREAK_METHODS:
        tiebreak = _allocation.power_tiebreak(theta_dot, settings.weights)
    tau = np.empty((N, mech.n))
    mu = np.empty(N) if mech.n <= 4 else np.empty((N, mech.n - 3))
    bad = np.zeros(N, dtype=bool)
    first = ""
    for j0 in range(0, N, PLAN_BLOCK):
        sl = slice(j0, min(j0 + PLAN_BLOCK, N))
        tdd = None if theta_ddot is None else theta_ddot[sl]
        res = _allocation_result(
            mech, J[sl], b[sl], theta_dot[sl], settings, t[sl], tiebreak, theta_ddot=tdd,
            reference=reference,
        )  # fmt: skip
        tau[sl], mu[sl] = res.tau, res.mu
        bad[sl] = res.status != "ok"
        if not first and np.any(bad[sl]):
            first = str(res.binding[int(np.argmax(bad[sl]))])
    _refuse_infeasible(settings, t, bad, first)
    return tau, mu


def sample_trajectory(traj: Trajectory, t: np.ndarray):
    """(x, xi, xi_dot, wrench) at times ``t``: analytic if possible, else interpolated.

    A sampled trajectory is interpolated with cubic Hermite splines (pose with the twist as
    slope, twist with the acceleration as slope; the acceleration is the twist spline's
    derivative, so the twist and the acceleration the torques are computed from agree), and
    the wrench linearly.
    """
    if traj.evaluator is not None:
        x, xi, xi_dot = traj.at(t)
    elif traj.n_samples < 2:
        raise TrajectoryError(f"{traj.name}: a simulation needs at least 2 samples")
    else:
        from scipy.interpolate import CubicHermiteSpline

        sx = CubicHermiteSpline(traj.t, traj.x, traj.xi, axis=0)
        sv = CubicHermiteSpline(traj.t, traj.xi, traj.xi_dot, axis=0)
        x, xi, xi_dot = sx(t), sv(t), sv.derivative()(t)
    wrench = None
    if traj.wrench is not None:
        wrench = np.stack([np.interp(t, traj.t, traj.wrench[:, j]) for j in range(3)], -1)
    return np.asarray(x), np.asarray(xi), np.asarray(xi_dot), wrench


def task_space_inertia(mech: Mechanism, x: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Lam (N, 3, 3) with b(x, xi, a) = Lam a + b(x, xi, 0): the slope of the screw ID.

    Evaluated in blocks of :data:`PLAN_BLOCK` samples (four ID calls per block).
    """
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    xi = np.asarray(xi, dtype=float).reshape(-1, 3)
    N = x.shape[0]
    out = np.empty((N, 3, 3))
    for j0 in range(0, N, PLAN_BLOCK):
        sl = slice(j0, min(j0 + PLAN_BLOCK, N))
        B = sl.stop - sl.start
        xs, vs = np.tile(x[sl], (4, 1)), np.tile(xi[sl], (4, 1))
        acc = np.zeros((4 * B, 3))
        for j in range(3):
            acc[(j + 1) * B : (j + 2) * B, j] = 1.0
        b = inverse_dynamics(mech, xs, vs, acc, continuous=False, with_cond=False).b
        b = b.reshape(4, B, 3)
        out[sl] = np.stack([b[j + 1] - b[0] for j in range(3)], axis=-1)
    return out


def step_mean_twist(x: np.ndarray, xi0: np.ndarray, h: float) -> np.ndarray:
    """(x[k] - x[k-1]) / h with the angle difference wrapped, and ``xi0`` at k = 0."""
    d = np.diff(x, axis=0)
    d[:, 2] = np.angle(np.exp(1j * d[:, 2]))
    return np.vstack((np.asarray(xi0, dtype=float).reshape(1, 3), d / h))


def planned_steps(
    traj: Trajectory, time_step: float, *, t_end=None, max_steps: int = DEFAULT_MAX_STEPS
) -> int:
    """The steps of h = ``time_step`` from the trajectory's start to ``t_end`` (its end when
    None): :func:`step_count`, after checking that ``t_end`` is within the trajectory.

    Raises:
        SimulationError: ``t_end`` after the trajectory's end, or a bad time step.
    """
    t0, t1 = float(traj.t[0]), float(traj.t[-1])
    if t_end is not None:
        if float(t_end) > t1:  # simulating on would need a motion the trajectory does not give
            raise SimulationError(
                f"t_end {float(t_end):g}: after the end of the trajectory (t = {t1:.6g} s); "
                "the run cannot go on past it",
                param="t_end",
            )
        t1 = float(t_end)
    return step_count(t1 - t0, float(time_step), max_steps=max_steps)


def make_plan(
    mech: Mechanism,
    traj: Trajectory,
    *,
    time_step: float = DEFAULT_TIME_STEP,
    allocation: AllocationSettings | None = None,
    t_end: float | None = None,
    cond_limit: float = DEFAULT_COND_LIMIT,
    with_inertia: bool = True,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> Plan:
    """Sample the trajectory at ``t0 + k h`` and compute the planned torques there, batched.

    Args:
        t_end: stop earlier than the trajectory's end (trajectory time, s).
        with_inertia: also compute the task-space inertia ``Lam`` (for ``feedforward-pd``).
        max_steps: refuse a plan of more steps (see :func:`step_count`).

    Raises:
        SimulationError: a bad time step, one that does not divide the duration, or too many
            steps (checked before anything is computed).
        UnreachablePoseError, SingularityError: a planned pose (named by time) cannot be
            reached or is singular; nothing is simulated.
        AllocationError: bad allocation settings.
        InfeasiblePlanError: the allocation is infeasible somewhere along the plan, or (with
            drives) its motor torques exceed a ``motor_torque_limit``.
    """
    allocation = allocation or AllocationSettings()
    t0 = float(traj.t[0])
    h = float(time_step)
    K = planned_steps(traj, h, t_end=t_end, max_steps=max_steps)
    t = t0 + h * np.arange(K + 1)
    x, xi, xi_dot, wrench = sample_trajectory(traj, t)
    N, n = K + 1, mech.n
    J = np.empty((N, n, 3))
    b = np.empty((N, 3))
    theta1, theta2 = np.empty((N, n)), np.empty((N, n))
    theta_dot, omega2, theta_ddot = np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    for j0 in range(0, N, PLAN_BLOCK):
        sl = slice(j0, min(j0 + PLAN_BLOCK, N))
        w = None if wrench is None else wrench[sl]
        dyn = inverse_dynamics(mech, x[sl], xi[sl], xi_dot[sl], w, t=t[sl], continuous=False)
        check_conditioning(dyn.cond, t=t[sl], limit=cond_limit)
        J[sl], b[sl] = dyn.J, dyn.b
        theta1[sl], theta2[sl] = dyn.poses.theta1, dyn.poses.theta2
        theta_dot[sl], omega2[sl], theta_ddot[sl] = dyn.theta_dot, dyn.omega2, dyn.theta_ddot
    reference = _allocation.reference_chains(J) if n > 4 else (0, 1, 2)
    tau, mu = allocate_plan(
        mech, J, b, theta_dot, allocation, t=t, theta_ddot=theta_ddot, reference=reference
    )
    return Plan(
        h=h,
        t=t,
        x=x,
        xi=xi,
        xi_dot=xi_dot,
        xi_step=step_mean_twist(x, xi[0], h),
        wrench=wrench,
        tau=tau,
        mu=mu,
        J=J,
        Lam=task_space_inertia(mech, x, xi) if with_inertia else None,
        theta1=np.unwrap(theta1, axis=0),
        theta2=np.unwrap(theta2, axis=0),
        theta_dot=theta_dot,
        omega2=omega2,
        allocation=allocation.describe(),
        name=traj.name,
        theta_ddot=theta_ddot,
        reference=reference,
    )
