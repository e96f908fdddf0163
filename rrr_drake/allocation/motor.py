"""The motor-shaft torque limit on an allocation (mechanisms with drives).

The allocation distributes the output-side torques tau_i; with a drive, the motor must supply
tau_motor_i = tau_i / N + I_r N thetaddot_i + friction
(:func:`rrr_drake.dynamics.drives.motor_torques`). A sample whose allocated torques need
|tau_motor_i| above ``motor_torque_limit`` is made infeasible, with the binding reason ``motor
torque limit`` naming the motor, its torque and the limit: the allocation's answer cannot be
delivered by that motor, and the other samples keep theirs. (The limit is a box on tau_i,
:func:`rrr_drake.dynamics.drives.output_torque_bounds`; it is checked after the allocation, not
imposed in it, so the result says where the motors fall short instead of quietly reshaping the
preload.)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rrr_drake.allocation.result import AllocationResult
from rrr_drake.dynamics.drives import has_drives, motor_torque_violations

#: The binding reason of a sample that the motor torque limit makes infeasible.
MOTOR_LIMIT_REASON = "motor torque limit"


def motor_torques_of(result: AllocationResult, mech, theta_dot, theta_ddot) -> np.ndarray:
    """tau_motor (N, n) of the allocated torques (NaN where the allocation is infeasible)."""
    return motor_torque_violations(mech, result.tau, theta_dot, theta_ddot).tau_motor


def apply_motor_torque_limits(
    result: AllocationResult, mech, theta_dot: np.ndarray, theta_ddot: np.ndarray
) -> AllocationResult:
    """``result`` with every sample whose motor torques exceed their limit made infeasible.

    Args:
        theta_dot, theta_ddot: actuated joint rates and accelerations (N, n), rad/s, rad/s^2.

    Returns:
        ``result`` itself when nothing is violated (or the mechanism has no drives); else a
        copy whose violating samples have status ``infeasible``, NaN torques and the binding
        ``motor torque limit: motor i |tau_motor| = X N m > L N m``.
    """
    if not has_drives(mech):
        return result
    v = motor_torque_violations(mech, result.tau, theta_dot, theta_ddot)
    bad = v.mask.any(axis=1) & result.ok
    if not bad.any():
        return result
    status, binding = result.status.copy(), result.binding.astype(object)
    tau, mu = result.tau.copy(), result.mu.copy()
    pattern, cost = result.pattern.copy(), result.cost.copy()
    for k in np.flatnonzero(bad):
        i = int(np.argmax(np.abs(v.tau_motor[k]) - v.limit))
        binding[k] = (
            f"{MOTOR_LIMIT_REASON}: motor {i + 1} |tau_motor| = {abs(v.tau_motor[k, i]):.4g} "
            f"N m > {v.limit[i]:.4g} N m"
        )
    status[bad], tau[bad], mu[bad], cost[bad] = "infeasible", np.nan, np.nan, np.nan
    pattern[bad] = ""
    return dataclasses.replace(
        result, status=status, binding=binding, tau=tau, mu=mu, pattern=pattern, cost=cost
    )
