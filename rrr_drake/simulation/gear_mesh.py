"""Gear meshes with backlash and rotor friction as a Drake system acting on a MultibodyPlant.

Each drive i couples a rotor body (its own revolute joint, angle theta_r, the motor shaft, the
actuator acts on it) to its output link (joint angle theta_l) through the tooth contact of a
gear with ratio N and total play b at the output. Output-side relative angle and its rate:

    delta = theta_r / N - theta_l,    delta_dot = omega_r / N - omega_l.

Mesh torque on the link (the rotor gets -tau_mesh / N), Nordin, Galic & Gutman (1997):

* inside the gap, |delta| <= b/2: tau_mesh = 0 (free motion within the play);
* on the flank delta > b/2: tau_mesh = max(0, k (delta - b/2) + c delta_dot);
* on the flank delta < -b/2: tau_mesh = min(0, k (delta + b/2) + c delta_dot).

The classical dead zone k (delta -+ b/2) + c delta_dot pulls the teeth together when they
separate fast (its damping term has the wrong sign just beyond the flank); the clip keeps the
contact torque from ever changing sign within contact: a tooth can push, never pull.

Flank +1 is the one that carries positive tau_i (delta > b/2: the rotor drives the link
forward), -1 the other, 0 inside the gap. The play output is delta itself: 0 at the centre of
the gap, +-b/2 at the flanks, beyond them the mesh deflection.

Rotor friction (at the motor shaft): tau_f = -(coulomb tanh(omega_r / omega_s) + viscous
omega_r), the one law of :func:`rrr_drake.dynamics.drives.friction_at_motor` with the drive's
``stiction_velocity`` omega_s (a physical parameter of the drive, independent of the step).
The tanh's slope at rest, coulomb / omega_s, acts as a damper on the rotor alone, and an
explicit step stays monotone (no chatter) when h coulomb / (omega_s I_r) <= 1/2
(:data:`COULOMB_STEP_FRACTION`): a larger step is refused.

Both forces are explicit: the plant's discrete step evaluates them at the state at the start
of the step. The mesh spring-damper is then stable when h^2 omega^2 + 2 h c / J_eff < 4, with
omega = sqrt(k / J_eff) and 1 / J_eff = 1 / (N^2 I_r) + 1 / J_link (a symplectic-Euler step of
the two-inertia oscillator); :class:`GearDrives` refuses a time step above half of that limit
(:data:`MESH_STEP_SAFETY`) before the run, with one line naming the drive.

Drake's implicit machinery cannot express this play: a joint limit is one-sided per bound and
without a spring-damper of our choosing, a coupler constraint has no play, and SAP's own
compliant elements (joint limits, contact) do not give a two-sided gap with a clipped
spring-damper between two joints. So the mesh is an explicit force element with a checked
stability limit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import BasicVector, LeafSystem

from rrr_drake.description.drive import Drive
from rrr_drake.dynamics.drives import friction_at_motor
from rrr_drake.errors import SimulationError

#: The time step must be at most this fraction of the explicit mesh's critical step (the
#: symplectic-Euler limit h^2 omega^2 + 2 h c / J_eff = 4): at half of it the step's amplitude
#: and phase errors stay small (h omega <= 1) instead of merely bounded.
MESH_STEP_SAFETY = 0.5
#: Accuracy, not stability: a step is accurate for the figures of a run (crossings, time in
#: the gap, impacts) when h omega <= this, omega the mesh mode's frequency in contact. A
#: contact from the gap is located to within one step, a phase error of h omega of the mesh
#: oscillation; the impact peak, sampled once per step, is then low by at most
#: 1 - cos(h omega / 2) = 1.1 %, and symplectic Euler's frequency error (h omega)^2 / 24 is
#: 0.4 %. A step above it is accepted with a warning (the refusal is the stability limit).
ACCURACY_H_OMEGA = 0.3
#: The regularised Coulomb friction's slope at rest, times h / I_r, stays at or below this (an
#: explicit step of a damper with h slope / I_r <= 1/2 decays monotonically, no chatter).
COULOMB_STEP_FRACTION = 0.5
#: A step equal to a limit up to rounding of the limit's product is at the limit, not above.
STEP_LIMIT_RTOL = 1.0e-12
#: Fraction of the rotor's inertia about z given to each in-plane axis (any value that keeps
#: the rotational inertia physically valid; the rotor only turns about z).
_ROTOR_OFF_AXIS = 0.6
#: Mass of a rotor body, kg: on a joint fixed to the ground with its centre of mass on the axis,
#: the mass does no work in the plane; it only has to be positive for Drake.
ROTOR_MASS = 0.1


# --------------------------------------------------------------------------- the force laws


def mesh_torque(
    delta: np.ndarray, delta_dot: np.ndarray, backlash, stiffness, damping
) -> np.ndarray:
    """Contact torque on the output link (Nordin-Galic-Gutman dead zone, never pulling).

    Args:
        delta, delta_dot: output-side relative angle theta_r / N - theta_l (rad) and its rate.
        backlash, stiffness, damping: b (rad), k (N m/rad), c (N m s/rad); scalars or arrays.
    """
    delta = np.asarray(delta, dtype=float)
    half = 0.5 * np.asarray(backlash, dtype=float)
    push = np.maximum(0.0, stiffness * (delta - half) + damping * delta_dot)
    pull = np.minimum(0.0, stiffness * (delta + half) + damping * delta_dot)
    return np.where(delta > half, push, np.where(delta < -half, pull, 0.0))


def flank(delta: np.ndarray, backlash) -> np.ndarray:
    """+1 on the flank that carries positive tau_i, -1 on the other, 0 inside the gap."""
    half = 0.5 * np.asarray(backlash, dtype=float)
    delta = np.asarray(delta, dtype=float)
    return np.subtract(delta > half, delta < -half, dtype=float)


def friction_torque(omega_r: np.ndarray, coulomb, viscous, stiction_velocity) -> np.ndarray:
    """Rotor friction torque (acting on the rotor), -(c tanh(omega_r / omega_s) + d omega_r)."""
    return -friction_at_motor(omega_r, coulomb, viscous, stiction_velocity)


def friction_step_limit(drive: Drive) -> float:
    """The largest h at which the explicit smooth Coulomb law stays monotone at rest, s:
    COULOMB_STEP_FRACTION omega_s I_r / c (inf without Coulomb friction)."""
    if drive.coulomb == 0.0:
        return math.inf
    return COULOMB_STEP_FRACTION * drive.stiction_velocity * drive.rotor_inertia / drive.coulomb


def mesh_inertia(drive: Drive, link_inertia: float) -> float:
    """J_eff of the mesh mode, 1 / (1 / (N^2 I_r) + 1 / J_link), kg m^2 (output side)."""
    return 1.0 / (1.0 / drive.reflected_inertia + 1.0 / link_inertia)


def mesh_frequency(drive: Drive, link_inertia: float) -> float:
    """omega = sqrt(k / J_eff) of the mesh mode in contact, rad/s."""
    return math.sqrt(drive.mesh_stiffness / mesh_inertia(drive, link_inertia))


def mesh_critical_step(drive: Drive, link_inertia: float) -> float:
    """The explicit mesh's critical time step, s: the root of h^2 k / J + 2 h c / J = 4."""
    J_eff = mesh_inertia(drive, link_inertia)
    a, bc = drive.mesh_stiffness / J_eff, drive.mesh_damping / J_eff
    return (-bc + math.sqrt(bc * bc + 4.0 * a)) / a


