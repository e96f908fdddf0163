"""The verification suite: every case file passes, the case format, the output contract."""

from __future__ import annotations

import dataclasses
import importlib.machinery
import importlib.util
import json
import sys
import types

import numpy as np
import pytest

from rrr_drake import verification
from rrr_drake.checks import KINDS, CheckResult
from rrr_drake.cli import main
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import Trajectory, preset, trajectory_to_csv
from rrr_drake.errors import RRRError
from rrr_drake.reference.drake_reference import DrakeReference
from rrr_drake.verification import (
    B_TOL,
    DEFAULT_CASES_DIR,
    FD_VELOCITY_TOL,
    J_TOL,
    TAU_TOL,
    CaseError,
    case_files,
    fd_weights,
    format_counts,
    load_case,
    run_case,
    run_verification,
    working_mode_row,
)

#: The project's requirement on J and b (screw vs Drake), relative on every sample; the suite's
#: own J_TOL and B_TOL are tighter, this pins the promise to users independently of them.
PROJECT_REL = 1e-9

#: Cases longer than this run on a subsample of SUBSAMPLE samples (ends kept); the rest in full.
LONG = 450
SUBSAMPLE = 121

CASES = case_files()

#: Rows of every case with an analytic trajectory whose two sides share no solve, and the rows
#: that are residuals of the reference's own solves.
INDEPENDENT = (
    "J",
    "b",
    "tau",
    "loop-pos",
    "vel-fd",
    "acc-fd",
    "working-mode",
)
#: The model audit's rows, in the first case that reads each described datum (run_case alone:
#: all).
AUDIT = (
    "audit-gravity",
    "audit-mass",
    "audit-inertia",
    "audit-com",
    "audit-base",
    "audit-links",
    "audit-attach",
)
RESIDUAL = ("loop-vel", "loop-acc", "force-balance")

REQUIRED = {
    "4rrr-paper",
    "3rrr-paper",
    "4rrr-preload",
    "4rrr-circle",
    "4rrr-gravity",
    "4rrr-wrench",
    "asym4-mixed",
    "com-offset",
    "3rrr-near-singular",
}


@pytest.fixture(autouse=True)
def no_sim_studies(monkeypatch):
    """Keep these tests to this suite: hide rrr_drake.studies.sim_checks unless a test installs
    one."""
    monkeypatch.delitem(sys.modules, "rrr_drake.studies.sim_checks", raising=False)
    real = importlib.util.find_spec

    def find_spec(name, *args):
        if name == "rrr_drake.studies.sim_checks" and name not in sys.modules:
            return None
        return real(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)


@pytest.fixture(scope="module")
def references():
    return {}


def test_the_suite_has_the_required_cases():
    names = {load_case(p).name for p in CASES}
    assert REQUIRED <= names
    mechs = {load_case(p).mechanism.name for p in CASES}
    assert {"4rrr", "3rrr", "asym4", "com_offset4"} <= mechs


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_case_passes(path, references):
    case = load_case(path)
    limit = SUBSAMPLE if case.trajectory.n_samples > LONG else None
    res = run_case(case, max_samples=limit, references=references)
    failed = [
        f"{r.check}: {r.bounded:.3g} > {r.tol:.3g} ({r.note})" for r in res.checks if not r.passed
    ]
    assert not failed
    assert {r.check for r in res.checks} >= set(INDEPENDENT) | set(RESIDUAL)
    for r in res.checks:
        if r.check in ("J", "b"):
            assert r.max_rel <= PROJECT_REL
    n = case.mechanism.n
    assert res.b_screw.shape == res.b_drake.shape == (res.n_samples, 3)
    assert res.tau_screw.shape == res.tau_drake.shape == (res.n_samples, n)
    assert res.t.shape == res.cond.shape == (res.n_samples,)


