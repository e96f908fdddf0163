"""The public API: ``import rrr_drake as rd`` exposes what docs/api.md documents, lazily."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

import rrr_drake as rd

ROOT = Path(__file__).resolve().parent.parent

#: Two implementations of the same min-norm torques agree to rounding: (J^T)^+ b by the SVD
#: (numpy) and the library's kernel, on O(10) N m torques at cond(J) ~ 20.
TAU_RTOL = 1e-12


def test_every_documented_name_resolves_and_every_export_is_documented():
    doc = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"`rd\.(\w+)", doc))
    exported = set(rd.__all__) - {"__version__"}
    assert documented <= exported, documented - exported
    assert exported <= documented, exported - documented
    for name in exported:
        assert getattr(rd, name) is not None


def test_import_does_not_load_drake():
    code = "import sys, rrr_drake; print('pydrake' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "False"


def test_torque_profile_is_the_min_norm_solution_of_the_papers_balance():
    mech = rd.load_mechanism("4rrr")
    traj = rd.load_trajectory("paper")
    prof = rd.torque_profile(mech, traj)
    expected = np.einsum("kij,kj->ki", np.linalg.pinv(np.transpose(prof.J, (0, 2, 1))), prof.b)
    scale = np.abs(expected).max()
    assert np.abs(prof.tau - expected).max() <= TAU_RTOL * scale


def test_unknown_name_is_an_attribute_error():
    try:
        rd.no_such_thing  # noqa: B018
    except AttributeError as exc:
        assert "no_such_thing" in str(exc)
    else:
        raise AssertionError("expected AttributeError")


#: The screw formulation against the Drake reference on the same mechanism: b agrees to
#: rounding (the verification suite holds it to 1e-12 relative; cond(J) ~ 20 here).
B_RTOL = 1e-12


def test_both_formulations_give_the_output_side_b_of_a_geared_mechanism():
    """With drives both formulations leave the rotors out of b (they act on the motor side)."""
    mech = rd.load_mechanism("4rrr-geared")
    traj = rd.load_trajectory("paper")
    screw = rd.torque_profile(mech, traj)
    drake = rd.torque_profile(mech, traj, formulation="drake")
    scale = np.abs(drake.b).max()
    assert np.abs(screw.b - drake.b).max() <= B_RTOL * scale
    assert (
        np.abs(screw.theta_ddot - drake.theta_ddot).max() <= B_RTOL * np.abs(drake.theta_ddot).max()
    )


#: cond(J) by the library's closed form against numpy's SVD, at cond ~ 20: rounding.
COND_RTOL = 1e-10


def test_one_pose_through_the_documented_calls():
    """The api.md rows on one pose x (3,): screw_jacobian gives a ScrewJacobian with J
    (1, n, 3); condition_number takes it as it is, and min_norm_torques takes J (1, n, 3)
    with b (3,); each against numpy (SVD condition number, pseudo-inverse)."""
    mech = rd.load_mechanism("4rrr")
    x = np.array([0.01, -0.02, 0.1])
    sj = rd.screw_jacobian(mech, x)
    J = sj.J
    assert J.shape == (1, 4, 3)
    cond = rd.condition_number(sj)
    assert cond.shape == (1,)
    assert abs(cond[0] - np.linalg.cond(J[0])) <= COND_RTOL * cond[0]
    b = np.array([3.0, -2.0, 0.5])
    tau = rd.min_norm_torques(J, b)
    expected = np.linalg.pinv(J[0].T) @ b
    assert tau.shape == (1, 4)
    assert np.abs(tau[0] - expected).max() <= TAU_RTOL * np.abs(expected).max()