def accurate_time_step(drive: Drive, link_inertia: float) -> float:
    """The largest step at which the mesh's figures are accurate, ACCURACY_H_OMEGA / omega, s."""
    return ACCURACY_H_OMEGA / mesh_frequency(drive, link_inertia)


def check_time_step(
    drives: Sequence[Drive], link_inertias: Sequence[float], time_step: float
) -> None:
    """Refuse a time step at which an explicit mesh or rotor friction is not safely stable.

    Raises:
        SimulationError: one line naming the drive, h, the limit and h sqrt(k / J_eff).
    """
    for i, (d, J_l) in enumerate(zip(drives, link_inertias, strict=True), start=1):
        if not (d.rotor_inertia > 0.0):
            raise SimulationError(
                f"drive {i}: a simulated drive needs rotor_inertia > 0 (its rotor is a body)"
            )
        if not (J_l > 0.0 and math.isfinite(J_l)):
            raise SimulationError(f"drive {i}: link inertia must be positive, got {J_l!r}")
        h_f = friction_step_limit(d)
        if time_step > h_f * (1.0 + STEP_LIMIT_RTOL):
            raise SimulationError(
                f"drive {i}: time step h = {time_step:.3g} s is above the limit {h_f:.3g} s of "
                f"its explicit smooth Coulomb law (h c / (omega_s I_r) <= "
                f"{COULOMB_STEP_FRACTION:g} with c = {d.coulomb:.4g} N m, stiction_velocity "
                f"omega_s = {d.stiction_velocity:.4g} rad/s, I_r = {d.rotor_inertia:.3g} "
                f"kg m^2); use h <= {h_f:.3g} s"
            )
        h_max = MESH_STEP_SAFETY * mesh_critical_step(d, J_l)
        if time_step > h_max:
            J_eff = mesh_inertia(d, J_l)
            h_omega = time_step * math.sqrt(d.mesh_stiffness / J_eff)
            raise SimulationError(
                f"drive {i}: time step h = {time_step:.3g} s is above the explicit gear mesh's "
                f"stability limit {h_max:.3g} s (h sqrt(k / J_eff) = {h_omega:.3g} with "
                f"k = {d.mesh_stiffness:.4g} N m/rad, J_eff = {J_eff:.3g} kg m^2); "
                f"use h <= {h_max:.3g} s"
            )


