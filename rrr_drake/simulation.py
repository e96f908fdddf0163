"""Forward simulation in Drake: the closed-chain mechanism driven by the allocated torques.

The Diagram (built in one straight line by :func:`build_simulation`)::

    TrajectorySource (plan)  --plan-->  PlatformController  --actuation-->  MultibodyPlant
          ^ x_ref, xi_ref, tau_ff, Lambda        ^                            (discrete, SAP,
          | at the controller's sample times     +------ plant state ------   ball-constraint
                                                                              loops)
    PlatformWrenchSource (planned external wrench + disturbance pulse) --> applied spatial force

plus a Simulator whose monitor logs every step from Drake's own frame poses and stops the
run (keeping the log) when the mechanism reaches a singular or torn configuration.

Plan sampling and the order it implies. The plant is discrete with step ``h`` and evaluates its
actuation input once per step, at the step's start ``t_k = k h``; the controller is
direct-feedthrough, so it runs exactly there. The plan (pose, twist, allocated torques, task
inertia) is therefore precomputed, batched, at the sample times ``t_k`` themselves and fed
through a first-order-hold ``TrajectorySource`` whose breaks are those times (at a break the
hold returns the sample exactly; the interpolation only absorbs round-off in the event times).
The torque then acts as a zero-order hold over each step, which differs from the continuous
torque by ``O(h)`` inside the step; SAP's time stepping is itself first order (velocities
implicit, positions advanced with the new velocities). Both make the open-loop
(``feedforward``) tracking error of first order in ``h``: halving ``h`` halves the error.
For a pure translation under a constant acceleration ``a`` this scheme gives exactly
``q_k - q(t_k) = a h t_k / 2``: 1.96 mm at the end of the paper's 10 g move at h = 1e-3 s.

Controllers:

* ``feedforward``: ``u = tau_plan(t_k)``, the allocated torques of the plan, open loop.
* ``computed-torque``: ``u = tau_plan(t_k) + (J(x)^T)^+ Lambda(x_ref) (Kp e + Kd de)`` with
  ``e = x_ref - x``: a task-space PD through the task-space inertia ``Lambda`` of the plan
  (``b`` is affine in the platform acceleration, ``Lambda`` is its slope), so ``Kp = w^2`` and
  ``Kd = 2 zeta w`` give the error dynamics a bandwidth ``w``. ``(J^T)^+ = J (J^T J)^-1``
  at the actual pose maps the corrective wrench onto ``range(J)``, which is orthogonal to the
  null direction ``B(x)``: the feedback adds no internal force, and the preload stays the
  allocation's.

.. math:: \\mu = B(x)^T u, \\quad J(x)^T B(x) = 0, \\ |B| = 1, \\ \\det[J\\ B] > 0
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from rrr_drake import allocation as _allocation
from rrr_drake.errors import AllocationError, SimulationError, TrajectoryError
from rrr_drake.kinematics import DEFAULT_COND_LIMIT, check_conditioning
from rrr_drake.mechanism import Mechanism
from rrr_drake.trajectory import Trajectory

#: Default time step of the discrete plant, s (the issue's default).
DEFAULT_TIME_STEP = 1.0e-4
CONTROLLERS = ("feedforward", "computed-torque")
#: Default bandwidth of the task-space PD, Hz, and its damping ratio. 40 Hz (w = 251 rad/s)
#: keeps w h <= 0.25 at the coarsest step of the studies (1e-3 s), well inside the stability
#: limit of a sampled PD (w h ~ 1); on the paper's 10 g move it leaves the platform a h / w
#: = 39 um behind the plan at h = 1e-4 s (the issue asks for 0.1 mm).
DEFAULT_BANDWIDTH_HZ = 40.0
DEFAULT_DAMPING_RATIO = 1.0
#: A loop gap above this (m) stops the run. SAP's gap is h^2 |a_rel| (see sim_studies): about
#: 1 um at h = 1e-4 s and 0.1 mm at 1e-3 s at the end of the 10 g move, so 1 mm means a loop
#: torn open or a step far too coarse for the motion.
LOOP_GAP_LIMIT = 1.0e-3
#: Round-off allowed when the duration is not an exact multiple of the step, in steps.
_STEP_ROUNDING = 1.0e-6


# --------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class AllocationSettings:
    """How the planned torques are allocated: the options of ``rrr-drake allocate``.

    They are passed to :func:`rrr_drake.allocation.allocate`, which validates them; ``None``
    means that function's default (``preload_min``: 0.2 N m for ``power``, none otherwise;
    ``tau_max``: the mechanism's torque limits). The backend defaults to the closed form, which
    the allocation tests hold equal to the MathematicalProgram to solver tolerance and which
    is batched (a plan has one sample per time step).
    """

    method: str = "min-norm"
    tau_min: float = 0.0
    tau_max: float | None = None
    preload_min: float | None = None
    preload_sign: str = "positive"
    weights: tuple[float, ...] | None = None
    hold_pattern: bool = False
    backend: str = "closed-form"

    def __post_init__(self) -> None:
        if not isinstance(self.method, str) or not self.method:
            raise AllocationError(f"allocation method: expected a name, got {self.method!r}")

    def describe(self) -> str:
        parts = [self.method]
        if self.preload_min is not None:
            parts.append(f"preload {self.preload_sign} {self.preload_min:g} N m")
        if self.weights is not None:
            parts.append(f"weights {','.join(f'{w:g}' for w in self.weights)}")
        if self.tau_min:
            parts.append(f"tau_min {self.tau_min:g} N m")
        if self.tau_max is not None:
            parts.append(f"tau_max {self.tau_max:g} N m")
        if self.hold_pattern:
            parts.append("held pattern")
        return ", ".join(parts)


class InfeasiblePlanError(AllocationError):
    """The allocation has no torques at some sample of the plan (an infeasible result)."""


@dataclass(frozen=True)
class Gains:
    """Task-space PD of the computed-torque controller: bandwidth (Hz) and damping ratio."""

    bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ
    damping_ratio: float = DEFAULT_DAMPING_RATIO

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bandwidth_hz) and self.bandwidth_hz > 0):
            raise SimulationError(f"gains: bandwidth must be > 0 Hz, got {self.bandwidth_hz!r}")
        if not (math.isfinite(self.damping_ratio) and self.damping_ratio >= 0):
            raise SimulationError(f"gains: damping ratio must be >= 0, got {self.damping_ratio!r}")

    @property
    def kp(self) -> float:
        """w^2, 1/s^2."""
        return (2 * math.pi * self.bandwidth_hz) ** 2

    @property
    def kd(self) -> float:
        """2 zeta w, 1/s."""
        return 2 * self.damping_ratio * 2 * math.pi * self.bandwidth_hz


@dataclass(frozen=True)
class Disturbance:
    """An external wrench pulse on the platform: ``wrench`` (f_x, f_y, m_z) at O', world frame,
    applied for ``start <= t < start + duration`` (trajectory time, s)."""

    start: float
    duration: float
    wrench: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and math.isfinite(self.duration) and self.duration > 0):
            raise SimulationError(
                f"disturbance: need a finite start and a duration > 0, got "
                f"start {self.start!r}, duration {self.duration!r}"
            )
        if len(self.wrench) != 3 or not all(math.isfinite(float(v)) for v in self.wrench):
            raise SimulationError(f"disturbance: wrench must be 3 finite numbers: {self.wrench!r}")

    def at(self, t: np.ndarray) -> np.ndarray:
        """The pulse at times ``t``, (N, 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        on = (t >= self.start) & (t < self.start + self.duration)
        return on[:, None] * np.asarray(self.wrench, dtype=float)


# --------------------------------------------------------------------------- allocation glue


def allocate_torques(
    mech: Mechanism,
    J: np.ndarray,
    b: np.ndarray,
    theta_dot: np.ndarray,
    settings: AllocationSettings,
    *,
    t: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Planned motor torques (N, n) and preload mu (N,) from :func:`rrr_drake.allocation.allocate`.

    Raises:
        AllocationError: bad settings (from the allocation).
        InfeasiblePlanError: no allocation at some sample (named by its time).
    """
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
    )
    bad = res.status != "ok"
    if np.any(bad):
        k = int(np.argmax(bad))
        where = f"sample {k}" if t is None else f"t = {t[k]:.6g} s"
        raise InfeasiblePlanError(
            f"allocation {settings.describe()} is infeasible at {where} "
            f"({int(bad.sum())} of {bad.size} plan samples; {res.binding[k]}): nothing simulated"
        )
    return np.asarray(res.tau, dtype=float), np.asarray(res.mu, dtype=float)


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class Plan:
    """The planned motion and torques at the controller's sample times ``t0 + k h``.

    Attributes:
        h: time step, s.
        t: sample times (trajectory time), (K+1,).
        x, xi, xi_dot: planned pose, twist, acceleration, (K+1, 3).
        wrench: planned external wrench on the platform at O' (world), (K+1, 3), or None.
        tau: planned (allocated) motor torques, (K+1, n).
        mu: planned preload B^T tau, (K+1,) (0 for n = 3: no internal force exists).
        J: screw Jacobian of the plan, (K+1, n, 3).
        Lam: task-space inertia, b = Lam xi_dot + (velocity and gravity terms), (K+1, 3, 3).
        theta1, theta2, theta_dot, omega2: link angles and rates of the plan, (K+1, n).
        allocation: a label of the allocation used.
    """

    h: float
    t: np.ndarray
    x: np.ndarray
    xi: np.ndarray
    xi_dot: np.ndarray
    wrench: np.ndarray | None
    tau: np.ndarray
    mu: np.ndarray
    J: np.ndarray
    Lam: np.ndarray
    theta1: np.ndarray
    theta2: np.ndarray
    theta_dot: np.ndarray
    omega2: np.ndarray
    allocation: str
    name: str = "plan"

    @property
    def steps(self) -> int:
        return int(self.t.shape[0] - 1)

    @property
    def duration(self) -> float:
        return float(self.steps * self.h)


def _sample_trajectory(traj: Trajectory, t: np.ndarray):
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
    """Lam (N, 3, 3) with b(x, xi, a) = Lam a + b(x, xi, 0): the slope of the screw ID."""
    from rrr_drake.screw import inverse_dynamics

    N = x.shape[0]
    xs = np.tile(x, (4, 1))
    vs = np.tile(xi, (4, 1))
    acc = np.zeros((4 * N, 3))
    for j in range(3):
        acc[(j + 1) * N : (j + 2) * N, j] = 1.0
    b = inverse_dynamics(mech, xs, vs, acc, continuous=False, with_cond=False).b.reshape(4, N, 3)
    return np.stack([b[j + 1] - b[0] for j in range(3)], axis=-1)


def make_plan(
    mech: Mechanism,
    traj: Trajectory,
    *,
    time_step: float = DEFAULT_TIME_STEP,
    allocation: AllocationSettings | None = None,
    t_end: float | None = None,
    cond_limit: float = DEFAULT_COND_LIMIT,
) -> Plan:
    """Sample the trajectory at ``t0 + k h`` and compute the planned torques there, batched.

    Args:
        t_end: stop earlier than the trajectory's end (trajectory time, s).

    Raises:
        SimulationError: a bad time step or fewer than one step to simulate.
        UnreachablePoseError, SingularityError: a planned pose (named by time) cannot be
            reached or is singular; nothing is simulated.
        AllocationError: bad allocation settings.
        InfeasiblePlanError: the allocation is infeasible somewhere along the plan.
    """
    from rrr_drake.screw import inverse_dynamics

    allocation = allocation or AllocationSettings()
    h = float(time_step)
    if not (math.isfinite(h) and h > 0):
        raise SimulationError(f"--time-step: must be a positive number of seconds, got {h!r}")
    t0, t1 = float(traj.t[0]), float(traj.t[-1])
    if t_end is not None:
        t1 = min(t1, float(t_end))
    K = int(math.floor((t1 - t0) / h + _STEP_ROUNDING))
    if K < 1:
        raise SimulationError(
            f"{traj.name}: duration {t1 - t0:.6g} s is shorter than one time step h = {h:g} s"
        )
    t = t0 + h * np.arange(K + 1)
    x, xi, xi_dot, wrench = _sample_trajectory(traj, t)
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, t=t)
    check_conditioning(dyn.cond, t=t, limit=cond_limit)
    tau, mu = allocate_torques(mech, dyn.J, dyn.b, dyn.theta_dot, allocation, t=t)
    return Plan(
        h=h,
        t=t,
        x=x,
        xi=xi,
        xi_dot=xi_dot,
        wrench=wrench,
        tau=tau,
        mu=mu,
        J=dyn.J,
        Lam=task_space_inertia(mech, x, xi),
        theta1=dyn.poses.theta1,
        theta2=dyn.poses.theta2,
        theta_dot=dyn.theta_dot,
        omega2=dyn.omega2,
        allocation=allocation.describe(),
        name=traj.name,
    )


# --------------------------------------------------------------------------- Drake pieces


@dataclass(frozen=True)
class StateMap:
    """Where the model's coordinates sit in the plant's q and v (found by joint name)."""

    nq: int
    nv: int
    planar_q: int
    planar_v: int
    q1: np.ndarray  # joint{i}1 positions (theta_i1), (n,)
    q2: np.ndarray  # joint{i}2 positions (theta_i2 - theta_i1), (n,)
    v1: np.ndarray
    v2: np.ndarray

    @staticmethod
    def of(plant, n: int) -> StateMap:
        from rrr_drake.drake_model import ModelNames

        names = ModelNames(n)
        pj = plant.GetJointByName(names.planar_joint)
        j1 = [plant.GetJointByName(names.joint(i, 1)) for i in range(1, n + 1)]
        j2 = [plant.GetJointByName(names.joint(i, 2)) for i in range(1, n + 1)]
        return StateMap(
            nq=plant.num_positions(),
            nv=plant.num_velocities(),
            planar_q=pj.position_start(),
            planar_v=pj.velocity_start(),
            q1=np.array([j.position_start() for j in j1]),
            q2=np.array([j.position_start() for j in j2]),
            v1=np.array([j.velocity_start() for j in j1]),
            v2=np.array([j.velocity_start() for j in j2]),
        )

    def initial_state(self, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of the plan's first sample: closed-form IK, loop-consistent rates."""
        q = np.zeros(self.nq)
        v = np.zeros(self.nv)
        q[self.planar_q : self.planar_q + 3] = plan.x[0]
        q[self.q1] = plan.theta1[0]
        q[self.q2] = np.angle(np.exp(1j * (plan.theta2[0] - plan.theta1[0])))
        v[self.planar_v : self.planar_v + 3] = plan.xi[0]
        v[self.v1] = plan.theta_dot[0]
        v[self.v2] = plan.omega2[0] - plan.theta_dot[0]
        return q, v


class ActualKinematics:
    """The screw Jacobian at the simulated configuration (Drake's state), memoised per state.

    Row i of J is the actuation wrench of chain i (unit force along B_i -> C_i, at the angle
    of link i2 that Drake simulates, referenced at O') over J_theta_i = zeta_ia o xi_i1
    = l_i1 (e_i1 x u_i2), as in Eq. 4-8. For 4 chains, B is the null direction of J^T in
    the convention of :func:`rrr_drake.allocation.null_direction` (signed cofactors of the last
    column of [J B], normalised: det([J B]) > 0; a test checks the two agree). Written for one
    sample, since it runs once per step.
    """

    def __init__(self, mech: Mechanism, smap: StateMap) -> None:
        self.smap = smap
        self._ax, self._ay = mech.attach[:, 0].copy(), mech.attach[:, 1].copy()
        self._bx, self._by = mech.base[:, 0].copy(), mech.base[:, 1].copy()
        self._rows = None
        if mech.n == 4:
            self._rows = np.array([[r for r in range(4) if r != j] for j in range(4)])
            self._signs = np.array([(-1.0) ** (j + 3) for j in range(4)])
        self._key: bytes | None = None
        self._val = None

    def __call__(self, q: np.ndarray):
        """(J (n, 3), J_theta (n,), B (n,) or None) at positions ``q``."""
        key = q.tobytes()
        if key == self._key:
            return self._val
        s = self.smap
        x, y, phi = q[s.planar_q], q[s.planar_q + 1], q[s.planar_q + 2]
        th2 = q[s.q1] + q[s.q2]
        ux, uy = np.cos(th2), np.sin(th2)
        c, sn = math.cos(phi), math.sin(phi)
        sx = c * self._ax - sn * self._ay
        sy = sn * self._ax + c * self._ay
        mz = sx * uy - sy * ux
        J_theta = uy * (x - self._bx) - ux * (y - self._by) + mz
        J = np.stack((ux, uy, mz), axis=1) / J_theta[:, None]
        B = None
        if self._rows is not None:
            C = np.linalg.det(J[self._rows]) * self._signs
            B = C / math.sqrt(C @ C)
        self._key, self._val = key, (J, J_theta, B)
        return self._val


def _controller_system(kin: ActualKinematics, n: int, mode: str, gains: Gains):
    """The controller LeafSystem (defined lazily so that importing this module is cheap)."""
    from pydrake.systems.framework import LeafSystem

    smap = kin.smap
    nx = smap.nq + smap.nv
    ip, iv = smap.planar_q, smap.nq + smap.planar_v
    kp, kd = gains.kp, gains.kd

    class PlatformController(LeafSystem):
        """u = tau_plan (+ (J^T)^+ Lam (Kp e + Kd de) for computed-torque)."""

        def __init__(self) -> None:
            super().__init__()
            self.set_name(f"{mode}_controller")
            self.state_port = self.DeclareVectorInputPort("plant_state", nx)
            self.plan_port = self.DeclareVectorInputPort("plan", 6 + n + 9)
            self.DeclareVectorOutputPort("actuation", n, self._calc)

        def _calc(self, context, output) -> None:
            p = self.plan_port.Eval(context)
            tau = p[6 : 6 + n]
            if mode == "computed-torque":
                s = self.state_port.Eval(context)
                J = kin(s[: smap.nq])[0]
                e = p[0:3] - s[ip : ip + 3]
                de = p[3:6] - s[iv : iv + 3]
                w = p[6 + n :].reshape(3, 3) @ (kp * e + kd * de)
                tau = tau + J @ np.linalg.solve(J.T @ J, w)
            output.SetFromVector(tau)

    return PlatformController()


def _wrench_system(plant, plan: Plan, disturbance: Disturbance | None):
    """Applied spatial force on the platform: the planned wrench plus the disturbance."""
    from pydrake.common.value import AbstractValue
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce
    from pydrake.systems.framework import LeafSystem

    from rrr_drake.drake_model import ModelNames

    body = plant.GetBodyByName(ModelNames(1).platform).index()
    h, t0 = plan.h, float(plan.t[0])
    planned = plan.wrench

    class PlatformWrenchSource(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            self.set_name("platform_wrench")
            self.DeclareAbstractOutputPort(
                "spatial_forces",
                lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                self._calc,
            )

        def _calc(self, context, output) -> None:
            s = context.get_time()
            w = np.zeros(3)
            if planned is not None:
                w += planned[min(int(round(s / h)), planned.shape[0] - 1)]
            if disturbance is not None:
                w += disturbance.at(t0 + s)[0]
            f = ExternallyAppliedSpatialForce()
            f.body_index = body
            f.p_BoBq_B = np.zeros(3)
            f.F_Bq_W = SpatialForce(tau=[0.0, 0.0, w[2]], f=[w[0], w[1], 0.0])
            output.set_value([f])

    return PlatformWrenchSource()


# --------------------------------------------------------------------------- the run log


@dataclass(frozen=True)
class SimulationResult:
    """What a run logged, one row per step (row k at trajectory time t[k]).

    Attributes:
        t: times, (K,).
        x_ref, x: planned and simulated platform pose, (K, 3).
        q: Drake's generalized positions, (K, nq) (for replays).
        tau: applied motor torques over the step that starts at t[k], (K, n).
        loop_gap: largest loop-closure gap |p(link i2 tip) - p(C_i)| from Drake's frame poses,
            (K,), m.
        mu: preload present, B(x)^T u at the simulated pose, (K,) (0 for n = 3).
        mu_plan: the plan's preload at t[k], (K,).
        mu_reaction: the preload from the motor torques rebuilt from Drake's joint reaction
            forces and accelerations (the constraint forces SAP solved), (K,); NaN when the
            cross-check was off.
        passive_torque: largest |moment about z| Drake reports at a passive joint, (K,), N m.
        energy: energy supplied by the motors up to t[k], sum of u . dtheta, (K,), J.
        kinetic: kinetic energy of the plant, (K,), J.
        cond: cond(J) at the simulated pose, (K,).
        controller, time_step, allocation: settings.
        wall_time: wall-clock time of the stepping only (Simulator.AdvanceTo), s.
        stopped: None, or the one-line reason the run stopped early (the log ends before it).
    """

    t: np.ndarray
    x_ref: np.ndarray
    x: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    loop_gap: np.ndarray
    mu: np.ndarray
    mu_plan: np.ndarray
    mu_reaction: np.ndarray
    passive_torque: np.ndarray
    energy: np.ndarray
    kinetic: np.ndarray
    cond: np.ndarray
    controller: str
    time_step: float
    allocation: str
    wall_time: float
    stopped: str | None = None
    mechanism: str = ""
    trajectory: str = ""
    planned_duration: float = field(default=float("nan"))

    @property
    def rows(self) -> int:
        return int(self.t.shape[0])

    @property
    def completed(self) -> bool:
        return self.stopped is None

    @property
    def position_error(self) -> np.ndarray:
        """|p - p_ref| of O', (K,), m."""
        return np.hypot(*(self.x[:, :2] - self.x_ref[:, :2]).T)

    @property
    def orientation_error(self) -> np.ndarray:
        """|phi - phi_ref|, (K,), rad."""
        return np.abs(self.x[:, 2] - self.x_ref[:, 2])

    @property
    def max_position_error(self) -> float:
        return float(self.position_error.max())

    @property
    def rms_position_error(self) -> float:
        return float(np.sqrt(np.mean(self.position_error**2)))

    @property
    def max_orientation_error(self) -> float:
        return float(self.orientation_error.max())

    @property
    def max_loop_gap(self) -> float:
        return float(self.loop_gap.max())

    @property
    def simulated_time(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.rows > 1 else 0.0

    @property
    def realtime_factor(self) -> float:
        """Simulated time / wall time of the stepping (> 1: faster than real time)."""
        return self.simulated_time / self.wall_time if self.wall_time > 0 else float("inf")

    @property
    def max_mu_reaction_mismatch(self) -> float:
        """max |mu - mu_reaction| (NaN when not cross-checked)."""
        d = np.abs(self.mu - self.mu_reaction)
        return float(np.nanmax(d)) if np.any(np.isfinite(d)) else float("nan")


class RunMonitor:
    """The Simulator monitor: logs one row per step and stops the run on a bad state.

    Every row is computed from Drake's context: frame positions for the loop gaps, the
    controller's actuation output for the torques, the reaction-forces and acceleration
    ports for the cross-check of the preload. A singular configuration (cond(J) above the
    limit, or a chain whose links pass through alignment into the other working mode) or a torn
    loop ends the run with ``EventStatus.ReachedTermination``; the log keeps every complete
    row before it.
    """

    def __init__(self, sim: SimulationSetup, *, cond_limit: float, progress) -> None:
        from pydrake.systems.framework import EventStatus

        from rrr_drake.drake_model import ModelNames

        self._succeeded = EventStatus.Succeeded
        self._terminate = EventStatus.ReachedTermination
        self.sim = sim
        mech, plan, plant = sim.mech, sim.plan, sim.plant
        K = plan.steps + 1
        self.n = mech.n
        self.cond_limit = cond_limit
        self.progress = progress
        self.count = 0
        self.stopped: str | None = None
        self.q = np.full((K, sim.smap.nq), np.nan)
        self.x = np.full((K, 3), np.nan)
        self.tau = np.full((K, mech.n), np.nan)
        self.gap = np.full(K, np.nan)
        self.mu = np.full(K, np.nan) if mech.n == 4 else np.zeros(K)
        self.mu_reaction = np.full(K, np.nan)
        self.passive = np.full(K, np.nan)
        self.energy = np.full(K, np.nan)
        self.kinetic = np.full(K, np.nan)
        self.cond = np.full(K, np.nan)
        self._theta_prev = None
        self._u_prev = None
        self._work = 0.0
        self._sign0 = None
        names = ModelNames(mech.n)
        self._world = plant.world_frame()
        self._tip_frames = [
            plant.GetBodyByName(names.link(i, 2)).body_frame() for i in range(1, mech.n + 1)
        ]
        self._tip_points = [np.array([mech.l2[i], 0.0, 0.0]) for i in range(mech.n)]
        self._platform_frame = plant.GetBodyByName(names.platform).body_frame()
        self._C_P = np.concatenate((mech.attach, np.zeros((mech.n, 1))), axis=1).T.copy()
        joints2 = [plant.GetJointByName(names.joint(i, 2)) for i in range(1, mech.n + 1)]
        for j in joints2:  # the reaction is expressed in the joint's child frame: link i2's
            X = j.frame_on_child().GetFixedPoseInBodyFrame()
            if not np.allclose(X.GetAsMatrix4(), np.eye(4)):
                raise SimulationError(f"{j.name()}: child frame is not link i2's body frame")
        self._j2 = [int(j.index()) for j in joints2]
        self._I_O1 = mech.I1 + mech.m1 * mech.c1**2
        self._l1 = mech.l1
        self._grav = mech.m1 * mech.c1 * np.array(mech.gravity)[:, None]  # (2, n)

    def __call__(self, root_context):
        sim = self.sim
        k = self.count
        if k >= self.x.shape[0]:
            return self._succeeded()
        plant = sim.plant
        pc = plant.GetMyContextFromRoot(root_context)
        q = plant.GetPositions(pc)
        s = sim.smap
        J, J_theta, B = sim.kinematics(q)
        sign = J_theta > 0
        if self._sign0 is None:
            self._sign0 = sign
        sv = np.linalg.svd(J, compute_uv=False) if np.all(np.isfinite(J)) else None
        cond = float(sv[0] / sv[-1]) if sv is not None and sv[-1] > 0 else math.inf
        p_WC = plant.CalcPointsPositions(pc, self._platform_frame, self._C_P, self._world)
        gap = 0.0
        for i, frame in enumerate(self._tip_frames):
            d = plant.CalcPointsPositions(pc, frame, self._tip_points[i], self._world)[:, 0]
            gap = max(
                gap,
                math.sqrt(
                    (d[0] - p_WC[0, i]) ** 2 + (d[1] - p_WC[1, i]) ** 2 + (d[2] - p_WC[2, i]) ** 2
                ),
            )
        why = None
        if np.any(sign != self._sign0):
            i = int(np.argmax(sign != self._sign0)) + 1
            why = (
                f"chain {i}'s links passed through alignment (a singularity at the edge of its "
                "reach) into the other working mode"
            )
        elif not cond <= self.cond_limit:
            why = f"singular pose: cond(J) = {cond:.3g} > limit {self.cond_limit:.3g}"
        elif not gap <= LOOP_GAP_LIMIT:
            why = (
                f"a loop came apart: gap {gap:.3g} m > {LOOP_GAP_LIMIT:g} m (torn, or the time "
                "step is too coarse for this motion)"
            )
        if why is not None:
            x = q[s.planar_q : s.planar_q + 3]
            t = float(sim.plan.t[0] + root_context.get_time())
            self.stopped = (
                f"simulation stopped at t = {t:.6g} s ({sim.controller}): {why}; "
                f"platform at ({x[0]:.6g} m, {x[1]:.6g} m, {x[2]:.6g} rad)"
            )
            return self._terminate(sim.controller_system, self.stopped)
        ctrl = sim.controller_system
        u = ctrl.get_output_port().Eval(ctrl.GetMyContextFromRoot(root_context))
        theta = q[s.q1]
        if self._theta_prev is not None:
            self._work += float(self._u_prev @ (theta - self._theta_prev))
        self._theta_prev, self._u_prev = theta, u
        self.q[k] = q
        self.x[k] = q[s.planar_q : s.planar_q + 3]
        self.tau[k] = u
        self.gap[k] = gap
        self.cond[k] = cond
        self.energy[k] = self._work
        self.kinetic[k] = plant.CalcKineticEnergy(pc)
        if B is not None:
            self.mu[k] = float(B @ u)
            if sim.cross_check:
                self.mu_reaction[k], self.passive[k] = self._reaction_preload(pc, q, B)
        self.count = k + 1
        if self.progress is not None:
            self.progress.update()
        return self._succeeded()

    def _reaction_preload(self, pc, q, B):
        """mu rebuilt from Drake's joint reactions: the torque each motor must give link i1.

        Link i1 turns about the fixed O_i; at B_i it feels minus the reaction F on link i2 at
        joint i2, which carries the loop's constraint force; so
        tau_i = I_O1 alpha_i1 + l1 e_i1 x F - m1 c1 e_i1 x g, with alpha from Drake's
        acceleration port, and ``mu_reaction = B^T tau``. Also returns the largest moment
        about z at a passive joint (zero for a frictionless revolute: a consistency check).
        """
        plant = self.sim.plant
        s = self.sim.smap
        F = plant.get_reaction_forces_output_port().Eval(pc)
        vdot = plant.get_generalized_acceleration_output_port().Eval(pc)
        f = np.array([F[j].translational() for j in self._j2])  # in link i2's frame
        m = max(abs(float(F[j].rotational()[2])) for j in self._j2)
        th1, th2 = q[s.q1], q[s.q1] + q[s.q2]
        c2, s2 = np.cos(th2), np.sin(th2)
        fx = c2 * f[:, 0] - s2 * f[:, 1]
        fy = s2 * f[:, 0] + c2 * f[:, 1]
        c1, s1 = np.cos(th1), np.sin(th1)
        tau = (
            self._I_O1 * vdot[s.v1]
            + self._l1 * (c1 * fy - s1 * fx)
            - (c1 * self._grav[1] - s1 * self._grav[0])
        )
        return float(B @ tau), m

    def result(self, wall_time: float) -> SimulationResult:
        sim = self.sim
        K = self.count
        plan = sim.plan
        return SimulationResult(
            t=plan.t[:K].copy(),
            x_ref=plan.x[:K].copy(),
            x=self.x[:K].copy(),
            q=self.q[:K].copy(),
            tau=self.tau[:K].copy(),
            loop_gap=self.gap[:K].copy(),
            mu=self.mu[:K].copy(),
            mu_plan=plan.mu[:K].copy(),
            mu_reaction=self.mu_reaction[:K].copy(),
            passive_torque=self.passive[:K].copy(),
            energy=self.energy[:K].copy(),
            kinetic=self.kinetic[:K].copy(),
            cond=self.cond[:K].copy(),
            controller=sim.controller,
            time_step=plan.h,
            allocation=plan.allocation,
            wall_time=wall_time,
            stopped=self.stopped,
            mechanism=sim.mech.name,
            trajectory=plan.name,
            planned_duration=plan.duration,
        )


# --------------------------------------------------------------------------- build and run


@dataclass
class SimulationSetup:
    """A built simulation: the Diagram, its Simulator and handles into it."""

    mech: Mechanism
    plan: Plan
    controller: str
    diagram: object
    simulator: object
    plant: object
    controller_system: object
    smap: StateMap
    kinematics: ActualKinematics
    cross_check: bool
    monitor: RunMonitor | None = None


def build_simulation(
    mech: Mechanism,
    plan: Plan,
    *,
    controller: str = "feedforward",
    gains: Gains | None = None,
    disturbance: Disturbance | None = None,
    cross_check: bool = True,
    cond_limit: float = DEFAULT_COND_LIMIT,
    progress=None,
) -> SimulationSetup:
    """Build the Diagram and its Simulator, initialised at the plan's first sample.

    Args:
        controller: ``feedforward`` or ``computed-torque``.
        cross_check: also rebuild the preload from Drake's reaction forces every step (the
            plant then computes its output ports from the current state and input,
            ``use_sampled_output_ports=False``).
        progress: a :class:`rrr_drake.progress.Progress` to advance once per step, or None.
    """
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from rrr_drake.drake_model import add_mechanism_to_plant

    if controller not in CONTROLLERS:
        raise SimulationError(
            f"unknown controller {controller!r} (controllers: {', '.join(CONTROLLERS)})"
        )
    gains = gains or Gains()
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(
        time_step=plan.h,
        discrete_contact_approximation="sap",
        use_sampled_output_ports=not cross_check,
    )
    plant, _scene_graph = AddMultibodyPlant(config, builder)
    add_mechanism_to_plant(plant, mech)
    plant.Finalize()
    smap = StateMap.of(plant, mech.n)
    kin = ActualKinematics(mech, smap)

    s = plan.t - plan.t[0]  # simulation time starts at 0
    samples = np.hstack((plan.x, plan.xi, plan.tau, plan.Lam.reshape(-1, 9))).T
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(s, samples)))
    source.set_name("plan")
    ctrl = builder.AddSystem(_controller_system(kin, mech.n, controller, gains))
    builder.Connect(source.get_output_port(), ctrl.plan_port)
    builder.Connect(plant.get_state_output_port(), ctrl.state_port)
    builder.Connect(ctrl.get_output_port(), plant.get_actuation_input_port())
    if plan.wrench is not None or disturbance is not None:
        wrench = builder.AddSystem(_wrench_system(plant, plan, disturbance))
        builder.Connect(wrench.get_output_port(), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    diagram.set_name(f"{mech.name}_{controller}")

    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(root)
    q0, v0 = smap.initial_state(plan)
    plant.SetPositions(pc, q0)
    plant.SetVelocities(pc, v0)
    setup = SimulationSetup(
        mech=mech,
        plan=plan,
        controller=controller,
        diagram=diagram,
        simulator=simulator,
        plant=plant,
        controller_system=ctrl,
        smap=smap,
        kinematics=kin,
        cross_check=cross_check,
    )
    setup.monitor = RunMonitor(setup, cond_limit=cond_limit, progress=progress)
    simulator.set_monitor(setup.monitor)
    return setup


def run(setup: SimulationSetup) -> SimulationResult:
    """Initialise and step to the end of the plan (or until the monitor stops the run)."""
    sim = setup.simulator
    monitor = setup.monitor
    t_wall = time.perf_counter()
    try:
        sim.Initialize()
        if monitor.stopped is None:
            sim.AdvanceTo(setup.plan.duration)
    except (RuntimeError, np.linalg.LinAlgError) as exc:
        if monitor.stopped is None:
            t = float(setup.plan.t[0] + sim.get_context().get_time())
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            monitor.stopped = (
                f"simulation stopped at t = {t:.6g} s ({setup.controller}): the step failed: "
                f"{first}"
            )
    wall = time.perf_counter() - t_wall
    return monitor.result(wall)


def simulate(
    mech: Mechanism,
    traj: Trajectory,
    *,
    controller: str = "feedforward",
    time_step: float = DEFAULT_TIME_STEP,
    allocation: AllocationSettings | None = None,
    gains: Gains | None = None,
    disturbance: Disturbance | None = None,
    t_end: float | None = None,
    cross_check: bool = True,
    cond_limit: float = DEFAULT_COND_LIMIT,
    progress=None,
) -> SimulationResult:
    """Plan, build and run one simulation (see the module docstring).

    A run the monitor stops returns normally with ``result.stopped`` set and the rows logged
    up to then; a bad plan raises before anything is simulated.
    """
    plan = make_plan(
        mech, traj, time_step=time_step, allocation=allocation, t_end=t_end, cond_limit=cond_limit
    )
    setup = build_simulation(
        mech,
        plan,
        controller=controller,
        gains=gains,
        disturbance=disturbance,
        cross_check=cross_check,
        cond_limit=cond_limit,
        progress=progress,
    )
    return run(setup)


def realtime_factor(
    mech: Mechanism,
    *,
    time_step: float,
    duration: float,
    controller: str = "computed-torque",
    trajectory: str = "circle",
    cross_check: bool = True,
) -> float:
    """Real-time factor of a run of ``duration`` s of a trajectory preset (for the bench).

    Only the stepping is timed (the plan and the build are not); every per-step measurement
    of :class:`RunMonitor` is included, as in ``rrr-drake simulate``.
    """
    from rrr_drake.trajectory import preset

    res = simulate(
        mech,
        preset(trajectory),
        controller=controller,
        time_step=time_step,
        t_end=float(preset(trajectory).t[0]) + duration,
        cross_check=cross_check,
    )
    if res.stopped:
        raise SimulationError(res.stopped)
    return res.realtime_factor


# --------------------------------------------------------------------------- Meshcat replay

#: Playback of the HTML animation: at least this long (s), at this frame rate; a run shorter
#: than that plays slowed down (the paper's 0.04 s move plays 100 times slower).
HTML_MIN_PLAYBACK = 4.0
HTML_FPS = 30.0
#: Line colours of the planned and simulated platform paths (RGBA).
_PLAN_RGBA = (0.95, 0.45, 0.05, 1.0)
_SIM_RGBA = (0.1, 0.35, 0.9, 1.0)


def export_html(mech: Mechanism, result: SimulationResult) -> tuple[str, float]:
    """A Meshcat recording of the run as one self-contained HTML page, and its slow-down.

    The logged states are replayed through a MeshcatVisualizer (Meshcat listens on localhost
    only) into an animation whose clock is ``slowdown * t``, with the planned path of O' drawn
    in orange and the simulated path in blue, and exported with ``Meshcat.StaticHtml()``. The
    replay runs after the simulation, so drawing never slows the timed stepping.
    """
    from pydrake.geometry import (
        Meshcat,
        MeshcatParams,
        MeshcatVisualizer,
        MeshcatVisualizerParams,
        Rgba,
    )
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from rrr_drake.drake_model import add_mechanism_to_plant

    if result.rows < 1:
        raise SimulationError("export_html: the run logged no rows")
    duration = max(result.simulated_time, 1e-12)
    slowdown = max(1.0, HTML_MIN_PLAYBACK / duration)
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    try:
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(
            MultibodyPlantConfig(time_step=result.time_step), builder
        )
        add_mechanism_to_plant(plant, mech)
        plant.Finalize()
        vis = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1.0 / HTML_FPS)
        )
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        pc = plant.GetMyMutableContextFromRoot(context)
        vc = vis.GetMyContextFromRoot(context)
        # Look down on the mechanism from the front, close enough that it fills the view.
        reach = float(np.max(np.linalg.norm(mech.base, axis=1)) + np.max(mech.l1))
        meshcat.SetCameraPose(
            camera_in_world=[0.0, -1.1 * reach, 1.6 * reach], target_in_world=[0.0, 0.0, 0.0]
        )
        z = 0.01  # draw the paths just above the platform
        for name, x, rgba, width in (
            ("plan", result.x_ref, _PLAN_RGBA, 3.0),
            ("simulated", result.x, _SIM_RGBA, 2.0),
        ):
            pts = np.vstack((x[:, 0], x[:, 1], np.full(len(x), z)))
            meshcat.SetLine(f"/paths/{name}", pts, width, Rgba(*rgba))
        n_frames = max(2, int(math.ceil(duration * slowdown * HTML_FPS)) + 1)
        t_play = np.linspace(0.0, duration, n_frames)
        rows = np.searchsorted(result.t - result.t[0], t_play - 1e-12).clip(0, result.rows - 1)
        vis.StartRecording(set_transforms_while_recording=False)
        for k, tk in zip(rows, t_play):
            context.SetTime(tk * slowdown)
            plant.SetPositions(pc, result.q[k])
            vis.ForcedPublish(vc)
        vis.StopRecording()
        vis.PublishRecording()
        return meshcat.StaticHtml(), slowdown
    finally:
        del meshcat


def external_urls(html: str) -> list[str]:
    """http(s) URLs the page would load: script/link/img sources, ES imports and fetches.

    URLs inside the inlined JavaScript that are only documentation or VR-mode assets (never
    loaded by playback) are not sources and are not listed.
    """
    import re

    pats = (
        r"<script[^>]*\bsrc\s*=\s*[\"']?(https?://[^\"'\s>]+)",
        r"<link[^>]*\bhref\s*=\s*[\"']?(https?://[^\"'\s>]+)",
        r"<img[^>]*\bsrc\s*=\s*[\"']?(https?://[^\"'\s>]+)",
        r"\bimport\s*(?:\(|[^;]*?\bfrom\s*)[\"'](https?://[^\"']+)",
        r"\bfetch\(\s*[\"'](https?://[^\"']+)",
        r"url\(\s*[\"']?(https?://[^\"')]+)",
    )
    found: list[str] = []
    for p in pats:
        found += re.findall(p, html, flags=re.IGNORECASE)
    return sorted(set(found))
