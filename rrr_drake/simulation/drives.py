"""The drive trains in the simulated plant: explicit rotors coupled to links i1 by gear meshes.

With drives, each geared chain i gets a rotor body on its own revolute joint at O_i (angle
theta_r, the motor angle); the motor's actuator acts on it, and joint i1 is passive. The rotor
drives link i1 through :class:`rrr_drake.simulation.gear_mesh.GearDrives` (play, flank spring-damper
that never pulls, rotor friction). A direct-drive chain in a mixed mechanism keeps an actuator on
joint i1. Every actuator is added in chain order, so the plant's actuation input is the n
motor torques u_m,i (N m at the motor shaft; tau_i at joint i1 for a direct chain).

The start is on the loaded flank of the first commanded output torque tau_i(t0): the rotor is
placed at delta0 = sign(tau_i) b / 2 + tau_i / k (the mesh then carries tau_i exactly, with
delta_dot = 0) and turns at N thetadot_i. Where tau_i(t0) = 0 the flank is that of the first
non-zero planned torque of the chain, touching (delta0 = +-b/2, no load).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from rrr_drake.description.drive import Drive
from rrr_drake.description.mechanism import Mechanism


class MotorSaturation(LeafSystem):
    """The drive amplifiers: each motor's torque command clipped to +-motor_torque_limit.

    Input port ``command`` (n): the controller's motor torques, N m. Output port
    ``actuation`` (n): clip(command, -L, L) (L = inf where a motor has no limit).

    Args:
        limits: (n,) per-motor limits, N m (:func:`rrr_drake.dynamics.drives.motor_torque_limits`).
    """

    def __init__(self, limits: np.ndarray) -> None:
        super().__init__()
        self.set_name("motor_saturation")
        self.limits = np.asarray(limits, dtype=float)
        n = self.limits.shape[0]
        self._in = self.DeclareVectorInputPort("command", n)
        self.DeclareVectorOutputPort("actuation", n, self._calc)

    def _calc(self, context, output) -> None:
        u = self._in.Eval(context)
        output.SetFromVector(np.clip(u, -self.limits, self.limits))


@dataclass(frozen=True)
class DriveBodies:
    """The bodies and joints of the drive trains in a plant (before or after Finalize).

    Attributes:
        geared: 0-based chain indices that carry a drive, (g,).
        drives: their :class:`~rrr_drake.description.drive.Drive`, in that order.
        rotor_joints, link_joints: the rotors' joints and the joints i1 they drive, (g,).
        motor_joints: per chain, the joint its actuator turns (rotor or joint i1), (n,).
    """

    geared: np.ndarray
    drives: tuple[Drive, ...]
    rotor_joints: tuple
    link_joints: tuple
    motor_joints: tuple

    def indices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(rotor q, rotor v, link i1 q, link i1 v) indices in the plant's q and v, (g,) each."""
        return tuple(
            np.array([getattr(j, attr)() for j in joints], dtype=int)
            for joints, attr in (
                (self.rotor_joints, "position_start"),
                (self.rotor_joints, "velocity_start"),
                (self.link_joints, "position_start"),
                (self.link_joints, "velocity_start"),
            )
        )

    def motor_positions(self) -> np.ndarray:
        """Per chain, the plant's q index of the joint its actuator turns, (n,)."""
        return np.array([j.position_start() for j in self.motor_joints], dtype=int)


def add_drive_bodies(plant, mech: Mechanism) -> DriveBodies:
    """Parse ``mech`` with passive joints i1 and add a rotor per drive, actuators in chain order.

    The plant must not be finalized yet.
    """
    from rrr_drake.reference.drake_model import ModelNames, add_mechanism_to_plant
    from rrr_drake.simulation.gear_mesh import add_rotor

    names = ModelNames(mech.n)
    model = add_mechanism_to_plant(plant, mech, explicit_rotors=True)
    ground = plant.GetBodyByName(names.ground).body_frame()
    geared, drives, rotors, links, motors = [], [], [], [], []
    for i, c in enumerate(mech.chains):
        link_joint = plant.GetJointByName(names.joint(i + 1, 1))
        if c.drive is None:
            plant.AddJointActuator(names.joint(i + 1, 1), link_joint)
            motors.append(link_joint)
            continue
        _, joint, _ = add_rotor(
            plant, name=f"rotor{i + 1}", drive=c.drive, frame=ground,
            p_FO=(float(c.base[0]), float(c.base[1]), 0.0), model_instance=model,
        )  # fmt: skip
        geared.append(i)
        drives.append(c.drive)
        rotors.append(joint)
        links.append(link_joint)
        motors.append(joint)
    return DriveBodies(
        geared=np.array(geared, dtype=int),
        drives=tuple(drives),
        rotor_joints=tuple(rotors),
        link_joints=tuple(links),
        motor_joints=tuple(motors),
    )