# --------------------------------------------------------------------------- the system


class GearDrives(LeafSystem):
    """n gear meshes with play, and rotor friction, as generalized forces on a plant.

    Input port:
        ``state``: the plant's state [q; v] (``plant.get_state_output_port()``).
    Output ports (n = number of drives, in the order given):
        ``generalized_force``: (nv,) for ``plant.get_applied_generalized_force_input_port()``:
            +tau_mesh on each link joint, -tau_mesh / N + tau_friction on each rotor joint.
        ``tau_mesh``: (n,) mesh torque on the output link, N m.
        ``play``: (n,) delta = theta_r / N - theta_l, rad (0 at the centre of the gap).
        ``flank``: (n,) +1, -1 or 0 (see the module docstring).
        ``tau_friction``: (n,) friction torque on each rotor, N m.

    Args:
        drives: one :class:`~rrr_drake.description.drive.Drive` per coupling.
        rotor_q, rotor_v, link_q, link_v: the rotor and link joints' position and velocity
            indices in the plant's q and v (``joint.position_start()``, ``velocity_start()``).
        num_positions, num_velocities: the plant's nq and nv.
        time_step: the plant's discrete step h, s (checked by :func:`check_time_step`).
        link_inertias: (n,) a lower bound of the inertia the mesh drives on the output side
            (for a chain: link i1 about O_i), kg m^2, for the stability check.

    Raises:
        SimulationError: the time step is above a drive's stability limit (mesh or friction),
            or a rotor has no inertia.
    """

    def __init__(
        self,
        *,
        drives: Sequence[Drive],
        rotor_q: Sequence[int],
        rotor_v: Sequence[int],
        link_q: Sequence[int],
        link_v: Sequence[int],
        num_positions: int,
        num_velocities: int,
        time_step: float,
        link_inertias: Sequence[float],
    ) -> None:
        super().__init__()
        self.set_name("gear_drives")
        n = len(drives)
        check_time_step(drives, link_inertias, time_step)
        self.drives = tuple(drives)
        self._N = np.array([d.gear_ratio for d in drives])
        self._b = np.array([d.backlash for d in drives])
        self._k = np.array([d.mesh_stiffness for d in drives])
        self._c = np.array([d.mesh_damping for d in drives])
        self._cf = np.array([d.coulomb for d in drives])
        self._df = np.array([d.viscous for d in drives])
        self._ws = np.array([d.stiction_velocity for d in drives])
        nq = int(num_positions)
        self._iq_r, self._iq_l = np.array(rotor_q, int), np.array(link_q, int)
        self._iv_r = nq + np.array(rotor_v, int)
        self._iv_l = nq + np.array(link_v, int)
        self._jr, self._jl = np.array(rotor_v, int), np.array(link_v, int)
        self._nv = int(num_velocities)
        joints = np.concatenate((self._jr, self._jl))
        if np.unique(joints).size != joints.size:
            raise SimulationError("gear drives: a joint is the rotor or the link of two drives")
        self._key, self._val = None, None
        self.state_port = self.DeclareVectorInputPort("state", nq + self._nv)
        self.DeclareVectorOutputPort("generalized_force", self._nv, self._calc_force)
        self.DeclareVectorOutputPort("tau_mesh", n, self._calc_tau_mesh)
        self.DeclareVectorOutputPort("play", n, self._calc_play)
        self.DeclareVectorOutputPort("flank", n, self._calc_flank)
        self.DeclareVectorOutputPort("tau_friction", n, self._calc_friction)

    def _relative(self, context) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(delta, delta_dot, omega_r, tau_mesh) at the context's state, memoised on the state
        (the plant and a logger read several ports of one state)."""
        x = self.state_port.Eval(context)
        key = x.tobytes()
        if key != self._key:
            delta = x[self._iq_r] / self._N - x[self._iq_l]
            omega_r = x[self._iv_r]
            delta_dot = omega_r / self._N - x[self._iv_l]
            tau = mesh_torque(delta, delta_dot, self._b, self._k, self._c)
            self._key, self._val = key, (delta, delta_dot, omega_r, tau)
        return self._val

    def readout(self, context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(play, flank, tau_mesh) at the context's state: the three output ports at once."""
        delta, _, _, tau = self._relative(context)
        return delta, flank(delta, self._b), tau

    def _mesh(self, context) -> tuple[np.ndarray, np.ndarray]:
        delta, _, omega_r, tau = self._relative(context)
        return tau, omega_r

    def _calc_force(self, context, output: BasicVector) -> None:
        tau_mesh, omega_r = self._mesh(context)
        f = np.zeros(self._nv)  # each joint is one drive's rotor or link, never two
        f[self._jl] = tau_mesh
        f[self._jr] = -tau_mesh / self._N + friction_torque(omega_r, self._cf, self._df, self._ws)
        output.SetFromVector(f)

    def _calc_tau_mesh(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._mesh(context)[0])

    def _calc_play(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._relative(context)[0])

    def _calc_flank(self, context, output: BasicVector) -> None:
        output.SetFromVector(flank(self._relative(context)[0], self._b))

    def _calc_friction(self, context, output: BasicVector) -> None:
        omega_r = self._relative(context)[2]
        output.SetFromVector(friction_torque(omega_r, self._cf, self._df, self._ws))


