"""Drake-simulated runs: consistent start, order in h, tracking, loops, preload, CLI, HTML."""

from __future__ import annotations

import base64
import csv
import math
import re

import numpy as np
import pytest

from rrr_drake.allocation import null_direction as allocation_null_direction
from rrr_drake.cli import main
from rrr_drake.drake_model import ModelNames, make_plant
from rrr_drake.errors import SimulationError
from rrr_drake.kinematics import inverse_kinematics, screw_jacobian
from rrr_drake.mechanism import load_mechanism
from rrr_drake.sim_studies import relative_tip_acceleration
from rrr_drake.simulation import (
    ActualKinematics,
    AllocationSettings,
    Disturbance,
    Gains,
    StateMap,
    build_simulation,
    external_urls,
    make_plan,
    simulate,
)
from rrr_drake.trajectory import PAPER_ACCELERATION, preset, trajectory_to_csv

#: Jacobians from Drake's joint angles and from the closed-form IK: the same formula on angles
#: that agree to rounding, so 1e-12 relative of |J| (~10 1/m).
JACOBIAN_RTOL = 1e-12
#: An assembled start: the IK places every loop to rounding of 0.2 m numbers, and the
#: loop-consistent rates make the tip and platform-point velocities agree to rounding.
START_GAP_TOL = 1e-14  # m
START_VEL_TOL = 1e-12  # m/s
#: Feedforward error ratio when h halves: first order predicts 2; measured 2.004 (1e-3 -> 5e-4).
HALVING_RATIO = 2.0
HALVING_TOL = 0.1
#: Feedforward error against the translation's leading term a h T / 2; the rotating links
#: shift the constant by ~3 %, so 8 % separates "that term" from anything else.
LEADING_TERM_RTOL = 0.08
#: Computed-torque: the platform lags the plan by a h / w (the PD against the stepping's
#: velocity offset a h / 2); measured within 0.1 % at h = 1e-4 s, allowed 2 %.
CT_PREDICTION_RTOL = 0.02
#: The issue's tracking target, m.
TRACKING_TOL = 1e-4
#: The loop gap of SAP's ball constraints is h^2 |a_rel| once the drift has built up (the
#: first quarter of the run is the build-up); measured within 3 %, allowed 5 %.
LOOP_PREDICTION_RTOL = 0.05
#: Feedback through (J^T)^+ lies in range(J), orthogonal to B(x): B^T tau_fb is zero to the
#: rounding of |tau| ~ 15 N m.
NO_INTERNAL_FORCE_TOL = 1e-12  # N m
#: The logged mu is B^T u computed once more: equal up to the summation order, ~1e-15 N m.
MU_ROUNDING = 1e-13
#: B(x)^T u against the torques rebuilt from Drake's joint reactions: the SAP solve's residual.
PRELOAD_CROSSCHECK_TOL = 1e-6  # N m
#: Motor work against the kinetic energy change: SAP dissipates O(h), 0.3 % at 1e-4 s.
ENERGY_RTOL = 0.01
#: The platform's translational velocity at the start, as Drake evaluates it, against the plan's:
#: the state is set from the plan, so equal to rounding of ~0.1 m/s (0 measured).
START_TWIST_TOL = 1e-15  # m/s
#: Plan from the CSV-sampled circle (Hermite interpolation of 5 ms samples) against the
#: analytic one: |x^(4)| dt^4 / 384 ~ 1e-11 m on the pose (4.4e-11 m measured); the acceleration
#: is the twist spline's derivative, O(dt^2) ~ 1e-5 relative on the torques at worst (3.2e-8 of
#: max |tau| measured).
SAMPLED_POSE_TOL = 1e-10  # m
SAMPLED_TAU_RTOL = 1e-4
#: Slack on the bound |mu - mu_plan| <= |B - B_ref| |tau_plan|: rounding of ~15 N m torques.
MU_BOUND_SLACK = 1e-12  # N m
#: The printed max position error has 4 significant digits (:.4g): <= 5e-4 relative.
PRINTED_RTOL = 1e-3
#: CSV values are written with 12 significant digits.
CSV_RTOL = 5e-12
#: A pulse that drives the open-loop mechanism through a chain's alignment at t ~ 0.02 s.
BIG_PULSE = Disturbance(start=0.005, duration=0.01, wrench=(0.0, 3000.0, 0.0))


