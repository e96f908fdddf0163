"""The preload capability of more than four chains (every mu_j >= mu_min, mu = N^+ tau in the
allocation's null basis N) against LPs that never see its half-spaces.

Independent checks: a MathematicalProgram LP maximises the acceleration along a direction over
the torques with J^T tau = b(a), the output and motor limits (the drive's own motor torques)
and N^+ tau >= mu_min; the radial certificate does the same with HiGHS. Only the definition of
mu (the null basis and its reference chains) is shared with the code under test; the projection
to wrench space (:mod:`rrr_drake.studies.capability_preload`) enters neither.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from sample_mechanisms import asymmetric
from test_capability import _lp_along

from rrr_drake.allocation import null_direction, reference_chains
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.studies.capability import (
    acceleration_halfspaces,
    capability_at,
    disk_radius,
    ray_length,
    rest_dynamics,
    worst_direction,
)
from rrr_drake.studies.capability_certificate import radial_certificate

#: The capability against a MathematicalProgram LP: the LP ends on a vertex (the 36 rays of
#: each design here agree to 2.4e-15 at worst, measured), so 1e-6 only leaves room for the
#: LP's own feasibility tolerance, should it stop off a vertex.
CAPABILITY_RTOL = 1.0e-6
#: Directions of the ray comparison (every 30 degrees).
RAYS = 12
#: The certificate's directions (the smallest the workspace command accepts).
K = 360

ROOT = Path(__file__).resolve().parent.parent
POSES = np.array([[0.0, 0.0, 0.0], [0.04, -0.03, 0.1], [-0.06, 0.05, -0.2]])


def geared5():
    """The asymmetric 5-chain mechanism under gravity with unequal drives (from
    tests/mechanisms/asym4-geared-all.toml), a 12 N m output limit and motor limits of
    0.35-0.6 N m: output and motor limits both bind."""
    drives = [
        c.drive for c in load_mechanism(ROOT / "tests/mechanisms/asym4-geared-all.toml").chains
    ]
    base = asymmetric(5)
    chains = tuple(
        dataclasses.replace(c, drive=drives[i % 4], torque_limit=12.0, motor_torque_limit=L)
        for i, (c, L) in enumerate(zip(base.chains, (0.45, 0.35, 0.6, 0.5, 0.4)))
    )
    return dataclasses.replace(base, chains=chains, name="asym5-geared")


def _mech(name):
    return (
        geared5()
        if name == "asym5-geared"
        else load_mechanism(ROOT / f"verify/mechanisms/{name}.toml")
    )


@pytest.mark.parametrize(
    "name,mu_min",
    [("asym5", 0.2), ("asym6", 0.2), ("asym6", 2.0), ("asym5-geared", 0.2)],
)
def test_preload_capability_of_five_and_six_chains_matches_lp(name, mu_min):
    # asym5 / asym6: the verification articles (unequal limits 15-30 N m); asym5-geared: under
    # gravity, with motor limits and the rotors' inertia; mu_min = 2 N m makes the preload bind
    # harder. Along 12 directions the exact ray length against the LP, and the radius against
    # the LP along its own worst direction.
    mech = _mech(name)
    rd = rest_dynamics(mech, POSES)
    ref = reference_chains(rd.J)
    hs = acceleration_halfspaces(mech, rd, mu_min=mu_min, reference=ref)
    r = disk_radius(hs.E, hs.f)
    np.testing.assert_array_equal(r, capability_at(mech, rd, mu_min=mu_min, reference=ref).radius)
    assert np.all(r > 0) and np.all(np.isfinite(r))
    free = capability_at(mech, rd).radius
    assert np.all(r < free)  # the preload costs capability on every design here
    angles = 2 * np.pi * np.arange(RAYS) / RAYS
    for k, x in enumerate(POSES):
        for a in angles:
            u = np.array([np.cos(a), np.sin(a)])
            want = _lp_along(mech, x, u, mu_min=mu_min, reference=ref)
            got = ray_length(hs.E[k : k + 1], hs.f[k : k + 1], u)[0]
            assert got == pytest.approx(want, rel=CAPABILITY_RTOL), (k, a)
        u = worst_direction(hs.E[k : k + 1], hs.f[k : k + 1])[0]
        assert r[k] == pytest.approx(
            _lp_along(mech, x, u, mu_min=mu_min, reference=ref), rel=CAPABILITY_RTOL
        )


def test_four_chain_preload_needs_only_b_where_chains_1_to_3_are_singular():
    # At these poses of the 4rrr preset chains 1-3 (and 2-4) are singular: B has zeros
    # (B_1 = B_4 = 0 at (0, -0.2)), so the basis of more chains is undefined there, but the
    # preload mu = B^T tau is not. Along 12 directions against the LP.
    mech = load_mechanism("4rrr")
    poses = np.array([[0.0, -0.2, 0.0], [-0.2, 0.0, 0.0]])
    rd = rest_dynamics(mech, poses)
    assert np.abs(null_direction(rd.J)[:, 3]).max() < 1e-12
    hs = acceleration_halfspaces(mech, rd, mu_min=0.2)
    assert np.all(disk_radius(hs.E, hs.f) > 0)
    for k, x in enumerate(poses):
        for a in 2 * np.pi * np.arange(RAYS) / RAYS:
            u = np.array([np.cos(a), np.sin(a)])
            got = ray_length(hs.E[k : k + 1], hs.f[k : k + 1], u)[0]
            assert got == pytest.approx(_lp_along(mech, x, u, mu_min=0.2), rel=CAPABILITY_RTOL)


@pytest.mark.parametrize("name", ["asym5-geared", "asym6"])
def test_preload_certificate_of_more_chains_holds_and_catches_a_dropped_row(name):
    # The radial LP (HiGHS) brackets the exact radius: r <= t_min <= r (1 + c / K^2). Dropping
    # the rows the disk touches first (every row along that normal) makes r too large and the
    # certificate's lower side fails.
    mech = _mech(name)
    rd = rest_dynamics(mech, POSES)
    ref = reference_chains(rd.J)
    r = capability_at(mech, rd, mu_min=0.2, reference=ref).radius
    cert = radial_certificate(mech, rd, r, directions=K, mu_min=0.2, reference=ref)
    assert cert.ok, cert.excess
    hs = acceleration_halfspaces(mech, rd, mu_min=0.2, reference=ref)
    grow = np.linalg.norm(hs.E, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(grow > 0, hs.f / grow, np.inf)
    faulty = np.empty_like(r)
    for p in range(len(r)):
        unit = hs.E[p] / np.maximum(grow[p], 1e-300)[:, None]
        keep = np.ones(len(unit), dtype=bool)
        for k in np.flatnonzero(reach[p] <= r[p] * (1 + 1e-9)):
            keep &= np.abs(unit @ unit[k] - 1.0) > 1e-9
        faulty[p] = disk_radius(hs.E[p : p + 1, keep], hs.f[p : p + 1, keep])[0]
    assert np.all(faulty > r * (1 + 1e-3))
    bad = radial_certificate(mech, rd, faulty, directions=K, mu_min=0.2, reference=ref)
    assert not bad.lower_ok


def test_workspace_command_gives_the_preload_of_six_chains(tmp_path, capsys):
    from rrr_drake.cli import main

    out = tmp_path / "ws"
    path = ROOT / "verify/mechanisms/asym6.toml"
    args = ["workspace", "-m", str(path), "--out", str(out), "--resolution", "5"]
    assert main([*args, "--lp-check", "2", "--lp-directions", str(K)]) == 0
    doc = json.loads((out / "workspace.json").read_text())["asym6"]
    check = doc["lp_check"]
    assert check["preload"] is not None and check["preload"]["ok"] and check["ok"]
    mech = load_mechanism(path)
    ref = tuple(i - 1 for i in doc["preload_reference_chains"])
    # the centre's figure is the LP's along the direction where the disk touches
    hs = acceleration_halfspaces(mech, rest_dynamics(mech, np.zeros((1, 3))), mu_min=0.2,
                                 reference=ref)  # fmt: skip
    want = _lp_along(mech, np.zeros(3), worst_direction(hs.E, hs.f)[0], mu_min=0.2, reference=ref)
    assert doc["capability_preload_centre"] == pytest.approx(want, rel=CAPABILITY_RTOL)
    (line,) = [x for x in capsys.readouterr().out.splitlines() if x.startswith("asym6: reach")]
    assert "nan" not in line and f"with preload {doc['capability_preload_centre']:.4g}" in line
