"""Drives in Drake: rotor inertia and gear ratio on the actuators, against the screw formulation.

Drake's JointActuator adds the reflected inertia rho^2 I_r to its joint's diagonal of the mass
matrix and takes the actuation input as the joint-side torque ("Actuation inputs and actuation
effort limits are taken to be in joint coordinates (they are not affected by the actuator gear
ratio)", MultibodyPlant's documentation). Friction is not part of Drake's reference.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint, SpatialInertia, UnitInertia

from rrr_drake.description.drive import Drive
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset
from rrr_drake.dynamics.drives import (
    drake_actuated_accelerations,
    joint_torques,
    reflected_inertias,
    rotor_wrench,
    without_drives,
)
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques
from rrr_drake.reference.drake_model import ModelNames, make_plant
from rrr_drake.reference.drake_reference import DrakeReference
from rrr_drake.verification import B_TOL, DEFAULT_CASES_DIR, run_verification

#: Drake's mass matrix with and without rotors: the difference is exactly rho^2 I_r on the
#: diagonal (one addition per entry), so it agrees to rounding of the ~0.02-0.1 kg m^2 entries.
MASS_MATRIX_ATOL = 1.0e-15
#: One revolute joint: vdot = u / (I + rho^2 I_r) from Drake's forward dynamics, rounding only.
FORWARD_RTOL = 1.0e-14
#: J^T (tau + N^2 I_r thetaddot) against Drake's b with rotors, relative to max |b|: two exact
#: formulations (1.2e-15 measured, the null-space move of 3 N m included); the verify suite's
#: B_TOL (1e-12) applies as it does to b itself.
WRENCH_RTOL = B_TOL
#: Drake's actuated accelerations (from its v-dot) against the screw's thetaddot, relative to
#: the largest: 8e-16 measured; B_TOL again.
ACCELERATION_RTOL = B_TOL
#: The drive cases of verify/cases.
DRIVE_CASES = ("4rrr-geared-circle", "3rrr-geared-paper", "asym4-geared-mixed")


def test_drake_adds_reflected_inertia_to_the_actuated_joints_only():
    mech = load_mechanism("4rrr-geared")
    names = ModelNames(mech.n)
    plants = {key: make_plant(m) for key, m in (("geared", mech), ("plain", without_drives(mech)))}
    q = DrakeReference(mech).positions(np.array([[0.01, -0.02, 0.1]]))[0]
    M = {}
    for key, (plant, _) in plants.items():
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q)
        M[key] = plant.CalcMassMatrix(ctx)
    plant, model = plants["geared"]
    v1 = [plant.GetJointByName(names.joint(i, 1), model).velocity_start() for i in range(1, 5)]
    expected = np.zeros_like(M["plain"])
    expected[v1, v1] = reflected_inertias(mech)
    np.testing.assert_allclose(M["geared"] - M["plain"], expected, rtol=0, atol=MASS_MATRIX_ATOL)
    for i in range(1, mech.n + 1):
        a = plant.GetJointActuatorByName(names.joint(i, 1), model)
        d = mech.chains[i - 1].drive
        assert (a.default_gear_ratio(), a.default_rotor_inertia()) == (
            d.gear_ratio,
            d.rotor_inertia,
        )


def test_drake_applies_the_actuation_input_as_the_joint_side_torque():
    # One body (I = 0.03 kg m^2 about its axis) on a revolute joint with a rotor: Drake's forward
    # dynamics under u must give the acceleration that joint_torques inverts, u = tau + rho^2
    # I_r thetaddot with tau = I thetaddot the torque that reaches the body.
    d = Drive(gear_ratio=20.0, rotor_inertia=5.0e-5, backlash=0.0, mesh_stiffness=1.0)
    plant = MultibodyPlant(time_step=0.0)
    body = plant.AddRigidBody("b", SpatialInertia(1.0, np.zeros(3), UnitInertia(0.02, 0.02, 0.03)))
    joint = plant.AddJoint(RevoluteJoint("j", plant.world_frame(), body.body_frame(), [0, 0, 1]))
    act = plant.AddJointActuator("a", joint)
    act.set_default_rotor_inertia(d.rotor_inertia)
    act.set_default_gear_ratio(d.gear_ratio)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    u = 0.7
    plant.get_actuation_input_port().FixValue(ctx, [u])
    vdot = plant.get_generalized_acceleration_output_port().Eval(ctx)[0]
    mech = load_mechanism("3rrr")  # any mechanism: joint_torques only needs per-chain drives
    mech = replace(mech, chains=tuple(replace(c, drive=d) for c in mech.chains))
    tau_body = 0.03 * vdot
    u_back = joint_torques(mech, np.full((1, 3), tau_body), np.full((1, 3), vdot))[0, 0]
    assert u_back == pytest.approx(u, rel=FORWARD_RTOL)
    assert vdot == pytest.approx(u / (0.03 + d.reflected_inertia), rel=FORWARD_RTOL)


@pytest.mark.parametrize("name", ["4rrr-geared", "3rrr-geared"])
def test_any_output_allocation_plus_reflected_inertia_balances_drakes_wrench(name):
    # J^T (tau + N^2 I_r thetaddot) = b_Drake(rotors) for every tau with J^T tau = b_screw (the
    # min-norm one and one moved along the null space): the output-equivalent motor torque of
    # the id formula is what Drake's geared actuators take.
    mech = load_mechanism(name)
    traj = preset("circle", period=0.5, n_samples=101)
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    ref = DrakeReference(mech)
    res = ref.solve_trajectory(traj)
    tau = min_norm_torques(dyn.J, dyn.b)
    candidates = [tau]
    if mech.n > 3:
        _, _, vt = np.linalg.svd(np.swapaxes(dyn.J, 1, 2))
        candidates.append(tau + 3.0 * vt[:, -1, :])  # a null-space move of 3 N m
    scale = np.abs(res.b).max()
    for t in candidates:
        lhs = np.einsum("kij,ki->kj", res.J, joint_torques(mech, t, dyn.theta_ddot))
        np.testing.assert_allclose(lhs, res.b, rtol=0, atol=WRENCH_RTOL * scale)
    # The rotors matter here: without them the wrenches differ by far more than the tolerance.
    assert np.abs(rotor_wrench(mech, dyn.J, dyn.theta_ddot)).max() > 1e6 * WRENCH_RTOL * scale
    # Drake's own actuated accelerations are the screw's.
    np.testing.assert_allclose(
        drake_actuated_accelerations(ref, res),
        dyn.theta_ddot,
        rtol=0,
        atol=ACCELERATION_RTOL * np.abs(dyn.theta_ddot).max(),
    )


def test_verify_passes_the_drive_cases():
    paths = [DEFAULT_CASES_DIR / f"{c}.toml" for c in DRIVE_CASES]
    report = run_verification(paths, progress=False, max_samples=101, sim_studies=False)
    assert [c.name for c in report.cases] == list(DRIVE_CASES)
    for case in report.cases:
        assert {r.check for r in case.checks} >= {
            "J",
            "b",
            "tau",
            "force-balance",
            "audit-gear-ratio",
        }
        assert case.passed, [(r.check, r.max_rel, r.tol) for r in case.checks if not r.passed]
