"""Time-optimal retiming against closed forms, a second algorithm and per-sample LPs.

Independent checks:

* the closed form T = 2 sqrt(L / a_max) of a straight line under one binding limit, and the
  exact bang-bang time under a varying limit whose accelerations come from the capability's
  zonotope half-spaces (:mod:`rrr_drake.studies.capability`), which share nothing with the stage
  projection or TOPP-RA;
* the convex programme (torques as variables, Clarabel) against TOPP-RA (projected rows,
  toppra's Seidel LPs) on the same discretised problem;
* the retimed samples against per-sample LPs (scipy's HiGHS) over the torques, with J and b
  from the screw inverse dynamics of the retimed CSV's own columns and the motor torques from
  ``drive.motor_torques``: feasible everywhere, bang-bang, and infeasible 2 % faster.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from rrr_drake.description.mechanism import Link, load_mechanism
from rrr_drake.description.trajectory import (
    Trajectory,
    parse_trajectory_csv,
    preset,
    trajectory_to_csv,
)
from rrr_drake.dynamics.drives import (
    gear_ratios,
    motor_speed_limits,
    motor_torque_limits,
    motor_torques,
)
from rrr_drake.dynamics.screw import inverse_dynamics
from rrr_drake.errors import AllocationError, TrajectoryError
from rrr_drake.retime import GRID_MIN, RetimeSettings, certify, retime, retime_path
from rrr_drake.retime.path import straight_line
from rrr_drake.retime.solve import AGREE_REL, travel_time
from rrr_drake.studies.capability import acceleration_halfspaces, ray_length, rest_dynamics

ASYM = Path(__file__).parent / "mechanisms" / "asym4-geared-limits.toml"

#: The closed-form case: the contract's 0.1 %. Measured 2.5e-5 (TOPP-RA) and 3e-6 (convex):
#: the discrete profile is exact for a constant limit; what is left is toppra's 1e-4 guard on
#: x (about 1e-5 in T), the interior-point tolerance and the link masses of 1e-9 kg.
CLOSED_FORM_REL = 1.0e-3
#: Negligible link masses, kg (Link needs a positive mass): 1e-9 of the platform's 0.5 kg.
NEGLIGIBLE_MASS = 1.0e-9
#: Per-sample LP feasibility: max_i |tau_i| / limit_i <= 1 + this. The retimed CSV holds 17
#: digits and TOPP-RA lands on its bounds to ~1e-12; 1e-7 is far above that and far below the
#: 4 % a 2 % faster motion needs (the torques scale with the square of the speed).
LP_FEAS_TOL = 1.0e-7
#: The done-when: at >= 90 % of the interior samples some motor within 2 % of its limit.
NEAR_LIMIT = 0.98
NEAR_FRACTION = 0.90
#: Speed-up of the infeasibility check: t -> t / 1.02.
FASTER = 1.02


def _massless(mech):
    def light(link: Link) -> Link:
        return dataclasses.replace(link, mass=NEGLIGIBLE_MASS, inertia=0.0)

    chains = tuple(
        dataclasses.replace(c, link1=light(c.link1), link2=light(c.link2)) for c in mech.chains
    )
    return dataclasses.replace(mech, chains=chains)


def _capability_along(mech, poses, direction):
    """Largest acceleration along ``direction`` (unit, in the plane) at each pose, at rest."""
    rd = rest_dynamics(mech, poses)
    hs = acceleration_halfspaces(mech, rd)
    return ray_length(hs.E, hs.f, np.asarray(direction, dtype=float))


@pytest.mark.parametrize("name", ["3rrr", "4rrr"])
def test_short_line_of_a_massless_platform_takes_twice_sqrt_L_over_a(name):
    # Exact: with link masses negligible, b = m_p a on a straight line (no velocity terms), and
    # on a line of 10 um the limit (one motor binds) changes by 5e-5 of itself at most, so
    # the bang-bang time is the constant-acceleration 2 sqrt(L / a) with a = the capability.
    mech = _massless(load_mechanism(name))
    L = 1.0e-5
    path = straight_line(start=(0.0, 0.0, 0.0), end=(L, 0.0, 0.0), grid=GRID_MIN)
    a_acc = _capability_along(mech, path.x, (1.0, 0.0))
    a_dec = _capability_along(mech, path.x, (-1.0, 0.0))
    assert np.ptp(np.r_[a_acc, a_dec]) / a_acc.min() < 1e-4  # one constant limit
    a = a_acc.mean()
    result = retime_path(mech, path, RetimeSettings(grid=GRID_MIN))
    T_exact = 2.0 * np.sqrt(L / a)
    assert abs(result.time - T_exact) / T_exact < CLOSED_FORM_REL
    T_cvx, _ = certify(result)
    assert abs(T_cvx - T_exact) / T_exact < CLOSED_FORM_REL


def test_paper_line_of_a_massless_platform_is_the_bang_bang_of_the_capability():
    # The exact time-optimal motion on a line with b = m_p a is full acceleration up to the
    # switching point and full deceleration after it: x(s) = min(2 int_0^s a_acc,
    # 2 int_s^L a_dec), T = int ds / sqrt(x). Computed here on 20,000 intervals from the
    # capability's half-spaces, against retime on 400 stages.
    mech = _massless(load_mechanism("4rrr"))
    L = 0.0784
    s_fine = np.linspace(0.0, L, 20_001)
    poses = s_fine[:, None] * np.array([1.0, 0.0, 0.0])
    a_acc = _capability_along(mech, poses, (1.0, 0.0))
    a_dec = _capability_along(mech, poses, (-1.0, 0.0))
    ds = np.diff(s_fine)
    fwd = np.r_[0.0, np.cumsum(ds * (a_acc[1:] + a_acc[:-1]))]
    bwd = np.r_[np.cumsum((ds * (a_dec[1:] + a_dec[:-1]))[::-1])[::-1], 0.0]
    T_ref = travel_time(s_fine, np.minimum(fwd, bwd))[-1]
    result = retime_path(
        mech, straight_line(start=(0, 0, 0), end=(L, 0, 0), grid=400), RetimeSettings()
    )
    assert abs(result.time - T_ref) / T_ref < CLOSED_FORM_REL


def _lp_usage(mech, traj, *, pattern=None, tau_min=0.0, preload_min=None):
    """Per sample, min over feasible torques of max_i usage_i (|tau_i| / torque_limit_i and
    |tau_motor_i| / motor_torque_limit_i): <= 1 iff the sample is feasible. scipy HiGHS."""
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    n = mech.n
    T, Lm, N = mech.torque_limits, motor_torque_limits(mech), gear_ratios(mech)
    r = motor_torques(mech, np.zeros_like(dyn.theta_dot), dyn.theta_dot, dyn.theta_ddot)
    usage = np.empty(traj.n_samples)
    for k in range(traj.n_samples):
        # variables (tau (n), z): min z, |tau_i| <= z T_i, |tau_i / N_i + r_i| <= z L_i
        A, b = [], []
        for i in range(n):
            e = np.zeros(n + 1)
            e[i] = 1.0
            for sgn in (1.0, -1.0):
                if np.isfinite(T[i]):
                    row = sgn * e.copy()
                    row[n] = -T[i]
                    A.append(row), b.append(0.0)
                if np.isfinite(Lm[i]):
                    row = sgn * e / N[i]
                    row[n] = -Lm[i]
                    A.append(row), b.append(-sgn * r[k, i])
            if pattern is not None:
                row = -pattern[i] * e
                A.append(row), b.append(-tau_min)
        if preload_min:
            from rrr_drake.allocation import null_direction

            B = null_direction(dyn.jac.J[k : k + 1])[0]
            A.append(np.r_[-B, 0.0]), b.append(-preload_min)
        Aeq = np.hstack([dyn.jac.J[k].T, np.zeros((3, 1))])
        res = linprog(
            np.r_[np.zeros(n), 1.0],
            A_ub=np.array(A),
            b_ub=np.array(b),
            A_eq=Aeq,
            b_eq=dyn.b[k],
            bounds=[(None, None)] * (n + 1),
            method="highs",
        )
        usage[k] = res.x[n] if res.status == 0 else np.inf
    return usage


def _faster(traj: Trajectory) -> Trajectory:
    return Trajectory(
        traj.t / FASTER, traj.x, traj.xi * FASTER, traj.xi_dot * FASTER**2, traj.wrench, "faster"
    )


def _through_csv(traj: Trajectory) -> Trajectory:
    return parse_trajectory_csv(trajectory_to_csv(traj), source="retimed.csv")


@pytest.mark.parametrize(
    ("mech_spec", "grid"), [("4rrr", 400), ("3rrr", 400), (str(ASYM), GRID_MIN), (str(ASYM), 200)]
)
def test_retimed_motion_is_feasible_bang_bang_and_infeasible_two_percent_faster(mech_spec, grid):
    mech = load_mechanism(mech_spec)
    result = retime(mech, preset("paper"), RetimeSettings(grid=grid))
    traj = _through_csv(result.trajectory)  # the CSV's own columns pass the consistency check
    usage = _lp_usage(mech, traj)
    assert usage.max() <= 1.0 + LP_FEAS_TOL
    assert np.mean(usage[1:-1] >= NEAR_LIMIT) >= NEAR_FRACTION
    assert _lp_usage(mech, _faster(traj)).max() > 1.0 + LP_FEAS_TOL
    T_cvx, gap = certify(result)
    assert gap <= AGREE_REL


@pytest.mark.parametrize("hold", [False, True])
def test_circle_at_the_coarsest_grid_agrees_with_the_convex_programme(hold):
    # The circle's velocity terms bind: where TOPP-RA's greedy pass is furthest from the
    # discrete optimum (see GRID_MIN).
    mech = load_mechanism(str(ASYM))
    settings = RetimeSettings(allocation="power", hold_pattern=True, grid=GRID_MIN)
    if not hold:
        settings = RetimeSettings(grid=GRID_MIN)
    _, gap = certify(retime(mech, preset("circle"), settings))
    assert gap <= AGREE_REL


def test_circle_and_held_pattern_agree_with_the_convex_programme_and_hold_their_signs():
    mech = load_mechanism(str(ASYM))
    settings = RetimeSettings(allocation="power", hold_pattern=True, grid=GRID_MIN)
    result = retime(mech, preset("circle"), settings)
    _, gap = certify(result)
    assert gap <= AGREE_REL
    usage = _lp_usage(
        mech, result.trajectory, pattern=result.pattern, tau_min=settings.limits(4).tau_min
    )
    assert usage.max() <= 1.0 + LP_FEAS_TOL
    free = retime(
        mech,
        preset("circle"),
        dataclasses.replace(settings, allocation="feasible", hold_pattern=False),
    )
    assert free.time <= result.time * (1 + 1e-9)  # a held pattern can only cost time


def test_preload_profile_keeps_mu_and_costs_time():
    mech = load_mechanism("4rrr")
    free = retime(mech, preset("paper"), RetimeSettings())
    pre = retime(mech, preset("paper"), RetimeSettings(allocation="power", preload_min=2.0))
    assert pre.time > free.time
    usage = _lp_usage(mech, pre.trajectory, preload_min=2.0)
    assert usage.max() <= 1.0 + LP_FEAS_TOL


def test_margin_keeps_the_fraction_free():
    mech = load_mechanism("4rrr")
    F = 0.05
    result = retime(mech, preset("paper"), RetimeSettings(margin=F))
    usage = _lp_usage(mech, result.trajectory)
    assert usage.max() <= 1.0 - F + LP_FEAS_TOL
    assert usage[1:-1].max() >= (1.0 - F) * NEAR_LIMIT


def test_motor_speed_limit_caps_every_motor_speed_and_binds():
    base = load_mechanism(str(ASYM))
    limits = (300.0, 800.0, None, 500.0)  # rad/s at the motor shaft; chain 3 has no drive
    chains = tuple(
        c
        if c.drive is None
        else dataclasses.replace(c, drive=dataclasses.replace(c.drive, motor_speed_limit=w))
        for c, w in zip(base.chains, limits)
    )
    mech = dataclasses.replace(base, chains=chains)
    free = retime(base, preset("paper"), RetimeSettings(grid=200))
    result = retime(mech, preset("paper"), RetimeSettings(grid=200))
    assert result.time > free.time  # it binds
    tr = result.trajectory
    dyn = inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot)
    speed = np.abs(dyn.theta_dot) * gear_ratios(mech)  # independent: J of the retimed samples
    W = motor_speed_limits(mech)
    assert np.all(speed <= W * (1 + 1e-9))
    assert np.any(speed >= W * (1 - 1e-3))
    _, gap = certify(result)
    assert gap <= AGREE_REL


def test_grid_below_the_minimum_is_refused():
    with pytest.raises(TrajectoryError, match="stages"):
        retime(load_mechanism("4rrr"), preset("paper"), RetimeSettings(grid=GRID_MIN - 1))


def test_mechanism_without_limits_is_refused():
    mech = load_mechanism(str(Path(__file__).parents[1] / "verify" / "mechanisms" / "asym4.toml"))
    with pytest.raises(AllocationError, match="no torque limit"):
        retime(mech, preset("paper"), RetimeSettings())


def test_external_wrench_is_carried_along_the_path_and_held():
    mech = load_mechanism("4rrr")
    traj = preset("paper").with_wrench(np.array([2.0, 1.0, 0.05]))  # N, N, N m on the platform
    result = retime(mech, traj, RetimeSettings(grid=200))
    assert np.array_equal(result.trajectory.wrench[0], [2.0, 1.0, 0.05])
    usage = _lp_usage(mech, _through_csv(result.trajectory))  # the LP sees the CSV's wrench
    assert usage.max() <= 1.0 + LP_FEAS_TOL
    assert np.mean(usage[1:-1] >= NEAR_LIMIT) >= NEAR_FRACTION


def test_a_path_that_retraces_itself_is_refused_naming_the_turn():
    """Out along x and back: the arc parameter's direction reverses at the far end (sample
    20 by construction, x = 10 mm), where a single profile would pass at speed. The path is
    refused there, and the same motion without its way back is retimed."""
    t = np.linspace(0.0, 1.0, 31)
    reach = np.minimum(t / t[20], 1.0 - (t - t[20]) / t[20])  # 0 -> 1 at sample 20 -> 0.5
    x = np.zeros((t.size, 3))
    x[:, 0] = 0.01 * reach
    zero = np.zeros_like(x)
    traj = Trajectory(t=t, x=x, xi=zero, xi_dot=zero, name="there-and-back")
    mech = load_mechanism("4rrr")
    with pytest.raises(TrajectoryError, match=r"reverses its direction at sample 20 .*x = 10 mm"):
        retime(mech, traj, RetimeSettings(grid=GRID_MIN))
    out = Trajectory(t=t[:21], x=x[:21], xi=zero[:21], xi_dot=zero[:21], name="there")
    assert retime(mech, out, RetimeSettings(grid=GRID_MIN)).time > 0