def test_the_near_singular_case_is_reported():
    case = load_case(DEFAULT_CASES_DIR / "3rrr-near-singular.toml")
    res = run_case(case)
    row = next(r for r in res.checks if r.check == "cond")
    assert row.passed and row.max_abs >= case.expect_cond_min
    assert "cond(J)" in row.note and "grow" in row.note
    tau = next(r for r in res.checks if r.check == "tau")
    # A finite, reported error, not a hidden one: above zero (cond ~4e3 amplifies rounding) and
    # within the suite's TAU_TOL (2e-14 measured at this pose).
    assert 0 < tau.max_rel <= TAU_TOL


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_well_conditioned_pose_fails_expect_singular(tmp_path):
    p = _write(
        tmp_path,
        "s.toml",
        'mechanism = "3rrr"\nexpect_singular = true\n[pose]\nx = [0.0, 0.0, 0.0]\n',
    )
    row = next(r for r in run_case(load_case(p)).checks if r.check == "cond")
    assert not row.passed and "BELOW" in row.note


def test_csv_trajectory_relative_to_the_case_file(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "move.csv").write_text(trajectory_to_csv(preset("circle", n_samples=21)))
    p = _write(
        tmp_path,
        "c.toml",
        'mechanism = "4rrr"\nwrench = [1.0, 0.0, 0.0]\n[trajectory]\ncsv = "data/move.csv"\n',
    )
    res = run_case(load_case(p))
    assert res.n_samples == 21 and res.passed
    assert "vel-fd" not in {r.check for r in res.checks}  # a sampled trajectory has no .at


def test_quick_mode_and_json_contract(tmp_path):
    report = run_verification(CASES[:2], quick=True, progress=False)
    assert all(c.n_samples <= verification.QUICK_MAX_SAMPLES for c in report.cases)
    d = json.loads(report.to_json())
    assert set(d) == {"passed", "counts", "cases", "tolerances", "environment"}
    assert d["passed"] is True
    kinds = [row["kind"] for c in d["cases"] for row in c["checks"]]
    assert set(kinds) <= set(KINDS)
    assert d["counts"] == {k: kinds.count(k) for k in KINDS}
    assert set(d["environment"]) == {"drake", "numpy", "scipy", "python", "date"}
    assert d["tolerances"]["J"] == J_TOL and d["tolerances"]["b"] == B_TOL
    for c in d["cases"]:
        assert set(c) == {"name", "mechanism", "trajectory", "n_samples", "description", "checks"}
        for row in c["checks"]:
            assert CheckResult.from_dict(row).case == c["name"]
            assert {"kind", "unit", "tol_on"} <= set(row)
    # The in-memory report keeps the time series, the JSON does not.
    assert report.cases[0].b_drake is not None and "b_drake" not in d["cases"][0]


def test_cli_verify_prints_the_table_and_writes_json(tmp_path, capsys):
    out = tmp_path / "v.json"
    cases = [
        str(DEFAULT_CASES_DIR / "3rrr-paper.toml"),
        str(DEFAULT_CASES_DIR / "4rrr-wrench.toml"),
    ]
    argv = ["verify", "--quick", "--json", str(out)]
    for c in cases:
        argv += ["--cases", c]
    assert main(argv) == 0
    text = capsys.readouterr()
    assert text.err == ""  # no progress bar off a terminal
    lines = text.out.splitlines()
    assert lines[0].split() == [
        "case", "check", "kind", "max", "abs", "unit", "max", "rel", "tol", "on", "result"
    ]  # fmt: skip
    rows = [ln for ln in lines if ln.startswith(("3rrr-paper ", "4rrr-wrench "))]
    # Both mechanism files write gravity (0, 0): one audit-gravity row between the two cases;
    # 4rrr-wrench's case file gives a wrench: its audit-wrench row.
    n_audit = 2 * len(AUDIT) - 1 + 1
    n_rows = 2 * (len(INDEPENDENT) + len(RESIDUAL)) + n_audit
    assert len(rows) == n_rows and all(ln.endswith("PASS") for ln in rows)
    assert sum(" resid " in ln for ln in rows) == 2 * len(RESIDUAL)
    assert "about 1e-9 relative or better" in text.out
    assert "NOT met" not in text.out
    d = json.loads(out.read_text())
    assert d["passed"] is True
    counts = d["counts"]
    assert counts == {
        "independent": 2 * len(INDEPENDENT) + n_audit,
        "residual": 2 * len(RESIDUAL),
        "expectation": 0,
    }
    assert lines[-2] == (
        f"verify: PASS: {counts['independent']} independent checks, {counts['residual']} "
        "solver residuals, 0 expectations (2 cases)"
    )


