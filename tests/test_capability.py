"""Acceleration capability (exact half-spaces) against LPs solved by MathematicalProgram and by
HiGHS (the radial certificate).

Independent checks: the LPs maximise the acceleration along a direction over the torque boxes
with J^T tau = b(a) and the motor torques of :func:`rrr_drake.dynamics.drives.motor_torques` at the
accelerations of the screw inverse dynamics directly; the half-spaces never enter them.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram, Solve
from sample_mechanisms import asymmetric

from rrr_drake.allocation import null_basis, null_direction
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.dynamics.drives import motor_torques
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques
from rrr_drake.studies.capability import (
    acceleration_capability,
    acceleration_halfspaces,
    capability_at,
    disk_radius,
    mechanism_halfspaces,
    ray_length,
    rest_dynamics,
    rotor_terms,
    worst_direction,
)
from rrr_drake.studies.capability_certificate import (
    LP_RTOL,
    certificate_c,
    radial_certificate,
)

#: The agreement required of the capability against an LP. The LP that MathematicalProgram
#: picks ends on a vertex here and agrees with the closed form to ~1e-15 (an interior-point
#: solver would stop ~1e-8 short), far below it.
CAPABILITY_RTOL = 1.0e-6
#: The workspace CSV writes 12 significant digits.
CSV_RTOL = 1.0e-11
#: One radius from two half-space sets that share its binding facet (a limit removed that does
#: not bind): each is f / |E| of the same facet, exact to a few ulps (~1e-15 relative; the
#: stacked products may take another BLAS kernel), so 1e-12 leaves three decades.
SAME_RADIUS_RTOL = 1.0e-12
#: Two radii set by different facets count as different, and a facet as touching the disk,
#: beyond this relative gap: far above the ~1e-15 rounding of f / |E| (SAME_RADIUS_RTOL) and
#: far below the gaps between the first and the next facet in these tests (>= 3.8e-3
#: measured: a dropped facet grows the radius by >= 2.7 %, removing one kind of limit where both
#: bind by >= 0.38 %, the output limit alone on the geared preset by 49 %).
DISTINCT_RTOL = 1.0e-9
LIMIT = 20.0  # N m, the presets' torque limit
MU_MIN = 0.2  # N m, the paper's preload bound

POSES = np.array([[0.0, 0.0, 0.0], [0.04, -0.03, 0.1], [-0.06, 0.05, -0.2]])
MECHANISMS = Path(__file__).parent / "mechanisms"


def _with_motor_limits(mech, motor_limits, *, torque_limit=None):
    chains = tuple(
        dataclasses.replace(
            c,
            motor_torque_limit=L,
            torque_limit=c.torque_limit if torque_limit is None else torque_limit,
        )
        for c, L in zip(mech.chains, np.broadcast_to(motor_limits, (mech.n,)))
    )
    return dataclasses.replace(mech, chains=chains, name=f"{mech.name}-motor-limited")


def asym_geared(n: int = 4):
    """The asymmetric mechanism under gravity with unequal drives (ratios 30-100, rotor
    inertias 2e-6-2e-5 kg m^2, from tests/mechanisms/asym4-geared-all.toml), an output limit
    of 12 N m and unequal motor limits: every kind of limit binds somewhere."""
    drives = [c.drive for c in load_mechanism(MECHANISMS / "asym4-geared-all.toml").chains]
    base = asymmetric(n)
    chains = tuple(dataclasses.replace(c, drive=drives[i % 4]) for i, c in enumerate(base.chains))
    mech = dataclasses.replace(base, chains=chains)
    return _with_motor_limits(mech, [0.3, 0.5, 0.4, 0.6][:n], torque_limit=12.0)


def geared_preset(motor_limit: float):
    return _with_motor_limits(load_mechanism("4rrr-geared"), motor_limit)


def _mech(name):
    if name == "4rrr":
        return load_mechanism("4rrr")
    if name.startswith("asym") and name.endswith("geared"):
        return asym_geared(int(name[4]))
    return asymmetric(int(name[-1]))


def _lp_along(mech, x, u, *, mu_min=None, reference=None):
    """max s with J^T tau = b(x, 0, s u) within the output limits, and with drives the motor
    limits on motor_torques(tau, 0, s thetaddot(u)), and with a preload every mu_j >= mu_min
    (mu = B^T tau for 4 chains, N^+ tau in the null basis against ``reference`` for more);
    None if infeasible."""
    zero = np.zeros((1, 3))
    b0 = inverse_dynamics(mech, x[None], zero, zero, continuous=False).b[0]
    dyn = inverse_dynamics(mech, x[None], zero, np.array([[u[0], u[1], 0.0]]), continuous=False)
    J, slope, qdd = dyn.J[0], dyn.b[0] - b0, dyn.theta_ddot[0]
    n = mech.n
    prog = MathematicalProgram()
    tau = prog.NewContinuousVariables(n, "tau")
    s = prog.NewContinuousVariables(1, "s")[0]
    prog.AddLinearEqualityConstraint(np.hstack((J.T, -slope[:, None])), b0, np.append(tau, s))
    lim = np.where(np.isfinite(mech.torque_limits), mech.torque_limits, 1.0e9)
    prog.AddBoundingBoxConstraint(-lim, lim, tau)
    prog.AddBoundingBoxConstraint(0.0, 1.0e6, s)
    for i, c in enumerate(mech.chains):
        if c.motor_torque_limit is not None:
            # motor torque i as an affine function of (tau_i, s), from the drive's own formula
            e = np.zeros((1, n))
            e[0, i] = 1.0
            z = np.zeros((1, n))
            m0 = motor_torques(mech, z, z, z)[0, i]
            per_tau = motor_torques(mech, e, z, z)[0, i] - m0
            per_s = motor_torques(mech, z, z, qdd[None])[0, i] - m0
            L = c.motor_torque_limit
            prog.AddLinearConstraint(np.array([[per_tau, per_s]]), [-L - m0], [L - m0], [tau[i], s])
    if mu_min is not None:
        if n == 4:
            rows = null_direction(J[None])
        else:
            rows = np.linalg.pinv(null_basis(J[None], reference)[0])
        prog.AddLinearConstraint(rows, np.full(n - 3, mu_min), np.full(n - 3, np.inf), tau)
    prog.AddLinearCost(-s)
    result = Solve(prog)
    if not result.is_success():
        return None
    return result.GetSolution(s)


def _with_limit(mech, limit=LIMIT):
    return dataclasses.replace(
        mech, chains=tuple(dataclasses.replace(c, torque_limit=limit) for c in mech.chains)
    )


@pytest.mark.parametrize(
    "name,mu_min",
    [
        ("4rrr", None), ("4rrr", MU_MIN), ("asym4", None), ("asym4", MU_MIN), ("asym3", None),
        ("asym4-geared", None), ("asym4-geared", MU_MIN), ("asym3-geared", None),
    ],
)  # fmt: skip
def test_capability_matches_lp(name, mu_min):
    # the asymmetric mechanisms are under gravity: their rest load g is not zero; the geared ones
    # have output and motor limits, and the rotors' inertia in the motor torques
    mech = _mech(name)
    if "geared" not in name:
        mech = _with_limit(mech)
    rd = rest_dynamics(mech, POSES)
    hs = acceleration_halfspaces(mech, rd, mu_min=mu_min)
    r = disk_radius(hs.E, hs.f)
    u_worst = worst_direction(hs.E, hs.f)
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
            ray = ray_length(hs.E[k : k + 1], hs.f[k : k + 1], u)[0]
            assert ray == pytest.approx(s, rel=CAPABILITY_RTOL)
            assert s >= r[k] * (1 - CAPABILITY_RTOL)
    full = acceleration_capability(mech, POSES, mu_min=mu_min)
    np.testing.assert_array_equal(full, r)


#: The motor-limited capability of the 4rrr-geared preset at the centre with
#: motor_torque_limit = 0.5 N m: the specification's figure, 115 m/s^2 from a radial LP over
#: 720 directions computed outside this code (not an earlier output of it), stated within
#: 0.5 % (the precision it was quoted with). An expectation beside the certificate, which is
#: the independent check.
GEARED_05_TARGET = 115.0
GEARED_05_RTOL = 5.0e-3


def test_motor_limits_bind_on_the_geared_preset_at_the_centre():
    centre = np.zeros((1, 3))
    mech = geared_preset(0.5)
    rd = rest_dynamics(mech, centre)
    cap = capability_at(mech, rd)
    # independent: the radial LP over 720 directions brackets it (r <= t_min <= r sec(pi/K))
    cert = radial_certificate(mech, rd, cap.radius, directions=720)
    assert cert.ok, (cert.r, cert.t_min)
    assert cap.radius[0] == pytest.approx(GEARED_05_TARGET, rel=GEARED_05_RTOL)  # expectation
    # which limit binds, against the capability with one kind of limit removed: the motor limit
    # alone gives the same radius, the output limit alone a larger one
    motor_only = capability_at(mech, rd, limits=np.inf).radius[0]
    output_only = capability_at(mech, rd, motor_limits=np.inf).radius[0]
    assert cap.binds[0] == "motor"
    assert motor_only == pytest.approx(cap.radius[0], rel=SAME_RADIUS_RTOL)
    assert output_only > cap.radius[0] * (1 + DISTINCT_RTOL)
    # with the preset's 1.11 N m the output limit binds and the motors cost nothing
    preset = load_mechanism("4rrr-geared")
    cap_preset = capability_at(preset, rest_dynamics(preset, centre))
    assert cap_preset.binds[0] == "output"
    assert cap_preset.radius[0] == pytest.approx(output_only, rel=SAME_RADIUS_RTOL)


@pytest.mark.parametrize("mu_min", [None, MU_MIN])
def test_binding_labels_match_the_capability_with_a_limit_removed(mu_min):
    # Over poses where each kind binds: "output" -> removing the motor limits changes nothing;
    # "motor" -> removing the output limits changes nothing; "output+motor" -> removing either
    # raises the capability.
    mech = asym_geared(4)
    rng = np.random.default_rng(7)
    x = np.column_stack([rng.uniform(-0.05, 0.05, (40, 2)), rng.uniform(-0.2, 0.2, 40)])
    rd = rest_dynamics(mech, x)
    cap = capability_at(mech, rd, mu_min=mu_min)
    no_motor = capability_at(mech, rd, mu_min=mu_min, motor_limits=np.inf).radius
    no_output = capability_at(mech, rd, mu_min=mu_min, limits=np.inf).radius
    held = cap.radius > 0  # elsewhere 12 N m cannot hold the platform against gravity
    assert held.sum() >= 20
    for r, b, rm, ro in zip(cap.radius[held], cap.binds[held], no_motor[held], no_output[held]):
        assert b in ("output", "motor", "output+motor")
        if b == "motor":
            assert ro == pytest.approx(r, rel=SAME_RADIUS_RTOL) and rm > r
        if b == "output":
            assert rm == pytest.approx(r, rel=SAME_RADIUS_RTOL)
        if b == "output+motor":
            assert rm > r * (1 + DISTINCT_RTOL) and ro > r * (1 + DISTINCT_RTOL)
    if mu_min is None:  # this design shows all three
        assert set(cap.binds[held]) == {"output", "motor", "output+motor"}


#: The short-radius fault: r (1 - SHORT_BY). The upper side tolerates t_min / r - 1 up to
#: c / K^2 + LP_RTOL = 3.9e-5 at K = 360, and t_min >= r (1 - LP_RTOL), so 1e-4 is caught.
SHORT_BY = 1.0e-4


@pytest.mark.parametrize("name,mu_min", [("asym4-geared", None), ("asym4-geared", MU_MIN),
                                         ("asym3-geared", None), ("4rrr", None)])  # fmt: skip
def test_certificate_holds_both_ways_and_catches_a_dropped_facet_and_a_short_radius(name, mu_min):
    mech = _mech(name)
    if "geared" not in name:
        mech = _with_limit(mech)
    rd = rest_dynamics(mech, POSES)
    K = 360
    r = capability_at(mech, rd, mu_min=mu_min).radius
    cert = radial_certificate(mech, rd, r, directions=K, mu_min=mu_min)
    assert cert.ok, cert.excess
    assert cert.bound == pytest.approx(certificate_c(K) / K**2)
    assert np.all(cert.excess <= cert.bound + LP_RTOL) and np.all(cert.excess >= -LP_RTOL)
    # Fault: drop the facet pair (both signs, every choice of binding limits) that the disk
    # touches first at each pose (every such pair where symmetry makes several touch at once).
    # The radius grows and the rays that leave through the dropped facet are shorter than it:
    # the lower side fails.
    hs = mechanism_halfspaces(mech, rd.J, mu_min=mu_min)
    r0, R = rotor_terms(mech, rd)
    E = np.einsum("nmk,nkj->nmj", hs.C, rd.A) + np.einsum("nmk,nkj->nmj", hs.D, R)
    f = hs.h - np.einsum("nmk,nk->nm", hs.C, rd.g) - np.einsum("nmk,nk->nm", hs.D, r0)
    np.testing.assert_array_equal(disk_radius(E, f), r)
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(np.linalg.norm(E, axis=-1) > 0, f / np.linalg.norm(E, axis=-1), np.inf)
    faulty = np.empty_like(r)
    for p in range(len(r)):
        unit = hs.C[p] / np.maximum(np.linalg.norm(hs.C[p], axis=-1, keepdims=True), 1e-300)
        keep = np.ones(len(unit), dtype=bool)
        for k in np.flatnonzero(reach[p] <= r[p] * (1 + DISTINCT_RTOL)):
            # every row along +-that normal
            keep &= np.abs(np.abs(unit @ unit[k]) - 1.0) > DISTINCT_RTOL
        faulty[p] = disk_radius(E[p : p + 1, keep], f[p : p + 1, keep])[0]
    # The lower side is sure to see the fault when the grown radius exceeds what the rays can
    # reach, t_min <= r (1 + c / K^2), by more than its tolerance LP_RTOL.
    assert np.all(faulty * (1 - LP_RTOL) > r * (1 + cert.bound))
    bad = radial_certificate(mech, rd, faulty, directions=K, mu_min=mu_min)
    assert not bad.lower_ok and not bad.ok
    # Fault the other way: a radius short by 1e-4 (2.6 times the bound c / K^2 = 3.8e-5 at
    # K = 360) fails the upper side.
    short = radial_certificate(mech, rd, r * (1 - SHORT_BY), directions=K, mu_min=mu_min)
    assert short.lower_ok and not short.upper_ok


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
    mech = _with_limit(
        dataclasses.replace(base, platform=dataclasses.replace(base.platform, mass=3.0))
    )
    cap = acceleration_capability(mech, POSES)
    for k, x in enumerate(POSES):
        s = _lp_along(mech, x, np.array([1.0, 0.0]))
        assert (cap[k] == 0.0) == (s is None)
    assert np.any(cap == 0.0) and np.any(cap > 0.0)


def test_workspace_command_writes_maps_on_one_scale(tmp_path, capsys):
    from rrr_drake.cli import main

    out = tmp_path / "ws"
    args = ["workspace", "-m", "4rrr", "--compare", "3rrr", "--out", str(out)]
    assert main([*args, "--resolution", "9", "--lp-check", "3", "--lp-directions", "360"]) == 0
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
    check = doc["4rrr"]["lp_check"]
    assert check["points"] in (3, 4) and check["directions"] == 360  # 3 random and the centre
    assert check["ok"] and check["capability"]["ok"] and check["preload"]["ok"]
    for part in (check["capability"], check["preload"]):
        assert -LP_RTOL <= part["min_excess"] <= part["max_excess"] <= check["bound"] + LP_RTOL
    assert doc["3rrr"]["lp_check"]["preload"] is None
    assert doc["4rrr"]["binds_centre"] == "output" and not doc["4rrr"]["motor_limited"]
    (line3,) = [x for x in capsys.readouterr().out.splitlines() if x.startswith("3rrr: reachable")]
    assert "nan" not in line3 and "with preload n/a: 3 chains" in line3
    assert re.search(r"min sigma_min\(J_x\) [0-9.e-]+ \(1, unit wrench rows\)", line3)
    # bad input: one line, exit 2, nothing written
    bad = tmp_path / "bad"
    capsys.readouterr()
    assert main(["workspace", "--out", str(bad), "--resolution", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resolution" in err and not bad.exists()
    assert main(["workspace", "--out", str(bad), "--lp-directions", "100"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--lp-directions" in err and not bad.exists()
    assert main(["workspace", "--out", str(bad), "--lp-directions", "1000000"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--lp-directions 1000000: at most" in err
    assert not bad.exists()


def test_workspace_command_uses_the_motor_limits(tmp_path, capsys):
    from rrr_drake.cli import main
    from rrr_drake.description.mechanism import mechanism_to_toml

    path = tmp_path / "geared.toml"
    path.write_text(mechanism_to_toml(geared_preset(0.5)))
    out = tmp_path / "ws"
    args = ["workspace", "-m", str(path), "--out", str(out), "--resolution", "5"]
    assert main([*args, "--half-width", "0.02", "--lp-check", "2"]) == 0
    doc = json.loads((out / "workspace.json").read_text())
    (s,) = doc.values()
    assert s["motor_limited"] and s["binds_centre"] == "motor" and s["lp_check"]["ok"]
    assert s["capability_centre"] == pytest.approx(GEARED_05_TARGET, rel=GEARED_05_RTOL)
    printed = capsys.readouterr().out
    assert "capability (output and motor torque limits) at the centre 115 m/s^2" in printed
    assert "motor limits bind" in printed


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
    from rrr_drake.studies.capability_plots import capability_comparison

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
