"""Property tests over random valid mechanisms (3 to 6 chains, both working modes, asymmetric
bases and attachments, unequal links) and random reachable, well-conditioned states.

Seeded (derandomized, deadline=None, at most 15 examples each) so CI is deterministic and the
suite stays fast.

Independent comparisons: FK after IK (a round trip through Newton's method), J against finite
differences of the closed-form IK, b against Lagrange's equations with finite-difference mass
matrices, the power balance, b and J against Drake. Residuals (the code's own answer put back
into its equation): test_min_norm_solves_the_projection, test_allocation_constraints_hold.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lagrange_reference import lagrange_b, power_balance_b_dot_xi
from strategies import mechanisms, states

from rrr_drake.dynamics.kinematics import forward_kinematics, inverse_kinematics, screw_jacobian
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques

SETTINGS = settings(
    max_examples=15,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)

#: FK converges to 1e-12 m in position (FK_TOLERANCE); after Newton the pose error is that
#: residual amplified by cond(J) < 1e3: 1e-9 covers it with margin.
FK_TOL = 1.0e-9
#: J against a 5-point central difference of the closed-form IK angles with step 2.5e-5:
#: truncation ~ h^4 |theta^(5)| (at 1e-4 it reached 1.5e-8 relative on an awkward random
#: mechanism, so the step is 4x smaller: 256x less), round-off ~ eps |theta| / h ~ 4e-11.
J_FD_STEP = 2.5e-5
J_FD_TOL = 1.0e-8
#: b against Lagrange's equations with finite-difference mass matrices (two nested 5-point
#: stencils, lagrange_reference): the measured agreement is ~1e-9 relative; 1e-7 leaves margin
#: for awkward random geometry (cond(J) up to 1e3).
LAGRANGE_TOL = 1.0e-7
#: Power balance with dT/dt by a 5-point stencil of step 1e-3 s: ~1e-7 relative measured.
POWER_TOL = 1.0e-6
#: Residual J^T tau = b of the min-norm solve (normal equations on cond(J) < 1e3): rounding
#: eps cond(J)^2 <= 2e-10 relative at worst; 1e-9.
SOLVE_TOL = 1.0e-9


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


@SETTINGS
@given(data=st.data(), mech=mechanisms())
def test_fk_inverts_ik(data, mech):
    x, *_ = data.draw(states(mech))
    P = inverse_kinematics(mech, x, continuous=False)
    x_fk = forward_kinematics(mech, P.theta1, x0=x + 1e-3)
    assert np.abs(x_fk - x).max() < FK_TOL


@SETTINGS
@given(data=st.data(), mech=mechanisms())
def test_jacobian_matches_finite_differences(data, mech):
    x, *_ = data.draw(states(mech))
    J = screw_jacobian(mech, inverse_kinematics(mech, x, continuous=False)).J
    th0 = inverse_kinematics(mech, x, continuous=False).theta1
    J_fd = np.zeros_like(J)
    h = J_FD_STEP
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        th = {
            s: th0 + _wrap(inverse_kinematics(mech, x + s * d, continuous=False).theta1 - th0)
            for s in (-2, -1, 1, 2)
        }
        J_fd[:, :, k] = (th[-2] - 8 * th[-1] + 8 * th[1] - th[2]) / (12 * h)
    scale = np.abs(J_fd).max(axis=(1, 2))
    assert (np.abs(J - J_fd).max(axis=(1, 2)) / scale).max() < J_FD_TOL


@SETTINGS
@given(data=st.data(), mech=mechanisms())
def test_b_matches_lagrange(data, mech):
    x, xi, xi_dot, wrench = data.draw(states(mech, n_samples=2))
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, continuous=False)
    ref = lagrange_b(mech, x, xi, xi_dot, wrench)
    rel = np.abs(dyn.b - ref).max(axis=1) / np.abs(ref).max(axis=1)
    assert rel.max() < LAGRANGE_TOL


@SETTINGS
@given(data=st.data(), mech=mechanisms())
def test_energy_balance(data, mech):
    x, xi, xi_dot, wrench = data.draw(states(mech, n_samples=2))
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, continuous=False)
    tau = min_norm_torques(dyn.J, dyn.b)
    motor_power = np.einsum("ni,ni->n", tau, dyn.theta_dot)
    ref = power_balance_b_dot_xi(mech, x, xi, xi_dot, wrench)
    scale = np.abs(tau).max(axis=1) * np.abs(dyn.theta_dot).max(axis=1)
    assert (np.abs(motor_power - ref) / scale).max() < POWER_TOL


@SETTINGS
@given(data=st.data(), mech=mechanisms())
def test_min_norm_solves_the_projection(data, mech):
    x, xi, xi_dot, wrench = data.draw(states(mech))
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, continuous=False)
    tau = min_norm_torques(dyn.J, dyn.b)
    res = np.einsum("nij,ni->nj", dyn.J, tau) - dyn.b
    assert (np.abs(res).max(axis=1) / np.abs(dyn.b).max(axis=1)).max() < SOLVE_TOL


#: Screw b against the Drake reference: two exact formulations in floating point; measured
#: agreement is a few 1e-15 relative on the presets and 4e-14 on awkward random geometry.
DRAKE_TOL = 1.0e-11
#: The allocation's contracts on its own answers (residuals): the closed form meets J^T tau = b
#: and every bound to al.FEAS_TOL (N, N m); the MathematicalProgram to al.MP_FEAS_REL of the
#: sample's torque scale (Clarabel stops at 1e-10 in scaled units).


@settings(SETTINGS, max_examples=8)
@given(data=st.data(), mech=mechanisms())
def test_b_matches_drake(data, mech):
    from rrr_drake.description.trajectory import Trajectory
    from rrr_drake.reference.drake_reference import DrakeReference

    x, xi, xi_dot, wrench = data.draw(states(mech, n_samples=3))
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, continuous=False)
    traj = Trajectory(t=np.arange(3.0), x=x, xi=xi, xi_dot=xi_dot, wrench=wrench)
    ref = DrakeReference(mech).solve_trajectory(traj)
    rel = np.abs(dyn.b - ref.b).max(axis=1) / np.abs(ref.b).max(axis=1)
    assert rel.max() < DRAKE_TOL
    assert np.abs(dyn.J - ref.J).max() / np.abs(ref.J).max() < DRAKE_TOL


@SETTINGS
@given(
    data=st.data(),
    mech=mechanisms(n_min=4, n_max=4),
    method=st.sampled_from(("power", "min-max", "weighted")),
)
def test_allocation_constraints_hold(data, mech, method):
    """Residual check: each allocation's answer meets its own contract on random mechanisms."""
    from rrr_drake import allocation as al
    from rrr_drake.allocation import allocate

    x, xi, xi_dot, wrench = data.draw(states(mech, n_samples=4))
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, continuous=False)
    tau_max = 1.5 * np.abs(min_norm_torques(dyn.J, dyn.b)).max() + 1.0
    kw = {"weights": (1.0, 2.0, 3.0, 4.0)} if method == "weighted" else {}
    backend = "closed-form" if method == "power" else "mp"
    args = (mech, dyn.J, dyn.b, dyn.theta_dot)
    res = allocate(*args, method=method, tau_max=tau_max, backend=backend, **kw)
    ok = res.status == "ok"
    assert ok.any()
    if backend == "closed-form":
        tol = np.full(int(ok.sum()), al.FEAS_TOL)
    else:
        scale = al.prepare_problem(*args, method=method, tau_max=tau_max, **kw).scale
        tol = al.MP_FEAS_REL * scale[ok]
    tau = res.tau[ok]
    res_b = np.einsum("nij,ni->nj", dyn.J[ok], tau) - dyn.b[ok]
    assert np.all(np.abs(res_b).max(axis=1) <= tol)
    assert np.all(np.abs(tau).max(axis=1) <= tau_max + tol)
    signs = np.array([[1.0 if c == "+" else -1.0 for c in p] for p in res.pattern[ok]])
    assert np.all((signs * tau).min(axis=1) >= -tol)
    if method == "power":
        assert np.all(res.mu[ok] >= al.PAPER_PRELOAD_MIN - tol)  # the default floor of 'power'