def test_cli_verify_exits_1_on_a_failed_check(tmp_path, capsys):
    p = _write(
        tmp_path,
        "bad.toml",
        'mechanism = "3rrr"\nexpect_singular = true\n[pose]\nx = [0, 0, 0.0]\n',
    )
    out = tmp_path / "v.json"
    assert main(["verify", "--cases", str(p), "--json", str(out)]) == 1
    assert "FAIL" in capsys.readouterr().out
    assert json.loads(out.read_text())["passed"] is False


def _fake_sim_studies(monkeypatch, fn):
    mod = types.ModuleType("rrr_drake.studies.sim_checks")
    mod.__spec__ = importlib.machinery.ModuleSpec("rrr_drake.studies.sim_checks", None)
    mod.verification_checks = fn
    monkeypatch.setitem(sys.modules, "rrr_drake.studies.sim_checks", mod)


def test_sim_studies_rows_are_grouped_by_case(monkeypatch):
    seen = {}

    def checks(quick):
        seen["quick"] = quick
        return [
            CheckResult("sim-a", "tracking", 1e-4, 1e-3, 1e-2, True, "x"),
            CheckResult("sim-b", "drift", 1e-7, 1e-7, 1e-6, True),
            CheckResult("sim-a", "energy", 1e-4, 2e-2, 1e-2, False),
            CheckResult(suite_name, "sim-tracking", 1e-5, 1e-5, 1e-4, True),
        ]

    suite_name = load_case(CASES[0]).name
    _fake_sim_studies(monkeypatch, checks)
    report = run_verification(CASES[:1], quick=True, progress=False)
    assert seen["quick"] is True
    sims = [c for c in report.cases if c.kind == "sim_studies"]
    assert [c.name for c in sims] == ["sim-a", "sim-b"]
    assert [r.check for r in sims[0].checks] == ["tracking", "energy"]
    # A group named like a suite case joins that case's rows.
    assert report.cases[0].name == suite_name
    assert report.cases[0].checks[-1].check == "sim-tracking"
    assert report.cases[0].b_drake is not None
    assert not report.passed
    d = report.to_dict()
    assert [c["name"] for c in d["cases"]] == [suite_name, "sim-a", "sim-b"]
    assert d["cases"][-1]["mechanism"] is None
    assert "sim-a" in verification.format_table(report)


def test_a_broken_sim_study_is_a_failed_row(monkeypatch):
    def checks(quick):
        raise RuntimeError("boom\nsecond line")

    _fake_sim_studies(monkeypatch, checks)
    report = run_verification(CASES[:1], quick=True, progress=False)
    row = report.cases[-1].checks[0]
    assert not row.passed and row.note == "RuntimeError: boom"
    json.loads(report.to_json())  # NaN entries are still valid JSON


