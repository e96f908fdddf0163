"""Inverse dynamics (Eq. 9-16) and min-norm torques (Eq. 17-19) against independent derivations.

The reference for ``b`` here does not use :mod:`rrr_drake.dynamics.screw`: it is d'Alembert's
principle in generalised coordinates x = (x, y, phi),

.. math:: b = \\sum_{bodies} J_{body}^T (m (a_c - g), I \\alpha) - F_{ext},

with each body's centre-of-mass position and angle taken from the closed-form IK, its
accelerations from 8th-order central differences in time along an analytic trajectory and its
Jacobian d(p_c, angle)/dx from 4th-order central differences in x. The power balance
sum(tau_i thetadot_i) = dT/dt - P_ext - P_gravity is checked with T from finite-difference
body velocities.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.optimize
from sample_mechanisms import asymmetric

from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import constant_acceleration
from rrr_drake.dynamics.kinematics import condition_number, inverse_kinematics
from rrr_drake.dynamics.screw import (
    SampleInverseDynamics,
    inverse_dynamics,
    kinetic_energy,
    min_norm_torques,
)
from rrr_drake.errors import SingularityError, UnreachablePoseError

#: Time step of the central differences along the trajectory, s. The test trajectory has
#: frequencies <= 25 rad/s, so omega h <= 0.025 and the 8th-order truncation (omega h)^8 / 3150
#: is ~1e-16; rounding is ~ 6.5 eps |p| / h^2 ~ 3e-10 m/s^2 against accelerations of ~10 m/s^2.
DT = 1e-3

#: Step of the central differences in x (m or rad) for the body Jacobians: as for J in
#: test_kinematics, the five-point stencil is accurate to ~1e-11 relative.
DX = 1e-5

#: b reference against the screw formulation, relative to the size of b (its force part for the
#: forces, its moment part for the moment). The two FD stages above leave ~1e-10 (1.6e-10
#: measured, on the moment); 1e-8 keeps a 60x margin and still fails on any modelling slip: a
#: 0.1 % change of one link's inertia moves b by 5e-6, a 0.1 mm com shift by 1e-4.
B_RTOL = 1e-8

#: Motor and link rates (theta_dot, omega2, theta_ddot, alpha2) against the FD of the IK angles,
#: relative to each quantity's largest magnitude: the same two FD stages as b without the body
#: Jacobians, 3.3e-11 measured over the cases; the B_RTOL bound of 1e-8 leaves a 300x margin.
RATE_RTOL = B_RTOL

#: Power balance: dT/dt by 8th-order central differences of T (itself from FD velocities),
#: relative to the largest of |dT/dt|, |P_ext|, |P_gravity| along the trajectory: 1e-11
#: measured, 1e-9 allowed.
POWER_RTOL = 1e-9

#: T from the library against T from FD body velocities (8th order, step DT): ~1e-12 relative.
ENERGY_RTOL = 1e-9

#: Linear-algebra identities (J^T tau = b, min-norm against an SVD pseudo-inverse, KKT) on
#: cond(J) <= ~300: residuals of eps * cond^2 ~ 1e-11 relative at worst.
LINALG_RTOL = 1e-10

#: scipy's SLSQP stops at ftol; 1e-12 on the objective gives tau to ~1e-6 relative.
SLSQP_RTOL = 1e-5


def slsqp_maxiter(n: int) -> int:
    """SLSQP's iteration limit on min tau^T W tau s.t. J^T tau = b with exact gradients (the
    objective's and the constraint's Jacobian J^T): a quasi-Newton method on a quadratic with
    linear constraints ends in at most n + 1 iterations with exact line searches; twice that
    for inexact ones (2-3 measured, whatever the BLAS kernel). Without the constraint's
    Jacobian SLSQP differences it (errors ~1e-8) and, depending on the kernel's rounding,
    stalls against ftol until a limit of 200."""
    return 2 * (n + 1)


#: Platform-only static load (link masses 1e-300 kg, their weights far below rounding): the
#: force is -m_p g computed once more (0 measured), the moment a cross product of 0.1 m and
#: ~10 N numbers (2.2e-16 relative measured).
STATIC_FORCE_RTOL = 1e-14
STATIC_MOMENT_RTOL = 1e-12

#: Batched against one-sample calls: the same floating-point operations per sample, so equal to
#: the last ulp (0 measured); 1e-15 relative only absorbs a different summation order.
BATCH_RTOL = 1e-15
BATCH_ATOL = 1e-15

#: The one-sample path against the batched kernel: the same operations in the same order on
#: floats (0 difference measured); 4 ulp of the largest magnitude only allows math.sin/cos
#: and numpy's to differ in the last bit.
SAMPLE_RTOL = 1e-15

# Central-difference weights (offset, weight).
D1_8 = ((1, 4 / 5), (2, -1 / 5), (3, 4 / 105), (4, -1 / 280))
D2_8 = ((0, -205 / 72), (1, 8 / 5), (2, -1 / 5), (3, 8 / 315), (4, -1 / 560))
D1_4 = ((1, 8 / 12), (2, -1 / 12))


def _wrap(a):
    return np.remainder(a + np.pi, 2 * np.pi) - np.pi


# ---------------------------------------------------------------- analytic test trajectory

_AMP = np.array([[0.02, 0.008], [0.015, -0.01], [0.12, 0.05]])
_OMEGA = np.array([[12.0, 25.0], [15.0, 21.0], [10.0, 23.0]])
_PHASE = np.array([[0.1, 0.7], [1.3, 0.2], [0.4, 2.0]])


def test_trajectory(t):
    """x, xi, xi_dot (N, 3) of a smooth multi-sine path; ~10 m/s^2 and ~100 rad/s^2."""
    arg = _OMEGA * np.asarray(t, dtype=float)[:, None, None] + _PHASE
    x = (_AMP * np.sin(arg)).sum(-1)
    xi = (_AMP * _OMEGA * np.cos(arg)).sum(-1)
    xi_dot = -(_AMP * _OMEGA**2 * np.sin(arg)).sum(-1)
    return x, xi, xi_dot


test_trajectory.__test__ = False  # a helper, not a test


def external_wrench(t):
    t = np.asarray(t, dtype=float)
    return np.column_stack((2.0 * np.sin(3 * t), -1.0 + np.cos(2 * t), 0.1 * np.sin(5 * t)))


# ---------------------------------------------------------------- the independent reference


def body_coordinates(mech, x):
    """Com positions (N, 2n+1, 2) and angles (N, 2n+1): links i1, links i2, the platform."""
    p = inverse_kinematics(mech, x, continuous=False)
    O = mech.base
    com1 = O + mech.c1[:, None] * (p.p_WB - O) / mech.l1[:, None]
    com2 = p.p_WB + mech.c2[:, None] * (p.p_WC - p.p_WB) / mech.l2[:, None]
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    rx, ry = mech.platform.com
    comp = np.column_stack((x[:, 0] + c * rx - s * ry, x[:, 1] + s * rx + c * ry))
    pos = np.concatenate((com1, com2, comp[:, None]), axis=1)
    ang = np.concatenate((p.theta1, p.theta2, x[:, 2:3]), axis=1)
    return pos, ang


def body_inertias(mech):
    p = mech.platform
    m = np.concatenate((mech.m1, mech.m2, [p.mass]))
    inertia = np.concatenate((mech.I1, mech.I2, [p.inertia]))
    return m, inertia


def _stencil(mech, path, t, offsets, h):
    """Body coordinates at t + k h for every offset k: pos (N, K, B, 2), angle (N, K, B)."""
    tt = (np.asarray(t)[:, None] + h * np.asarray(offsets)[None, :]).ravel()
    pos, ang = body_coordinates(mech, path(tt)[0])
    K = len(offsets)
    return pos.reshape(len(t), K, *pos.shape[1:]), ang.reshape(len(t), K, ang.shape[1])


def fd_time_derivatives(mech, path, t, h=DT):
    """(v_c, a_c, omega, alpha) of every body by 8th-order central differences in time."""
    offsets = np.arange(-4, 5)
    pos, ang = _stencil(mech, path, t, offsets, h)
    ang = _wrap(ang - ang[:, 4:5])  # angles relative to the centre: no 2 pi jumps
    v = sum(w * (pos[:, 4 + k] - pos[:, 4 - k]) for k, w in D1_8) / h
    om = sum(w * (ang[:, 4 + k] - ang[:, 4 - k]) for k, w in D1_8) / h
    a = sum(w * (pos[:, 4 + k] + pos[:, 4 - k]) for k, w in D2_8[1:]) + D2_8[0][1] * pos[:, 4]
    al = sum(w * (ang[:, 4 + k] + ang[:, 4 - k]) for k, w in D2_8[1:]) + D2_8[0][1] * ang[:, 4]
    return v, a / h**2, om, al / h**2


def fd_body_jacobians(mech, x, h=DX):
    """d(p_c)/dx (N, B, 2, 3) and d(angle)/dx (N, B, 3) by 4th-order central differences."""
    pos0, ang0 = body_coordinates(mech, x)
    Jp = np.zeros(pos0.shape + (3,))
    Ja = np.zeros(ang0.shape + (3,))
    for j in range(3):
        for k, w in D1_4:
            for sign in (1, -1):
                xs = x.copy()
                xs[:, j] += sign * k * h
                pos, ang = body_coordinates(mech, xs)
                Jp[..., j] += sign * w * (pos - pos0) / h
                Ja[..., j] += sign * w * _wrap(ang - ang0) / h
    return Jp, Ja


def reference_b(mech, path, t, wrench=None):
    """d'Alembert / virtual work in x with FD accelerations and FD body Jacobians."""
    x = path(t)[0]
    _, a, _, al = fd_time_derivatives(mech, path, t)
    Jp, Ja = fd_body_jacobians(mech, x)
    m, inertia = body_inertias(mech)
    F = m[None, :, None] * (a - mech.gravity_vector)  # (N, B, 2)
    M = inertia[None, :] * al  # (N, B)
    b = np.einsum("nbij,nbi->nj", Jp, F) + np.einsum("nbj,nb->nj", Ja, M)
    return b if wrench is None else b - wrench


