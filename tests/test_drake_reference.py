"""The Drake reference on single samples, against independent computations.

* J and V (the whole velocity map) against central differences of the tree positions q(x)
  that seed Drake (closed-form IK), and vdot against central differences of v along time;
* b against the screw formulation on random poses, twists, accelerations, gravity and wrenches;
* the loop forces against the platform's own Newton-Euler equations;
* Drake's kinetic energy against the screw module's;
* loop residuals and the bad-input errors (a model that does not match, an unreachable pose).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rrr_drake.cli import main
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import circle, preset
from rrr_drake.dynamics.kinematics import cross2, perp, rotation
from rrr_drake.dynamics.screw import inverse_dynamics, kinetic_energy, min_norm_torques
from rrr_drake.errors import DrakeModelError, UnreachablePoseError
from rrr_drake.reference.drake_model import ModelNames, make_sdf
from rrr_drake.reference.drake_reference import (
    LOOP_CLOSURE_TOLERANCE,
    DrakeIDResult,
    DrakeReference,
)
from rrr_drake.verification import REPO_ROOT

#: Step (m, rad) of the 5-point central differences of q(x): truncation h^4 q^(5) / 30 with
#: q^(5) ~ 1/L^5 for L ~ 0.1 m lengths is ~1e-14 of J, rounding eps q / h ~ 1e-13 of J.
DX = 1e-4
#: J, V against those differences, relative to max |V|: ~1e-11 measured; 1e-9 allowed.
FD_RTOL = 1e-9
#: Time step of the 5-point differences of v(t) on the 0.5 s circle (frequencies <= ~60
#: rad/s): truncation (60 h)^4 / 30 ~ 4e-10, rounding eps / h ~ 2e-12, relative to |vdot|.
DT = 1e-4
VDOT_RTOL = 1e-8
#: Two exact formulations of the same quantity, relative per sample (as the verify J, b rows):
#: J and b agree to ~1e-15 (1.1e-15 measured), far inside.
EXACT_RTOL = 1e-12
#: tau = (J^T)^+ b from each side: the J, b differences amplified by up to cond(J) (<= ~30 on
#: these samples), 1.4e-15 measured; EXACT_RTOL times that amplification, rounded up.
TAU_RTOL = 1e-11
#: cond(J) from Drake's J against the screw module's: the same closed form on J's that agree to
#: EXACT_RTOL, amplified by up to ~cond (<= ~30 here): 3.6e-14 relative measured.
COND_RTOL = 1e-10
#: Platform Newton-Euler from Drake's loop forces, relative to the largest term: the forces come
#: from one linear solve on cond(J) <= ~30 poses (3.3e-15 on F, 3.8e-14 on the moment measured;
#: the moment adds lever arms of ~0.1 m, hence the looser bound).
NEWTON_EULER_FORCE_RTOL = 1e-11
NEWTON_EULER_MOMENT_RTOL = 1e-10
#: Loop residuals of Drake's kinematics at IK-closed states, rounding only: position on 0.2 m
#: links (1.7e-16 m measured), velocity on ~1 m/s (3.3e-16 m/s), acceleration on ~50 m/s^2
#: (8.8e-15 m/s^2); the force balance relative to max |tau_tree| (5.1e-16 measured).
LOOP_POSITION_TOL = 1e-15  # m
LOOP_VELOCITY_TOL = 1e-13  # m/s
LOOP_ACCELERATION_TOL = 1e-11  # m/s^2
FORCE_RESIDUAL_RTOL = 1e-11
#: Drake's unwrapped theta1 against the closed-form IK, modulo 2 pi: both atan2 of the same
#: points, rounding of |theta| <~ 2 pi only (2.4e-16 rad measured).
ANGLE_TOL = 1e-12  # rad
#: The id CSV keeps 12 significant digits (%.12g): half a unit in the 12th digit is 5e-12
#: relative, per value or of the column's largest magnitude.
CSV_RTOL = 1e-11
#: A model slip the loop check must catch: link 2 of one chain 1 um longer than the mechanism's.
MODEL_SLIP = 1e-6  # m
#: Seeded random samples per mechanism.
N_RANDOM = 25


def _rng():
    return np.random.default_rng(20140301)


def _mech(spec, gravity=(0.0, 0.0)):
    m = load_mechanism(spec if spec in ("4rrr", "3rrr") else REPO_ROOT / spec)
    return replace(m, gravity=gravity)


def _random_samples(rng, n):
    x = np.column_stack((rng.uniform(-0.03, 0.03, (n, 2)), rng.uniform(-0.3, 0.3, n)))
    xi = np.column_stack((rng.uniform(-1, 1, (n, 2)), rng.uniform(-3, 3, n)))
    xi_dot = np.column_stack((rng.uniform(-20, 20, (n, 2)), rng.uniform(-50, 50, n)))
    wrench = np.column_stack((rng.uniform(-5, 5, (n, 2)), rng.uniform(-0.5, 0.5, n)))
    return x, xi, xi_dot, wrench


def _rel(a, b):
    a = np.asarray(a).reshape(len(a), -1)
    b = np.asarray(b).reshape(len(b), -1)
    return float((np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)).max())


@pytest.fixture(scope="module")
def ref4():
    return DrakeReference(load_mechanism("4rrr"))


@pytest.mark.parametrize("spec", ["4rrr", "3rrr", "verify/mechanisms/asym4.toml"])
def test_velocity_map_against_finite_differences_of_positions(spec):
    ref = DrakeReference(_mech(spec))
    x0 = np.array([0.012, -0.007, 0.15])
    res = ref.solve(x0, np.zeros(3), np.zeros(3))
    V_fd = np.empty((ref.nv, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = DX
        q = {k: ref.positions(x0 + k * e, continuous=False)[0] for k in (-2, -1, 1, 2)}
        V_fd[:, j] = (8 * (q[1] - q[-1]) - (q[2] - q[-2])) / (12 * DX)
    scale = np.abs(V_fd).max()
    assert np.abs(res.V[0] - V_fd).max() / scale < FD_RTOL
    # rows of the actuated joints i1, found by name in Drake's plant
    names = ModelNames(ref.mech.n)
    v1 = [
        ref.plant.GetJointByName(names.joint(i, 1)).velocity_start()
        for i in range(1, 1 + ref.mech.n)
    ]
    J_fd = V_fd[v1]
    assert np.abs(res.J[0] - J_fd).max() / np.abs(J_fd).max() < FD_RTOL


def test_accelerations_against_finite_differences_of_velocities():
    mech = _mech("verify/mechanisms/asym4.toml")
    ref = DrakeReference(mech)
    traj = circle(period=0.5, n_samples=5)
    res = ref.solve_trajectory(traj)

    def v_at(t):
        x, xi, _ = traj.at(t)
        q, V = ref.velocity_map(x)
        return np.einsum("nij,nj->ni", V, xi)

    v = {k: v_at(traj.t + k * DT) for k in (-2, -1, 1, 2)}
    vdot_fd = (8 * (v[1] - v[-1]) - (v[2] - v[-2])) / (12 * DT)
    assert _rel(res.vdot, vdot_fd) < VDOT_RTOL


@pytest.mark.parametrize(
    "spec, gravity",
    [
        ("4rrr", (0.0, -9.81)),
        ("3rrr", (3.0, -8.0)),
        ("verify/mechanisms/asym4.toml", (1.0, -9.0)),
        ("verify/mechanisms/com_offset4.toml", (0.0, -9.81)),
        ("verify/mechanisms/sym5.toml", (-2.0, 4.0)),
    ],
)
def test_b_and_tau_against_the_screw_formulation(spec, gravity):
    mech = _mech(spec, gravity)
    x, xi, xi_dot, wrench = _random_samples(_rng(), N_RANDOM)
    res = DrakeReference(mech).solve(x, xi, xi_dot, wrench)
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, continuous=False)
    assert _rel(dyn.J, res.J) < EXACT_RTOL
    assert _rel(dyn.b, res.b) < EXACT_RTOL
    assert _rel(dyn.theta_dot, res.theta_dot) < EXACT_RTOL
    assert _rel(min_norm_torques(dyn.J, dyn.b), res.tau) < TAU_RTOL
    np.testing.assert_allclose(res.cond, dyn.cond, rtol=COND_RTOL)


def test_tau_solves_the_projected_equation_with_minimum_norm(ref4):
    """Residuals of the reference's own solve: J^T tau = b, and tau orthogonal to null(J^T)
    (from numpy's SVD, an independent null space)."""
    x, xi, xi_dot, wrench = _random_samples(_rng(), N_RANDOM)
    res = ref4.solve(x, xi, xi_dot, wrench)
    Jt_tau = np.einsum("nij,ni->nj", res.J, res.tau)
    assert _rel(Jt_tau, res.b) < EXACT_RTOL
    # Minimum norm: tau lies in the range of J, i.e. orthogonal to the null space of J^T.
    for k in range(N_RANDOM):
        null = np.linalg.svd(res.J[k].T)[2][3:]
        assert np.abs(null @ res.tau[k]).max() < EXACT_RTOL * np.abs(res.tau[k]).max()


def test_loop_forces_balance_the_platform():
    """Newton-Euler of the platform alone: m a_c = m g + F_ext - sum lambda_i, and moments."""
    mech = _mech("verify/mechanisms/com_offset4.toml", (0.5, -9.81))
    x, xi, xi_dot, wrench = _random_samples(_rng(), N_RANDOM)
    res = DrakeReference(mech).solve(x, xi, xi_dot, wrench)
    p = mech.platform
    r_c = np.einsum("nij,j->ni", rotation(x[:, 2]), np.array(p.com))
    a_c = xi_dot[:, :2] + xi_dot[:, 2, None] * perp(r_c) - xi[:, 2, None] ** 2 * r_c
    s = np.einsum("nij,cj->nci", rotation(x[:, 2]), mech.attach)
    f_chain = -res.loop_forces  # chain i on the platform at C_i
    F = p.mass * mech.gravity_vector + wrench[:, :2] + f_chain.sum(axis=1)
    M = (
        wrench[:, 2]
        + cross2(s, f_chain).sum(axis=1)
        + cross2(r_c, p.mass * np.asarray(mech.gravity_vector))
    )
    M_inertia = p.inertia * xi_dot[:, 2] + p.mass * cross2(r_c, a_c)  # about O'
    assert _rel(F, p.mass * a_c) < NEWTON_EULER_FORCE_RTOL
    assert _rel(M[:, None], M_inertia[:, None]) < NEWTON_EULER_MOMENT_RTOL


def test_kinetic_energy_against_the_screw_module():
    mech = _mech("verify/mechanisms/asym4.toml")
    x, xi, xi_dot, _ = _random_samples(_rng(), N_RANDOM)
    T = DrakeReference(mech).kinetic_energy(x, xi)
    dyn = inverse_dynamics(mech, x, xi, xi_dot, continuous=False)
    np.testing.assert_allclose(T, kinetic_energy(mech, dyn, xi), rtol=EXACT_RTOL)


def test_residuals_are_at_rounding_level(ref4):
    """Residuals of Drake's kinematics and force balance at the reference's own states."""
    x, xi, xi_dot, wrench = _random_samples(_rng(), N_RANDOM)
    res = ref4.solve(x, xi, xi_dot, wrench)
    assert isinstance(res, DrakeIDResult) and res.n_samples == N_RANDOM
    assert res.loop_position_residual.max() < LOOP_POSITION_TOL
    assert res.loop_velocity_residual.max() < LOOP_VELOCITY_TOL
    assert res.loop_acceleration_residual.max() < LOOP_ACCELERATION_TOL
    assert res.force_residual.max() < FORCE_RESIDUAL_RTOL * np.abs(res.tau_tree).max()
    assert res.loop_forces.shape == (N_RANDOM, 4, 2)
    assert np.all(res.gravity_power == 0.0)  # the 4rrr preset's plane is horizontal


def test_external_power_against_drake_generalized_forces(ref4):
    """external_power (wrench . xi_p) against Drake's generalized forces of that wrench . v."""
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.tree import MultibodyForces

    x, xi, xi_dot, wrench = _random_samples(_rng(), N_RANDOM)
    res = ref4.solve(x, xi, xi_dot, wrench)
    plant = ref4.plant
    ctx = plant.CreateDefaultContext()
    platform = plant.GetBodyByName("platform")
    P = np.empty(N_RANDOM)
    for k in range(N_RANDOM):
        plant.SetPositionsAndVelocities(ctx, np.concatenate((res.q[k], res.v[k])))
        forces = MultibodyForces(plant)
        f = SpatialForce([0.0, 0.0, wrench[k, 2]], [wrench[k, 0], wrench[k, 1], 0.0])
        platform.AddInForce(ctx, np.zeros(3), f, plant.world_frame(), forces)
        P[k] = plant.CalcGeneralizedForces(ctx, forces) @ res.v[k]
    np.testing.assert_allclose(res.external_power, P, rtol=EXACT_RTOL, atol=0)


def test_gravity_power_against_the_rate_of_drake_potential_energy():
    """gravity_power = -dU/dt with U Drake's CalcPotentialEnergy along the trajectory."""
    ref = DrakeReference(_mech("verify/mechanisms/asym4.toml", gravity=(2.0, -9.6)))
    traj = circle(period=0.5, n_samples=7)
    res = ref.solve_trajectory(traj)
    plant, ctx = ref.plant, ref.plant.CreateDefaultContext()

    def U_at(t):
        q = ref.positions(traj.at(t)[0], continuous=False)
        out = np.empty(len(t))
        for k in range(len(t)):
            plant.SetPositions(ctx, q[k])
            out[k] = plant.CalcPotentialEnergy(ctx)
        return out

    U = {k: U_at(traj.t + k * DT) for k in (-2, -1, 1, 2)}
    dU = (8 * (U[1] - U[-1]) - (U[2] - U[-2])) / (12 * DT)
    assert np.abs(res.gravity_power + dU).max() <= VDOT_RTOL * np.abs(dU).max()


def test_chain_points_against_the_closed_form_ik():
    """Drake's frame positions of O_i, B_i and both sides of C_i against the IK's own points,
    and their velocities at the solved v against the platform twist (C_i on the platform)."""
    from rrr_drake.dynamics.kinematics import inverse_kinematics

    mech = _mech("verify/mechanisms/asym4.toml")
    ref = DrakeReference(mech)
    x, xi, xi_dot, _ = _random_samples(_rng(), N_RANDOM)
    res = ref.solve(x, xi, xi_dot)
    pts = ref.chain_points(res.q, res.v, res.vdot)
    ik = inverse_kinematics(mech, x, continuous=False)
    np.testing.assert_allclose(
        pts.p_WO[..., :2], np.broadcast_to(mech.base, ik.p_WB.shape), atol=LOOP_POSITION_TOL
    )
    for got in (pts.p_WB, pts.p_Wtip, pts.p_WC):
        assert np.all(got[..., 2] == 0.0)  # the plane of motion
    np.testing.assert_allclose(pts.p_WB[..., :2], ik.p_WB, rtol=0, atol=LOOP_POSITION_TOL)
    np.testing.assert_allclose(pts.p_Wtip[..., :2], ik.p_WC, rtol=0, atol=LOOP_POSITION_TOL)
    np.testing.assert_allclose(pts.p_WC[..., :2], ik.p_WC, rtol=0, atol=LOOP_POSITION_TOL)
    v_C = xi[:, None, :2] + xi[:, 2, None, None] * perp(ik.s_W)  # rigid platform
    np.testing.assert_allclose(pts.v_WC[..., :2], v_C, rtol=0, atol=LOOP_VELOCITY_TOL)
    np.testing.assert_allclose(pts.v_Wtip[..., :2], v_C, rtol=0, atol=LOOP_VELOCITY_TOL)
    assert pts.a_WB.shape == (N_RANDOM, mech.n, 3)
    with pytest.raises(ValueError, match="vdot needs v"):
        ref.chain_points(res.q, vdot=res.vdot)


def test_theta1_is_unwrapped_along_the_samples(ref4):
    traj = circle(phi_amplitude=0.6, n_samples=201)  # chain 4 crosses theta = +-pi
    res = ref4.solve_trajectory(traj)
    # steps of the true angles are <= 0.011 rad at 201 samples; a wrap would be a 2 pi step
    assert np.abs(np.diff(res.theta1, axis=0)).max() < 0.1
    dyn = inverse_dynamics(ref4.mech, traj.x, traj.xi, traj.xi_dot, continuous=False)
    wrapped = np.angle(np.exp(1j * (res.theta1 - dyn.poses.theta1)))
    assert np.abs(wrapped).max() < ANGLE_TOL
    assert res.theta1[:, 3].max() - res.theta1[:, 3].min() < np.pi


def test_a_model_that_does_not_match_fails_the_loop_check():
    mech = load_mechanism("4rrr")
    c = mech.chains[2]
    longer = replace(c, link2=replace(c.link2, length=c.link2.length + MODEL_SLIP))
    other = replace(mech, chains=mech.chains[:2] + (longer,) + mech.chains[3:])
    ref = DrakeReference(mech, sdf_text=make_sdf(other))
    with pytest.raises(DrakeModelError) as exc:
        ref.solve_trajectory(preset("paper", n_samples=3))
    msg = str(exc.value)
    assert "chain 3" in msg and f"{MODEL_SLIP:g} m" in msg and "\n" not in msg
    assert LOOP_CLOSURE_TOLERANCE < MODEL_SLIP


def test_the_committed_sdf_gives_the_same_reference(tmp_path):
    from rrr_drake.reference.drake_model import committed_sdf_path

    traj = preset("circle", n_samples=7)
    a = DrakeReference(load_mechanism("4rrr"), sdf_path=committed_sdf_path("4rrr"))
    b = DrakeReference(load_mechanism("4rrr"))
    np.testing.assert_array_equal(a.solve_trajectory(traj).b, b.solve_trajectory(traj).b)
    with pytest.raises(DrakeModelError, match="cannot read"):
        DrakeReference(load_mechanism("4rrr"), sdf_path=tmp_path / "missing.sdf")


def test_a_model_of_another_mechanism_is_rejected():
    with pytest.raises(DrakeModelError, match="chain 4"):
        DrakeReference(load_mechanism("4rrr"), sdf_text=make_sdf(load_mechanism("3rrr")))
    renamed = make_sdf(load_mechanism("3rrr")).replace('name="joint21"', 'name="motor2"')
    with pytest.raises(DrakeModelError, match="lacks an element.*joint21"):
        DrakeReference(load_mechanism("3rrr"), sdf_text=renamed)
    with pytest.raises(DrakeModelError, match="does not parse"):
        DrakeReference(load_mechanism("3rrr"), sdf_text="<sdf version='1.7'>")


def test_a_model_without_its_ball_constraint_is_rejected():
    text = make_sdf(load_mechanism("3rrr"))
    start = text.index("    <drake:ball_constraint>")
    end = text.index("</drake:ball_constraint>\n", start) + len("</drake:ball_constraint>\n")
    with pytest.raises(DrakeModelError) as exc:
        DrakeReference(load_mechanism("3rrr"), sdf_text=text[:start] + text[end:])
    assert "chain 1" in str(exc.value)


def test_an_unreachable_pose_names_the_chain(ref4):
    with pytest.raises(UnreachablePoseError, match="chain 2"):
        ref4.solve([0.3, 0.0, 0.0], np.zeros(3), np.zeros(3))


def test_bad_shapes_are_rejected(ref4):
    with pytest.raises(ValueError, match="xi"):
        ref4.solve(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros((2, 3)))


def test_the_module_does_not_use_the_screw_code():
    path = Path(
        __import__("rrr_drake.reference.drake_reference").reference.drake_reference.__file__
    )
    tree = ast.parse(path.read_text())
    imported = {
        node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module
    } | {a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
    assert not any("screw" in m for m in imported)
    code = (
        "import sys\n"
        "from rrr_drake.reference.drake_reference import DrakeReference\n"
        "from rrr_drake.description.mechanism import load_mechanism\n"
        "from rrr_drake.description.trajectory import preset\n"
        "DrakeReference(load_mechanism('3rrr')).solve_trajectory(preset('paper', n_samples=3))\n"
        "print('rrr_drake.dynamics.screw' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )  # the timeout (s) only bounds a hang
    assert out.stdout.strip() == "False"


def test_cli_id_formulation_drake_matches_screw(tmp_path, capsys):
    a, b = tmp_path / "drake.csv", tmp_path / "screw.csv"
    assert main(["id", "-m", "3rrr", "-t", "circle", "--formulation", "drake", "-o", str(a)]) == 0
    assert main(["id", "-m", "3rrr", "-t", "circle", "-o", str(b)]) == 0
    assert "formulation drake" in capsys.readouterr().out
    da = np.loadtxt(a, delimiter=",", skiprows=1)
    db = np.loadtxt(b, delimiter=",", skiprows=1)
    assert a.read_text().splitlines()[0] == b.read_text().splitlines()[0]
    # The CSV keeps 12 significant digits.
    np.testing.assert_allclose(da, db, rtol=CSV_RTOL, atol=CSV_RTOL * np.abs(db).max())