def gear_drives_for(
    plant,
    *,
    drives: Sequence[Drive],
    rotor_joints: Sequence,
    link_joints: Sequence,
    link_inertias: Sequence[float],
) -> GearDrives:
    """A :class:`GearDrives` for a finalized discrete ``plant`` and its rotor and link joints.

    Connect ``plant.get_state_output_port()`` to its ``state`` input and its
    ``generalized_force`` output to ``plant.get_applied_generalized_force_input_port()``.
    """
    return GearDrives(
        drives=drives,
        rotor_q=[j.position_start() for j in rotor_joints],
        rotor_v=[j.velocity_start() for j in rotor_joints],
        link_q=[j.position_start() for j in link_joints],
        link_v=[j.velocity_start() for j in link_joints],
        num_positions=plant.num_positions(),
        num_velocities=plant.num_velocities(),
        time_step=plant.time_step(),
        link_inertias=link_inertias,
    )


def add_rotor(plant, *, name: str, drive: Drive, frame, p_FO=(0.0, 0.0, 0.0), model_instance=None):
    """Add a rotor body on its own actuated revolute joint about z through ``p_FO`` of ``frame``.

    The rotor has inertia I_r about z (mass :data:`ROTOR_MASS` on the axis); its joint angle is
    the motor angle (N times the output angle when the mesh is centred). ``model_instance``:
    where the body goes (needed once the plant holds a parsed model; default the plant's
    default instance).

    Returns:
        (body, joint, actuator), named ``name``, ``name + "_joint"``, ``name + "_motor"``.

    Raises:
        SimulationError: the drive has no rotor inertia.
    """
    if not (drive.rotor_inertia > 0.0):
        raise SimulationError(f"{name}: a simulated drive needs rotor_inertia > 0")
    g = drive.rotor_inertia / ROTOR_MASS
    M = SpatialInertia(
        ROTOR_MASS, np.zeros(3), UnitInertia(_ROTOR_OFF_AXIS * g, _ROTOR_OFF_AXIS * g, g)
    )
    body = (
        plant.AddRigidBody(name, M)
        if model_instance is None
        else plant.AddRigidBody(name, model_instance, M)
    )
    axis_frame = plant.AddFrame(
        FixedOffsetFrame(f"{name}_axis", frame, RigidTransform(np.asarray(p_FO, dtype=float)))
    )
    joint = plant.AddJoint(
        RevoluteJoint(f"{name}_joint", axis_frame, body.body_frame(), [0.0, 0.0, 1.0])
    )
    actuator = plant.AddJointActuator(f"{name}_motor", joint)
    return body, joint, actuator