@pytest.fixture(scope="module")
def mech():
    return load_mechanism("4rrr")


@pytest.fixture(scope="module")
def paper():
    return preset("paper")


@pytest.fixture(scope="module")
def ct_run(mech, paper):
    """The issue's done-when run: computed-torque, paper move, h = 1e-4 s (400 steps)."""
    return simulate(mech, paper, controller="computed-torque", time_step=1e-4)


def _state_map(mech):
    plant, _ = make_plant(mech, time_step=1e-3)
    return plant, StateMap.of(plant, mech.n)


def test_actual_kinematics_matches_the_screw_jacobian(mech):
    plant, smap = _state_map(mech)
    kin = ActualKinematics(mech, smap)
    rng = np.random.default_rng(5)
    x = np.column_stack(
        (rng.uniform(-0.05, 0.05, 20), rng.uniform(-0.05, 0.05, 20), rng.uniform(-0.3, 0.3, 20))
    )
    poses = inverse_kinematics(mech, x, continuous=False)
    J_ref = screw_jacobian(mech, poses).J
    B_ref = allocation_null_direction(J_ref)
    for k in range(len(x)):
        q = np.zeros(smap.nq)
        q[smap.planar_q : smap.planar_q + 3] = x[k]
        q[smap.q1] = poses.theta1[k]
        q[smap.q2] = poses.theta2[k] - poses.theta1[k]
        J, J_theta, B = kin(q)
        scale = np.abs(J_ref[k]).max()
        np.testing.assert_allclose(J, J_ref[k], rtol=0, atol=JACOBIAN_RTOL * scale)
        np.testing.assert_allclose(B, B_ref[k], rtol=0, atol=JACOBIAN_RTOL * 10)
        assert np.linalg.det(np.column_stack((J, B))) > 0
        assert np.all(np.sign(J_theta) == np.sign(J_theta[0]))


def test_start_is_assembled_with_loop_consistent_velocities(mech):
    """Drake's own kinematics at the initial state: gaps and relative velocities vanish."""
    circle = preset("circle")  # moving at t = 0 (the paper move starts at rest)
    plan = make_plan(mech, circle, time_step=1e-3, t_end=0.002)
    setup = build_simulation(mech, plan, controller="feedforward")
    plant = setup.plant
    pc = plant.GetMyContextFromRoot(setup.simulator.get_context())
    names = ModelNames(mech.n)
    W = plant.world_frame()
    P = plant.GetBodyByName(names.platform)
    V_P = P.EvalSpatialVelocityInWorld(pc)
    X_P = P.EvalPoseInWorld(pc)
    for i in range(mech.n):
        link = plant.GetBodyByName(names.link(i + 1, 2))
        p_tip = plant.CalcPointsPositions(pc, link.body_frame(), [mech.l2[i], 0, 0], W)[:, 0]
        p_C = X_P.multiply(np.r_[mech.attach[i], 0.0])
        assert np.linalg.norm(p_tip - p_C) < START_GAP_TOL
        X_L = link.EvalPoseInWorld(pc)
        V_L = link.EvalSpatialVelocityInWorld(pc)
        v_tip = V_L.Shift(X_L.rotation().multiply([mech.l2[i], 0, 0])).translational()
        v_C = V_P.Shift(X_P.rotation().multiply(np.r_[mech.attach[i], 0.0])).translational()
        assert np.linalg.norm(v_tip - v_C) < START_VEL_TOL
    np.testing.assert_allclose(
        V_P.translational()[:2], plan.xi[0, :2], rtol=0, atol=START_TWIST_TOL
    )


def test_feedforward_error_is_first_order_in_h(mech, paper):
    runs = [simulate(mech, paper, controller="feedforward", time_step=h) for h in (1e-3, 5e-4)]
    e = [r.max_position_error for r in runs]
    assert abs(e[0] / e[1] - HALVING_RATIO) < HALVING_TOL
    for r in runs:
        lead = PAPER_ACCELERATION * r.time_step * r.simulated_time / 2
        assert abs(r.max_position_error / lead - 1) < LEADING_TERM_RTOL


