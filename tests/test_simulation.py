"""Drake-simulated runs: consistent start, order in h, tracking, loops, preload, stops."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from sample_mechanisms import asymmetric

from rrr_drake.allocation import null_direction
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset, trajectory_to_csv
from rrr_drake.dynamics.kinematics import inverse_kinematics, screw_jacobian
from rrr_drake.errors import SimulationError
from rrr_drake.reference.drake_model import ModelNames, make_plant
from rrr_drake.simulation import (
    ActualKinematics,
    AllocationSettings,
    Disturbance,
    Gains,
    StateMap,
    build_simulation,
    make_plan,
    run,
    simulate,
    step_count,
)
from rrr_drake.simulation.controllers import step_index
from rrr_drake.studies.sim_studies import (
    DECAY_GAINS,
    DECAY_OFFSET,
    DECAY_STEP,
    DECAY_TOL,
    LEADING_TERM_TOL,
    TORQUE_CHECK_RTOL,
    applied_torque_check,
    decay_deviation,
    relative_tip_acceleration,
)

#: Drake's joint coordinates mapped back to chain poses against the closed-form IK of the same
#: pose: the same angles to rounding, so J agrees to 1e-12 relative of |J| (~10 1/m).
JACOBIAN_RTOL = 1e-12

#: ActualKinematics' one-sample arithmetic against the batched screw_jacobian and
#: null_direction at the same joint angles: the same formulas, cofactors in closed form instead
#: of LAPACK's LU determinants (2e-16 relative measured); 1e-14 of |J| or |B| = 1.
ONE_SAMPLE_RTOL = 1e-14
#: An assembled start: the IK places every loop to rounding of 0.2 m numbers, and the
#: loop-consistent rates make the tip and platform-point velocities agree to rounding.
START_GAP_TOL = 1e-14  # m
START_VEL_TOL = 1e-12  # m/s
#: The platform's pose and twist at the start, as Drake evaluates them, against the ones asked
#: for: the state is set from them, so equal to rounding.
START_POSE_TOL = 1e-15
#: Feedforward error ratio when h halves: first order predicts 2; measured 2.004 (1e-3 -> 5e-4).
HALVING_RATIO = 2.0
HALVING_TOL = 0.1
#: feedforward-pd lags the plan by a h / w (the PD against the stepping's velocity offset
#: a h / 2); measured within 0.1 % at h = 1e-4 s, allowed 2 %.
LAG_PREDICTION_RTOL = 0.02
#: Tracking target, m.
TRACKING_TOL = 1e-4
#: The loop gap of SAP's ball constraints is h^2 |a_rel| once the drift has built up (the
#: first quarter of the run is the build-up); measured within 3 %, allowed 5 %.
LOOP_PREDICTION_RTOL = 0.05
#: Identity: feedback through (J^T)^+ lies in range(J), orthogonal to B(x), so B^T tau_fb is
#: zero to the rounding of |tau| ~ 15 N m.
NO_INTERNAL_FORCE_TOL = 1e-12  # N m
#: The applied torques against the ones rebuilt from Drake's joint reactions: both meet in the
#: SAP step, so they agree to its solve's residual (~1e-9 N m measured).
JOINT_REACTION_TOL = 1e-6  # N m
#: The fault "inverse dynamics at the plan's state" moves the torques by ~5 per cent of their
#: size on the large-offset decay (measured); a million times the check's tolerance is still
#: far below that and far above rounding.
FAULT_FACTOR = 1e6
#: Motor and external work against Drake's kinetic plus potential energy change: SAP
#: dissipates O(h), 0.3 % at 1e-4 s.
ENERGY_RTOL = 0.01
#: Plan from the CSV-sampled circle (Hermite interpolation of 5 ms samples) against the
#: analytic one: |x^(4)| dt^4 / 384 ~ 1e-11 m on the pose (4.4e-11 m measured); the acceleration
#: is the twist spline's derivative, O(dt^2) ~ 1e-5 relative on the torques at worst (3.2e-8 of
#: max |tau| measured).
SAMPLED_POSE_TOL = 1e-10  # m
SAMPLED_TAU_RTOL = 1e-4
#: Slack on the bound |mu - mu_plan| <= |B - B_ref| |tau_plan|: rounding of ~15 N m torques.
MU_BOUND_SLACK = 1e-12  # N m
#: The running summary against the same figure from the kept series: equal up to the order
#: of the floating-point sums (the RMS), ~1e-16 relative.
SUMMARY_RTOL = 1e-12
#: Blocked against one-call allocation: the same closed form per sample with the same
#: tie-break, so equal to rounding of torques up to the 20 N m limits.
BLOCK_RTOL = 1e-12
#: A pulse that drives the open-loop mechanism through a chain's alignment before the end.
BIG_PULSE = Disturbance(start=0.005, duration=0.01, wrench=(0.0, 3000.0, 0.0))


@pytest.fixture(scope="module")
def mech():
    return load_mechanism("4rrr")


@pytest.fixture(scope="module")
def paper():
    return preset("paper")


@pytest.fixture(scope="module")
def ct_run(mech, paper):
    """Computed-torque, paper move, h = 1e-4 s (400 steps)."""
    return simulate(mech, paper, controller="computed-torque", time_step=1e-4)


@pytest.fixture(scope="module")
def pd_run(mech, paper):
    """feedforward-pd, paper move, h = 1e-4 s."""
    return simulate(mech, paper, controller="feedforward-pd", time_step=1e-4)


def _state_map(mech):
    plant, _ = make_plant(mech, time_step=1e-3)
    return plant, StateMap.of(plant, mech.n)


def _acceleration(traj) -> float:
    return float(np.hypot(*traj.xi_dot[0, :2]))


def test_actual_kinematics_reads_drake_joint_coordinates(mech):
    """Drake's q (planar pose, theta_i1, relative theta_i2) read back as the IK's chain poses."""
    plant, smap = _state_map(mech)
    kin = ActualKinematics(mech, smap)
    rng = np.random.default_rng(5)
    x = np.column_stack(
        (rng.uniform(-0.05, 0.05, 20), rng.uniform(-0.05, 0.05, 20), rng.uniform(-0.3, 0.3, 20))
    )
    poses = inverse_kinematics(mech, x, continuous=False)
    J_ref = screw_jacobian(mech, poses).J
    for k in range(len(x)):
        q = np.zeros(smap.nq)
        q[smap.planar_q : smap.planar_q + 3] = x[k]
        q[smap.q1] = poses.theta1[k]
        q[smap.q2] = poses.theta2[k] - poses.theta1[k]
        J, J_theta, B = kin(q)
        scale = np.abs(J_ref[k]).max()
        np.testing.assert_allclose(J, J_ref[k], rtol=0, atol=JACOBIAN_RTOL * scale)
        assert np.all(np.sign(J_theta) == np.sign(J_theta[0]))
        # Identities of the null direction: J^T B = 0, |B| = 1, det [J B] > 0.
        assert np.abs(J.T @ B).max() < JACOBIAN_RTOL * scale
        assert abs(np.linalg.norm(B) - 1) < JACOBIAN_RTOL
        assert np.linalg.det(np.column_stack((J, B))) > 0
        batched = screw_jacobian(mech, kin.poses(q))
        np.testing.assert_allclose(J, batched.J[0], rtol=0, atol=ONE_SAMPLE_RTOL * scale)
        np.testing.assert_allclose(J_theta, batched.J_theta[0], rtol=ONE_SAMPLE_RTOL)
        np.testing.assert_allclose(B, null_direction(batched.J)[0], rtol=0, atol=ONE_SAMPLE_RTOL)


def _assembly_errors(mech, setup):
    """Largest loop gap and tip-vs-platform-point velocity, from Drake's own kinematics."""
    plant = setup.plant
    pc = plant.GetMyContextFromRoot(setup.simulator.get_context())
    names = ModelNames(mech.n)
    W = plant.world_frame()
    P = plant.GetBodyByName(names.platform)
    V_P, X_P = P.EvalSpatialVelocityInWorld(pc), P.EvalPoseInWorld(pc)
    gap = vel = 0.0
    for i in range(mech.n):
        link = plant.GetBodyByName(names.link(i + 1, 2))
        p_tip = plant.CalcPointsPositions(pc, link.body_frame(), [mech.l2[i], 0, 0], W)[:, 0]
        p_C = X_P.multiply(np.r_[mech.attach[i], 0.0])
        gap = max(gap, np.linalg.norm(p_tip - p_C))
        X_L, V_L = link.EvalPoseInWorld(pc), link.EvalSpatialVelocityInWorld(pc)
        v_tip = V_L.Shift(X_L.rotation().multiply([mech.l2[i], 0, 0])).translational()
        v_C = V_P.Shift(X_P.rotation().multiply(np.r_[mech.attach[i], 0.0])).translational()
        vel = max(vel, np.linalg.norm(v_tip - v_C))
    phi = math.atan2(X_P.rotation().matrix()[1, 0], X_P.rotation().matrix()[0, 0])
    pose = np.r_[X_P.translation()[:2], phi]
    return gap, vel, pose, V_P.translational()[:2]


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.002, -0.001, 0.01)])
def test_start_is_assembled_with_loop_consistent_velocities(mech, offset):
    """Drake's own kinematics at the initial state: gaps and relative velocities vanish, and
    the platform sits at the plan's first pose plus the offset."""
    circle = preset("circle")  # moving at t = 0 (the paper move starts at rest)
    plan = make_plan(mech, circle, time_step=1e-3, t_end=0.002)
    setup = build_simulation(mech, plan, controller="feedforward", offset=offset)
    gap, vel, pose, v = _assembly_errors(mech, setup)
    assert gap < START_GAP_TOL and vel < START_VEL_TOL
    np.testing.assert_allclose(pose, plan.x[0] + np.array(offset), rtol=0, atol=START_POSE_TOL)
    np.testing.assert_allclose(v, plan.xi[0, :2], rtol=0, atol=START_POSE_TOL)


