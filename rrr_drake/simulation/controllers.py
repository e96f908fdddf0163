"""The Diagram's LeafSystems: the plan as a source, the controllers, the platform wrench.

Every port is named; a controller reads the plan through the :class:`PlanSource` ports and the
measured state through ``plant_state``, and writes ``actuation`` (the n motor torques, N m).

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

from rrr_drake.errors import SimulationError
from rrr_drake.screw import inverse_dynamics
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
    at t_k), ``xi_dot_ref`` (3 each), ``tau_plan`` (n), ``mu_plan`` (1), ``wrench_plan`` (3,
    zeros without a planned wrench) and, when the plan has it, ``Lam_ref`` (9, row-major).
    """

    def __init__(self, plan: Plan) -> None:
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
            "mu_plan": p.mu[:, None],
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


class FeedforwardPDController(LeafSystem):
    """u = tau_plan + (J(x)^T)^+ Lam_ref (Kp e + Kd de), J at Drake's joint angles.

    Input ports: ``plant_state``, ``x_ref``, ``xi_ref``, ``tau_plan``, ``Lam_ref``.
    Output port: ``actuation``.
    """

    def __init__(self, kinematics: ActualKinematics, gains: Gains) -> None:
        super().__init__()
        self.set_name("feedforward-pd_controller")
        s = kinematics.smap
        n = kinematics.mech.n
        self.kinematics, self.smap = kinematics, s
        self.kp, self.kd = gains.kp, gains.kd
        self.DeclareVectorInputPort("plant_state", s.nq + s.nv)
        self.DeclareVectorInputPort("x_ref", 3)
        self.DeclareVectorInputPort("xi_ref", 3)
        self.DeclareVectorInputPort("tau_plan", n)
        self.DeclareVectorInputPort("Lam_ref", 9)
        self.DeclareVectorOutputPort("actuation", n, self._calc)

    def _calc(self, context, output) -> None:
        s = self.smap
        state = self.GetInputPort("plant_state").Eval(context)
        q, v = state[: s.nq], state[s.nq :]
        e = self.GetInputPort("x_ref").Eval(context) - s.pose(q)
        e[2] = wrap_angle(e[2])
        de = self.GetInputPort("xi_ref").Eval(context) - s.twist(v)
        Lam = self.GetInputPort("Lam_ref").Eval(context).reshape(3, 3)
        J = self.kinematics(q)[0]
        w = Lam @ (self.kp * e + self.kd * de)
        tau = self.GetInputPort("tau_plan").Eval(context) + J @ np.linalg.solve(J.T @ J, w)
        output.SetFromVector(tau)


class ComputedTorqueController(LeafSystem):
    """Inverse dynamics at the measured state: u = (J(x)^T)^+ b(x, xi, a_cmd) + mu_plan B(x).

    b is :func:`rrr_drake.screw.inverse_dynamics` at the measured platform pose and twist with
    the commanded acceleration; J and B are those of the configuration Drake simulates
    (:class:`ActualKinematics`: the screw Jacobian at Drake's joint angles and its
    :func:`rrr_drake.allocation.null_direction`). The internal-force term keeps the plan's
    preload at the simulated pose: B(x)^T u = mu_plan exactly, whatever the tracking error,
    since range(J(x)) is orthogonal to B(x); the range part realises the commanded wrench.
    The planned external wrench is part of b (it is known); a disturbance is not.

    Input ports: ``plant_state``, ``x_ref``, ``xi_ref`` (connected to the plan's
    ``xi_step_ref``: the plant's velocity state is the mean over the step just taken),
    ``xi_dot_ref``, ``mu_plan``, ``wrench_plan``. Output port: ``actuation``.
    """

    def __init__(self, kinematics: ActualKinematics, gains: Gains, *, wrench: bool) -> None:
        super().__init__()
        self.set_name("computed-torque_controller")
        mech, smap = kinematics.mech, kinematics.smap
        self.kinematics, self.mech, self.smap = kinematics, mech, smap
        self.kp, self.kd = gains.kp, gains.kd
        self.wrench = wrench
        self.DeclareVectorInputPort("plant_state", smap.nq + smap.nv)
        for name in ("x_ref", "xi_ref", "xi_dot_ref"):
            self.DeclareVectorInputPort(name, 3)
        self.DeclareVectorInputPort("mu_plan", 1)
        self.DeclareVectorInputPort("wrench_plan", 3)
        self.DeclareVectorOutputPort("actuation", mech.n, self._calc)

    def _calc(self, context, output) -> None:
        s = self.smap
        state = self.GetInputPort("plant_state").Eval(context)
        q = state[: s.nq]
        x, xi = s.pose(q), s.twist(state[s.nq :])
        e = self.GetInputPort("x_ref").Eval(context) - x
        e[2] = wrap_angle(e[2])
        de = self.GetInputPort("xi_ref").Eval(context) - xi
        a_cmd = self.GetInputPort("xi_dot_ref").Eval(context) + self.kd * de + self.kp * e
        w = self.GetInputPort("wrench_plan").Eval(context)[None, :] if self.wrench else None
        b = inverse_dynamics(
            self.mech, x[None, :], xi[None, :], a_cmd[None, :], w, continuous=False,
            with_cond=False,
        ).b[0]  # fmt: skip
        J, _, B = self.kinematics(q)
        tau = J @ np.linalg.solve(J.T @ J, b)
        if B is not None:
            tau += self.GetInputPort("mu_plan").Eval(context)[0] * B
        output.SetFromVector(tau)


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
