"""An independent inverse-dynamics reference for closed-chain n-RRR mechanisms, built on Drake.

Drake's ``CalcInverseDynamics`` works on the kinematic tree and ignores the loop constraints
(drake#23842). This module closes the loops itself, with Drake's own kinematics only:

1. Positions. The tree coordinates q come from the closed-form IK angles (q_i1 = theta_i1,
   q_i2 = theta_i2 - theta_i1, planar q = (x, y, phi)); the loop closure is then checked with
   Drake's frame poses: |p_W(tip of link i2) - p_W(C_i)| for every chain.
2. Velocities. The two in-plane rows of each loop's translational Jacobian,
   A_i = Jv_W(tip of link i2) - Jv_W(C_i) (``CalcJacobianTranslationalVelocity``, kV), stack to
   A (2n x nv). Splitting v = (chain rates v_c, platform twist xi_p), A v = 0 gives
   v_c = -A_c^-1 A_p xi_p, so v = V xi_p with V = [-A_c^-1 A_p; I] (in Drake's velocity order).
3. Accelerations. A vdot + Adot v = 0, with Adot v from ``CalcBiasTranslationalAcceleration``:
   vdot = V xi_dot + w, w_c = -A_c^-1 (Adot v), w_p = 0.
4. Dynamics. tau_tree = ``CalcInverseDynamics`` on the tree with gravity
   (``CalcForceElementsContribution``) and the external wrench on the platform at O'
   (``AddInForce``). The true system satisfies tau_tree = B u + A^T lambda; projecting with V^T
   (V^T A^T = 0) eliminates the loop forces:

.. math:: b = V^T \\tau_{tree}, \\qquad J = B^T V, \\qquad J^T u = b

J here is Drake's: the actuated rows of the velocity map. The loop forces follow from the chain
rows, A_c^T lambda = tau_tree,c - B_c u. Nothing here uses the screw-theory code
(``rrr_drake.dynamics.screw``); the only shared piece is the closed-form IK that seeds the
positions.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.dynamics.kinematics import (
    as_batch,
    inverse_kinematics,
    sample_label,
    svd_condition_number,
)
from rrr_drake.errors import DrakeModelError, SingularityError
from rrr_drake.reference.drake_model import ModelNames, make_plant, make_sdf

#: A loop whose Drake-measured gap |p_W(tip of link i2) - p_W(C_i)| exceeds this (m) is not
#: closed: the model does not match the mechanism. Rounding leaves ~1e-17 m on 0.1 m links; 1 nm
#: is eight orders above that and far below any real assembly error.
LOOP_CLOSURE_TOLERANCE = 1.0e-9


@dataclass(frozen=True)
class DrakeIDResult:
    """The Drake reference along N samples of an n-chain mechanism (nq = nv = 2n + 3).

    Attributes:
        q, v, vdot: tree positions, velocities and accelerations, (N, nv), Drake's order.
        V: velocity map v = V xi_p, (N, nv, 3).
        theta1: actuated angles theta_i1 (unwrapped along the samples), (N, n), rad.
        theta_dot: actuated rates, (N, n), rad/s.
        J: actuated rows of V, theta_dot = J xi_p, (N, n, 3).
        b: V^T tau_tree, the wrench at O' (world) the motors must supply, (N, 3).
        tau: min-norm motor torques, J^T tau = b, (N, n), N m.
        cond: cond(J) per sample, (N,).
        tau_tree: CalcInverseDynamics of the tree (gravity and external wrench applied), (N, nv).
        loop_forces: force the platform exerts on link i2 at C_i, world x-y, (N, n, 2), N (the
            chain exerts the opposite force on the platform).
        loop_position_residual: max over chains of |p_W(tip of link i2) - p_W(C_i)|, (N,), m.
        loop_velocity_residual: max over chains of |A_i v|, (N,), m/s.
        loop_acceleration_residual: max over chains of |A_i vdot + Adot_i v|, (N,), m/s^2.
        force_residual: max over coordinates of |tau_tree - B tau - A^T lambda|, (N,); its
            platform rows are J^T tau = b, the chain rows define lambda.
        kinetic_energy: CalcKineticEnergy, (N,), J.
        gravity_power: CalcGravityGeneralizedForces . v, (N,), W.
        external_power: external wrench . xi_p, (N,), W.
    """

    q: np.ndarray
    v: np.ndarray
    vdot: np.ndarray
    V: np.ndarray
    theta1: np.ndarray
    theta_dot: np.ndarray
    J: np.ndarray
    b: np.ndarray
    tau: np.ndarray
    cond: np.ndarray
    tau_tree: np.ndarray
    loop_forces: np.ndarray
    loop_position_residual: np.ndarray
    loop_velocity_residual: np.ndarray
    loop_acceleration_residual: np.ndarray
    force_residual: np.ndarray
    kinetic_energy: np.ndarray
    gravity_power: np.ndarray
    external_power: np.ndarray

    def __post_init__(self) -> None:
        N, n = self.theta1.shape
        nv = self.v.shape[1]
        shapes = {
            "q": (N, nv),
            "v": (N, nv),
            "vdot": (N, nv),
            "V": (N, nv, 3),
            "theta_dot": (N, n),
            "J": (N, n, 3),
            "b": (N, 3),
            "tau": (N, n),
            "cond": (N,),
            "tau_tree": (N, nv),
            "loop_forces": (N, n, 2),
            "loop_position_residual": (N,),
            "loop_velocity_residual": (N,),
            "loop_acceleration_residual": (N,),
            "force_residual": (N,),
            "kinetic_energy": (N,),
            "gravity_power": (N,),
            "external_power": (N,),
        }
        for key, shape in shapes.items():
            if getattr(self, key).shape != shape:
                raise ValueError(
                    f"DrakeIDResult.{key}: shape {getattr(self, key).shape} != {shape}"
                )

    @property
    def n_samples(self) -> int:
        return int(self.theta1.shape[0])


_DRAKE_NS = "{http://drake.mit.edu}"


def _ball_constraints(sdf_text: str, names: ModelNames, source: str) -> list:
    """The loop points of each chain as the model declares them: [(p_AP, p_BQ)] in chain order.

    Drake's Python bindings do not expose a ball constraint's points, so they are read from the
    model's own ``drake:ball_constraint`` elements (body A = link i2, body B = the platform).

    Raises:
        DrakeModelError: a chain's constraint is missing, duplicated or malformed.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(sdf_text)
    except ET.ParseError as exc:
        raise DrakeModelError(f"{source}: the SDF model is not valid XML: {exc}") from None

    def vec(el, tag: str) -> np.ndarray:
        node = el.find(_DRAKE_NS + tag)
        try:
            v = np.array([float(s) for s in node.text.split()])
        except (AttributeError, ValueError):
            v = np.empty(0)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise DrakeModelError(f"{source}: a drake:ball_constraint has a malformed {tag}")
        return v

    found: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for el in root.iter(_DRAKE_NS + "ball_constraint"):
        a = (el.findtext(_DRAKE_NS + "ball_constraint_body_A") or "").strip()
        b = (el.findtext(_DRAKE_NS + "ball_constraint_body_B") or "").strip()
        if b != names.platform or a in found:
            raise DrakeModelError(
                f"{source}: unexpected drake:ball_constraint between {a!r} and {b!r} (expected "
                f"one per chain between link i2 and {names.platform!r})"
            )
        found[a] = (vec(el, "ball_constraint_p_AP"), vec(el, "ball_constraint_p_BQ"))
    out = []
    for i in range(1, names.n + 1):
        if names.link(i, 2) not in found:
            raise DrakeModelError(
                f"{source}: chain {i}: no drake:ball_constraint closes its loop "
                f"({names.link(i, 2)} to {names.platform})"
            )
        out.append(found.pop(names.link(i, 2)))
    if found:
        raise DrakeModelError(f"{source}: unexpected drake:ball_constraint on {sorted(found)[0]!r}")
    return out