def fd_kinetic_energy(mech, path, t):
    v, _, om, _ = fd_time_derivatives(mech, path, t)
    m, inertia = body_inertias(mech)
    return 0.5 * (m * np.einsum("nbi,nbi->nb", v, v)).sum(1) + 0.5 * (inertia * om**2).sum(1)


# ---------------------------------------------------------------- cases


def _preset(name, **kw):
    mech = load_mechanism(name)
    return replace(mech, **kw) if kw else mech


CASES = {
    # name: (mechanism factory, external wrench or None)
    "4rrr": (lambda: _preset("4rrr"), None),
    "3rrr": (lambda: _preset("3rrr"), None),
    "4rrr-gravity-wrench": (lambda: _preset("4rrr", gravity=(0.0, -9.81)), external_wrench),
    "3rrr-gravity-wrench": (lambda: _preset("3rrr", gravity=(3.0, -9.81)), external_wrench),
    "asym4-wrench": (lambda: asymmetric(4), external_wrench),
    "asym3": (lambda: asymmetric(3), None),
    "asym5-wrench": (lambda: asymmetric(5), external_wrench),
}

TIMES = np.linspace(0.0, 0.6, 25)


def _run(name):
    factory, wrench_fn = CASES[name]
    mech = factory()
    x, xi, xi_dot = test_trajectory(TIMES)
    wrench = None if wrench_fn is None else wrench_fn(TIMES)
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, t=TIMES)
    assert np.max(dyn.cond) < 300.0, "test trajectory too close to a singularity"
    return mech, x, xi, xi_dot, wrench, dyn


