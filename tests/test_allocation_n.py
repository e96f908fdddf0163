"""Allocation for n > 4 chains: the null basis, the MathematicalProgram against the exact
enumeration, the platform balance against Drake's b, the held preload, and the CLI.

Independent checks: the MathematicalProgram (Clarabel) against the active-set enumeration or
HiGHS (two solvers sharing only the problem data); J^T tau of the allocated torques against the
b of the Drake MultibodyPlant reference. Exact identities (residuals): J^T N = 0, tau = tau0 +
N mu, the bounds and the held sign pattern on the returned torques.
"""

from __future__ import annotations

import csv
import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from cli_runner import run_cli

from rrr_drake import allocation as al
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import load_trajectory
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques
from rrr_drake.errors import AllocationError
from rrr_drake.reference.formulations import torque_profile
from rrr_drake.verification.tolerances import B_TOL

ROOT = Path(__file__).resolve().parents[1]
MECHS = {5: ROOT / "verify/mechanisms/asym5.toml", 6: ROOT / "verify/mechanisms/asym6.toml"}

SUB = 8  # subsampling keeps the MathematicalProgram runs short (51 samples of 401)

#: J^T N and |N_j| - 1: the columns are cofactor vectors of 3x3 minors, normalised; their
#: products with J cancel to a few ulps of |J|^3 / |cofactors| (J entries <= ~30 1/m here).
NULL_TOL = 1.0e-12

#: tau0 + N (N^+ tau) against tau, relative to max |tau|: tau - tau0 lies in the null space
#: only to the solver's residual |J^T tau - b| (measured <= 6e-12 N m, ~1e-12 of the scale,
#: on these cases) times cond(J) <= 25, i.e. ~3e-11, plus rounding of the pseudo-inverse;
#: measured 3.7e-15. 1e-10 keeps that margin and fails on any coordinate error.
REBUILD_REL = 1.0e-10

#: The MathematicalProgram's contract, relative to the torque scale (al.MP_FEAS_REL = 1e-8).
MP_FEAS = al.MP_FEAS_REL

#: J^T tau against Drake's b: the allocated tau meets the screw b to MP_FEAS times the torque
#: scale, and the screw b meets Drake's to B_TOL relative (the verification suite's measured
#: bound); the sum, relative to the torque scale times the largest |J| entry, bounds the gap.
BALANCE_REL = MP_FEAS + B_TOL


@cache
def case(n: int, traj_name: str = "paper"):
    mech = load_mechanism(MECHS[n])
    traj = load_trajectory(traj_name).subsample(SUB)
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    return mech, traj, dyn


@cache
def power_held(n: int, traj_name: str = "paper"):
    mech, traj, dyn = case(n, traj_name)
    return al.allocate(
        mech, dyn.J, dyn.b, dyn.theta_dot, method="power", preload_min=0.2, tau_min=0.1,
        hold_pattern=True, t=traj.t,
    )  # fmt: skip


@pytest.mark.parametrize("n", [5, 6])
def test_null_basis_is_a_unit_null_basis(n):
    """Exact identities: J^T N = 0, unit columns, rank n - 3, zero off its 4-chain loop."""
    _, _, dyn = case(n)
    ref = al.reference_chains(dyn.J)
    N = al.null_basis(dyn.J, ref)
    assert N.shape == (dyn.J.shape[0], n, n - 3)
    assert np.abs(np.einsum("nia,nik->nka", N, dyn.J)).max() < NULL_TOL
    assert np.abs(np.linalg.norm(N, axis=1) - 1.0).max() < NULL_TOL
    assert (np.linalg.matrix_rank(N) == n - 3).all()
    others = [c for c in range(n) if c not in ref]
    for j, c in enumerate(others):
        off = [i for i in others if i != c]
        assert np.all(N[:, off, j] == 0.0)


def test_null_basis_of_four_chains_is_the_null_direction():
    """Exact identity: for n = 4 the basis is B itself, whatever the reference triple."""
    mech = load_mechanism("4rrr")
    traj = load_trajectory("paper").subsample(SUB)
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    B = al.null_direction(dyn.J)
    for ref in [(0, 1, 2), (1, 2, 3), (0, 2, 3)]:
        assert np.array_equal(al.null_basis(dyn.J, ref)[:, :, 0], B)


