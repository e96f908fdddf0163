"""The simulation studies: their verification rows, their data, and their predictions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rrr_drake.checks import KINDS, CheckResult
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset
from rrr_drake.simulation import Gains, make_plan, task_space_inertia
from rrr_drake.studies.sim_checks import study_data, verification_checks
from rrr_drake.studies.sim_studies import (
    CONVERGENCE_STEPS,
    DEFAULT_PULSE,
    LEADING_TERM_TOL,
    PREDICTED_ORDER,
    constant_acceleration,
    convergence_study,
    fitted_order,
    linear_error_response,
    observed_orders,
    relative_tip_acceleration,
)

#: Orders of an exact power law come back to rounding.
ORDER_ATOL = 1e-12
#: Fitted convergence order against PREDICTED_ORDER (first order): 1.002 measured in quick mode;
#: 0.15 still tells first order from half or second order.
CONVERGENCE_ORDER_TOL = 0.15
#: The closed-form step response against a tight adaptive ODE solve (rtol 1e-11): equal up to
#: the integrator's tolerance, relative to the peak.
RESPONSE_RTOL = 1e-6
#: The adaptive ODE reference's own tolerances, set far below RESPONSE_RTOL so the comparison
#: measures the closed form, not the integrator (the state is O(1e-3) m, O(1e-2) rad).
ODE_RTOL, ODE_ATOL = 1e-11, 1e-16
#: Second central difference of the tip position with step eps = 1e-5 (rad-scaled): error
#: O(eps^2 |p''''|) ~ 1e-9 relative, plus rounding 1e-16 / eps^2 ~ 1e-6 of 0.2 m numbers.
CENTRIPETAL_RTOL = 1e-4


@pytest.fixture(scope="module")
def quick_rows():
    return verification_checks(quick=True)


def test_quick_verification_rows_all_pass(quick_rows):
    names = {r.check for r in quick_rows}
    assert {
        "sim-ff-order",
        "sim-ff-leading-term",
        "sim-ct-tracking",
        "sim-ffpd-lag",
        "sim-ct-decay",
        "sim-ct-inverse-dynamics",
        "sim-ct-loop-gap",
        "sim-joint-reaction",
        "sim-energy",
        "sim-disturbance",
    } <= names
    for r in quick_rows:
        assert isinstance(r, CheckResult)
        assert r.passed, f"{r.check}: {r.note}"
        assert math.isfinite(r.max_abs) and r.note
        # a row bounded on its absolute value (a count) may have no relative error
        assert math.isfinite(r.max_rel) or r.tol_on == "abs"
        assert r.kind in KINDS and r.unit, r.check
        assert "NOT met" not in r.note
        CheckResult.from_dict(r.to_dict())  # the rows serialise


def test_loop_gap_row_is_within_the_physical_bound(quick_rows):
    (gap,) = [r for r in quick_rows if r.check == "sim-ct-loop-gap"]
    assert gap.max_abs <= 1.2e-6 and gap.max_rel <= 0.05


def test_leading_term_follows_the_trajectorys_own_acceleration():
    """The prediction reads traj.xi_dot: a 5 g move gets its own a h T / 2, met by Drake."""
    half = preset("paper", acceleration=(49.0, 0.0, 0.0))
    assert constant_acceleration(half) == 49.0
    assert math.isnan(constant_acceleration(preset("circle")))
    assert math.isnan(constant_acceleration(preset("preload")))
    cs = convergence_study(load_mechanism("4rrr"), half, steps=(1e-3, 5e-4))
    np.testing.assert_array_less(np.abs(cs.max_error / cs.leading_term - 1), LEADING_TERM_TOL)


def test_observed_order_of_an_exact_power_law():
    h = np.array(CONVERGENCE_STEPS)
    for p in (1.0, 2.0):
        e = 3.0 * h**p
        np.testing.assert_allclose(observed_orders(h, e), p, atol=ORDER_ATOL)
        assert fitted_order(h, e) == pytest.approx(p, abs=ORDER_ATOL)


def test_linear_error_response_matches_an_ode_solve():
    mech = load_mechanism("4rrr")
    gains = Gains()
    x0, xi0, _ = preset("paper").at(np.array([DEFAULT_PULSE.start]))
    Lam = task_space_inertia(mech, x0, xi0)[0]
    t = np.linspace(0.0, 0.04, 81)
    closed = linear_error_response(t, DEFAULT_PULSE, Lam, gains)
    w, z = 2 * math.pi * gains.bandwidth_hz, gains.damping_ratio

    # Integrate piecewise (before, during, after the pulse), the forcing constant on each.
    on, off = DEFAULT_PULSE.start, DEFAULT_PULSE.start + DEFAULT_PULSE.duration
    y = np.zeros(6)
    out = np.zeros((len(t), 3))
    for t0, t1, force in ((0.0, on, 0.0), (on, off, 1.0), (off, 0.04, 0.0)):
        a = force * np.linalg.solve(Lam, np.asarray(DEFAULT_PULSE.wrench))

        def rhs(tt, yy, a=a):
            return np.r_[yy[3:], a - 2 * z * w * yy[3:] - w**2 * yy[:3]]

        inside = (t >= t0) & (t <= t1)
        sol = solve_ivp(rhs, (t0, t1), y, dense_output=True, rtol=ODE_RTOL, atol=ODE_ATOL)
        out[inside] = sol.sol(t[inside])[:3].T
        y = sol.y[:, -1]
    peak = np.abs(closed).max()
    np.testing.assert_allclose(out, closed, rtol=0, atol=RESPONSE_RTOL * peak)


def test_centripetal_drift_matches_a_finite_difference():
    """h^2 |a_rel| of the loop-gap prediction: the tip's second difference at fixed rates."""
    mech = load_mechanism("4rrr")
    plan = make_plan(mech, preset("circle"), time_step=1e-2, t_end=1.0)
    a = relative_tip_acceleration(mech, plan)
    eps = 1e-5

    def gap(k, s):
        th1 = plan.theta1[k] + s * plan.theta_dot[k]
        th2 = plan.theta2[k] + s * plan.omega2[k]
        tip = (
            mech.base
            + mech.l1[:, None] * np.stack((np.cos(th1), np.sin(th1)), -1)
            + mech.l2[:, None] * np.stack((np.cos(th2), np.sin(th2)), -1)
        )
        phi = plan.x[k, 2] + s * plan.xi[k, 2]
        c, sn = math.cos(phi), math.sin(phi)
        C = plan.x[k, :2] + s * plan.xi[k, :2] + mech.attach @ np.array([[c, sn], [-sn, c]])
        return tip - C

    for k in range(0, plan.steps + 1, 10):
        d2 = (gap(k, eps) - 2 * gap(k, 0.0) + gap(k, -eps)) / eps**2
        assert np.linalg.norm(d2, axis=1).max() == pytest.approx(a[k], rel=CENTRIPETAL_RTOL)


def test_study_data_has_the_report_series():
    d = study_data(quick=True)
    c = d["convergence"]
    assert list(c["h"]) == list(CONVERGENCE_STEPS)
    assert abs(c["order"] - PREDICTED_ORDER) < CONVERGENCE_ORDER_TOL
    assert len(c["series"]) == len(CONVERGENCE_STEPS)
    for s in c["series"]:
        assert s["t"].shape == s["error"].shape
    tr = d["tracking"]
    assert tr["t"].shape == tr["error"].shape == tr["loop_gap"].shape == tr["mu"].shape
    assert tr["tau"].shape == (tr["t"].shape[0], 4)
    dec = d["decay"]
    for ctrl in ("computed-torque", "feedforward-pd"):
        assert dec[ctrl]["error"].shape == (dec["t"].shape[0], 3)
        assert set(dec[ctrl]["deviation"]) == {"x", "y", "phi"}
    assert tr["pd_error"].shape == tr["error"].shape
    ds = d["disturbance"]
    assert ds["t"].shape == ds["deviation"].shape == ds["predicted"].shape
    assert ds["peak"] > 0 and math.isfinite(ds["recovery_time"])
    assert "preload" not in d