@pytest.mark.parametrize(
    "text, match",
    [
        ('mechanism = "4rrr"\nfoo = 1\n[pose]\nx = [0, 0, 0]\n', "unknown key 'foo'"),
        ('mechanism = "4rrr"\n', "exactly one of"),
        ('mechanism = "4rrr"\n[pose]\nx = [0, 0]\n', "pose.x: expected an array of 3"),
        ('mechanism = "4rrr"\n[pose]\nx = [0, 0, "a"]\n', "pose.x"),
        ('mechanism = "nope.toml"\n[pose]\nx = [0, 0, 0]\n', "nope.toml"),
        ('mechanism = "4rrr"\n[trajectory]\npreset = "circle"\nradius_m = 1\n', "radius_m"),
        ('mechanism = "4rrr"\n[trajectory]\npreset = "spiral"\n', "spiral"),
        ('mechanism = "4rrr"\n[trajectory]\ncsv = "x.csv"\nn = 3\n', "no parameters"),
        ('mechanism = "4rrr"\ngravity = [0, "g"]\n[pose]\nx = [0, 0, 0]\n', "gravity"),
        ('mechanism = "4rrr"\nquick_samples = 0\n[pose]\nx = [0, 0, 0]\n', "quick_samples"),
        ("mechanism = [", "not valid TOML"),
    ],
)
def test_bad_case_files(tmp_path, text, match):
    p = _write(tmp_path, "bad.toml", text)
    with pytest.raises(RRRError, match=match) as exc:
        load_case(p)
    assert "\n" not in str(exc.value)