def _assert_b_close(b, b_ref):
    for sl in (slice(0, 2), slice(2, 3)):
        scale = np.max(np.abs(b_ref[:, sl]))
        err = np.max(np.abs(b[:, sl] - b_ref[:, sl])) / scale
        assert err <= B_RTOL, (sl, err)


def test_the_cases_have_nonzero_offsets_gravity_and_wrench():
    mech = asymmetric(4)
    assert set(mech.elbow) == {1.0, -1.0}
    assert not np.allclose(mech.c1, mech.l1 / 2) and not np.allclose(mech.c2, mech.l2 / 2)
    assert mech.platform.com != (0.0, 0.0) and mech.gravity != (0.0, 0.0)
    assert len(set(mech.l1)) == mech.n and not np.allclose(mech.l1, mech.l2)


@pytest.mark.parametrize("name", sorted(CASES))
def test_b_matches_dalembert_with_finite_differences(name):
    mech, x, xi, xi_dot, wrench, dyn = _run(name)
    _assert_b_close(dyn.b, reference_b(mech, lambda t: test_trajectory(t), TIMES, wrench))


def test_b_on_the_paper_trajectory():
    mech = load_mechanism("4rrr")
    traj = constant_acceleration(n_samples=9)
    t = traj.t[1:-1]  # the stencil needs both sides of every sample
    x, xi, xi_dot = traj.at(t)
    dyn = inverse_dynamics(mech, x, xi, xi_dot, t=t)
    _assert_b_close(dyn.b, reference_b(mech, traj.at, t))


