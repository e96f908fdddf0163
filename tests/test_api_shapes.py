"""The public API takes one sample where it takes a batch, or says which shapes it expects."""

from __future__ import annotations

import numpy as np
import pytest

import rrr_drake as rd
from rrr_drake.description.trajectory import preset

#: One sample through the batched kernels is the same arithmetic on a batch of one: equal to
#: round-off (an exact identity up to the BLAS kernel's summation order).
SAME_RTOL = 1e-12


@pytest.fixture(scope="module")
def dyn():
    mech = rd.load_mechanism("tests/mechanisms/asym4-geared-all.toml")
    traj = preset("circle", center=(0.01, -0.005), n_samples=21)
    return mech, traj, rd.inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, t=traj.t)


def test_min_norm_torques_of_one_sample_is_that_row_of_the_batch(dyn):
    _, _, d = dyn
    batch = rd.min_norm_torques(d.J, d.b)
    for k in (0, 7, 20):
        one = rd.min_norm_torques(d.J[k], d.b[k])
        assert one.shape == (d.J.shape[1],)
        assert np.allclose(one, batch[k], rtol=SAME_RTOL, atol=SAME_RTOL * np.abs(batch).max())


def test_min_norm_torques_names_the_shapes_it_expects(dyn):
    _, _, d = dyn
    with pytest.raises(rd.RRRError, match=r"expected J \(N, n, 3\) with b \(N, 3\)"):
        rd.min_norm_torques(d.J[0], d.b)


def test_screw_jacobian_of_platform_poses_equals_that_of_their_chain_poses(dyn):
    mech, traj, d = dyn
    J_batch = rd.screw_jacobian(mech, traj.x).J
    J_one = rd.screw_jacobian(mech, traj.x[5]).J
    J_poses = rd.screw_jacobian(mech, rd.inverse_kinematics(mech, traj.x)).J
    assert np.allclose(J_batch, J_poses, rtol=SAME_RTOL, atol=0)
    assert np.allclose(J_one[0], J_poses[5], rtol=SAME_RTOL, atol=0)
    # and the fused kernel of inverse_dynamics gives the same J (held to rounding elsewhere)
    assert np.allclose(J_batch, d.J, rtol=1e-12, atol=1e-12 * np.abs(d.J).max())
    with pytest.raises(rd.RRRError, match="poses must be ChainPoses"):
        rd.screw_jacobian(mech, "not poses")