def test_singular_reference_chains_are_refused():
    """Three chains with parallel lines of action give a singular 3x3 minor: refused."""
    _, _, dyn = case(5)
    J = dyn.J.copy()
    J[:, 1] = J[:, 0]  # chain 2's row equal to chain 1's: every minor with both is singular
    with pytest.raises(AllocationError, match="singular at sample 0"):
        al.null_basis(J, (0, 1, 2))


SETTINGS = [
    {"method": "power", "preload_min": 0.2},
    {"method": "power", "preload_min": 0.2, "preload_sign": "either", "tau_min": 0.1},
    {"method": "min-norm", "tau_min": 0.2},
    {"method": "weighted", "weights": (1.0, 2.0, 0.5, 1.5, 3.0, 1.0), "preload_min": 0.1},
    {"method": "min-max", "preload_min": 0.2},
]


@pytest.mark.parametrize("n", [5, 6])
@pytest.mark.parametrize("kw", SETTINGS, ids=lambda kw: "-".join(map(str, kw.values())))
def test_mathematical_program_agrees_with_the_enumeration(n, kw):
    """Independent: Clarabel's verdict and optimum of every (sample, pattern, branch) against
    the exact active-set enumeration (HiGHS for min-max), within the certificate's AGREE_REL."""
    mech, traj, dyn = case(n)
    kw = dict(kw)
    if "weights" in kw:
        kw["weights"] = kw["weights"][:n]
    # HiGHS is called once per sub-problem: fewer samples for min-max
    sl = slice(0, None, 5) if kw["method"] == "min-max" else slice(None)
    r = al.allocate(
        mech, dyn.J[sl], dyn.b[sl], dyn.theta_dot[sl], t=traj.t[sl], hold_pattern=True, **kw
    )
    cert = r.certificate
    assert cert.reference == ("HiGHS" if kw["method"] == "min-max" else "active-set enumeration")
    assert cert.n_disagreements == 0, cert.disagreements[:3]
    assert cert.max_tau_gap_rel <= al.AGREE_REL
    assert cert.n_status_differs == 0 and cert.n_pattern_differs == 0
    assert r.n_infeasible == 0


@pytest.mark.parametrize("n", [5, 6])
def test_balance_on_every_sample_against_drake_b(n):
    """Independent: J^T tau of the held power allocation against the b of the Drake
    MultibodyPlant reference (its own J and b), on every sample; and (the solver's residual)
    against the screw formulation's J and b it was given."""
    mech, traj, dyn = case(n)
    r = power_held(n)
    assert r.n_infeasible == 0
    res = np.abs(np.einsum("nij,ni->nj", dyn.J, r.tau) - dyn.b).max(axis=1)
    assert (res <= MP_FEAS * np.abs(r.tau).max(axis=1)).all(), res.max()
    dr = torque_profile(mech, traj, formulation="drake")
    Jt_tau = np.einsum("nij,ni->nj", dr.J, r.tau)
    scale = np.abs(r.tau).max(axis=1) * np.abs(dr.J).max(axis=(1, 2))
    gap = np.abs(Jt_tau - dr.b).max(axis=1) / scale
    assert gap.max() <= BALANCE_REL, (gap.max(), int(np.argmax(gap)))


@pytest.mark.parametrize("n", [5, 6])
def test_held_preload_bounds_and_coordinates(n):
    """Exact identities on the returned torques: one sign pattern throughout, every
    |tau_i| >= tau_min in it, every mu_j >= mu_min, and tau = tau0 + N mu."""
    mech, traj, dyn = case(n)
    r = power_held(n)
    assert r.mu.shape == (traj.n_samples, n - 3)
    assert len(set(r.pattern)) == 1 and not r.switches
    s = np.array([1.0 if c == "+" else -1.0 for c in r.pattern[0]])
    scale = np.abs(r.tau).max()
    assert (s * r.tau >= 0.1 - MP_FEAS * scale).all()
    assert (r.mu >= 0.2 - MP_FEAS * scale).all()
    rebuilt = min_norm_torques(dyn.J, dyn.b) + np.einsum("nia,na->ni", r.Nb, r.mu)
    assert np.abs(rebuilt - r.tau).max() <= REBUILD_REL * scale