@pytest.mark.parametrize("name", sorted(CASES))
def test_rates_match_finite_differences(name):
    """theta_dot, theta_ddot of the motors and omega, alpha of the links i2."""
    mech, x, xi, xi_dot, wrench, dyn = _run(name)
    _, _, om, al = fd_time_derivatives(mech, test_trajectory, TIMES)
    n = mech.n
    for got, ref in (
        (dyn.theta_dot, om[:, :n]),
        (dyn.omega2, om[:, n : 2 * n]),
        (dyn.theta_ddot, al[:, :n]),
        (dyn.alpha2, al[:, n : 2 * n]),
    ):
        assert np.max(np.abs(got - ref)) <= RATE_RTOL * np.max(np.abs(ref))


@pytest.mark.parametrize("name", sorted(CASES))
def test_power_balance(name):
    """sum(tau_i thetadot_i) = dT/dt - P_ext - P_gravity along the trajectory."""
    mech, x, xi, xi_dot, wrench, dyn = _run(name)
    tau = min_norm_torques(dyn.J, dyn.b)
    v, _, om, _ = fd_time_derivatives(mech, test_trajectory, TIMES)
    P_motor = np.sum(tau * om[:, : mech.n], axis=1)  # thetadot from FD of the IK angles
    H = DT
    T = np.stack(
        [fd_kinetic_energy(mech, test_trajectory, TIMES + k * H) for k in range(-4, 5)], axis=1
    )
    dT = sum(w * (T[:, 4 + k] - T[:, 4 - k]) for k, w in D1_8) / H
    P_ext = np.zeros_like(dT) if wrench is None else np.sum(wrench * xi, axis=1)
    m, _ = body_inertias(mech)
    P_grav = np.einsum("b,nbi,i->n", m, v, mech.gravity_vector)
    scale = max(np.abs(dT).max(), np.abs(P_ext).max(), np.abs(P_grav).max())
    assert np.max(np.abs(P_motor - (dT - P_ext - P_grav))) <= POWER_RTOL * scale


@pytest.mark.parametrize("name", sorted(CASES))
def test_kinetic_energy_matches_fd_velocities(name):
    mech, x, xi, xi_dot, wrench, dyn = _run(name)
    T_ref = fd_kinetic_energy(mech, test_trajectory, TIMES)
    np.testing.assert_allclose(kinetic_energy(mech, dyn, xi), T_ref, rtol=ENERGY_RTOL)


def test_gravity_alone_is_the_static_load():
    """At rest, b = -(total weight) at O' plus the moment of the weights about O'."""
    mech = asymmetric(4)
    x = np.array([[0.01, -0.005, 0.05]])
    dyn = inverse_dynamics(mech, x, np.zeros((1, 3)), np.zeros((1, 3)))
    pos, _ = body_coordinates(mech, x)
    Jp, _ = fd_body_jacobians(mech, x)
    m, _ = body_inertias(mech)
    g = mech.gravity_vector
    b_ref = -np.einsum("nbij,b,i->nj", Jp, m, g)
    _assert_b_close(dyn.b, b_ref)
    # The platform's own weight enters as a force at O' plus its moment about O'.
    only_platform = replace(
        mech,
        chains=tuple(
            replace(c, link1=replace(c.link1, mass=1e-300), link2=replace(c.link2, mass=1e-300))
            for c in mech.chains
        ),
    )
    d = inverse_dynamics(only_platform, x, np.zeros((1, 3)), np.zeros((1, 3)))
    mp = mech.platform.mass
    r = pos[0, -1] - x[0, :2]
    np.testing.assert_allclose(d.b[0, :2], -mp * g, rtol=STATIC_FORCE_RTOL)
    np.testing.assert_allclose(
        d.b[0, 2], -mp * (r[0] * g[1] - r[1] * g[0]), rtol=STATIC_MOMENT_RTOL
    )