@dataclass(frozen=True)
class ChainPoints:
    """Drake's world-frame points of every chain at N states, (N, n, 3) each, m (m/s, m/s^2).

    Attributes:
        p_WO: O_i, the axis of joint i1 (its frame on link i1).
        p_WB: B_i, the axis of joint i2 (its frame on link i2).
        p_Wtip: the ball constraint's point on link i2 (the chain's side of C_i).
        p_WC: the ball constraint's point on the platform (the platform's side of C_i).
        v_WB, v_Wtip, v_WC: their velocities at the given v (None without v).
        a_WB, a_Wtip, a_WC: their accelerations J vdot + Jdot v at the given v, vdot (None
            without vdot).
    """

    p_WO: np.ndarray
    p_WB: np.ndarray
    p_Wtip: np.ndarray
    p_WC: np.ndarray
    v_WB: np.ndarray | None = None
    v_Wtip: np.ndarray | None = None
    v_WC: np.ndarray | None = None
    a_WB: np.ndarray | None = None
    a_Wtip: np.ndarray | None = None
    a_WC: np.ndarray | None = None


class DrakeReference:
    """Inverse dynamics of a closed-chain mechanism from Drake's MultibodyPlant alone.

    Built once per mechanism (one plant, one reused context); joints, frames and actuators are
    found by name (:class:`~rrr_drake.reference.drake_model.ModelNames`).

    Args:
        mech: the mechanism (its gravity is the plant's gravity).
        sdf_text: SDF to parse instead of the generated one (it must describe ``mech``: the
            loop check, on the model's own ball-constraint points, catches a geometry that
            does not).
        sdf_path: a file to read that SDF from (for example a committed ``sdf/*.sdf``).

    Raises:
        DrakeModelError: the SDF does not parse or lacks an element the reference needs.
    """

    def __init__(
        self, mech: Mechanism, *, sdf_text: str | None = None, sdf_path: str | Path | None = None
    ) -> None:
        from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

        if sdf_path is not None:
            if sdf_text is not None:
                raise ValueError("give sdf_text or sdf_path, not both")
            try:
                sdf_text = Path(sdf_path).read_text()
            except (OSError, UnicodeDecodeError) as exc:
                raise DrakeModelError(f"{sdf_path}: cannot read the SDF model: {exc}") from None
        self.mech = mech
        sdf_text = make_sdf(mech) if sdf_text is None else sdf_text
        self.plant, self.model = make_plant(mech, sdf_text=sdf_text)
        plant, n = self.plant, mech.n
        self.names = names = ModelNames(n)
        # Loop points as the model declares them (not from the mechanism): a model that does
        # not match the mechanism then fails the loop check instead of passing silently.
        loops = _ball_constraints(sdf_text, names, mech.name)
        self._kV = JacobianWrtVariable.kV
        try:
            j1 = [plant.GetJointByName(names.joint(i, 1), self.model) for i in range(1, n + 1)]
            j2 = [plant.GetJointByName(names.joint(i, 2), self.model) for i in range(1, n + 1)]
            planar = plant.GetJointByName(names.planar_joint, self.model)
            self._links2 = [
                plant.GetBodyByName(names.link(i, 2), self.model) for i in range(1, n + 1)
            ]
            self._platform = plant.GetBodyByName(names.platform, self.model)
            actuators = [
                plant.GetJointActuatorByName(names.joint(i, 1), self.model) for i in range(1, n + 1)
            ]
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()[0]
            raise DrakeModelError(
                f"{mech.name}: the Drake model lacks an element of a {n}-chain mechanism: {first}"
            ) from None
        self.nq, self.nv = plant.num_positions(), plant.num_velocities()
        if (self.nq, self.nv) != (2 * n + 3, 2 * n + 3) or plant.num_constraints() != n:
            raise DrakeModelError(
                f"{mech.name}: the Drake model has {self.nq} positions, {self.nv} velocities and "
                f"{plant.num_constraints()} constraints; a {n}-chain mechanism needs "
                f"{2 * n + 3}, {2 * n + 3} and {n}"
            )
        self._q1 = np.array([j.position_start() for j in j1])
        self._q2 = np.array([j.position_start() for j in j2])
        self._qp = planar.position_start() + np.arange(3)
        self._v1 = np.array([j.velocity_start() for j in j1])
        self._v2 = np.array([j.velocity_start() for j in j2])
        self._vp = planar.velocity_start() + np.arange(3)
        # Chain velocity columns, in chain order (v_11, v_12, v_21, ...).
        self._vc = np.stack((self._v1, self._v2), axis=1).reshape(-1)
        # Actuation matrix with columns in chain order; only joint i1 may carry actuator i.
        B = plant.MakeActuationMatrix()
        self._B = B[:, [int(a.index()) for a in actuators]]
        expected = np.zeros_like(self._B)
        expected[self._v1, np.arange(n)] = 1.0
        if plant.num_actuators() != n or not np.array_equal(self._B, expected):
            raise DrakeModelError(
                f"{mech.name}: the Drake model's actuators are not exactly one per joint i1 "
                f"({plant.num_actuators()} actuators for {n} chains)"
            )
        self._world = plant.world_frame()
        # The joint axes O_i (joint i1) and B_i (joint i2), as the model places them.
        self._framesO = [j.frame_on_child() for j in j1]
        self._framesB = [j.frame_on_child() for j in j2]
        self._frames2 = [body.body_frame() for body in self._links2]
        self._frameP = self._platform.body_frame()
        self._p_tip = [p_AP.reshape(3, 1).copy() for p_AP, _ in loops]
        self._p_PC = np.asfortranarray(np.stack([p_BQ for _, p_BQ in loops], axis=1))
        self.context = plant.CreateDefaultContext()
        self._forces = MultibodyForces(plant)

    # ------------------------------------------------------------------ positions

    def positions(
        self, x: np.ndarray, *, t: np.ndarray | None = None, continuous: bool = True
    ) -> np.ndarray:
        """Tree positions q (N, nq) of platform poses x (N, 3) from the closed-form IK."""
        poses = inverse_kinematics(self.mech, x, t=t, continuous=continuous)
        q = np.empty((poses.x.shape[0], self.nq))
        q[:, self._q1] = poses.theta1
        q[:, self._q2] = poses.theta2 - poses.theta1
        q[:, self._qp] = poses.x
        return q

    def _kinematics(self, q: np.ndarray, t: np.ndarray | None):
        """Per sample: loop gaps from Drake's poses and the loop Jacobians; batched V."""
        plant, ctx, kV, W = self.plant, self.context, self._kV, self._world
        N, n, nv = q.shape[0], self.mech.n, self.nv
        p_Wtip = np.empty((N, n, 3, 1))
        p_WC = np.empty((N, 3, n))
        Jtip = np.empty((N, n, 3, nv))
        JC = np.empty((N, 3 * n, nv))
        chains = list(zip(range(n), self._frames2, self._p_tip))
        frameP, p_PC = self._frameP, self._p_PC
        set_q = plant.SetPositions
        pos = plant.CalcPointsPositions
        jac = plant.CalcJacobianTranslationalVelocity
        for k in range(N):
            set_q(ctx, q[k])
            p_WC[k] = pos(ctx, frameP, p_PC, W)
            JC[k] = jac(ctx, kV, frameP, p_PC, W, W)
            p_tip_k, J_tip_k = p_Wtip[k], Jtip[k]
            for i, frame, tip in chains:
                p_tip_k[i] = pos(ctx, frame, tip, W)
                J_tip_k[i] = jac(ctx, kV, frame, tip, W, W)
        dist = np.linalg.norm(p_Wtip[..., 0] - np.swapaxes(p_WC, 1, 2), axis=2)
        bad = ~(dist <= LOOP_CLOSURE_TOLERANCE)
        if np.any(bad):
            k, i = (int(a[0]) for a in np.nonzero(bad))
            raise DrakeModelError(
                f"{self.mech.name}: chain {i + 1}: loop cannot be closed at {sample_label(k, t)}: "
                f"|p_W(tip of {self.names.link(i + 1, 2)}) - p_W(C_{i + 1})| = {dist[k, i]:.3g} m "
                f"> {LOOP_CLOSURE_TOLERANCE:.0e} m (the Drake model does not match the mechanism)"
            )
        # In-plane rows of A_i = Jv(tip of link i2) - Jv(C_i): (N, 2n, nv).
        A = (Jtip[:, :, :2, :] - JC.reshape(N, n, 3, nv)[:, :, :2, :]).reshape(N, 2 * n, nv)
        A_c = A[:, :, self._vc]
        A_p = A[:, :, self._vp]
        try:
            X = np.linalg.solve(A_c, -A_p)  # (N, 2n, 3)
        except np.linalg.LinAlgError:
            k = int(np.argmin(np.abs(np.linalg.det(A_c))))
            raise SingularityError(
                f"{self.mech.name}: a chain is at a serial singularity at {sample_label(k, t)}: "
                "the loop Jacobian of its passive and actuated joints is singular"
            ) from None
        V = np.zeros((N, nv, 3))
        V[:, self._vc, :] = X
        V[:, self._vp, :] = np.eye(3)
        return dist.max(axis=1), A, A_c, V

    def velocity_map(
        self, x: np.ndarray, *, t: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q, V): tree positions (N, nq) and the velocity map v = V xi_p (N, nv, 3)."""
        q = self.positions(x, t=t)
        return q, self._kinematics(q, t)[3]

    def chain_points(
        self, q: np.ndarray, v: np.ndarray | None = None, vdot: np.ndarray | None = None
    ) -> ChainPoints:
        """Drake's positions (and velocities, accelerations) of the chain points at N states.

        Positions from ``CalcPointsPositions``; velocities ``Jv v`` and accelerations
        ``Jv vdot + Jdot v`` from ``CalcJacobianTranslationalVelocity`` and
        ``CalcBiasTranslationalAcceleration`` (kV). Nothing here enforces the loops.

        Args:
            q: tree positions (N, nq); v, vdot: tree velocities and accelerations (N, nv).
        """
        plant, ctx, kV, W = self.plant, self.context, self._kV, self._world
        q = np.atleast_2d(np.asarray(q, dtype=float))
        N, n = q.shape[0], self.mech.n
        want_v, want_a = v is not None, vdot is not None
        if want_a and not want_v:
            raise ValueError("chain_points: vdot needs v")
        # Per chain: O_i on joint i1's frame; B_i and the tip on link i2 (one call, 2 points).
        pts2 = [np.hstack((np.zeros((3, 1)), tip)) for tip in self._p_tip]
        origin = np.zeros((3, 1))
        P = np.empty((4, N, n, 3))
        Vel = np.empty((3, N, n, 3)) if want_v else None
        Acc = np.empty((3, N, n, 3)) if want_a else None
        frameP, p_PC = self._frameP, self._p_PC
        pos = plant.CalcPointsPositions
        jac = plant.CalcJacobianTranslationalVelocity
        bias = plant.CalcBiasTranslationalAcceleration
        for k in range(N):
            if want_v:
                plant.SetPositionsAndVelocities(ctx, np.concatenate((q[k], v[k])))
            else:
                plant.SetPositions(ctx, q[k])
            P[3, k] = pos(ctx, frameP, p_PC, W).T
            if want_v:
                Jc = jac(ctx, kV, frameP, p_PC, W, W)  # (3n, nv), point-major
                Vel[2, k] = (Jc @ v[k]).reshape(n, 3)
                if want_a:
                    Acc[2, k] = (Jc @ vdot[k]).reshape(n, 3) + bias(ctx, kV, frameP, p_PC, W, W).T
            for i in range(n):
                P[0, k, i] = pos(ctx, self._framesO[i], origin, W)[:, 0]
                frame = self._frames2[i]
                pb = pos(ctx, frame, pts2[i], W)
                P[1, k, i], P[2, k, i] = pb[:, 0], pb[:, 1]
                if want_v:
                    Jb = jac(ctx, kV, frame, pts2[i], W, W)  # (6, nv): B rows, then the tip's
                    vb = (Jb @ v[k]).reshape(2, 3)
                    Vel[0, k, i], Vel[1, k, i] = vb
                    if want_a:
                        ab = (Jb @ vdot[k]).reshape(2, 3) + bias(ctx, kV, frame, pts2[i], W, W).T
                        Acc[0, k, i], Acc[1, k, i] = ab
        out = dict(p_WO=P[0], p_WB=P[1], p_Wtip=P[2], p_WC=P[3])
        if want_v:
            out.update(v_WB=Vel[0], v_Wtip=Vel[1], v_WC=Vel[2])
        if want_a:
            out.update(a_WB=Acc[0], a_Wtip=Acc[1], a_WC=Acc[2])
        return ChainPoints(**out)

    def kinetic_energy(self, x: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Drake's CalcKineticEnergy at poses x (N, 3) with platform twists xi (N, 3), (N,) J."""
        q, V = self.velocity_map(x)
        v = np.einsum("nij,nj->ni", V, as_batch(xi, "xi", q.shape[0]))
        plant, ctx = self.plant, self.context
        T = np.empty(q.shape[0])
        for k in range(q.shape[0]):
            plant.SetPositionsAndVelocities(ctx, np.concatenate((q[k], v[k])))
            T[k] = plant.CalcKineticEnergy(ctx)
        return T

    # ------------------------------------------------------------------ inverse dynamics

    def solve(
        self,
        x: np.ndarray,
        xi: np.ndarray,
        xi_dot: np.ndarray,
        wrench: np.ndarray | None = None,
        *,
        t: np.ndarray | None = None,
    ) -> DrakeIDResult:
        """The reference at N samples of pose x, twist xi_p and acceleration xi_dot, (N, 3) each.

        Args:
            wrench: external wrench (f_x, f_y, m_z) on the platform at O', world frame, (N, 3).
            t: sample times, used only in error messages.

        Raises:
            UnreachablePoseError: a chain cannot reach a pose (closed-form IK).
            DrakeModelError: a loop is not closed in Drake's model, naming chain and residual.
            SingularityError: a chain is at a serial singularity (its loop block is singular).
        """
        from pydrake.multibody.math import SpatialForce

        x = np.asarray(x, dtype=float)
        N = 1 if x.ndim == 1 else x.shape[0]
        x = as_batch(x, "x", N)
        xi = as_batch(xi, "xi", N)
        xi_dot = as_batch(xi_dot, "xi_dot", N)
        wrench = None if wrench is None else as_batch(wrench, "wrench", N)
        mech, plant, ctx, kV, W = self.mech, self.plant, self.context, self._kV, self._world
        n, nv = mech.n, self.nv

        q = self.positions(x, t=t)
        gap, A, A_c, V = self._kinematics(q, t)
        v = np.einsum("nij,nj->ni", V, xi)
        qv = np.concatenate((q, v), axis=1)

        # Accelerations: Adot v per loop, then vdot = V xi_dot + w.
        a_tip = np.empty((N, n, 3, 1))
        a_C = np.empty((N, 3, n))
        chains = list(zip(range(n), self._frames2, self._p_tip))
        frameP, p_PC = self._frameP, self._p_PC
        set_qv = plant.SetPositionsAndVelocities
        acc = plant.CalcBiasTranslationalAcceleration
        for k in range(N):
            set_qv(ctx, qv[k])
            a_C[k] = acc(ctx, kV, frameP, p_PC, W, W)
            a_tip_k = a_tip[k]
            for i, frame, tip in chains:
                a_tip_k[i] = acc(ctx, kV, frame, tip, W, W)
        bias = (a_tip[:, :, :2, 0] - np.swapaxes(a_C, 1, 2)[:, :, :2]).reshape(N, 2 * n)
        vdot = np.einsum("nij,nj->ni", V, xi_dot)
        vdot[:, self._vc] += np.linalg.solve(A_c, -bias[..., None])[..., 0]

        # Tree inverse dynamics with gravity and the external wrench.
        tau_tree = np.empty((N, nv))
        T = np.empty(N)
        tau_g = np.empty((N, nv))
        forces, platform = self._forces, self._platform
        zero3 = np.zeros(3)
        fe = plant.CalcForceElementsContribution
        inv = plant.CalcInverseDynamics
        energy = plant.CalcKineticEnergy
        gravity = plant.CalcGravityGeneralizedForces
        add = platform.AddInForce
        for k in range(N):
            set_qv(ctx, qv[k])
            fe(ctx, forces)
            if wrench is not None:
                w = wrench[k]
                add(ctx, zero3, SpatialForce([0.0, 0.0, w[2]], [w[0], w[1], 0.0]), W, forces)
            tau_tree[k] = inv(ctx, vdot[k], forces)
            T[k] = energy(ctx)
            tau_g[k] = gravity(ctx)

        # Projection onto the platform coordinates and the min-norm torques (numpy only).
        b = np.einsum("nij,ni->nj", V, tau_tree)
        J = np.einsum("ia,nij->naj", self._B, V)
        # Min-norm solution of J^T tau = b (what lstsq / pinv give) through a batched QR of J:
        # J = Q R, tau = Q R^-T b. QR is backward stable; the SVD route loses ~100x accuracy
        # when b is dominated by one component (measured 1e-13 against 1e-15 on the paper move).
        Q, R = np.linalg.qr(J)
        tau = np.einsum(
            "nij,nj->ni", Q, np.linalg.solve(np.swapaxes(R, 1, 2), b[..., None])[..., 0]
        )
        cond = svd_condition_number(J)  # numpy's SVD, not the screw code's closed form

        # Loop forces from the chain rows, then the full generalized-force balance.
        Bu = np.einsum("ia,na->ni", self._B, tau)
        rhs = (tau_tree - Bu)[:, self._vc]
        lam = np.linalg.solve(np.swapaxes(A_c, 1, 2), rhs[..., None])[..., 0]
        force_res = np.abs(tau_tree - Bu - np.einsum("nri,nr->ni", A, lam)).max(axis=1)
        vel_res = np.linalg.norm(np.einsum("nri,ni->nr", A, v).reshape(N, n, 2), axis=2)
        acc_res = np.einsum("nri,ni->nr", A, vdot) + bias
        acc_res = np.linalg.norm(acc_res.reshape(N, n, 2), axis=2)

        theta1 = q[:, self._q1]
        if N > 1:
            theta1 = np.unwrap(theta1, axis=0)
        return DrakeIDResult(
            q=q,
            v=v,
            vdot=vdot,
            V=V,
            theta1=theta1,
            theta_dot=v[:, self._v1],
            J=J,
            b=b,
            tau=tau,
            cond=cond,
            tau_tree=tau_tree,
            loop_forces=lam.reshape(N, n, 2),
            loop_position_residual=gap,
            loop_velocity_residual=vel_res.max(axis=1),
            loop_acceleration_residual=acc_res.max(axis=1),
            force_residual=force_res,
            kinetic_energy=T,
            gravity_power=np.einsum("ni,ni->n", tau_g, v),
            external_power=(np.zeros(N) if wrench is None else np.einsum("ni,ni->n", wrench, xi)),
        )

    def solve_trajectory(self, traj: Trajectory) -> DrakeIDResult:
        """:meth:`solve` along a trajectory (its wrench column is the external wrench)."""
        return self.solve(traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
