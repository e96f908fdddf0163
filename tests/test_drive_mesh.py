"""The gear mesh with backlash and the rotor friction, on a standalone MultibodyPlant.

A rotor body on its own revolute joint and a link on another, both about the world z axis,
coupled by :class:`rrr_drake.simulation.gear_mesh.GearDrives` only; the plant is discrete (the step
the closed-chain simulation uses), the rotor is actuated by a constant torque.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from rrr_drake.description.drive import Drive
from rrr_drake.errors import SimulationError
from rrr_drake.simulation.gear_mesh import (
    MESH_STEP_SAFETY,
    add_rotor,
    check_time_step,
    friction_step_limit,
    gear_drives_for,
    mesh_critical_step,
)

#: The drive of the geared presets (12 arcmin play, 1 N m/arcmin) and link i1's 4e-3 kg m^2.
DRIVE = Drive(
    gear_ratio=50.0,
    rotor_inertia=7.0e-6,
    backlash=3.4907e-3,
    mesh_stiffness=3.4377e3,
    mesh_damping=0.37,
    coulomb=0.01,
    viscous=1.0e-5,
)
J_LINK = 4.0e-3
FRICTIONLESS = replace(DRIVE, mesh_damping=0.0, coulomb=0.0, viscous=0.0)
#: Free motion inside the gap: both bodies coast; the positions after n steps of h are
#: theta0 + omega n h with n roundings of a sum, ~n eps |theta| ~ 1e-12 rad over 2000 steps.
FREE_MOTION_ATOL = 1.0e-11
#: Energy of the undamped mesh: the error stays bounded, so the last tenth of a run may differ
#: from the start by at most DRIFT_FACTOR times what the first tenth does (a drift grows
#: ~10x between them), plus ENERGY_FLOOR_J for a first tenth spent entirely in the gap.
DRIFT_FACTOR = 2.0
ENERGY_FLOOR_J = 1.0e-15
#: Momentum against the impulse of the logged torques: n additions of ~1e-6 N m s terms over
#: 1000 steps, ~n eps of the momentum; 1e-12 of the largest momentum or motor impulse.
MOMENTUM_RTOL = 1.0e-12
#: Coulomb deceleration while omega_r > 10 omega_s: 1 - tanh(omega_r / omega_s) <= 2 e^-20 =
#: 4e-9 only at the edge of that range and falls off exponentially above it, so the integrated
#: speed keeps only rounding (2.5e-12 of omega0 measured); 1e-9 of omega0.
COULOMB_SPEED_RTOL = 1.0e-9
#: After the stop the speed decays below this fraction of the smoothing speed omega_s.
AT_REST_SHARE = 1.0e-3


def _simulate(drive, *, h, T, delta0=0.0, omega_l0=0.0, delta_dot0=0.0, u=0.0, J_l=J_LINK):
    """Run the rotor + link plant; return (t, state rows (theta_r, theta_l, omega_r, omega_l),
    tau_mesh, play, flank), each logged every step."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(time_step=h))
    _, rotor_joint, _ = add_rotor(plant, name="rotor", drive=drive, frame=plant.world_frame())
    link = plant.AddRigidBody(
        "link", SpatialInertia(1.0, np.zeros(3), UnitInertia(0.6 * J_l, 0.6 * J_l, J_l))
    )
    link_joint = plant.AddJoint(
        RevoluteJoint("link_joint", plant.world_frame(), link.body_frame(), [0.0, 0.0, 1.0])
    )
    plant.Finalize()
    mesh = builder.AddSystem(
        gear_drives_for(
            plant,
            drives=[drive],
            rotor_joints=[rotor_joint],
            link_joints=[link_joint],
            link_inertias=[J_l],
        )
    )
    builder.Connect(plant.get_state_output_port(), mesh.GetInputPort("state"))
    builder.Connect(
        mesh.GetOutputPort("generalized_force"), plant.get_applied_generalized_force_input_port()
    )
    torque = builder.AddSystem(ConstantVectorSource([u]))
    builder.Connect(torque.get_output_port(), plant.get_actuation_input_port())
    ports = {k: mesh.GetOutputPort(k) for k in ("tau_mesh", "play", "flank")}
    ports["x"] = plant.get_state_output_port()
    loggers = {k: LogVectorOutput(p, builder, publish_period=h) for k, p in ports.items()}
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    N = drive.gear_ratio
    rotor_joint.set_angle(pc, N * delta0)
    link_joint.set_angle(pc, 0.0)
    link_joint.set_angular_rate(pc, omega_l0)
    rotor_joint.set_angular_rate(pc, N * (omega_l0 + delta_dot0))
    sim.AdvanceTo(T)
    logs = {k: lg.FindLog(ctx) for k, lg in loggers.items()}
    t = logs["x"].sample_times()
    x = logs["x"].data()
    rows = (x[rotor_joint.position_start()], x[link_joint.position_start()])
    nq = plant.num_positions()
    rows += (x[nq + rotor_joint.velocity_start()], x[nq + link_joint.velocity_start()])
    return t, np.array(rows), *(logs[k].data()[0] for k in ("tau_mesh", "play", "flank"))