def test_feedforward_error_is_first_order_in_h(mech, paper):
    runs = [simulate(mech, paper, controller="feedforward", time_step=h) for h in (1e-3, 5e-4)]
    e = [r.max_position_error for r in runs]
    assert abs(e[0] / e[1] - HALVING_RATIO) < HALVING_TOL
    for r in runs:
        lead = _acceleration(paper) * r.time_step * r.simulated_time / 2
        assert abs(r.max_position_error / lead - 1) < LEADING_TERM_TOL


def test_computed_torque_tracks_within_the_target(ct_run):
    assert ct_run.completed and ct_run.rows == 401
    assert ct_run.max_position_error < TRACKING_TOL


def test_feedforward_pd_lags_by_a_h_over_w(pd_run, paper):
    r = pd_run
    assert r.completed
    predicted = _acceleration(paper) * r.time_step / Gains().w
    assert abs(r.position_error[-1] / predicted - 1) < LAG_PREDICTION_RTOL


def test_loop_gap_is_the_sap_prediction(mech, paper, ct_run):
    r = ct_run
    plan = make_plan(mech, paper, time_step=r.time_step)
    pred = r.time_step**2 * relative_tip_acceleration(mech, plan)
    settled = slice(r.rows // 4, None)
    np.testing.assert_allclose(r.loop_gap[settled], pred[settled], rtol=LOOP_PREDICTION_RTOL)


def test_identity_feedback_is_orthogonal_to_the_null_direction(mech, paper, pd_run):
    """An identity of the construction, not a cross-check: feedforward-pd's feedback is
    (J(x)^T)^+ w, in range(J(x)), so B(x)^T of it is zero to rounding."""
    r = pd_run
    plan = make_plan(mech, paper, time_step=r.time_step)
    _, smap = _state_map(mech)
    kin = ActualKinematics(mech, smap)
    B = np.array([kin(q)[2] for q in r.q])
    tau_fb = r.tau - plan.tau[: r.rows]
    assert np.abs(tau_fb).max() > 1e-3  # the feedback is at work
    assert np.abs(np.einsum("ki,ki->k", B, tau_fb)).max() < NO_INTERNAL_FORCE_TOL


def test_energy_supplied_matches_stored_energy(ct_run):
    assert abs(ct_run.energy_supplied / ct_run.energy_stored - 1) < ENERGY_RTOL


def test_energy_balance_counts_gravity_and_the_external_wrench(mech):
    """Gravity in the plane and a constant planned wrench: the potential energy and the
    wrench's work enter the balance (without them it is off by far more than SAP's loss)."""
    w = (5.0, -3.0, 0.1)
    traj = preset("circle").with_wrench(w)
    heavy = dataclasses.replace(mech, gravity=(0.0, -9.81))
    r = simulate(heavy, traj, controller="computed-torque", time_step=1e-3, t_end=0.3)
    s = r.summary
    assert r.completed and abs(s.external_work) > 0.01 * abs(s.motor_work)
    assert abs(s.potential_last - s.potential_first) > 0.01 * abs(s.motor_work)
    assert abs(r.energy_supplied / r.energy_stored - 1) < ENERGY_RTOL
    assert abs(s.motor_work / r.energy_stored - 1) > 10 * ENERGY_RTOL


def test_preload_is_held(mech, paper):
    """Power allocation (mu >= 0.2 N m): the preload present keeps its sign and its size."""
    settings = AllocationSettings(method="power")
    h = 2.5e-4
    plan = make_plan(mech, paper, time_step=h, allocation=settings)
    _, smap = _state_map(mech)
    kin = ActualKinematics(mech, smap)
    B_ref = null_direction(plan.J)
    for ctrl in ("feedforward-pd", "computed-torque"):
        r = simulate(mech, paper, controller=ctrl, time_step=h, allocation=settings)
        assert r.completed and np.all(r.mu > 0)
        assert np.abs(r.tau - r.tau_reaction).max() < JOINT_REACTION_TOL
        # The preload Drake's mechanism carries: mu_r = B(q)^T tau_r, tau_r from its joint
        # reactions (not B(q)^T u, which equals the command's own construction).
        if ctrl == "feedforward-pd":
            # mu_r - mu_plan = (B(q) - B(x_ref))^T tau_plan + B(q)^T (tau_r - u): the pose's
            # drift (feedback adds nothing along B) plus the SAP residual.
            B = np.array([kin(q)[2] for q in r.q])
            bound = np.linalg.norm(B - B_ref, axis=1) * np.linalg.norm(plan.tau, axis=1)
            assert np.all(r.mu_reaction >= 0.2 - bound - MU_BOUND_SLACK - JOINT_REACTION_TOL)
        else:
            # computed-torque sets B(q)^T u = mu_plan: only the SAP residual is left.
            assert np.abs(r.mu_reaction - r.mu_plan).max() < JOINT_REACTION_TOL
    slow = simulate(mech, preset("preload"), controller="computed-torque", time_step=1e-3,
                    allocation=settings, t_end=0.3)  # fmt: skip
    assert slow.mu_reaction.min() > 0.2 - JOINT_REACTION_TOL
    assert np.all(np.sign(slow.tau_reaction) == np.sign(slow.tau_reaction[0]))


def _inverse_dynamics_at_the_plan_state(setup) -> None:
    """A fault: the computed-torque controller's inverse dynamics evaluated at the plan's pose
    and twist, its PD (the commanded acceleration) still at the measured state."""
    ctrl, plan = setup.controller_system, setup.plan
    compute, dynamics = ctrl._compute, ctrl._dynamics
    step = {}

    def at_step(context, state):
        step["k"] = step_index(context.get_time(), plan.h, plan.steps)
        return compute(context, state)

    def at_plan(x, xi, a_cmd, wrench):
        k = step["k"]
        return dynamics(plan.x[k], plan.xi_step[k], a_cmd, wrench)

    ctrl._compute, ctrl._dynamics = at_step, at_plan


def _decay_run(mech, traj, *, fault: bool = False):
    plan = make_plan(mech, traj, time_step=DECAY_STEP, with_inertia=False)
    setup = build_simulation(mech, plan, controller="computed-torque", gains=DECAY_GAINS,
                             offset=DECAY_OFFSET, log_steps=True)  # fmt: skip
    if fault:
        _inverse_dynamics_at_the_plan_state(setup)
    r = run(setup)
    assert r.completed
    dev = decay_deviation(r, np.array(DECAY_OFFSET), DECAY_GAINS.w)["deviation"]
    return dev, applied_torque_check(setup)


@pytest.mark.parametrize("which", ["4rrr", "asym4"])
def test_large_offset_decays_with_drakes_inverse_dynamics(mech, paper, which):
    """From (20 mm, 10 mm, 0.1 rad) off the plan, computed-torque's x, y and phi errors follow
    e0 (1 + w t) exp(-w t), and its torques at sampled steps are Drake's inverse dynamics at
    the logged state and commanded acceleration (on the preset and on an asymmetric design
    under gravity with offset centroids)."""
    dev, tc = _decay_run(mech if which == "4rrr" else asymmetric(4), paper)
    assert set(dev) == {"x", "y", "phi"}
    assert max(dev.values()) <= DECAY_TOL, dev
    assert len(tc.t) > 10 and tc.max_rel <= TORQUE_CHECK_RTOL


def test_inverse_dynamics_at_the_plan_state_fails_both_checks(mech, paper):
    """The fault the checks are there for: the inverse dynamics at (x_ref, xi_ref) instead of
    the measured state tracks well enough near the plan, but not from a large offset."""
    dev, tc = _decay_run(mech, paper, fault=True)
    assert max(dev.values()) > DECAY_TOL, dev
    assert tc.max_rel > FAULT_FACTOR * TORQUE_CHECK_RTOL


@pytest.mark.parametrize("which", ["asym4", "asym3", "4rrr-geared"])
def test_applied_torques_are_drakes_inverse_dynamics(which):
    """Every step of short runs: an asymmetric 4- and 3-chain design (n = 3: no null direction)
    under gravity with a planned external wrench at the coarsest step, and a geared one (its
    output-side torques; the gear meshes need h = 1e-4 s)."""
    traj = preset("circle").with_wrench((5.0, -3.0, 0.1))
    if which == "4rrr-geared":
        mech, h, t_end = load_mechanism(which), 1e-4, 0.01
    else:
        mech, h, t_end = asymmetric(int(which[-1])), 1e-3, 0.04
    plan = make_plan(mech, traj, time_step=h, t_end=t_end)
    setup = build_simulation(mech, plan, controller="computed-torque",
                             offset=(0.002, -0.001, 0.02), log_steps=True)  # fmt: skip
    assert run(setup).completed
    tc = applied_torque_check(setup, stride=1)
    assert len(tc.t) == plan.steps + 1 and tc.max_rel <= TORQUE_CHECK_RTOL
    with pytest.raises(SimulationError, match="no logger 'missing'"):
        setup.logged("missing")


def test_singular_configuration_stops_the_run_and_keeps_the_log(mech, paper):
    """A pulse pushes a chain through alignment: the run stops at the step it happens, names
    the chain and the time, and keeps every row before it."""
    h = 1e-4
    r = simulate(mech, paper, controller="feedforward", time_step=h, disturbance=BIG_PULSE)
    assert not r.completed
    m = re.search(r"t = ([0-9.e+-]+) s .*chain (\d)'s links passed through alignment", r.stopped)
    t_stop, chain = float(m.group(1)), int(m.group(2))
    assert BIG_PULSE.start < t_stop < paper.t[-1]
    assert r.rows == round(t_stop / h)  # the rows before the stopping step, none after
    assert r.t[-1] == pytest.approx(t_stop - h, abs=1e-12)
    assert np.all(np.isfinite(r.tau)) and np.all(np.isfinite(r.x))
    _, smap = _state_map(mech)
    kin = ActualKinematics(mech, smap)
    J_theta = np.array([kin(q)[1] for q in r.q])
    assert np.all(np.sign(J_theta) == np.sign(J_theta[0]))  # every logged row in the mode
    ratio = np.abs(J_theta[-1] / J_theta[0])
    assert int(np.argmin(ratio)) == chain - 1  # the named chain is the one nearest alignment


def test_streamed_log_keeps_only_the_summary(mech, paper):
    """keep_series=False: no per-step arrays, the same summary as the kept series give."""
    kw = dict(controller="computed-torque", time_step=1e-3)
    full = simulate(mech, paper, **kw)
    lean = simulate(mech, paper, keep_series=False, replay_stride=7, **kw)
    assert lean.t.shape[0] == 0 and lean.rows == full.rows
    e = full.position_error
    s = lean.summary
    assert s.max_position_error == pytest.approx(e.max(), rel=SUMMARY_RTOL)
    assert s.rms_position_error == pytest.approx(np.sqrt(np.mean(e**2)), rel=SUMMARY_RTOL)
    assert s.max_loop_gap == pytest.approx(full.loop_gap.max(), rel=SUMMARY_RTOL)
    assert s.mu_min == pytest.approx(full.mu.min(), abs=1e-15)
    assert lean.energy_supplied == pytest.approx(full.energy[-1], rel=SUMMARY_RTOL)
    rows = np.r_[np.arange(0, full.rows, 7), full.rows - 1]  # every 7th, and the last
    np.testing.assert_array_equal(lean.replay.q, full.q[rows])


def test_time_step_rules():
    """Steps that do not divide the duration name the nearest that do; too many are refused
    before anything is computed; h <= 0 is refused with the reason."""
    with pytest.raises(SimulationError, match="nearest steps") as err:
        step_count(0.04, 3e-4)
    near = [float(v) for v in re.findall(r"([0-9.e-]+) s and ([0-9.e-]+) s", str(err.value))[0]]
    for h in near:
        assert abs(0.04 / h - round(0.04 / h)) < 1e-9 * (0.04 / h)
    assert near[0] < 3e-4 < near[1]
    with pytest.raises(SimulationError, match=r"4e\+07 steps .* limit of 2000000 steps"):
        step_count(0.04, 1e-9)
    assert step_count(0.04, 1e-9, max_steps=50_000_000) == 40_000_000
    for bad in (0.0, -1e-4, math.inf):
        with pytest.raises(SimulationError, match="positive number of seconds"):
            step_count(0.04, bad)
    assert step_count(0.3, 1e-3) == 300  # 0.3 / 1e-3 = 299.99999999999994 in floating point


def test_gains_and_pulse_validation():
    with pytest.raises(SimulationError):
        Gains(bandwidth_hz=0.0)
    with pytest.raises(SimulationError):
        Disturbance(start=0.0, duration=-1.0, wrench=(0.0, 0.0, 0.0))
    with pytest.raises(SimulationError):
        simulate(load_mechanism("4rrr"), preset("paper"), time_step=0.1)
    with pytest.raises(SimulationError, match="start pose"):
        simulate(load_mechanism("4rrr"), preset("paper"), time_step=1e-3, offset=(1.0, 0, 0))


def test_sampled_trajectory_gives_the_analytic_plan(mech, tmp_path):
    circle = preset("circle")
    path = tmp_path / "circle.csv"
    path.write_text(trajectory_to_csv(circle))
    from rrr_drake.description.trajectory import load_trajectory

    sampled = load_trajectory(str(path))
    a = make_plan(mech, circle, time_step=1e-3, t_end=0.5)
    b = make_plan(mech, sampled, time_step=1e-3, t_end=0.5)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=SAMPLED_POSE_TOL)
    np.testing.assert_allclose(b.tau, a.tau, rtol=0, atol=SAMPLED_TAU_RTOL * np.abs(a.tau).max())