def check_drive_step(mech: Mechanism, time_step: float) -> None:
    """Refuse, before anything is computed, a time step above a gear mesh's stability limit.

    Raises:
        SimulationError: one line naming the drive (see
            :func:`rrr_drake.simulation.gear_mesh.check_time_step`).
    """
    from rrr_drake.simulation.gear_mesh import check_time_step

    geared = [i for i, c in enumerate(mech.chains) if c.drive is not None]
    if geared:
        check_time_step(
            [mech.chains[i].drive for i in geared],
            [float(mech.I1_proximal[i]) for i in geared],
            float(time_step),
        )


def drive_step_warning(mech: Mechanism, time_step: float) -> str | None:
    """One line when ``time_step`` is stable but above a mesh's accuracy step
    (:func:`rrr_drake.simulation.gear_mesh.accurate_time_step`), else None."""
    from rrr_drake.simulation.gear_mesh import ACCURACY_H_OMEGA, accurate_time_step

    for i, c in enumerate(mech.chains, start=1):
        if c.drive is None:
            continue
        h_acc = accurate_time_step(c.drive, float(mech.I1_proximal[i - 1]))
        if time_step > h_acc:
            return (
                f"warning: drive {i}: time step h = {time_step:.3g} s is stable but above the "
                f"mesh's accuracy step {h_acc:.3g} s (h omega <= {ACCURACY_H_OMEGA:g}): "
                "crossings, time in the gap and impacts may move with h; use h <= "
                f"{h_acc:.3g} s"
            )
    return None


def largest_accurate_step(mech: Mechanism) -> float:
    """The smallest accuracy step over the drives, s (inf without drives)."""
    from rrr_drake.simulation.gear_mesh import accurate_time_step

    steps = [
        accurate_time_step(c.drive, float(mech.I1_proximal[i]))
        for i, c in enumerate(mech.chains)
        if c.drive is not None
    ]
    return min(steps, default=float("inf"))


def make_gear_drives(plant, mech: Mechanism, bodies: DriveBodies):
    """The :class:`~rrr_drake.simulation.gear_mesh.GearDrives` of a finalized plant (its stability
    check runs here: a time step above a mesh's limit raises SimulationError before any run)."""
    from rrr_drake.simulation.gear_mesh import gear_drives_for

    return gear_drives_for(
        plant,
        drives=bodies.drives,
        rotor_joints=bodies.rotor_joints,
        link_joints=bodies.link_joints,
        link_inertias=[float(mech.I1_proximal[i]) for i in bodies.geared],
    )


def loaded_flank_offsets(
    drives: tuple[Drive, ...], tau0: np.ndarray, sign_hint: np.ndarray
) -> np.ndarray:
    """delta0 per drive: sign(tau0) b / 2 + tau0 / k, or sign_hint b / 2 where tau0 = 0, rad.

    On that offset with delta_dot = 0 the mesh torque is exactly tau0 (see the module docs).
    """
    b = np.array([d.backlash for d in drives])
    k = np.array([d.mesh_stiffness for d in drives])
    tau0 = np.asarray(tau0, dtype=float)
    s = np.where(tau0 != 0.0, np.sign(tau0), np.where(sign_hint < 0, -1.0, 1.0))
    return s * 0.5 * b + tau0 / k


def first_signs(tau: np.ndarray) -> np.ndarray:
    """Per column of ``tau`` (K, g), the sign of its first non-zero entry (+1 if none)."""
    tau = np.asarray(tau, dtype=float)
    nz = tau != 0.0
    first = np.argmax(nz, axis=0)
    val = tau[first, np.arange(tau.shape[1])]
    return np.where(nz.any(axis=0) & (val < 0), -1.0, 1.0)


def set_rotor_rates(plant, pc, bodies: DriveBodies) -> None:
    """Turn every rotor at N times its link's rate (before the first command is evaluated: a
    controller damps the motors' rates)."""
    if bodies.geared.size == 0:
        return
    N = np.array([d.gear_ratio for d in bodies.drives])
    _, iv_r, _, iv_l = bodies.indices()
    v = plant.GetVelocities(pc).copy()
    v[iv_r] = N * v[iv_l]
    plant.SetVelocities(pc, v)


def set_loaded_start(plant, pc, bodies: DriveBodies, tau0_out: np.ndarray, plan_tau) -> None:
    """Put every rotor on the loaded flank of ``tau0_out`` (the first commanded output torques,
    (n,)); ``plan_tau`` (K, n) gives the flank where tau0 = 0. The rates are
    :func:`set_rotor_rates`'."""
    g = bodies.geared
    if g.size == 0:
        return
    N = np.array([d.gear_ratio for d in bodies.drives])
    delta0 = loaded_flank_offsets(bodies.drives, tau0_out[g], first_signs(plan_tau[:, g]))
    iq_r, _, iq_l, _ = bodies.indices()
    q = plant.GetPositions(pc).copy()
    q[iq_r] = N * (q[iq_l] + delta0)
    plant.SetPositions(pc, q)