@pytest.mark.parametrize("n", [5, 6])
def test_split_batch_gives_the_one_call_answer(n):
    """Passing the reference chains and the tie-break, two halves give the one-call torques."""
    mech, traj, dyn = case(n)
    one = al.allocate(mech, dyn.J, dyn.b, dyn.theta_dot, method="power", backend="closed-form")
    kw = {
        "method": "power",
        "backend": "closed-form",
        "reference": one.reference,
        "tiebreak": al.power_tiebreak(dyn.theta_dot),
    }
    h = dyn.J.shape[0] // 2
    a = al.allocate(mech, dyn.J[:h], dyn.b[:h], dyn.theta_dot[:h], **kw)
    b = al.allocate(mech, dyn.J[h:], dyn.b[h:], dyn.theta_dot[h:], **kw)
    assert np.array_equal(np.vstack([a.tau, b.tau]), one.tau)


@pytest.mark.parametrize("n", [5, 6])
def test_cli_power_preload_hold_pattern(n, tmp_path):
    """`allocate --method power --preload-min 0.2 --hold-pattern` on a 5- and a 6-RRR: exit 0,
    the CSV header with mu_1..mu_{n-3}, and the certificate agrees."""
    out, js = tmp_path / "a.csv", tmp_path / "a.json"
    p = run_cli(
        "allocate", "-m", str(MECHS[n]), "-t", "paper", "--method", "power",
        "--preload-min", "0.2", "--hold-pattern", "-o", str(out), "--json", str(js),
        cwd=tmp_path,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    with open(out) as f:
        header = next(csv.reader(f))
    taus = [f"tau_{i}" for i in range(1, n + 1)]
    mus = [f"mu_{j}" for j in range(1, n - 2)]
    assert header == ["t", *taus, *mus, "pattern", "cost", "status"]
    cert = json.loads(js.read_text())["summary"]["certificate"]
    assert cert["agrees"] and cert["n_disagreements"] == 0
    assert "vs the active-set enumeration: agree" in p.stdout


#: The measured preload N(x)^+ u of the computed-torque controller is mu_plan exactly (its
#: torques are (J(x)^T)^+ b + N(x) mu_plan at the same pose): rounding of one least-squares
#: solve, plus the plan's own tolerance on mu_j >= 0.2 (MP_FEAS of a ~10 N m scale).
SIM_PRELOAD_TOL = 1.0e-7


def test_cli_simulate_a_5rrr_with_the_held_preload(tmp_path):
    """`simulate` on a 5-RRR: exit 0, the CSV with mu_1, mu_2, and the preload measured at
    Drake's pose (N(x)^+ u) held at mu_j >= 0.2 on every step."""
    out = tmp_path / "s.csv"
    p = run_cli(
        "simulate", "-m", str(MECHS[5]), "-t", "paper", "--allocation", "power",
        "--preload-min", "0.2", "--hold-pattern", "--out", str(out), cwd=tmp_path,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    with open(out) as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert header[-3:] == ["loop_gap", "mu_1", "mu_2"]
    assert data.shape[0] == 401
    assert data[:, -2:].min() >= 0.2 - SIM_PRELOAD_TOL


def test_infeasible_samples_are_a_result_for_n_5():
    """Limits below the needed torques: the infeasible samples are a result with the same
    verdicts from both backends, and each names its nearest pattern."""
    mech, traj, dyn = case(5)
    r = al.allocate(
        mech, dyn.J, dyn.b, dyn.theta_dot, method="power", tau_min=0.5, tau_max=9.0, t=traj.t
    )
    assert 0 < r.n_infeasible < traj.n_samples
    assert r.certificate.n_disagreements == 0 and r.certificate.n_status_differs == 0
    bad = ~r.ok
    assert np.isnan(r.tau[bad]).all() and np.isnan(r.mu[bad]).all()
    assert all(b.startswith("no pattern feasible; nearest ") for b in r.binding[bad])


def _ring_toml(n: int) -> str:
    """A ring of n chains like the presets' (0.2 m links, bases on a 0.25 m circle), working
    modes alternating, link masses varied per chain, torque limit 20 N m."""
    parts = ['name = "ring"\n[platform]\nmass = 0.6\ninertia = 1.0e-3\n']
    for k in range(n):
        a = 2 * np.pi * k / n + 0.1 * np.sin(3 * k)
        m1, m2 = 0.25 + 0.03 * k, 0.12 + 0.01 * k
        base = [float(0.25 * np.cos(a)), float(0.25 * np.sin(a))]
        attach = [float(0.05 * np.cos(a + 0.1)), float(0.05 * np.sin(a + 0.1))]
        parts.append(
            f"[[chains]]\nbase = {base!r}\nattach = {attach!r}\n"
            f"elbow = {1 if k % 2 == 0 else -1}\ntorque_limit = 20.0\n"
            f"link1 = {{ length = 0.2, mass = {m1!r}, inertia = {m1 * 0.04 / 12!r}, com = 0.1 }}\n"
            f"link2 = {{ length = 0.2, mass = {m2!r}, inertia = {m2 * 0.04 / 12!r}, com = 0.1 }}\n"
        )
    return "\n".join(parts)


@pytest.mark.parametrize("n", [7, 8])
def test_any_n_allocates_and_agrees(n, tmp_path):
    """Seven and eight chains (the limit that used to refuse them): the held power allocation
    with preload runs, and Clarabel agrees with the enumeration on every sub-problem (three
    samples: 2^n patterns each)."""
    path = tmp_path / "ring.toml"
    path.write_text(_ring_toml(n))
    mech = load_mechanism(str(path))
    traj = load_trajectory("paper").subsample(200)
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    r = al.allocate(
        mech, dyn.J, dyn.b, dyn.theta_dot, method="power", preload_min=0.2, hold_pattern=True,
        t=traj.t,
    )  # fmt: skip
    assert r.n_infeasible == 0 and r.mu.shape == (traj.n_samples, n - 3)
    assert r.certificate.agrees, r.certificate.as_dict(3)
    assert (r.mu >= 0.2 - MP_FEAS * np.abs(r.tau).max()).all()


#: N m: a torque that touches zero lands on its zero bound to rounding (the closed form; the
#: MathematicalProgram stops ~1e-10 of the torque scale inside it), far below any torque the
#: paths load a motor with (>= 1e-2 N m here).
ZERO_TORQUE_TOL = 1.0e-8


def test_a_held_pattern_that_touches_zero_torque_says_so(tmp_path):
    """A zero torque holds no sign for the backlash: allocate says which motor touches zero
    and at how many samples (counted here from the CSV it writes), and no bound reads "-0";
    with a dead band --tau-min > 0 the note goes."""
    out = tmp_path / "a.csv"
    args = ["allocate", "-m", str(MECHS[6]), "-t", "preload", "--method", "power",
            "--preload-min", "0.2", "--hold-pattern"]  # fmt: skip
    p = run_cli(*args, "-o", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    with open(out) as f:
        rows = list(csv.DictReader(f))
    notes = [line.strip() for line in p.stdout.splitlines() if "touches zero" in line]
    expected = []
    for i in range(1, 7):
        k = sum(abs(float(r[f"tau_{i}"])) <= ZERO_TORQUE_TOL for r in rows)
        if k:
            expected.append(
                f"note: motor {i} touches zero torque at {k} samples: give --tau-min > 0 to keep "
                "it off the gear's dead band"
            )
    assert expected and notes == expected
    assert "-0 " not in p.stdout and "-0;" not in p.stdout
    q = run_cli(*args, "--tau-min", "0.01", cwd=tmp_path)
    assert q.returncode == 0, q.stderr
    assert "touches zero" not in q.stdout
