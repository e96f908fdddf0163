"""The Diagram's LeafSystems: the plan as a source, the controllers, the platform wrench.

Every port is named; a controller reads the plan through the :class:`PlanSource` ports and the
measured state through ``plant_state``, and writes ``tau`` (the n output-side torques tau_i,
N m, at joints i1) and ``actuation`` (the n motor torques, N m). Without drives the two are the
same. With drives (:mod:`rrr_drake.description.drive`) the actuation is the motor-shaft torque of
the controller's model, ``u_m = tau / N + I_r N thetaddot + c tanh(N thetadot / omega_s) + d N
thetadot`` (:func:`rrr_drake.dynamics.drives.motor_torques`): the reflected inertia and the friction
included, the friction with the plant's smooth law and the model's parameters.

* ``feedforward``: ``u = tau_plan(t_k)`` (the plan source's ``tau_plan`` drives the plant).
* ``feedforward-pd`` (:class:`FeedforwardPDController`): ``u = tau_plan(t_k) + (J(x)^T)^+
  Lam(x_ref) (Kp e + Kd de)``, e = x_ref - x: the plan's inverse dynamics plus a task-space PD
  scaled by the planned task-space inertia. ``(J^T)^+ = J (J^T J)^-1`` at the simulated pose
  maps the corrective wrench onto range(J), orthogonal to B(x): the feedback adds no internal
  force.
* ``computed-torque`` (:class:`ComputedTorqueController`): the inverse dynamics at the measured
  state every step, ``u = (J(x)^T)^+ b(x, xi, a_cmd) + mu_plan B(x)`` with
  ``a_cmd = xi_dot_ref + Kd (xi_ref - xi) + Kp (x_ref - x)`` (orientation error wrapped).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from rrr_drake.dynamics.drives import gear_ratios, has_drives, motor_torques
from rrr_drake.dynamics.screw import SampleInverseDynamics
from rrr_drake.errors import SimulationError
from rrr_drake.simulation.plan import Plan
from rrr_drake.simulation.settings import Disturbance, Gains
from rrr_drake.simulation.state import ActualKinematics

#: A sample time must sit this close to k h (in steps) to be read as step k (Drake's clock is
#: t0 + k h to rounding).
STEP_TIME_TOL = 1.0e-6


def step_index(t: float, h: float, K: int) -> int:
    """The step k = round(t / h) of simulation time ``t``, asserted to be a sample time.

    Raises:
        SimulationError: t is not k h (to :data:`STEP_TIME_TOL` steps) for 0 <= k <= K.
    """
    r = t / h
    k = int(round(r))
    if abs(r - k) > STEP_TIME_TOL or not 0 <= k <= K:
        raise SimulationError(f"time {t!r} s is not a step time k h (h = {h:g} s, K = {K})")
    return k


def wrap_angle(a: float) -> float:
    """a wrapped into (-pi, pi]."""
    return math.remainder(a, 2 * math.pi)


class PlanSource(LeafSystem):
    """The plan's samples at step k = round(t / h), one named output port per quantity.

    Output ports: ``x_ref``, ``xi_ref``, ``xi_step_ref`` (mean twist over the step that ends
    at t_k), ``xi_dot_ref`` (3 each), ``tau_plan`` (n), ``tau_motor_plan`` (n: the plan's
    motor torques, ``tau_motor`` or tau_plan itself), ``mu_plan`` (1), ``wrench_plan`` (3,
    zeros without a planned wrench) and, when the plan has it, ``Lam_ref`` (9, row-major).
    """

    def __init__(self, plan: Plan, *, tau_motor: np.ndarray | None = None) -> None:
        super().__init__()
        self.set_name("plan")
        self.plan = plan
        p = plan
        wrench = p.wrench if p.wrench is not None else np.zeros_like(p.x)
        ports = {
            "x_ref": p.x,
            "xi_ref": p.xi,
            "xi_step_ref": p.xi_step,
            "xi_dot_ref": p.xi_dot,
            "tau_plan": p.tau,
            "tau_motor_plan": p.tau if tau_motor is None else np.asarray(tau_motor, float),
            "mu_plan": p.mu[:, None] if p.mu.ndim == 1 else p.mu,
            "wrench_plan": wrench,
        }
        if p.Lam is not None:
            ports["Lam_ref"] = p.Lam.reshape(-1, 9)
        for name, data in ports.items():
            self.DeclareVectorOutputPort(name, data.shape[1], self._reader(data))

    def _reader(self, data: np.ndarray):
        h, K = self.plan.h, self.plan.steps

        def calc(context, output) -> None:
            output.SetFromVector(data[step_index(context.get_time(), h, K)])

        return calc


class MotorRates:
    """The velocity the feedback damps: the platform's twist, or with drives the twist the
    motor encoders give, xi_m = (J^T J)^-1 J^T thetadot_m with thetadot_m,i = omega_r,i / N_i
    (the link rate on a direct chain), J at Drake's joint angles.

    A gear mesh is a spring between the motor that acts and the link that is measured. A PD
    on the link's position and rate through it is unstable unless Kd < c / J_eff (two-inertia
    model: the closed loop's s^3 coefficient c (J_r + J_l) must exceed J_r J_l Kd); for the
    presets c / J_eff = 113 1/s, i.e. below 9 Hz at zeta = 1. Damping the motor's rate
    (collocated) and correcting the link's position is stable up to Kp < k / (J_r + J_l)
    (Routh on the same model): about 64 Hz for the presets with link i1 alone.

    Args:
        motor_v: per chain, the plant's v index of the joint its actuator turns, or None
            (no drives: the platform's twist itself).
    """

    def __init__(self, mech, motor_v: np.ndarray | None) -> None:
        self.motor_v = None if motor_v is None else np.asarray(motor_v, dtype=int)
        self._N = gear_ratios(mech)

    def joint_rates(self, v: np.ndarray, theta_dot_link: np.ndarray) -> np.ndarray:
        """thetadot_m (n,): the encoders' output-side rates omega_r / N (the link's rate on a
        direct chain, or without drives ``theta_dot_link`` itself)."""
        if self.motor_v is None:
            return theta_dot_link
        return v[self.motor_v] / self._N

    def twist(self, v: np.ndarray, xi: np.ndarray, J: np.ndarray) -> np.ndarray:
        """The damped twist from the plant's velocities ``v``, the platform's ``xi`` and J."""
        if self.motor_v is None:
            return xi
        theta_dot = v[self.motor_v] / self._N
        return np.linalg.solve(J.T @ J, J.T @ theta_dot)


class SampleHold:
    """A controller's last output, held: ``tau`` and ``actuation`` are one evaluation (the
    plant reads one, the monitor the other, at the same context), and with ``hold_steps`` m > 1
    the command is computed at steps k = 0, m, 2m, ... from the state there and held over the
    m plant steps that follow (a servo loop slower than the plant's step, no delay).

    Args:
        h: the plant's step, s.
        hold_steps: m >= 1 (1: a new command every step).
    """

    def __init__(self, h: float, hold_steps: int = 1) -> None:
        self.h, self.m = float(h), int(hold_steps)
        self.key, self.value, self.block = None, None, None

    def get(self, context, state_port, calc):
        """The held value, or ``calc(context, state)`` with the state from ``state_port``
        (evaluated only when a new command is due)."""
        t = context.get_time()
        if self.m > 1:
            k = int(round(t / self.h))
            if k % self.m and self.block == k // self.m and self.value is not None:
                return self.value
        state = state_port.Eval(context)
        key = (t, state.tobytes())
        if key != self.key:
            self.key, self.value = key, calc(context, state)
            self.block = int(round(t / self.h)) // self.m
        return self.value


class _TorqueController(LeafSystem):
    """The plumbing both feedback controllers share: the ``plant_state`` input, and the
    ``tau`` (output side) and ``actuation`` (motor side) outputs of one ``_compute(context,
    state) -> (tau, actuation)``, evaluated once per state (and held over a control period)."""

    def __init__(self, name: str, n_state: int, hold: SampleHold | None) -> None:
        super().__init__()
        self.set_name(name)
        self._memo = hold or SampleHold(1.0)
        self._state_port = self.DeclareVectorInputPort("plant_state", n_state)

    def _declare_torque_outputs(self, n: int) -> None:
        self.DeclareVectorOutputPort("tau", n, self._calc_tau)
        self.DeclareVectorOutputPort("actuation", n, self._calc_actuation)

    def _compute(self, context, state) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _torques(self, context) -> tuple[np.ndarray, np.ndarray]:
        return self._memo.get(context, self._state_port, self._compute)

    def _calc_tau(self, context, output) -> None:
        output.SetFromVector(self._torques(context)[0])

    def _calc_actuation(self, context, output) -> None:
        output.SetFromVector(self._torques(context)[1])


class FeedforwardPDController(_TorqueController):
    """tau = tau_plan + (J(x)^T)^+ Lam_ref (Kp e + Kd de), J at Drake's joint angles.

    The actuation is the plan's motor torques plus the feedback through the gears,
    ``tau_motor_plan + (tau - tau_plan) / N`` (motor torques are affine in tau with slope
    1/N; the rotor and friction terms are the plan's). Lam_ref is that of the links and the
    platform: the rotors' reflected inertia makes the feedback softer than designed.

    Input ports: ``plant_state``, ``x_ref``, ``xi_ref``, ``tau_plan``, ``tau_motor_plan``,
    ``Lam_ref``. Output ports: ``tau``, ``actuation``.
    """

    def __init__(
        self,
        kinematics: ActualKinematics,
        gains: Gains,
        *,
        motor_v: np.ndarray | None = None,
        hold: SampleHold | None = None,
    ) -> None:
        s = kinematics.smap
        super().__init__("feedforward-pd_controller", s.nq + s.nv, hold)
        self._rates = MotorRates(kinematics.mech, motor_v)
        n = kinematics.mech.n
        self.kinematics, self.smap = kinematics, s
        self.kp, self.kd = gains.kp, gains.kd
        self._N = gear_ratios(kinematics.mech)
        self.DeclareVectorInputPort("x_ref", 3)
        self.DeclareVectorInputPort("xi_ref", 3)
        self.DeclareVectorInputPort("tau_plan", n)
        self.DeclareVectorInputPort("tau_motor_plan", n)
        self.DeclareVectorInputPort("Lam_ref", 9)
        self._declare_torque_outputs(n)

    def _compute(self, context, state) -> tuple[np.ndarray, np.ndarray]:
        s = self.smap
        q, v = state[: s.nq], state[s.nq :]
        e = self.GetInputPort("x_ref").Eval(context) - s.pose(q)
        e[2] = wrap_angle(e[2])
        J = self.kinematics(q)[0]
        de = self.GetInputPort("xi_ref").Eval(context) - self._rates.twist(v, s.twist(v), J)
        Lam = self.GetInputPort("Lam_ref").Eval(context).reshape(3, 3)
        w = Lam @ (self.kp * e + self.kd * de)
        fb = J @ np.linalg.solve(J.T @ J, w)
        tau = self.GetInputPort("tau_plan").Eval(context) + fb
        return tau, self.GetInputPort("tau_motor_plan").Eval(context) + fb / self._N


class ComputedTorqueController(_TorqueController):
    """Inverse dynamics at the measured state: u = (J(x)^T)^+ b(x, xi, a_cmd) + mu_plan B(x).

    b is :func:`rrr_drake.dynamics.screw.inverse_dynamics` at the measured platform pose and twist
    with the commanded acceleration (in its one-sample form,
    :class:`rrr_drake.dynamics.screw.SampleInverseDynamics`); J and B are those of the configuration
    Drake simulates (:class:`ActualKinematics`: the screw Jacobian at Drake's joint angles and
    its :func:`rrr_drake.allocation.null_direction`). The internal-force term keeps the plan's
    preload at the simulated pose: B(x)^T u = mu_plan exactly, whatever the tracking error,
    since range(J(x)) is orthogonal to B(x); the range part realises the commanded wrench.
    The planned external wrench is part of b (it is known); a disturbance is not.
    With drives the actuation is :func:`rrr_drake.dynamics.drives.motor_torques` of tau at the
    motors' measured rates (the friction is that of the rotor's speed, as the plant's) and the
    commanded accelerations thetaddot_i (those of a_cmd).

    Input ports: ``plant_state``, ``x_ref``, ``xi_ref`` (connected to the plan's
    ``xi_step_ref``: the plant's velocity state is the mean over the step just taken),
    ``xi_dot_ref``, ``mu_plan``, ``wrench_plan``. Output ports: ``tau``, ``actuation``,
    ``a_cmd`` (the commanded platform acceleration of the same evaluation, 3).
    """

    def __init__(
        self,
        kinematics: ActualKinematics,
        gains: Gains,
        *,
        wrench: bool,
        motor_v: np.ndarray | None = None,
        hold: SampleHold | None = None,
        model=None,
    ) -> None:
        mech, smap = model or kinematics.mech, kinematics.smap
        super().__init__("computed-torque_controller", smap.nq + smap.nv, hold)
        self._rates = MotorRates(kinematics.mech, motor_v)
        self.kinematics, self.mech, self.smap = kinematics, mech, smap
        self.kp, self.kd = gains.kp, gains.kd
        self.wrench = wrench
        self.drives = has_drives(mech)
        self._dynamics = SampleInverseDynamics(mech)
        for name in ("x_ref", "xi_ref", "xi_dot_ref"):
            self.DeclareVectorInputPort(name, 3)
        self.DeclareVectorInputPort("mu_plan", max(mech.n - 3, 1))
        self.DeclareVectorInputPort("wrench_plan", 3)
        self._declare_torque_outputs(mech.n)
        self.DeclareVectorOutputPort("a_cmd", 3, self._calc_a_cmd)

    def _calc_a_cmd(self, context, output) -> None:
        output.SetFromVector(self._torques(context)[2])

    def _compute(self, context, state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = self.smap
        q = state[: s.nq]
        x, xi = s.pose(q), s.twist(state[s.nq :])
        e = self.GetInputPort("x_ref").Eval(context) - x
        e[2] = wrap_angle(e[2])
        J, _, B = self.kinematics(q)
        de = self.GetInputPort("xi_ref").Eval(context) - self._rates.twist(state[s.nq :], xi, J)
        a_cmd = self.GetInputPort("xi_dot_ref").Eval(context) + self.kd * de + self.kp * e
        w = self.GetInputPort("wrench_plan").Eval(context) if self.wrench else None
        b, _, theta_ddot = self._dynamics(x, xi, a_cmd, w)
        tau = J @ np.linalg.solve(J.T @ J, b)
        if B is not None:
            mu = self.GetInputPort("mu_plan").Eval(context)
            tau += mu[0] * B if B.ndim == 1 else B @ mu
        if not self.drives:
            return tau, tau, a_cmd
        theta_dot = self._rates.joint_rates(state[s.nq :], state[s.nq :][s.v1])
        u = motor_torques(self.mech, tau[None], theta_dot[None], theta_ddot[None])[0]
        return tau, u, a_cmd


class PlatformWrenchSource(LeafSystem):
    """Applied spatial force on the platform: the planned wrench plus the disturbance.

    Input port: ``wrench_plan`` (3). Output ports: ``spatial_forces`` (for the plant's
    applied-spatial-force input) and ``wrench`` (f_x, f_y, m_z at O', world frame).
    """

    def __init__(self, platform_body_index, t0: float, disturbance: Disturbance | None) -> None:
        super().__init__()
        self.set_name("platform_wrench")
        self.body, self.t0, self.disturbance = platform_body_index, t0, disturbance
        self.DeclareVectorInputPort("wrench_plan", 3)
        self.DeclareVectorOutputPort("wrench", 3, self._calc_wrench)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_forces,
        )

    def _wrench(self, context) -> np.ndarray:
        w = np.array(self.GetInputPort("wrench_plan").Eval(context))
        if self.disturbance is not None:
            w += self.disturbance.at(self.t0 + context.get_time())[0]
        return w

    def _calc_wrench(self, context, output) -> None:
        output.SetFromVector(self._wrench(context))

    def _calc_forces(self, context, output) -> None:
        w = self._wrench(context)
        f = ExternallyAppliedSpatialForce()
        f.body_index = self.body
        f.p_BoBq_B = np.zeros(3)
        f.F_Bq_W = SpatialForce(tau=[0.0, 0.0, w[2]], f=[w[0], w[1], 0.0])
        output.set_value([f])