def test_cli_bad_case_is_one_line_and_exit_2(tmp_path, capsys):
    p = _write(tmp_path, "bad.toml", 'mechanism = "4rrr"\n[pose]\nx = [0.5, 0, 0]\n')
    out = tmp_path / "v.json"
    assert main(["verify", "--cases", str(p), "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "case bad" in err[0] and "chain" in err[0]
    assert not out.exists()
    with pytest.raises(CaseError, match="no such case"):
        case_files([tmp_path / "missing"])


def test_cases_missing_from_an_installed_package_say_where_they_are(tmp_path, monkeypatch, capsys):
    # a package built without the suite: the default verify/cases does not exist
    import rrr_drake.verification.cases as cases_module

    monkeypatch.setattr(cases_module, "DEFAULT_CASES_DIR", tmp_path / "verify" / "cases")
    assert main(["verify"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "lacks the verification cases (verify/cases)" in err
    assert "pip install ." in err and "--cases FILE" in err


def test_subsampling_keeps_the_ends():
    case = load_case(DEFAULT_CASES_DIR / "4rrr-preload.toml")
    traj = case.sampled(SUBSAMPLE)
    assert traj.n_samples <= SUBSAMPLE + 1
    assert traj.t[0] == case.trajectory.t[0] and traj.t[-1] == case.trajectory.t[-1]
    np.testing.assert_array_equal(case.sampled(None).t, case.trajectory.t)


def test_counts_keep_the_kinds_apart(monkeypatch):
    def checks(quick):
        return [
            CheckResult("sim-a", "gap", 1e-7, 1e-2, 5e-2, True, kind="independent", unit="m"),
            CheckResult("sim-a", "solve", 1e-14, 1e-14, 1e-12, False, kind="residual"),
            CheckResult("sim-a", "target", 1e-5, 0.1, 1e-4, False, kind="expectation"),
            CheckResult("sim-a", "verdict", 0, 0, 0, True, kind="expectation", tol_on="abs"),
        ]

    _fake_sim_studies(monkeypatch, checks)
    report = run_verification(CASES[:1], quick=True, progress=False)
    n_suite = len(report.cases[0].checks)
    n_indep = n_suite - len(RESIDUAL) + 1
    assert report.counts == {"independent": n_indep, "residual": 4, "expectation": 2}
    assert format_counts(report) == (
        f"FAIL: 0 of {n_indep} independent checks, 1 of 4 solver residuals and 1 of 2 "
        "expectations failed"
    )
    text = verification.format_table(report)
    assert sum(" expect " in ln for ln in text.splitlines()) == 2


#: Stencil weights applied to t^m at h = 1/8: the weights are rational numbers rounded once
#: (~eps of |w| <= ~10 for these stencils) and the powers of h are exact, so the sums are off
#: by ~1e-14 of h^(m - k); 1e-12 of that.
FD_WEIGHTS_RTOL = 1e-12


def test_fd_weights_differentiate_polynomials_exactly():
    """The stencil weights against the derivatives of t^m, known in closed form."""
    h = 0.125  # a power of two: the sums below are exact but for the weights' own rounding
    for offsets in ((-2, -1, 0, 1, 2), (0, 1, 2, 3, 4, 5), (-5, -4, -3, -2, -1, 0)):
        o = np.asarray(offsets, dtype=float)
        for order in (1, 2):
            w = fd_weights(offsets, order)
            for m in range(len(offsets)):
                exact = (m == order) * float(np.prod(range(1, order + 1)))  # d^k t^m at t = 0
                err = abs(w @ (o * h) ** m / h**order - exact)
                assert err <= FD_WEIGHTS_RTOL * max(1, h ** (m - order))


def test_a_flipped_working_mode_fails_the_working_mode_row():
    """Drake's model at the IK of the mirrored description: the row counts every flipped chain."""
    mech = load_mechanism("4rrr")
    chains = list(mech.chains)
    chains[1] = dataclasses.replace(chains[1], elbow=-chains[1].elbow)
    flipped = dataclasses.replace(mech, chains=tuple(chains))
    traj = preset("circle", period=0.5, n_samples=11)
    ref = DrakeReference(flipped)  # same links, so the same Drake model
    points = ref.chain_points(ref.positions(traj.x))
    assert working_mode_row("t", flipped.elbow, points).passed
    row = working_mode_row("t", mech.elbow, points)
    assert not row.passed and row.max_abs == traj.n_samples and row.tol_on == "abs"
    assert row.unit == "count" and row.max_rel == 1 / mech.n  # one chain of n, exactly


def test_a_twist_inconsistent_with_the_poses_fails_the_fd_rows():
    """xi 1e-6 too large: J, b, the solver residuals all pass, the FD of Drake's frames does not."""
    good = preset("circle", period=0.5, n_samples=21)

    def fn(t):
        x, xi, xi_dot = good.evaluator(t)
        return x, xi * (1 + 1e-6), xi_dot

    x, xi, xi_dot = fn(good.t)
    bad = Trajectory(t=good.t, x=x, xi=xi, xi_dot=xi_dot, name="bad", evaluator=fn)
    case = dataclasses.replace(load_case(DEFAULT_CASES_DIR / "4rrr-circle.toml"), trajectory=bad)
    rows = {r.check: r for r in run_case(case).checks}
    assert not rows["vel-fd"].passed and rows["vel-fd"].max_rel > 10 * FD_VELOCITY_TOL
    assert all(rows[c].passed for c in ("J", "b", "tau", "loop-vel", "loop-acc", "force-balance"))


def test_loop_residuals_of_a_motion_sampled_at_rest_in_acceleration_are_finite(references):
    """The preload quintic at 3 samples (both ends and the midpoint) has zero acceleration at
    every sample, while the solve's residual |A vdot + Adot v| keeps its rounding (Adot v is
    not zero at the midpoint): relative to a peak of 0 it would be infinite. The rows measure
    it against the floored scale and pass as the residuals they are."""
    case = load_case(DEFAULT_CASES_DIR / "4rrr-preload.toml")
    assert np.max(np.abs(case.sampled(3).xi_dot)) == 0.0  # the premise: no acceleration at all
    rows = {r.check: r for r in run_case(case, max_samples=3, references=references).checks}
    acc = rows["loop-acc"]
    assert acc.max_abs > 0.0  # a rounding residual, which a zero scale would make inf
    assert np.isfinite(acc.max_rel) and acc.passed, acc.note
    assert "at least" in acc.note and "at least" in rows["loop-vel"].note
    assert all(rows[c].passed for c in ("loop-vel", "force-balance", "vel-fd", "acc-fd"))


def test_rows_without_a_relative_error_bound_their_absolute_value():
    res = run_case(load_case(DEFAULT_CASES_DIR / "3rrr-near-singular.toml"))
    cond = next(r for r in res.checks if r.check == "cond")
    assert cond.tol_on == "abs" and np.isnan(cond.max_rel) and cond.bounded == cond.max_abs
    for r in res.checks:
        if r.tol_on == "rel":
            assert np.isfinite(r.max_rel) and r.bounded == r.max_rel