def _energy(drive, x, play, J_l=J_LINK):
    """Kinetic energy of rotor and link plus the mesh spring's energy on either flank, J."""
    half = 0.5 * drive.backlash
    spring = 0.5 * drive.mesh_stiffness * np.maximum(np.abs(play) - half, 0.0) ** 2
    return 0.5 * drive.rotor_inertia * x[2] ** 2 + 0.5 * J_l * x[3] ** 2 + spring


def test_no_torque_inside_the_gap_and_free_motion():
    # Centred in the play with a slow relative drift: |delta| stays below b/2 for the whole run.
    h, T = 1.0e-4, 0.2
    drift = 0.2 * DRIVE.backlash / T  # delta reaches 0.2 b, inside the half-gap 0.5 b
    t, x, tau_mesh, play, flank = _simulate(FRICTIONLESS, h=h, T=T, omega_l0=0.8, delta_dot0=drift)
    assert np.all(np.abs(play) < 0.5 * DRIVE.backlash)
    assert np.all(tau_mesh == 0.0) and np.all(flank == 0.0)
    # Both bodies coast at their initial rates (no force reaches either).
    N = DRIVE.gear_ratio
    np.testing.assert_allclose(x[3], 0.8, rtol=0, atol=FREE_MOTION_ATOL)
    np.testing.assert_allclose(x[2], N * (0.8 + drift), rtol=0, atol=FREE_MOTION_ATOL)
    np.testing.assert_allclose(x[1], 0.8 * t, rtol=0, atol=FREE_MOTION_ATOL)
    np.testing.assert_allclose(x[0], N * (0.8 + drift) * t, rtol=0, atol=N * FREE_MOTION_ATOL)


@pytest.mark.parametrize("h", [1.0e-5, 1.0e-4])
def test_energy_is_conserved_without_damping_across_flank_impacts(h):
    # The rotor is launched across the gap; it hits a flank, bounces, crosses the gap and hits
    # the other flank, many times: kinetic energy of both bodies + spring energy is conserved.
    # The plant's discrete step is symplectic Euler for this explicit force: its energy error
    # stays bounded (no drift) at about (h omega / 2) of the energy in the spring, omega the
    # mesh frequency sqrt(k / J_eff). Tolerance: h omega / 2 of the total energy.
    t, x, tau_mesh, play, flank = _simulate(FRICTIONLESS, h=h, T=0.1, delta_dot0=0.5)
    E = _energy(FRICTIONLESS, x, play)
    J_eff = 1.0 / (1.0 / FRICTIONLESS.reflected_inertia + 1.0 / J_LINK)
    h_omega = h * math.sqrt(FRICTIONLESS.mesh_stiffness / J_eff)
    crossings = np.count_nonzero(np.diff(flank[flank != 0.0]) != 0.0)
    assert crossings >= 5  # the run really crosses the play many times (9 here)
    assert np.abs(E - E[0]).max() <= 0.5 * h_omega * E[0]
    # ... and the error is not drift: the last tenth is no worse than the first tenth.
    k = len(E) // 10
    drift_end = np.abs(E[-k:] - E[0]).max()
    assert drift_end <= DRIFT_FACTOR * np.abs(E[:k] - E[0]).max() + ENERGY_FLOOR_J


