"""Retiming mechanisms of more than 4 chains: the null basis of J^T, mu_j >= mu_min each.

Independent checks: TOPP-RA on the Fourier-Motzkin projection (one component of mu
eliminated at a time) against the convex programme, which keeps the torques as variables and
needs no projection; the retimed motion against the allocation (its closed-form min-max with
the same preload, per sample), which has its own null basis and enumeration of patterns.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sample_mechanisms import asymmetric

from rrr_drake.allocation import allocate
from rrr_drake.description.trajectory import Trajectory, point_to_point
from rrr_drake.dynamics.screw import inverse_dynamics
from rrr_drake.retime import AGREE_REL, RetimeSettings, certify, retime

#: The two algorithms must agree within the contract's 0.5 % (AGREE_REL; measured 2e-8 to 2e-5
#: here). A retimed motion played this much faster must leave the limits somewhere (the optimum is
#: bang-bang), as for 3 and 4 chains.
FASTER = 1.02
PRELOAD = 0.2


def _limited(n: int):
    """The asymmetric n-chain test mechanism (gravity (1.5, -9.81)) with unequal limits."""
    m = asymmetric(n)
    chains = tuple(dataclasses.replace(c, torque_limit=20.0 + i) for i, c in enumerate(m.chains))
    return dataclasses.replace(m, chains=chains)


MOVE = point_to_point(start=(0.0, 0.0, 0.0), end=(0.02, 0.01, 0.05), duration=1.0)


def _min_max(mech, traj: Trajectory, preload_min):
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    return allocate(
        mech, dyn.jac.J, dyn.b, dyn.theta_dot, method="min-max", preload_min=preload_min,
        backend="closed-form", t=traj.t,
    )  # fmt: skip


@pytest.mark.parametrize("settings", [
    RetimeSettings(grid=60),
    RetimeSettings(allocation="power", preload_min=PRELOAD, grid=60),
])  # fmt: skip
def test_five_chains_agree_with_the_convex_programme_and_the_allocation(settings):
    mech = _limited(5)
    r = retime(mech, MOVE, settings)
    _, gap = certify(r)
    assert gap <= AGREE_REL
    mu_min = settings.preload_min or 0.0
    res = _min_max(mech, r.trajectory, mu_min)
    assert np.all(res.status == "ok")
    tr = r.trajectory
    fast = Trajectory(tr.t / FASTER, tr.x, tr.xi * FASTER, tr.xi_dot * FASTER**2, None, "fast")
    assert np.any(_min_max(mech, fast, mu_min).status != "ok")


def test_five_chains_hold_a_pattern_agreed_by_the_convex_programme():
    mech = _limited(5)
    r = retime(mech, MOVE, RetimeSettings(allocation="power", hold_pattern=True, grid=60))
    _, gap = certify(r)
    assert gap <= AGREE_REL
    assert len(r.pattern) == 5