def test_computed_torque_tracks_within_the_target(ct_run):
    r = ct_run
    assert r.completed and r.rows == 401
    assert r.max_position_error < TRACKING_TOL
    predicted = PAPER_ACCELERATION * r.time_step / (2 * math.pi * Gains().bandwidth_hz)
    assert abs(r.position_error[-1] / predicted - 1) < CT_PREDICTION_RTOL


def test_loop_gap_is_the_sap_prediction(mech, paper, ct_run):
    r = ct_run
    plan = make_plan(mech, paper, time_step=r.time_step)
    pred = r.time_step**2 * relative_tip_acceleration(mech, plan)
    settled = slice(r.rows // 4, None)
    np.testing.assert_allclose(r.loop_gap[settled], pred[settled], rtol=LOOP_PREDICTION_RTOL)


def test_feedback_adds_no_internal_force(mech, paper, ct_run):
    r = ct_run
    plan = make_plan(mech, paper, time_step=r.time_step)
    _, smap = _state_map(mech)
    kin = ActualKinematics(mech, smap)
    B = np.array([kin(q)[2] for q in r.q])
    tau_fb = r.tau - plan.tau[: r.rows]
    assert np.abs(tau_fb).max() > 1e-3  # the feedback is at work
    assert np.abs(np.einsum("ki,ki->k", B, tau_fb)).max() < NO_INTERNAL_FORCE_TOL
    np.testing.assert_allclose(r.mu, np.einsum("ki,ki->k", B, r.tau), rtol=0, atol=MU_ROUNDING)


def test_energy_supplied_matches_kinetic_energy(ct_run):
    r = ct_run
    dke = r.kinetic[-1] - r.kinetic[0]
    assert abs(r.energy[-1] / dke - 1) < ENERGY_RTOL


def test_preload_sign_is_held(mech, paper):
    """Power allocation (mu >= 0.2 N m): the preload present keeps its sign and its size."""
    settings = AllocationSettings(method="power")
    r = simulate(mech, paper, controller="computed-torque", time_step=2.5e-4, allocation=settings)
    plan = make_plan(mech, paper, time_step=2.5e-4, allocation=settings)
    assert r.completed
    assert np.all(r.mu > 0)
    # mu - mu_plan = (B(x) - B(x_ref))^T tau_plan, so |mu - mu_plan| <= |B(x) - B(x_ref)| |tau|.
    _, smap = _state_map(mech)
    kin = ActualKinematics(mech, smap)
    B = np.array([kin(q)[2] for q in r.q])
    B_ref = allocation_null_direction(plan.J)
    bound = np.linalg.norm(B - B_ref, axis=1) * np.linalg.norm(plan.tau, axis=1) + MU_BOUND_SLACK
    assert np.all(r.mu >= 0.2 - bound)
    assert np.abs(r.mu - r.mu_reaction).max() < PRELOAD_CROSSCHECK_TOL
    slow = simulate(
        mech,
        preset("preload"),
        controller="computed-torque",
        time_step=1e-3,
        allocation=settings,
        t_end=0.3,
    )
    assert slow.mu.min() > 0.2 - PRELOAD_CROSSCHECK_TOL
    assert np.all(np.sign(slow.tau) == np.sign(slow.tau[0]))


def test_singular_configuration_stops_the_run_and_keeps_the_log(mech, paper):
    r = simulate(mech, paper, controller="feedforward", time_step=1e-4, disturbance=BIG_PULSE)
    assert not r.completed
    assert "chain 3" in r.stopped and "t = 0.0196 s" in r.stopped
    assert r.rows == 196 and np.all(np.isfinite(r.tau)) and np.all(np.isfinite(r.x))
    assert r.t[-1] == pytest.approx(0.0195)


def test_gains_and_pulse_validation():
    with pytest.raises(SimulationError):
        Gains(bandwidth_hz=0.0)
    with pytest.raises(SimulationError):
        Disturbance(start=0.0, duration=-1.0, wrench=(0.0, 0.0, 0.0))
    with pytest.raises(SimulationError):
        simulate(load_mechanism("4rrr"), preset("paper"), time_step=0.1)


def test_sampled_trajectory_gives_the_analytic_plan(mech, tmp_path):
    circle = preset("circle")
    path = tmp_path / "circle.csv"
    path.write_text(trajectory_to_csv(circle))
    from rrr_drake.trajectory import load_trajectory

    sampled = load_trajectory(str(path))
    a = make_plan(mech, circle, time_step=1e-3, t_end=0.5)
    b = make_plan(mech, sampled, time_step=1e-3, t_end=0.5)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=SAMPLED_POSE_TOL)
    np.testing.assert_allclose(b.tau, a.tau, rtol=0, atol=SAMPLED_TAU_RTOL * np.abs(a.tau).max())