def test_contact_torque_never_pulls_when_the_teeth_separate():
    # Strong damping and the teeth separating fast from a small deflection on flank +1: the
    # classical dead zone k (delta - b/2) + c delta_dot is negative here (it would pull the
    # teeth together); the mesh torque must stay >= 0 on flank +1 and <= 0 on flank -1.
    damped = replace(FRICTIONLESS, mesh_damping=5.0)
    half = 0.5 * damped.backlash
    t, x, tau_mesh, play, flank = _simulate(
        damped, h=1.0e-5, T=0.05, delta0=half + 1.0e-4, delta_dot0=-0.6
    )
    delta_dot = x[2] / damped.gear_ratio - x[3]
    classical = np.where(
        play > half,
        damped.mesh_stiffness * (play - half) + damped.mesh_damping * delta_dot,
        damped.mesh_stiffness * (play + half) + damped.mesh_damping * delta_dot,
    )
    on_pos, on_neg = flank > 0, flank < 0
    assert on_pos.any() and on_neg.any()  # both flanks are reached
    # The scenario exercises the defect: the classical law has the pulling sign on some samples.
    assert np.any(classical[on_pos] < 0.0) or np.any(classical[on_neg] > 0.0)
    assert np.all(tau_mesh[on_pos] >= 0.0) and np.all(tau_mesh[on_neg] <= 0.0)
    assert np.all(tau_mesh[flank == 0.0] == 0.0)


def test_positive_motor_torque_loads_flank_plus_one_and_momentum_balances():
    # A positive motor torque from rest closes the gap on flank +1 (the flank that carries
    # positive tau_i) and never reaches flank -1. Each body's angular momentum equals the
    # impulse of the torques on it: the discrete step applies the logged torque of step n over
    # [t_n, t_n+1], so J_l omega_l = h sum(tau_mesh) and I_r omega_r = u t - h sum(tau_mesh) / N
    # to rounding (~n eps of the momentum).
    damped = replace(FRICTIONLESS, mesh_damping=DRIVE.mesh_damping)
    h, u = 1.0e-4, 0.02
    t, x, tau_mesh, play, flank = _simulate(damped, h=h, T=0.1, u=u)
    assert set(np.unique(flank)) == {0.0, 1.0} and np.all(tau_mesh >= 0.0)
    assert flank[-1] == 1.0 and tau_mesh[-1] > 0.0
    impulse = h * np.concatenate(([0.0], np.cumsum(tau_mesh[:-1])))
    p_link, p_rotor = J_LINK * x[3], damped.rotor_inertia * x[2]
    tol = MOMENTUM_RTOL * max(np.abs(p_link).max(), u * t[-1])
    np.testing.assert_allclose(p_link, impulse, rtol=0, atol=tol)
    np.testing.assert_allclose(p_rotor, u * t - impulse / damped.gear_ratio, rtol=0, atol=tol)


def test_stability_limit_refuses_a_too_large_step():
    mesh = replace(DRIVE, coulomb=0.0)  # the mesh's own limit (the friction's is below)
    h_crit = mesh_critical_step(mesh, J_LINK)
    # The critical step is where the explicit step's amplification matrix for the in-contact
    # oscillator, v+ = v + h (-k q - c v) / J, q+ = q + h v+, reaches spectral radius 1.
    J_eff = 1.0 / (1.0 / mesh.reflected_inertia + 1.0 / J_LINK)
    k, c = mesh.mesh_stiffness / J_eff, mesh.mesh_damping / J_eff

    def radius(h):
        A = np.array([[1.0 - h * h * k, h - h * h * c], [-h * k, 1.0 - h * c]])
        return max(abs(np.linalg.eigvals(A)))

    assert radius(0.999 * h_crit) <= 1.0 < radius(1.001 * h_crit)
    check_time_step([mesh], [J_LINK], MESH_STEP_SAFETY * h_crit * 0.999)
    with pytest.raises(SimulationError) as info:
        check_time_step([mesh], [J_LINK], MESH_STEP_SAFETY * h_crit * 1.01)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("drive 1:") and "h sqrt(k / J_eff)" in msg
    # Building the system on a plant with that step refuses too, before any run.
    plant = MultibodyPlant(time_step=0.9 * h_crit)
    _, jr, _ = add_rotor(plant, name="rotor", drive=mesh, frame=plant.world_frame())
    body = plant.AddRigidBody("link", SpatialInertia(1.0, np.zeros(3), UnitInertia(1, 1, 1)))
    jl = plant.AddJoint(RevoluteJoint("j", plant.world_frame(), body.body_frame(), [0, 0, 1.0]))
    plant.Finalize()
    with pytest.raises(SimulationError, match="stability limit"):
        gear_drives_for(
            plant, drives=[mesh], rotor_joints=[jr], link_joints=[jl], link_inertias=[J_LINK]
        )


