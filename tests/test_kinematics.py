"""Kinematics: closed-form IK, Newton FK and the screw Jacobian against independent checks."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
from sample_mechanisms import asymmetric

from rrr_drake.description.mechanism import Mechanism, load_mechanism
from rrr_drake.dynamics.kinematics import (
    check_conditioning,
    condition_number,
    forward_kinematics,
    inverse_kinematics,
    screw_jacobian,
)
from rrr_drake.errors import ConvergenceError, SingularityError, UnreachablePoseError

#: IK identities |B - O| = l1, |C - B| = l2 hold to rounding: a few ulps of 0.2-0.5 m numbers.
IK_LENGTH_TOL = 1e-15

#: FK stops once every loop residual is below FK_TOLERANCE (1e-12 m); Newton's last, quadratic
#: step usually lands at the rounding floor, so pose errors are ~1e-15 (2e-13 measured at cond(J)
#: ~250). 1e-11 m (and rad) still catches any wrong solution or a stop short of convergence.
FK_POSE_TOL = 1e-11

#: Central differences of the IK angles: the 4th-order five-point stencil with step 1e-5 (m or
#: rad) has truncation h^4 |theta^(5)| / 30 ~ 1e-20 * 1e5 (derivatives grow like 1/l^k with
#: l ~ 0.1 m) and rounding ~ 3 eps |theta| / h ~ 1e-10; entries of J are 1-10, so the error
#: relative to the largest entry is ~1e-11 (1.5e-11 measured): 1e-9 leaves a 50x margin.
FD_STEP = 1e-5
J_FD_RTOL = 1e-9

#: Exact identities (reciprocity, J_theta = l1 sin(theta2 - theta1)) evaluated in floating point
#: on quantities of size ~0.1-1: a few ulps.
IDENTITY_TOL = 1e-14

#: cond(J) from the library (closed-form eigenvalues of J^T J, relative error ~eps cond^2, and an
#: SVD above cond 1e3) against numpy's SVD-based 2-norm condition number: for cond <= 300,
#: eps cond^2 ~ 2e-11; 1e-10 relative.
COND_RTOL = 1e-10

#: Unwrapped IK angles against the wrapped ones, modulo 2 pi: both atan2 of the same points,
#: the unwrapping adds multiples of 2 pi, rounding of |theta| <~ 4 pi (0 measured).
UNWRAP_TOL = 1e-12

#: Error messages print lengths with 6 significant digits (:.6g): half a unit in the 6th digit
#: is <= 5e-6 relative.
MESSAGE_RTOL = 1e-5

#: cond(J) of J = U diag(sigma) V^T against max(sigma) / min(sigma). The library's closed form
#: on J^T J is accurate to ~eps cond^2 relative (CLOSED_FORM_COND_EPS, a few eps rounded up);
#: above cond 1e3 it falls back to the SVD, accurate to ~eps cond (SVD_COND_EPS); never asked
#: for better than COND_FLOOR_RTOL, the rounding of U, V and sigma themselves.
CLOSED_FORM_COND_EPS = 1e-14
SVD_COND_EPS = 1e-15
COND_FLOOR_RTOL = 1e-13
#: Above this cond the library uses the SVD (kinematics.condition_number).
SVD_FALLBACK_COND = 1e3
#: A rank-2 J (sigma_min = 0 exactly) is computed with a sigma_min of rounding size,
#: ~eps sigma_max, so cond > 1e14 (1 / (100 eps)) at least.
RANK_DEFICIENT_COND = 1e14

#: Sampled poses keep cond(J) below this so that the finite differences above are meaningful.
WELL_CONDITIONED = 300.0


def flipped(mech: Mechanism) -> Mechanism:
    """The same mechanism with every chain in the other working mode."""
    return replace(mech, chains=tuple(replace(c, elbow=-c.elbow) for c in mech.chains))


MECHANISMS = {
    "4rrr": lambda: load_mechanism("4rrr"),
    "3rrr": lambda: load_mechanism("3rrr"),
    "4rrr-flipped": lambda: flipped(load_mechanism("4rrr")),
    "asym4": lambda: asymmetric(4),
    "asym3": lambda: asymmetric(3),
    "asym5": lambda: asymmetric(5),
}


def _ref_points(mech, x):
    """C_i and |O_i C_i| computed here, independently of the library."""
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    ax, ay = mech.attach[:, 0], mech.attach[:, 1]
    C = np.stack(
        (
            x[:, :1] + c[:, None] * ax - s[:, None] * ay,
            x[:, 1:2] + s[:, None] * ax + c[:, None] * ay,
        ),
        -1,
    )
    d = C - mech.base
    return C, np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)


def random_poses(mech, n_samples, seed, *, xy=0.04, phi=0.25):
    """Seeded random poses around home that every chain reaches, with cond(J) bounded."""
    rng = np.random.default_rng(seed)
    x = np.column_stack(
        (rng.uniform(-xy, xy, (4 * n_samples, 2)), rng.uniform(-phi, phi, 4 * n_samples))
    )
    _, L = _ref_points(mech, x)
    margin = 0.01
    ok = np.all((L < mech.l1 + mech.l2 - margin) & (L > np.abs(mech.l1 - mech.l2) + margin), axis=1)
    x = x[ok]
    jac = screw_jacobian(mech, inverse_kinematics(mech, x, continuous=False))
    x = x[condition_number(jac.J) < WELL_CONDITIONED]
    assert x.shape[0] >= n_samples, "too few reachable, well-conditioned samples"
    return x[:n_samples]


def _wrap(a):
    return np.remainder(a + np.pi, 2 * np.pi) - np.pi


# --------------------------------------------------------------------------- IK


@pytest.mark.parametrize("name", sorted(MECHANISMS))
def test_ik_satisfies_loop_lengths_and_working_mode(name):
    mech = MECHANISMS[name]()
    x = random_poses(mech, 200, seed=1)
    p = inverse_kinematics(mech, x, continuous=False)
    C, _ = _ref_points(mech, x)
    np.testing.assert_allclose(p.p_WC, C, rtol=0, atol=IK_LENGTH_TOL)
    np.testing.assert_allclose(p.s_W, C - x[:, None, :2], rtol=0, atol=IK_LENGTH_TOL)
    OB = p.p_WB - mech.base
    BC = C - p.p_WB
    np.testing.assert_allclose(
        np.linalg.norm(OB, axis=-1), mech.l1 + 0 * OB[..., 0], atol=IK_LENGTH_TOL
    )
    np.testing.assert_allclose(
        np.linalg.norm(BC, axis=-1), mech.l2 + 0 * BC[..., 0], atol=IK_LENGTH_TOL
    )
    # Elbow side: B left (+1) or right (-1) of the directed line O -> C.
    OC = C - mech.base
    side = np.sign(OC[..., 0] * OB[..., 1] - OC[..., 1] * OB[..., 0])
    assert np.all(side == mech.elbow)
    # The angles are those of the link vectors.
    np.testing.assert_allclose(
        _wrap(p.theta1 - np.arctan2(OB[..., 1], OB[..., 0])), 0, atol=IDENTITY_TOL
    )
    np.testing.assert_allclose(
        _wrap(p.theta2 - np.arctan2(BC[..., 1], BC[..., 0])), 0, atol=IDENTITY_TOL
    )


def test_both_working_modes_mirror_each_other():
    """Flipping the elbow reflects B across the line O C: theta1 +- the same half-angle."""
    mech = load_mechanism("4rrr")
    x = random_poses(mech, 50, seed=2)
    a = inverse_kinematics(mech, x, continuous=False)
    b = inverse_kinematics(flipped(mech), x, continuous=False)
    C, _ = _ref_points(mech, x)
    d = C - mech.base
    line = np.arctan2(d[..., 1], d[..., 0])
    np.testing.assert_allclose(
        _wrap(a.theta1 - line), -_wrap(b.theta1 - line), rtol=0, atol=IDENTITY_TOL
    )
    assert np.all(_wrap(a.theta1 - line) > 0)


def test_ik_continuous_unwraps_along_a_trajectory():
    mech = load_mechanism("3rrr")
    phi = np.linspace(0.0, 0.5, 200)
    x = np.column_stack((0.02 * np.cos(5 * phi), 0.02 * np.sin(5 * phi), phi))
    cont = inverse_kinematics(mech, x, continuous=True)
    wrapped = inverse_kinematics(mech, x, continuous=False)
    # 200 samples over phi in [0, 0.5]: true steps are <= 0.0023 rad, a wrap would be 2 pi
    assert np.all(np.abs(np.diff(cont.theta1, axis=0)) < 0.1)
    np.testing.assert_allclose(_wrap(cont.theta1 - wrapped.theta1), 0, atol=UNWRAP_TOL)
    assert np.all(np.abs(wrapped.theta1) <= np.pi)


def _floats(msg):
    return [float(v) for v in re.findall(r"[-+]?\d+\.?\d*(?:[eE][-+]?\d+)?", msg)]


def test_unreachable_pose_names_chain_time_distance_and_reach():
    mech = asymmetric(4)
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.35, 0.05, 0.0]])
    C, L = _ref_points(mech, x)
    reach = mech.l1 + mech.l2
    i = int(np.argmax(L[2] >= reach))  # first chain that cannot reach sample 2
    assert L[2, i] >= reach[i]
    t = np.array([0.0, 0.5, 1.25])
    with pytest.raises(UnreachablePoseError) as info:
        inverse_kinematics(mech, x, t=t)
    msg = str(info.value)
    assert "\n" not in msg
    assert f"chain {i + 1} " in msg and "sample 2" in msg and "t = 1.25 s" in msg
    nums = _floats(msg)
    assert any(abs(v - L[2, i]) <= MESSAGE_RTOL * L[2, i] for v in nums), msg
    assert any(abs(v - reach[i]) <= MESSAGE_RTOL * reach[i] for v in nums), msg
    assert "reach" in msg


def test_inner_reach_is_named():
    mech = asymmetric(3)
    # Put C_1 onto O_1: distance 0 < |l1 - l2|.
    O, a = np.array(mech.base[0]), np.array(mech.attach[0])
    x = np.array([[O[0] - a[0], O[1] - a[1], 0.0]])
    with pytest.raises(UnreachablePoseError, match=r"chain 1 .*inner reach"):
        inverse_kinematics(mech, x)


# --------------------------------------------------------------------------- FK


@pytest.mark.parametrize("name", sorted(MECHANISMS))
def test_fk_inverts_ik(name):
    mech = MECHANISMS[name]()
    x = random_poses(mech, 200, seed=3)
    theta1 = inverse_kinematics(mech, x, continuous=False).theta1
    rng = np.random.default_rng(4)
    x0 = x + rng.normal(scale=(3e-3, 3e-3, 0.03), size=x.shape)
    np.testing.assert_allclose(forward_kinematics(mech, theta1, x0=x0), x, rtol=0, atol=FK_POSE_TOL)


def test_fk_from_home_near_home():
    mech = load_mechanism("4rrr")
    x = random_poses(mech, 50, seed=5, xy=0.02, phi=0.1)
    theta1 = inverse_kinematics(mech, x, continuous=False).theta1
    np.testing.assert_allclose(forward_kinematics(mech, theta1), x, rtol=0, atol=FK_POSE_TOL)
    # Angles shifted by 2 pi describe the same configuration.
    np.testing.assert_allclose(
        forward_kinematics(mech, theta1 + 2 * np.pi), x, rtol=0, atol=FK_POSE_TOL
    )


def test_fk_failure_raises_convergence_error():
    mech = load_mechanism("4rrr")
    x = random_poses(mech, 5, seed=6)
    theta1 = inverse_kinematics(mech, x, continuous=False).theta1
    # Loops that cannot close: chain 1 turned by half a turn.
    bad = theta1.copy()
    bad[:, 0] += np.pi
    with pytest.raises(ConvergenceError, match="forward kinematics"):
        forward_kinematics(mech, bad, x0=x)
    # Too few iterations from a far guess.
    with pytest.raises(ConvergenceError, match="did not converge at sample"):
        forward_kinematics(mech, theta1, x0=x + 0.01, max_iterations=1)


# --------------------------------------------------------------------------- Jacobian


def _fd_jacobian(mech, x):
    """d theta_i1 / d x by the five-point central stencil on the closed-form IK."""
    J = np.empty(x.shape[:1] + (mech.n, 3))
    weights = ((-2, 1 / 12), (-1, -8 / 12), (1, 8 / 12), (2, -1 / 12))
    th0 = inverse_kinematics(mech, x, continuous=False).theta1
    for k in range(3):
        acc = np.zeros_like(th0)
        for m, w in weights:
            xs = x.copy()
            xs[:, k] += m * FD_STEP
            acc += -w * _wrap(th0 - inverse_kinematics(mech, xs, continuous=False).theta1)
        J[:, :, k] = acc / FD_STEP
    return J


@pytest.mark.parametrize("name", sorted(MECHANISMS))
def test_jacobian_matches_finite_differences_of_ik(name):
    mech = MECHANISMS[name]()
    x = random_poses(mech, 100, seed=7)
    jac = screw_jacobian(mech, inverse_kinematics(mech, x, continuous=False))
    J_fd = _fd_jacobian(mech, x)
    scale = np.abs(jac.J).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(jac.J - J_fd) / scale) <= J_FD_RTOL
    assert jac.J.shape == (x.shape[0], mech.n, 3)


def _twist_at(p_WJ, p_WR):
    """Unit twist of a revolute at J about z, referenced at R: (omega x (R - J), 1)."""
    r = p_WR - p_WJ
    return np.concatenate((-r[..., 1:2], r[..., 0:1], np.ones_like(r[..., :1])), axis=-1)


@pytest.mark.parametrize("name", sorted(MECHANISMS))
def test_reciprocity_and_j_theta(name):
    mech = MECHANISMS[name]()
    x = random_poses(mech, 100, seed=8)
    p = inverse_kinematics(mech, x, continuous=False)
    jac = screw_jacobian(mech, p)
    O = x[:, None, :2]
    for joint in (p.p_WB, p.p_WC):  # both passive joints of every chain
        xi = _twist_at(joint, O)
        assert np.max(np.abs(np.sum(jac.zeta_a * xi, axis=-1))) <= IDENTITY_TOL
    # xi_i1 is the unit rotation about O_i seen at O': its velocity part is the velocity of O'
    # turning about O_i at 1 rad/s, i.e. orthogonal to O' - O_i, as long, counter-clockwise.
    r = O - mech.base
    v = jac.xi_1[..., :2]
    np.testing.assert_allclose(jac.xi_1[..., 2], 1.0, rtol=0, atol=0)
    np.testing.assert_allclose(np.sum(v * r, -1), 0.0, rtol=0, atol=IDENTITY_TOL)
    np.testing.assert_allclose(
        np.linalg.norm(v, axis=-1), np.linalg.norm(r, axis=-1), rtol=IDENTITY_TOL
    )
    assert np.all(r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0] > 0)
    # J_theta = zeta_ia o xi_i1 against its closed form l1 sin(theta2 - theta1).
    np.testing.assert_allclose(
        jac.J_theta, mech.l1 * np.sin(p.theta2 - p.theta1), rtol=0, atol=IDENTITY_TOL
    )
    # zeta_ia is a unit force (its line passes B_i and C_i by the reciprocity above), pointing
    # from B_i to C_i. J = J_theta^-1 J_x is held to finite differences of the IK (above).
    f = jac.zeta_a[..., :2]
    np.testing.assert_allclose(np.linalg.norm(f, axis=-1), 1.0, rtol=0, atol=IDENTITY_TOL)
    assert np.all(np.sum(f * (p.p_WC - p.p_WB), axis=-1) > 0)


@pytest.mark.parametrize(
    "sigma",
    [
        (1.0, 1.0, 1.0),  # isotropic
        (2.0, 1.0, 1.0),  # a double pair at the bottom
        (2.0, 2.0, 1.0),  # a double pair at the top
        (3.0, 1.0 + 1e-9, 1.0),  # nearly double
        (5.0, 0.3, 0.02),
        (40.0, 3.0, 0.2),  # cond 200
        (1.0, 1e-3, 1e-5),  # cond 1e5: the SVD fallback
        (1.0, 0.5, 0.0),  # rank 2
    ],
)
@pytest.mark.parametrize("n", [3, 4, 6])
def test_condition_number_of_prescribed_singular_values(sigma, n):
    """J = U diag(sigma) V^T with random orthonormal U (n x 3) and V: cond = max / min."""
    rng = np.random.default_rng(n)
    N = 50
    U = np.linalg.qr(rng.normal(size=(N, n, 3)))[0]
    V = np.linalg.qr(rng.normal(size=(N, 3, 3)))[0]
    scale = 10.0 ** rng.uniform(-2, 2, N)[:, None, None]  # J mixes 1/m and 1 columns
    J = scale * np.einsum("nik,k,njk->nij", U, np.array(sigma), V)
    expected = max(sigma) / min(sigma) if min(sigma) > 0 else np.inf
    cond = condition_number(J)
    if np.isfinite(expected):
        if expected <= SVD_FALLBACK_COND:
            rtol = max(COND_FLOOR_RTOL, CLOSED_FORM_COND_EPS * expected**2)
        else:
            rtol = max(COND_FLOOR_RTOL, SVD_COND_EPS * expected)
        np.testing.assert_allclose(cond, expected, rtol=rtol)
        np.testing.assert_allclose(cond, [np.linalg.cond(j) for j in J], rtol=rtol)
    else:
        assert np.all(cond > RANK_DEFICIENT_COND)


def test_condition_number_and_singularity_check():
    mech = asymmetric(4)
    x = random_poses(mech, 100, seed=9)
    J = screw_jacobian(mech, inverse_kinematics(mech, x, continuous=False)).J
    cond = condition_number(J)
    np.testing.assert_allclose(cond, [np.linalg.cond(j) for j in J], rtol=COND_RTOL)
    J0 = J.copy()
    J0[3] = 0.0
    assert condition_number(J0)[3] == np.inf
    check_conditioning(cond, limit=WELL_CONDITIONED)
    k = 17
    cond[k] = 5e4
    t = np.linspace(0, 1, cond.size)
    with pytest.raises(SingularityError) as info:
        check_conditioning(cond, t=t)
    msg = str(info.value)
    assert f"sample {k}" in msg and "5e+04" in msg and "\n" not in msg
    with pytest.raises(SingularityError, match="sample 0"):
        check_conditioning(np.array([np.nan, 1.0]))