# --------------------------------------------------------------------------- CLI


def _read(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_cli_writes_the_contract_csv_and_summary(tmp_path, capsys, mech, paper):
    out = tmp_path / "run.csv"
    args = ["simulate", "--controller", "computed-torque", "--time-step", "1e-3", "--out", str(out)]
    assert main(args) == 0
    stdout = capsys.readouterr().out
    header, data = _read(out)
    assert header == (
        ["t", "x_ref", "y_ref", "phi_ref", "x", "y", "phi"]
        + [f"tau_{i}" for i in range(1, 5)]
        + ["loop_gap", "mu"]
    )
    r = simulate(mech, paper, controller="computed-torque", time_step=1e-3)
    ref = np.column_stack((r.t, r.x_ref, r.x, r.tau, r.loop_gap, r.mu))
    assert data.shape == ref.shape == (41, 13)
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
    assert np.all(np.abs(data - ref) <= CSV_RTOL * scale + 1e-300)
    for what in ("position error", "RMS", "orientation error", "loop-closure gap",
                 "real-time factor", "preload mu", "energy supplied"):  # fmt: skip
        assert what in stdout
    m = re.search(r"position error\s+max ([0-9.e+-]+) mm", stdout)
    assert float(m.group(1)) == pytest.approx(r.max_position_error * 1e3, rel=PRINTED_RTOL)


def test_cli_stopped_run_writes_the_partial_log_and_exits_2(tmp_path, capsys):
    out = tmp_path / "ff.csv"
    args = ["simulate", "--controller", "feedforward", "--pulse", "0.005,0.01,0,3000,0",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "stopped at t = 0.0196 s" in err[0] and str(out) in err[0]
    _, data = _read(out)
    assert data.shape[0] == 196 and np.all(np.isfinite(data))
    assert "partial" in captured.out


def test_cli_bad_plans_write_nothing(tmp_path, capsys):
    out = tmp_path / "x.csv"
    # 20 N m limits (the preset's) cannot give the 10 g move 1 N m motors: infeasible -> 1.
    assert main(["simulate", "--tau-max", "1", "--time-step", "1e-3", "--out", str(out)]) == 1
    assert "infeasible at t = 0 s" in capsys.readouterr().err
    assert not out.exists()
    far = preset("paper", acceleration=(400.0, 0.0, 0.0))
    path = tmp_path / "far.csv"
    path.write_text(trajectory_to_csv(far))
    assert main(["simulate", "-t", str(path), "--time-step", "1e-3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach" in err[0]
    assert not out.exists()
    assert main(["simulate", "--time-step", "-1", "--out", str(out)]) == 2
    assert not out.exists()


def _commands(html):
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [base64.b64decode(b) for b in blobs]


def test_cli_html_is_self_contained_and_animated(tmp_path, capsys):
    out, page = tmp_path / "run.csv", tmp_path / "run.html"
    args = ["simulate", "--time-step", "1e-3", "--out", str(out), "--html", str(page)]
    assert main(args) == 0
    assert "plays offline, 100x slower" in capsys.readouterr().out
    html = page.read_text()
    assert external_urls(html) == []
    cmds = _commands(html)
    assert any(c.startswith(b"\x83\xa4type\xadset_animation") for c in cmds)
    objects = b"".join(c for c in cmds if b"set_object" in c)
    assert b"/paths/plan" in objects and b"/paths/simulated" in objects


def test_external_urls_finds_loaded_sources():
    html = (
        '<script src="https://cdn.example.com/x.js"></script>'
        '<link rel="stylesheet" href="http://example.com/s.css">'
        "<script>import('https://example.com/m.js'); fetch(\"data:application/x;base64,AA\");"
        "// see https://developer.mozilla.org/docs</script>"
    )
    assert external_urls(html) == [
        "http://example.com/s.css",
        "https://cdn.example.com/x.js",
        "https://example.com/m.js",
    ]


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