def test_planned_wrench_is_applied_and_compensated(mech):
    """A trajectory's external wrench acts on the plant and its torques are in the plan."""
    w = (5.0, -3.0, 0.1)
    with_w = preset("circle").with_wrench(w)
    kw = dict(controller="feedforward", time_step=1e-3, t_end=0.3)
    planned = simulate(mech, with_w, **kw)
    bare = simulate(mech, preset("circle"), **kw)
    pulse = Disturbance(start=-1.0, duration=10.0, wrench=w)  # the same wrench, unplanned
    unplanned = simulate(mech, preset("circle"), disturbance=pulse, **kw)
    # Compensated: the open-loop error stays at the stepping level of the bare run (0.05 mm);
    # uncompensated, the same wrench pushes the platform 0.19 m off the plan in 0.3 s.
    assert planned.max_position_error < 2 * bare.max_position_error
    assert unplanned.max_position_error > 20 * bare.max_position_error


def test_long_plan_is_allocated_in_blocks_with_the_one_call_answer(mech):
    """A plan longer than PLAN_BLOCK is allocated block by block (bounded temporaries) with
    the batch's power tie-break: the torques are the one-call allocation's to rounding."""
    from rrr_drake.dynamics.screw import inverse_dynamics
    from rrr_drake.simulation.plan import PLAN_BLOCK, allocate_plan, allocate_torques

    traj = preset("preload")
    t = np.linspace(0.0, 6.0, PLAN_BLOCK + 5001)
    x, xi, xi_dot = traj.at(t)
    dyn = inverse_dynamics(mech, x, xi, xi_dot, t=t)
    for method in ("power", "min-norm"):
        settings = AllocationSettings(method=method)
        one = allocate_torques(mech, dyn.J, dyn.b, dyn.theta_dot, settings, t=t)
        blocks = allocate_plan(mech, dyn.J, dyn.b, dyn.theta_dot, settings, t=t)
        np.testing.assert_allclose(blocks[0], one[0], rtol=0, atol=BLOCK_RTOL * 20.0)
        np.testing.assert_allclose(blocks[1], one[1], rtol=0, atol=BLOCK_RTOL * 20.0)