# ---------------------------------------------------------------- torques


@pytest.mark.parametrize("name", sorted(CASES))
def test_min_norm_torques(name):
    mech, x, xi, xi_dot, wrench, dyn = _run(name)
    J, b = dyn.J, dyn.b
    tau = min_norm_torques(J, b)
    scale = np.abs(b).max(axis=1, keepdims=True)
    assert np.max(np.abs(np.einsum("nij,ni->nj", J, tau) - b) / scale) <= LINALG_RTOL
    tau_pinv = np.stack([np.linalg.pinv(j.T) @ bb for j, bb in zip(J, b)])
    tscale = np.abs(tau_pinv).max(axis=1, keepdims=True)
    assert np.max(np.abs(tau - tau_pinv) / tscale) <= LINALG_RTOL
    if mech.n == 3:
        tau_inv = np.stack([np.linalg.inv(j).T @ bb for j, bb in zip(J, b)])
        assert np.max(np.abs(tau - tau_inv) / tscale) <= LINALG_RTOL
        # Weights do not matter when the solution is unique.
        tau_w = min_norm_torques(J, b, weights=np.array([1.0, 5.0, 0.2]))
        assert np.max(np.abs(tau_w - tau_inv) / tscale) <= LINALG_RTOL


def _kkt(j, bb, w):
    """min tau^T W tau s.t. J^T tau = b by the KKT system [[2W, J], [J^T, 0]]."""
    n = j.shape[0]
    K = np.block([[2 * np.diag(w), j], [j.T, np.zeros((3, 3))]])
    return np.linalg.solve(K, np.r_[np.zeros(n), bb])[:n]


