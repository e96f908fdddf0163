"""Acceleration capability (exact zonotope half-spaces) against LPs solved by MathematicalProgram.

Independent checks: the LP maximises the acceleration along a direction over the motor box
(and the preload bound) with J^T tau = b(a) taken from the screw inverse dynamics directly; the
half-space formulas never enter it.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram, Solve
from sample_mechanisms import asymmetric

from rrr_drake.allocation import null_direction
from rrr_drake.capability import (
    acceleration_capability,
    disk_radius,
    preload_halfspaces,
    ray_length,
    rest_dynamics,
    worst_direction,
    zonotope_halfspaces,
)
from rrr_drake.mechanism import load_mechanism
from rrr_drake.screw import inverse_dynamics, min_norm_torques

#: The agreement required of the capability against an LP. The LP that MathematicalProgram
#: picks ends on a vertex here and agrees with the closed form to ~1e-15 (an interior-point
#: solver would stop ~1e-8 short), far below it.
CAPABILITY_RTOL = 1.0e-6
#: The workspace CSV writes 12 significant digits.
CSV_RTOL = 1.0e-11
LIMIT = 20.0  # N m, the presets' torque limit
MU_MIN = 0.2  # N m, the paper's preload bound

POSES = np.array([[0.0, 0.0, 0.0], [0.04, -0.03, 0.1], [-0.06, 0.05, -0.2]])


def _lp_along(mech, x, u, *, mu_min=None):
    """max s with J^T tau = b(x, 0, s u), |tau_i| <= LIMIT (and B^T tau >= mu_min)."""
    zero = np.zeros((1, 3))
    b0 = inverse_dynamics(mech, x[None], zero, zero, continuous=False).b[0]
    dyn = inverse_dynamics(mech, x[None], zero, np.array([[u[0], u[1], 0.0]]), continuous=False)
    J, slope = dyn.J[0], dyn.b[0] - b0
    prog = MathematicalProgram()
    tau = prog.NewContinuousVariables(mech.n, "tau")
    s = prog.NewContinuousVariables(1, "s")[0]
    prog.AddLinearEqualityConstraint(np.hstack((J.T, -slope[:, None])), b0, np.append(tau, s))
    prog.AddBoundingBoxConstraint(-LIMIT, LIMIT, tau)
    prog.AddBoundingBoxConstraint(0.0, 1.0e6, s)
    if mu_min is not None:
        B = null_direction(J[None])[0]
        prog.AddLinearConstraint(B[None, :], [mu_min], [np.inf], tau)
    prog.AddLinearCost(-s)
    result = Solve(prog)
    if not result.is_success():
        return None
    return result.GetSolution(s)


def _halfspaces(J, mu_min):
    return zonotope_halfspaces(J, LIMIT) if mu_min is None else preload_halfspaces(J, LIMIT, mu_min)


@pytest.mark.parametrize(
    "name,mu_min",
    [("4rrr", None), ("4rrr", MU_MIN), ("asym4", None), ("asym4", MU_MIN), ("asym3", None)],
)
def test_capability_matches_lp(name, mu_min):
    # the asymmetric mechanisms are under gravity: their rest load g is not zero
    mech = load_mechanism("4rrr") if name == "4rrr" else asymmetric(int(name[-1]))
    rd = rest_dynamics(mech, POSES)
    C, h = _halfspaces(rd.J, mu_min)
    r = disk_radius(C, h, rd.A, rd.g)
    u_worst = worst_direction(C, h, rd.A, rd.g)
    angles = np.linspace(0.0, 2 * np.pi, 13)[:-1]
    for k, x in enumerate(POSES):
        assert 0.0 < r[k] < np.inf
        # along the worst direction the LP optimum is the disk radius itself
        s = _lp_along(mech, x, u_worst[k], mu_min=mu_min)
        assert s is not None
        assert s == pytest.approx(r[k], rel=CAPABILITY_RTOL)
        # along any direction the half-space ray length is the LP optimum, and not below r
        for a in angles:
            u = np.array([np.cos(a), np.sin(a)])
            s = _lp_along(mech, x, u, mu_min=mu_min)
            ray = ray_length(C[k : k + 1], h[k : k + 1], rd.A[k : k + 1], rd.g[k : k + 1], u)[0]
            assert ray == pytest.approx(s, rel=CAPABILITY_RTOL)
            assert s >= r[k] * (1 - CAPABILITY_RTOL)
    full = acceleration_capability(mech, POSES, limits=LIMIT, mu_min=mu_min)
    np.testing.assert_array_equal(full, r)


def test_preload_shrinks_capability_and_zero_when_load_cannot_be_held():
    mech = load_mechanism("4rrr")
    free = acceleration_capability(mech, POSES)
    pre = acceleration_capability(mech, POSES, mu_min=MU_MIN)
    assert np.all(pre < free)
    # a preload the motors cannot produce at all leaves no acceleration: 4 motors of 20 N m
    # give |mu| = |B^T tau| <= 20 |B|_1 <= 40 N m
    assert np.all(acceleration_capability(mech, POSES, mu_min=100.0) == 0.0)


def test_zero_capability_where_the_rest_load_cannot_be_held():
    # a 3 kg platform under gravity: at the home pose of the asymmetric 4-chain mechanism the
    # motors cannot hold it within 20 N m (the LP has no solution even at a = 0)
    base = asymmetric(4)
    mech = dataclasses.replace(base, platform=dataclasses.replace(base.platform, mass=3.0))
    cap = acceleration_capability(mech, POSES, limits=LIMIT)
    for k, x in enumerate(POSES):
        s = _lp_along(mech, x, np.array([1.0, 0.0]))
        assert (cap[k] == 0.0) == (s is None)
    assert np.any(cap == 0.0) and np.any(cap > 0.0)


def test_workspace_command_writes_maps_on_one_scale(tmp_path, capsys):
    from rrr_drake.cli import main

    out = tmp_path / "ws"
    args = ["workspace", "-m", "4rrr", "--compare", "3rrr", "--out", str(out)]
    assert main([*args, "--resolution", "9"]) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {
        "4rrr_maps.png", "3rrr_maps.png", "capability_compare.png", "4rrr_workspace.csv",
        "3rrr_workspace.csv", "workspace.json",
    }  # fmt: skip
    lines = (out / "4rrr_workspace.csv").read_text().splitlines()
    assert lines[0] == "x,y,cond,sigma_min_jx,accel_capability,accel_capability_preload"
    assert len(lines) == 1 + 81
    centre = [float(v) for v in lines[1 + 40].split(",")]  # (0, 0): the middle of the 9 x 9
    assert centre[:2] == [0.0, 0.0]
    mech = load_mechanism("4rrr")
    want = acceleration_capability(mech, np.zeros((1, 3)))[0]
    assert centre[4] == pytest.approx(want, rel=CSV_RTOL)
    # the command's own certificate: LPs at grid points against the exact radius
    doc = json.loads((out / "workspace.json").read_text())
    assert doc["4rrr"]["lp_check"]["points"] == 5
    assert doc["4rrr"]["lp_check"]["max_rel_diff"] <= CAPABILITY_RTOL
    assert doc["4rrr"]["lp_check"]["max_rel_diff_preload"] <= CAPABILITY_RTOL
    assert doc["3rrr"]["lp_check"]["max_rel_diff_preload"] is None
    (line3,) = [x for x in capsys.readouterr().out.splitlines() if x.startswith("3rrr: reachable")]
    assert "nan" not in line3 and "with preload n/a: 3 chains" in line3
    # bad input: one line, exit 2, nothing written
    bad = tmp_path / "bad"
    capsys.readouterr()
    assert main(["workspace", "--out", str(bad), "--resolution", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resolution" in err and not bad.exists()


#: Direction scan with 3601 directions: the largest |tau_i| is smooth at its maximum over the
#: direction (a linear form of u), so the scan misses the minimum by (step/2)^2 / 2 ~ 2e-6
#: relative.
SCAN_RTOL = 1.0e-5


@pytest.mark.parametrize("name", ["3rrr", "asym3"])
def test_three_chain_capability_is_the_worst_direction_of_the_unique_torques(name):
    # A 3-chain mechanism has one torque vector per wrench (J^-T b, Eq. 19): along each unit
    # direction u the largest acceleration is the one that brings the largest |tau_i| to the
    # limit (b is affine in a). The minimum over directions is the capability.
    mech = load_mechanism("3rrr") if name == "3rrr" else asymmetric(3)
    x = POSES[1]
    angles = np.linspace(0.0, 2 * np.pi, 3601)
    u = np.stack((np.cos(angles), np.sin(angles), np.zeros_like(angles)), -1)
    zero = np.zeros_like(u)
    xs = np.broadcast_to(x, u.shape)
    tau0 = min_norm_torques(*_jb(inverse_dynamics(mech, xs, zero, zero, continuous=False)))
    tau1 = min_norm_torques(*_jb(inverse_dynamics(mech, xs, zero, u, continuous=False)))
    slope = tau1 - tau0  # torque per m/s^2 along u
    with np.errstate(divide="ignore"):
        s = np.where(
            slope > 0, (LIMIT - tau0) / slope, np.where(slope < 0, (-LIMIT - tau0) / slope, np.inf)
        ).min(axis=1)
    r = acceleration_capability(mech, x[None], limits=LIMIT)[0]
    assert s.min() >= r * (1 - CAPABILITY_RTOL)
    assert s.min() == pytest.approx(r, rel=SCAN_RTOL)


def _jb(dyn):
    return dyn.J, dyn.b


def test_comparison_figure_shares_one_scale_and_labels_units():
    from rrr_drake.capability_plots import capability_comparison

    fig, maps = capability_comparison(
        [load_mechanism("3rrr"), load_mechanism("4rrr")], resolution=7
    )
    images = [im for ax in fig.axes for im in ax.get_images()]
    assert len(images) == 3  # 3-RRR without preload, 4-RRR without and with
    assert len({im.get_clim() for im in images}) == 1
    top = max(np.nanmax(m.capability) for m in maps)
    assert images[0].get_clim() == (0.0, top)
    for ax in fig.axes:
        if ax.get_images():
            assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "y (mm)"
        elif ax.axison:  # a colour bar
            assert "m/s^2" in ax.get_ylabel()
    # one scale, one colour bar, right of every panel (none between the columns)
    bars = [ax for ax in fig.axes if not ax.get_images() and ax.axison]
    assert len(bars) == 1
    fig.canvas.draw()
    right = max(ax.get_window_extent().x1 for ax in fig.axes if ax.get_images())
    assert bars[0].get_window_extent().x0 > right
    import matplotlib.pyplot as plt

    plt.close(fig)