def test_friction_step_limit_refuses_a_step_where_the_smooth_coulomb_law_chatters():
    """An explicit step of the rotor alone near rest, w+ = w - h (c / omega_s) w / I_r, is
    monotone (no sign flip) for h <= omega_s I_r / c and the limit keeps half of that."""
    d = DRIVE
    slope = d.coulomb / (d.stiction_velocity * d.rotor_inertia)  # 1/s
    h_f = friction_step_limit(d)
    assert 1.0 - h_f * slope == pytest.approx(0.5, rel=1e-12)  # half-way to the sign flip
    check_time_step([d], [J_LINK], 0.999 * h_f)
    with pytest.raises(SimulationError, match="smooth Coulomb law") as info:
        check_time_step([d], [J_LINK], 1.01 * h_f)
    assert "\n" not in str(info.value) and "stiction_velocity" in str(info.value)


def test_a_drive_without_rotor_inertia_cannot_be_simulated():
    rigid = Drive(gear_ratio=10.0, rotor_inertia=0.0, backlash=0.0, mesh_stiffness=1.0e3)
    with pytest.raises(SimulationError, match="rotor_inertia > 0"):
        check_time_step([rigid], [J_LINK], 1.0e-4)


#: The rotor alone: a play so large that it never meets a flank in these runs, no mesh damping.
FREE_ROTOR = replace(FRICTIONLESS, backlash=100.0)


def test_coulomb_friction_stops_the_rotor_in_the_analytic_time_without_chatter():
    # Coulomb only: omega_r(t) = omega0 - (c / I_r) t until it stops at t_stop = I_r omega0 / c.
    d = replace(FREE_ROTOR, coulomb=0.01)
    h, omega0 = 1.0e-4, 50.0
    t, x, *_ = _simulate(d, h=h, T=0.06, delta_dot0=omega0 / d.gear_ratio)
    w = x[2]
    decel = d.coulomb / d.rotor_inertia
    t_stop = omega0 / decel
    w_s = d.stiction_velocity
    # While omega_r >> omega_s, tanh(omega_r / omega_s) = 1 to below 1e-8 (omega_r > 10 omega_s)
    # and an explicit step integrates a constant deceleration exactly: rounding only.
    fast = omega0 - decel * t > 10.0 * w_s
    np.testing.assert_allclose(
        w[fast], omega0 - decel * t[fast], rtol=0, atol=COULOMB_SPEED_RTOL * omega0
    )
    # After the stop: no sign change (no chatter), decaying to rest within a few steps.
    assert np.all(w >= 0.0)
    # Near rest the law is a damper of slope c / omega_s: one step multiplies the speed by
    # rho = 1 - h c / (omega_s I_r) (0.86 here), so it is below AT_REST_SHARE omega_s within
    # log(AT_REST_SHARE) / log(rho) steps of reaching omega_s; 10 steps more for the approach.
    rho = 1.0 - h * d.coulomb / (w_s * d.rotor_inertia)
    settle = math.ceil(math.log(AT_REST_SHARE) / math.log(rho)) + 10
    assert np.all(w[t > t_stop + settle * h] < AT_REST_SHARE * w_s)


def test_viscous_friction_decays_the_rotor_exponentially():
    d = replace(FREE_ROTOR, viscous=1.0e-5)
    h, omega0, T = 1.0e-4, 50.0, 0.5
    t, x, *_ = _simulate(d, h=h, T=T, delta_dot0=omega0 / d.gear_ratio)
    lam = d.viscous / d.rotor_inertia
    # The explicit step's (1 - h lam)^n against exp(-lam t): relative error ~ n (h lam)^2 / 2
    # = t lam^2 h / 2, 5e-5 at the end here; tolerance twice that.
    np.testing.assert_allclose(x[2], omega0 * np.exp(-lam * t), rtol=T * lam**2 * h, atol=0)