@pytest.mark.parametrize("name", ["4rrr-gravity-wrench", "asym4-wrench", "asym5-wrench"])
def test_weighted_torques_minimise_tau_w_tau(name):
    mech, x, xi, xi_dot, wrench, dyn = _run(name)
    J, b = dyn.J, dyn.b
    w = np.linspace(0.5, 3.0, mech.n)
    tau = min_norm_torques(J, b, weights=w)
    scale = np.abs(b).max(axis=1, keepdims=True)
    assert np.max(np.abs(np.einsum("nij,ni->nj", J, tau) - b) / scale) <= LINALG_RTOL
    tau_kkt = np.stack([_kkt(j, bb, w) for j, bb in zip(J, b)])
    tscale = np.abs(tau_kkt).max(axis=1, keepdims=True)
    assert np.max(np.abs(tau - tau_kkt) / tscale) <= LINALG_RTOL
    # The unweighted solution is feasible too but costs more in the weighted objective.
    tau0 = min_norm_torques(J, b)
    assert np.all(np.einsum("ni,i,ni->n", tau, w, tau) <= np.einsum("ni,i,ni->n", tau0, w, tau0))
    for k in (0, len(b) // 2):  # a general-purpose optimiser agrees
        res = scipy.optimize.minimize(
            lambda z: z @ (w * z),
            tau0[k],
            jac=lambda z: 2 * w * z,
            constraints=[
                {
                    "type": "eq",
                    "fun": lambda z, k=k: J[k].T @ z - b[k],
                    "jac": lambda z, k=k: J[k].T,
                }
            ],
            method="SLSQP",
            options={"ftol": 1e-14, "maxiter": slsqp_maxiter(mech.n)},
        )
        assert res.success, res.message
        np.testing.assert_allclose(tau[k], res.x, rtol=0, atol=SLSQP_RTOL * np.abs(tau[k]).max())


def test_batched_torques_equal_per_sample():
    """Exact identity: the batched solve gives what one sample at a time gives (no cross-talk
    in the batch); and the batch's cond(J) against numpy (independent)."""
    mech, x, xi, xi_dot, wrench, dyn = _run("asym4-wrench")
    tau = min_norm_torques(dyn.J, dyn.b)
    one = np.concatenate([min_norm_torques(dyn.J[k : k + 1], dyn.b[k : k + 1]) for k in range(5)])
    np.testing.assert_allclose(tau[:5], one, rtol=BATCH_RTOL, atol=0)
    single = inverse_dynamics(mech, x[7], xi[7], xi_dot[7], None if wrench is None else wrench[7])
    np.testing.assert_allclose(single.b[0], dyn.b[7], rtol=BATCH_RTOL, atol=BATCH_ATOL)
    # The batch's cond(J) against numpy's SVD, sample by sample (cond < 300 here).
    np.testing.assert_allclose(
        condition_number(dyn.J), [np.linalg.cond(j) for j in dyn.J], rtol=LINALG_RTOL
    )


@pytest.mark.parametrize("name", ["3rrr", "asym4-wrench"])
def test_singular_jacobian_is_a_typed_error(name):
    """A rank-deficient J cannot carry b: a SingularityError naming the sample, no inf/nan."""
    mech, x, xi, xi_dot, wrench, dyn = _run(name)
    J = np.array(dyn.J)
    J[4, :, 2] = 0.0  # no motor can produce a moment: J^T loses rank
    with pytest.raises(SingularityError, match="singular at sample 4"):
        min_norm_torques(J, dyn.b)


#: Two implementations of the same Jacobian: the paper-form screw_jacobian (twists, wrenches,
#: reciprocal products) and the fused kernel inside inverse_dynamics. Same formulas, different
#: order of floating-point operations: they agree to a few eps. This is a consistency check of
#: the two code paths, not an independent one; J itself is held to finite differences of the
#: IK in test_kinematics and to Drake in test_drake_reference.
KERNEL_TOL = 1.0e-13


@pytest.mark.parametrize("n", [3, 4, 5])
def test_fused_kernel_matches_the_paper_form_jacobian(n):
    from rrr_drake.dynamics.kinematics import inverse_kinematics, screw_jacobian

    mech = asymmetric(n)
    rng = np.random.default_rng(77 + n)
    x = rng.uniform(-1, 1, (300, 3)) * [0.02, 0.02, 0.1]
    xi = rng.normal(size=(300, 3))
    dyn = inverse_dynamics(mech, x, xi, 0 * xi, continuous=False)
    ref = screw_jacobian(mech, inverse_kinematics(mech, x, continuous=False))
    scale = np.abs(ref.J).max()
    assert np.abs(dyn.J - ref.J).max() <= KERNEL_TOL * scale
    assert np.abs(dyn.jac.J_theta - ref.J_theta).max() <= KERNEL_TOL
    assert np.abs(dyn.jac.zeta_a - ref.zeta_a).max() <= KERNEL_TOL


@pytest.mark.parametrize("name", sorted(CASES))
def test_one_sample_path_equals_the_batched_kernel(name):
    """SampleInverseDynamics (the per-step controllers' path) against inverse_dynamics."""
    mech, x, xi, xi_dot, wrench, dyn = _run(name)
    one = SampleInverseDynamics(mech)
    for k in range(len(x)):
        b, theta_dot, theta_ddot = one(
            x[k], xi[k], xi_dot[k], None if wrench is None else wrench[k]
        )
        for got, ref in ((b, dyn.b[k]), (theta_dot, dyn.theta_dot[k]),
                         (theta_ddot, dyn.theta_ddot[k])):  # fmt: skip
            scale = np.abs(ref).max()
            np.testing.assert_allclose(got, ref, rtol=0, atol=4 * SAMPLE_RTOL * scale)


def test_one_sample_path_refuses_an_unreachable_pose_as_the_kernel_does():
    mech = load_mechanism("4rrr")
    far, zero = np.array([0.5, 0.0, 0.0]), np.zeros(3)
    with pytest.raises(UnreachablePoseError) as batched:
        inverse_dynamics(mech, far[None], zero[None], zero[None], continuous=False)
    with pytest.raises(UnreachablePoseError) as one:
        SampleInverseDynamics(mech)(far, zero, zero)
    assert str(one.value) == str(batched.value)
