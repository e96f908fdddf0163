"""Torque allocation: MathematicalProgram vs the closed form, constraints, Eq. 19, hold mode.

Independent checks: the two backends (the solver's own verdicts and torques against the exact
intervals on the null-space line), Eq. 19 against a pseudo-inverse computed here, min-max
against scipy's HiGHS, n = 3 against a direct solve, hold mode against brute force, the
summary's integrals against closed forms on constructed inputs.

Residuals (the allocation's contract, checked on its own output, not a second computation):
test_every_tau_satisfies_balance_and_bounds and the feasibility lines of the other tests.
Exact identities: blocks against one batch, the pattern order, a rest tie.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.optimize import linprog

from rrr_drake import allocation as al
from rrr_drake.cli import main
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import load_trajectory
from rrr_drake.dynamics.screw import inverse_dynamics
from rrr_drake.errors import AllocationError

#: The closed form's contract: J^T tau = b and every bound hold to al.FEAS_TOL = 1e-9 (N, N m);
#: it meets it to rounding (~1e-14).
FEAS = al.FEAS_TOL

#: The MathematicalProgram's contract, relative to the sample's torque scale: Clarabel stops at
#: al.SOLVER_TOL (1e-10) in scaled units, so 1e-8 (al.MP_FEAS_REL) bounds its residuals.
MP_FEAS_REL = al.MP_FEAS_REL

#: Closed form vs a pseudo-inverse computed here (numpy's SVD): both exact, they differ by
#: rounding of a 4x3 least-squares solve only (~1e-15 of the scale measured).
EXACT_REL = 1e-12

#: MathematicalProgram vs the closed form, per (sample, pattern), in units of the torque scale
#: s (problem.scale). An interior-point solver that stops at tolerance eps (al.SOLVER_TOL) on
#: an O(1)-scaled programme leaves an error in mu of about eps / lambda, lambda = the multiplier
#: of the nearest bound (or 2 a sigma for an inactive bound at distance sigma, a the curvature),
#: and never more than sqrt(eps / a) (at a degenerate optimum, e.g. tau = 0 at rest). We hold
#: MP to MODEL_FACTOR times that model plus FLOOR_REL: the measured worst ratio over the preset
#: cases is 5.5, so 100 leaves margin without hiding an error of a different kind.
MODEL_FACTOR = 100.0
FLOOR_REL = 1e-9

#: min-max is a linear programme (no curvature, no sqrt loss): measured 2e-10 of the scale.
MINMAX_REL = 1e-8

#: MP vs Eq. 19 for the chosen min-norm torques: worst measured 8e-9 of the scale near a zero
#: crossing of a motor torque (a nearly degenerate bound tau_i >= 0), bound sqrt(eps) = 1e-5.
MP_EQ19_REL = 1e-6

#: scipy's HiGHS LP against our min-max optimum value (HiGHS's own feasibility tolerance 1e-7).
LINPROG_TOL = 1e-6

#: |B| = 1 for a normalized vector: a few ulps (2.2e-16 measured on the circle).
UNIT_TOL = 1e-14

#: J^T B = 0 for the null direction: rounding of eps |J| |B| with |J| ~ 6 (2.9e-15 measured).
NULL_TOL = 1e-12

#: |v . B| = 1 against numpy's SVD null vector: both unit, accurate to ~eps cond(J) on these
#: well-conditioned poses (2.2e-16 measured).
SVD_ALIGN_TOL = 1e-12

#: Neighbouring samples of a continuous B: min dot 0.99993 measured on the circle (a sign flip
#: gives -1, so 0.99 separates the two cleanly).
CONTINUITY_MIN_DOT = 0.99

#: Held pattern against per-sample switching: per sample the switching optimum is never worse,
#: so the totals differ in the held direction up to summation rounding only (~1e-14 relative of
#: the sum); 1e-9 is the allocation's contract tolerance, as FEAS.
HOLD_COST_REL = 1e-9

#: preload_sign="either" keeps the cheaper of the two branches, each solved as in the one-sign
#: runs: equal up to rounding (0 measured).
BRANCH_REL = 1e-12

#: Jump bound at rest-to-rest: the unbounded power torques may change between samples at most
#: JUMP_FACTOR times Eq. 19's largest change (ratio 0.49 of that bound measured on the preload
#: move), plus JUMP_SLACK N m so that equal changes at rounding level still pass.
JUMP_FACTOR = 2.0
JUMP_SLACK = 1e-12

#: summarize's trapezoid integrals (energy, RMS) against scipy's trapezoid: equal up to the
#: summation order, a few eps times the number of samples.
SUMMARY_REL = 1e-12

#: summarize's peak / min |tau| pick entries of the same array: equal bit for bit.
SELECTION_REL = 1e-15

SUB = {"paper": 4, "preload": 6, "circle": 4}  # subsampling keeps the MP runs short


@cache
def case(mech_name: str, traj_name: str):
    mech = load_mechanism(mech_name)
    traj = load_trajectory(traj_name).subsample(SUB[traj_name])
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    return mech, traj, dyn


def run(mech_name, traj_name, backend="closed-form", **kw):
    mech, traj, dyn = case(mech_name, traj_name)
    return al.allocate(mech, dyn.J, dyn.b, dyn.theta_dot, backend=backend, t=traj.t, **kw)


def problem_of(mech_name, traj_name, **kw):
    mech, traj, dyn = case(mech_name, traj_name)
    return al.prepare_problem(mech, dyn.J, dyn.b, dyn.theta_dot, t=traj.t, **kw)


def pinv_torques(J, b, w=None):
    """Eq. 19 (weighted: the W-norm minimiser) by numpy's pseudo-inverse, sample by sample:
    tau = W^-1/2 (J^T W^-1/2)^+ b."""
    r = np.ones(J.shape[1]) if w is None else 1.0 / np.sqrt(np.asarray(w, dtype=float))
    out = [r * (np.linalg.pinv(Jk.T * r) @ bk) for Jk, bk in zip(J, b)]
    return np.array(out)


# --------------------------------------------------------------------------- null direction


def test_null_direction_is_unit_null_and_oriented():
    mech, traj, dyn = case("4rrr", "circle")
    B = al.null_direction(dyn.J)
    assert np.allclose(np.linalg.norm(B, axis=1), 1.0, atol=UNIT_TOL)
    assert np.abs(np.einsum("nij,ni->nj", dyn.J, B)).max() < NULL_TOL
    assert np.all(np.linalg.det(np.concatenate([dyn.J, B[:, :, None]], axis=2)) > 0)
    # Independent: the last right-singular vector of J^T spans the same line.
    v = np.linalg.svd(np.swapaxes(dyn.J, 1, 2))[2][:, -1, :]
    assert np.allclose(np.abs(np.einsum("ni,ni->n", v, B)), 1.0, atol=SVD_ALIGN_TOL)
    # Continuous along the trajectory (no sign flips between neighbouring samples).
    assert np.einsum("ni,ni->n", B[1:], B[:-1]).min() > CONTINUITY_MIN_DOT


def test_null_direction_rejects_other_shapes():
    mech, traj, dyn = case("3rrr", "paper")
    with pytest.raises(AllocationError, match="n = 4"):
        al.null_direction(dyn.J)
    J = case("4rrr", "paper")[2].J[:2].copy()
    J[1, 3] = J[1, 2] = J[1, 1] = J[1, 0]  # rank 1
    with pytest.raises(AllocationError, match="rank deficient at sample 1"):
        al.null_direction(J)


def test_sign_pattern_order():
    names, S = al.sign_patterns(4)
    assert names[0] == "++++" and names[1] == "+++-" and names[15] == "----"
    assert len(set(names)) == 16
    for p, name in enumerate(names):
        assert al.pattern_index(name) == p
        assert "".join("+" if s > 0 else "-" for s in S[p]) == name


# --------------------------------------------------------------------------- MP vs closed form

AGREEMENT_CASES = [
    ("4rrr", "preload", dict(method="power")),
    ("4rrr", "preload", dict(method="power", tau_min=0.05, preload_sign="either")),
    ("4rrr", "preload", dict(method="min-norm", preload_min=0.1, preload_sign="negative")),
    ("4rrr", "paper", dict(method="power-unbounded")),
    ("4rrr", "paper", dict(method="power", tau_min=0.5, tau_max=12.3)),
    ("4rrr", "circle", dict(method="weighted", weights=[1.0, 2.0, 3.0, 4.0])),
    ("4rrr", "circle", dict(method="min-max")),
    ("4rrr", "paper", dict(method="min-max", tau_min=0.5, preload_min=0.3)),
    ("3rrr", "paper", dict(method="power", preload_min=0.0, tau_max=13.0)),
]


def mp_tolerance(problem: al.AllocationProblem, sc: al.PatternSolutions) -> np.ndarray:
    """Allowed |tau_mp - tau_cf| per (sample, pattern), N m (see MODEL_FACTOR)."""
    s = problem.scale[:, None]
    if problem.minmax:
        return np.where(sc.feasible, s * MINMAX_REL, np.inf)
    seg = al.segments(problem)
    br = sc.branch[..., None]
    lo = np.take_along_axis(seg.lo, br, 2)[..., 0] / s
    hi = np.take_along_axis(seg.hi, br, 2)[..., 0] / s
    qn = problem.q / problem.q.max(axis=1, keepdims=True)
    a = (qn * problem.B**2).sum(1)[:, None]
    c = (qn * problem.B * problem.tau0).sum(1)[:, None] / s
    mu = np.where(sc.feasible, sc.mu, 0.0) / s
    lam = np.abs(2 * (a * mu + c))
    with np.errstate(invalid="ignore"):
        sig = np.minimum(np.abs(mu - lo), np.abs(mu - hi))
    eps = al.SOLVER_TOL
    with np.errstate(divide="ignore", invalid="ignore"):
        model = np.where(
            a > 0,
            np.minimum(eps / np.maximum(lam, 2 * a * sig), np.sqrt(eps / np.where(a > 0, a, 1))),
            10 * eps,  # n = 3: a unique point fixed by the equality
        )
    return np.where(sc.feasible, s * (MODEL_FACTOR * model + FLOOR_REL), np.inf)


@pytest.mark.parametrize("mech_name,traj_name,kw", AGREEMENT_CASES)
def test_mathematical_program_agrees_with_closed_form(mech_name, traj_name, kw):
    problem = problem_of(mech_name, traj_name, **kw)
    sm = al.solve_problem(problem, "mp")
    sc = al.solve_problem(problem, "closed-form")
    assert sm.solver == "Clarabel" and sc.solver == "closed form"
    assert not sm.failed.any()
    # Feasibility: the solver's status and the exact segments agree on every sub-problem.
    np.testing.assert_array_equal(sm.feasible_branches, sc.feasible_branches)
    both = sc.feasible
    assert both.any()
    np.testing.assert_array_equal(sm.branch[both], sc.branch[both])
    err = np.where(both, np.abs(sm.tau - sc.tau).max(axis=-1), 0.0)
    tol = mp_tolerance(problem, sc)
    k, p = np.unravel_index(np.argmax(err / tol), err.shape)
    assert np.all(err <= tol), (
        f"sample {k} pattern {sc.names[p]}: |tau_mp - tau_cf| = {err[k, p]:.3g} > {tol[k, p]:.3g}"
    )


def test_infeasible_patterns_exist_in_agreement_cases():
    """The agreement cases include infeasible patterns and fully infeasible samples."""
    problem = problem_of("4rrr", "paper", method="power", tau_min=0.5, tau_max=12.3)
    sc = al.solve_problem(problem, "closed-form")
    assert (~sc.feasible).any() and sc.feasible.any()
    r = run("4rrr", "paper", method="power", tau_min=0.5, tau_max=12.3)
    assert 0 < r.n_infeasible < r.t.size


@pytest.mark.parametrize("mech_name,traj_name,kw", AGREEMENT_CASES[:6])
def test_allocate_backends_agree(mech_name, traj_name, kw):
    rm = run(mech_name, traj_name, backend="mp", **kw)
    rc = run(mech_name, traj_name, backend="closed-form", **kw)
    np.testing.assert_array_equal(rm.status, rc.status)
    np.testing.assert_array_equal(rm.pattern, rc.pattern)
    problem = problem_of(mech_name, traj_name, **kw)
    sc = al.solve_problem(problem, "closed-form")
    p = np.array([al.pattern_index(x) if x else 0 for x in rc.pattern])
    tol = mp_tolerance(problem, sc)[np.arange(p.size), p]
    err = np.nan_to_num(np.abs(rm.tau - rc.tau).max(axis=1))
    assert np.all(err <= tol)
    # The certificate that comes with the solver's answer says the same.
    cert = rm.certificate
    assert rc.certificate is None and cert is not None
    assert cert.agrees and cert.n_disagreements == 0 and cert.n_pattern_differs == 0
    assert cert.max_chosen_tau_gap <= tol.max()


# --------------------------------------------------------------------------- the contract

CONTRACT_CASES = [
    ("4rrr", "paper", dict(method="min-norm")),
    ("4rrr", "paper", dict(method="power", tau_min=0.5, tau_max=12.5)),
    ("4rrr", "preload", dict(method="power", tau_min=0.05, preload_sign="either")),
    ("4rrr", "preload", dict(method="power", hold_pattern=True)),
    ("4rrr", "circle", dict(method="min-max", tau_min=0.01)),
    ("4rrr", "circle", dict(method="power-unbounded")),
    ("3rrr", "paper", dict(method="weighted", weights=[1.0, 2.0, 1.0], tau_max=13.0)),
]


@pytest.mark.parametrize("backend", al.BACKENDS)
@pytest.mark.parametrize("mech_name,traj_name,kw", CONTRACT_CASES)
def test_every_tau_satisfies_balance_and_bounds(mech_name, traj_name, kw, backend):
    """Residual check of the contract: J^T tau = b, the bounds and the preload on each answer."""
    mech, traj, dyn = case(mech_name, traj_name)
    r = run(mech_name, traj_name, backend=backend, **kw)
    ok = r.ok
    assert ok.any()
    tau = r.tau[ok]
    kw.pop("hold_pattern", None)
    scale = problem_of(mech_name, traj_name, **kw).scale[ok]
    tol = np.full(tau.shape[0], FEAS) if backend == "closed-form" else MP_FEAS_REL * scale
    res = np.abs(np.einsum("nij,ni->nj", dyn.J[ok], tau) - dyn.b[ok]).max(axis=1)
    assert np.all(res <= tol)
    S = np.array([[1.0 if c == "+" else -1.0 for c in p] for p in r.pattern[ok]])
    st = S * tau
    t2 = tol[:, None]
    assert np.all(st >= r.tau_min - t2) and np.all(st <= r.tau_max + t2)
    assert np.all(np.abs(tau) <= r.tau_max + t2)
    if r.preload:
        mu_min, sign = r.preload
        mu = r.mu[ok]
        np.testing.assert_allclose(mu, np.einsum("ni,ni->n", r.B[ok], tau), atol=FEAS)
        if sign == "positive":
            assert np.all(mu >= mu_min - tol)
        elif sign == "negative":
            assert np.all(mu <= -mu_min + tol)
        else:
            assert np.all(np.abs(mu) >= mu_min - tol)
    assert np.all(np.isnan(r.tau[~ok])) and np.all(r.pattern[~ok] == "")
    assert set(r.status) <= {"ok", "infeasible"}


def test_closed_form_blocks_do_not_change_the_answer():
    """The closed form runs in blocks of al.CHUNK samples; samples are independent, so a batch
    longer than two blocks (the trajectory tiled) gives every sample the answer it has alone."""
    mech, traj, dyn = case("4rrr", "preload")
    reps = 2 * al.CHUNK // traj.t.size + 1
    J, b, thd = (np.concatenate([a] * reps) for a in (dyn.J, dyn.b, dyn.theta_dot))
    kw = dict(method="power", tau_min=0.05, preload_sign="either", tiebreak=1.0)
    one = al.allocate(mech, dyn.J, dyn.b, dyn.theta_dot, backend="closed-form", **kw)
    many = al.allocate(mech, J, b, thd, backend="closed-form", **kw)
    assert many.t.size > 2 * al.CHUNK
    np.testing.assert_array_equal(many.tau, np.concatenate([one.tau] * reps))
    np.testing.assert_array_equal(many.pattern, np.concatenate([one.pattern] * reps))


# --------------------------------------------------------------------------- Eq. 19, n = 3


@pytest.mark.parametrize("traj_name", ["paper", "circle"])
def test_min_norm_is_eq19(traj_name):
    """With tau_min = 0 the 16 patterns cover the box |tau_i| <= tau_max, so inside the limits
    the min-norm allocation is Eq. 19: both backends against numpy's pseudo-inverse."""
    mech, traj, dyn = case("4rrr", traj_name)
    ref = pinv_torques(dyn.J, dyn.b)
    scale = problem_of("4rrr", traj_name).scale[:, None]
    rc = run("4rrr", traj_name, method="min-norm")
    assert np.all(np.abs(rc.tau - ref) <= EXACT_REL * scale)
    np.testing.assert_allclose(rc.mu, 0.0, atol=EXACT_REL * scale.max())  # B^T (J^T)^+ b = 0
    rm = run("4rrr", traj_name, method="min-norm", backend="mp")
    assert np.all(np.abs(rm.tau - ref) <= MP_EQ19_REL * scale)
    w = np.array([1.0, 3.0, 0.5, 2.0])
    ref_w = pinv_torques(dyn.J, dyn.b, w)
    for backend, rel in (("closed-form", EXACT_REL), ("mp", MP_EQ19_REL)):
        rw = run("4rrr", traj_name, method="weighted", weights=w, backend=backend)
        assert np.all(np.abs(rw.tau - ref_w) <= rel * scale), backend


def test_3rrr_allocation_is_the_unique_solution():
    mech, traj, dyn = case("3rrr", "paper")
    ref = np.linalg.solve(np.swapaxes(dyn.J, 1, 2), dyn.b[..., None])[..., 0]
    scale = np.abs(ref).max(axis=1, keepdims=True)
    for method in ("min-norm", "min-max", "power-unbounded"):
        r = run("3rrr", "paper", method=method)
        assert np.all(r.ok)
        assert np.all(np.abs(r.tau - ref) <= EXACT_REL * scale)
        np.testing.assert_array_equal(r.mu, 0.0)
        # A torque that is zero to rounding (|tau| <= ROUND_TOL * scale) fits both signs, and
        # the first pattern in order ('+') wins the tie.
        zero = al.ROUND_TOL * scale
        want = ["".join("+" if v >= -z else "-" for v in row) for row, z in zip(ref, zero[:, 0])]
        np.testing.assert_array_equal(r.pattern, want)


def test_3rrr_preload_is_an_error():
    with pytest.raises(AllocationError, match="no internal force"):
        run("3rrr", "paper", method="power")
    with pytest.raises(AllocationError, match="no internal force"):
        run("3rrr", "paper", method="min-norm", preload_min=0.1)


# --------------------------------------------------------------------------- bad input, infeasible


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(tau_min=5.0, tau_max=2.0), "exceeds tau_max"),
        (dict(tau_min=-0.1), "must be >= 0"),
        (dict(tau_max=-1.0), "must be positive"),
        (dict(tau_max=[20.0, 20.0, 0.0, 20.0]), "must be positive"),
        (dict(method="fastest"), "unknown allocation method"),
        (dict(backend="gurobi"), "unknown backend"),
        (dict(method="power", preload_sign="up"), "preload sign"),
        (dict(method="power", preload_min=-0.2), "preload_min"),
        (dict(method="min-norm", weights=[1, 1, 1, 1]), "takes no weights"),
        (dict(method="weighted", weights=[1, 1, -1, 1]), "positive"),
        (dict(method="weighted", weights=[1, 1]), "4 numbers"),
        (dict(method="power-unbounded", tau_max=5.0), "no torque bounds"),
        (dict(method="power-unbounded", preload_min=0.2), "no preload"),
        (dict(method="power", tiebreak=0.0), "tiebreak"),
    ],
)
def test_bad_settings_raise_one_clear_error(kw, match):
    with pytest.raises(AllocationError, match=match) as exc:
        run("4rrr", "paper", **kw)
    assert "\n" not in str(exc.value)


def test_bad_arrays_raise():
    mech, traj, dyn = case("4rrr", "paper")
    b = dyn.b.copy()
    b[7, 1] = np.nan
    with pytest.raises(AllocationError, match="b is not finite at sample 7"):
        al.allocate(mech, dyn.J, b, dyn.theta_dot)
    with pytest.raises(AllocationError, match="theta_dot must be"):
        al.allocate(mech, dyn.J, dyn.b, dyn.theta_dot[:, :3])


def test_infeasible_samples_are_a_result():
    mech, traj, dyn = case("3rrr", "paper")
    limit = 12.0
    r = run("3rrr", "paper", method="min-norm", tau_max=limit)
    ref = np.linalg.solve(np.swapaxes(dyn.J, 1, 2), dyn.b[..., None])[..., 0]
    want_bad = np.abs(ref).max(axis=1) > limit
    assert want_bad.any() and not want_bad.all()
    np.testing.assert_array_equal(r.status == "infeasible", want_bad)
    assert all("tau_2" in b for b in r.binding[want_bad])
    assert np.all(np.isnan(r.cost[want_bad]))
    runs = al.infeasible_ranges(r)
    assert sum(c for _, _, c, _ in runs) == want_bad.sum()
    # Feasible rows of the pattern matrix: only the sign pattern of the unique tau.
    # (A torque that is zero to rounding fits both signs: 2^(zeros) patterns.)
    names = r.patterns
    for k in np.flatnonzero(~want_bad):
        zero = np.abs(ref[k]) <= al.ROUND_TOL * np.abs(ref[k]).max()
        sign = "".join("+" if v >= 0 else "-" for v in ref[k])
        assert r.feasible[k, names.index(sign)] and r.feasible[k].sum() == 2 ** zero.sum()


# --------------------------------------------------------------------------- hold mode


def _brute_hold(ok, cost, w):
    N, P = ok.shape
    best = None
    for path in itertools.product(range(P), repeat=N):
        if not all(ok[k, p] for k, p in enumerate(path)):
            continue
        key = (sum(a != b for a, b in zip(path[:-1], path[1:])),
               sum(w[k] * cost[k, p] for k, p in enumerate(path)))  # fmt: skip
        if best is None or key < best[0]:
            best = (key, path)
    return best


def test_hold_path_is_the_shortest_path():
    rng = np.random.default_rng(4)
    for _ in range(30):
        N, P = 6, 3
        ok = rng.random((N, P)) < 0.6
        ok[np.arange(N), rng.integers(0, P, N)] = True  # every sample has a feasible pattern
        cost = rng.random((N, P))
        w = rng.random(N) + 0.1
        path = al.hold_path(ok, cost, w)
        (sw, tot), _ = _brute_hold(ok, cost, w)
        assert all(ok[k, p] for k, p in enumerate(path))
        assert int(np.count_nonzero(path[1:] != path[:-1])) == sw
        total = sum(w[k] * cost[k, p] for k, p in enumerate(path))
        assert abs(total - tot) <= HOLD_COST_REL * tot


def test_hold_keeps_one_pattern_without_sign_change():
    kw = dict(method="power", tau_min=0.5, preload_sign="either")
    per = run("4rrr", "paper", **kw)
    assert per.switches, "the per-sample choice switches patterns on this case"
    held = run("4rrr", "paper", hold_pattern=True, **kw)
    assert held.hold_pattern and not held.switches
    assert np.all(held.ok) and len(set(held.pattern)) == 1
    np.testing.assert_array_equal(al.sign_changes(held.tau), 0)
    # Independent: the held (closed-form) pattern has the least trapezoid-weighted total cost,
    # by the MathematicalProgram's own per-pattern optima, among the patterns it finds
    # feasible at every sample.
    sm = al.solve_problem(problem_of("4rrr", "paper", **kw), "mp")
    always = sm.feasible.all(axis=0)
    cost = np.where(sm.feasible, sm.cost, 0.0)
    total = np.where(always, [trapezoid(cost[:, p], held.t) for p in range(cost.shape[1])], np.inf)
    assert held.pattern[0] == sm.names[int(np.argmin(total))]
    assert held.cost.sum() >= per.cost.sum() - HOLD_COST_REL * abs(per.cost.sum())


def test_hold_mp_matches_closed_form():
    kw = dict(method="power", tau_min=0.5, preload_sign="either", hold_pattern=True)
    rm, rc = run("4rrr", "paper", backend="mp", **kw), run("4rrr", "paper", **kw)
    np.testing.assert_array_equal(rm.pattern, rc.pattern)
    assert rm.switches == rc.switches


def test_hold_reports_switches_when_needed():
    # A 3-RRR has one feasible pattern per sample (the signs of its unique torques), so the
    # fewest switches are the torques' own sign changes, at the same times.
    per = run("3rrr", "circle", method="min-norm")
    held = run("3rrr", "circle", method="min-norm", hold_pattern=True)
    assert len(held.switches) == int(al.sign_changes(held.tau).sum()) > 0
    assert held.switches == per.switches
    t_sw = {t for t, _, _ in held.switches}
    for k in range(1, held.t.size):
        if held.pattern[k] != held.pattern[k - 1]:
            assert held.t[k] in t_sw


# --------------------------------------------------------------------------- methods


def test_preload_either_is_the_better_branch():
    kw = dict(method="power", tau_min=0.05)
    pos = run("4rrr", "preload", preload_sign="positive", **kw)
    neg = run("4rrr", "preload", preload_sign="negative", **kw)
    either = run("4rrr", "preload", preload_sign="either", **kw)
    best = np.fmin(pos.cost, neg.cost)
    np.testing.assert_allclose(either.cost, best, rtol=BRANCH_REL, atol=0)


def test_min_max_matches_linprog():
    mech, traj, dyn = case("4rrr", "circle")
    r = run("4rrr", "circle", method="min-max")
    n = 4
    for k in range(0, traj.t.size, 10):
        c = np.r_[np.zeros(n), 1.0]
        A_ub = np.block([[np.eye(n), -np.ones((n, 1))], [-np.eye(n), -np.ones((n, 1))]])
        A_eq = np.hstack([dyn.J[k].T, np.zeros((3, 1))])
        lim = mech.torque_limits
        bounds = [(-lim[i], lim[i]) for i in range(n)] + [(0, None)]
        lp = linprog(c, A_ub=A_ub, b_ub=np.zeros(2 * n), A_eq=A_eq, b_eq=dyn.b[k], bounds=bounds)
        assert lp.status == 0
        assert abs(np.abs(r.tau[k]).max() - lp.fun) <= LINPROG_TOL * max(1.0, lp.fun)
    mn = run("4rrr", "circle", method="min-norm")
    assert np.all(np.abs(r.tau).max(1) <= np.abs(mn.tau).max(1) + FEAS)


def test_power_tiebreak_at_rest_gives_min_norm():
    # At the rest-to-rest ends thetadot = 0, Theta^2 = 0: only the tie-break eps tau^T tau is
    # left, so the unbounded power optimum is the min-norm torque (Eq. 19) there. Under gravity
    # (the plane stood upright) the motors hold a static load at rest, so b != 0 there and the
    # comparison is not one of zeros.
    mech = replace(load_mechanism("4rrr"), gravity=(0.0, -9.81))
    traj = load_trajectory("preload").subsample(SUB["preload"])
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    r = al.allocate(
        mech, dyn.J, dyn.b, dyn.theta_dot, method="power-unbounded", backend="closed-form"
    )
    rest = np.abs(dyn.theta_dot).max(axis=1) == 0
    assert rest.sum() == 2  # both ends
    ref = pinv_torques(dyn.J, dyn.b)
    scale = np.abs(ref[rest]).max()
    assert scale > 1.0  # N m: the static load is carried
    np.testing.assert_allclose(r.tau[rest], ref[rest], rtol=0, atol=EXACT_REL * scale)
    # (The size of eps is the library's own rule, al.TIEBREAK_REL; only its consequence, the
    # min-norm torque at rest above, is checked.)
    assert r.tiebreak > 0


def test_unbounded_power_torques_are_continuous_in_t():
    # No jump between samples larger than JUMP_FACTOR times the largest torque change of Eq. 19.
    mech, traj, dyn = case("4rrr", "preload")
    r = run("4rrr", "preload", method="power-unbounded")
    ref = pinv_torques(dyn.J, dyn.b)
    jump = np.abs(np.diff(r.tau, axis=0)).max()
    assert jump <= JUMP_FACTOR * np.abs(np.diff(ref, axis=0)).max() + JUMP_SLACK


def test_power_tiebreak_lets_a_split_batch_give_the_one_call_answer():
    # The tie-break eps is relative to the whole batch: allocating the rest-to-rest move in two
    # halves, each given power_tiebreak of the whole (weighted), reproduces the one call to
    # rounding; each half on its own eps does not at the rest end, where eps decides.
    mech, traj, dyn = case("4rrr", "preload")
    w = (1.0, 2.0, 1.0, 2.0)
    kw = dict(method="power-unbounded", weights=w, backend="closed-form")
    whole = al.allocate(mech, dyn.J, dyn.b, dyn.theta_dot, t=traj.t, **kw)
    eps = al.power_tiebreak(dyn.theta_dot, w)
    assert eps == pytest.approx(whole.tiebreak, rel=EXACT_REL)
    half = dyn.J.shape[0] // 2
    parts = [slice(0, half), slice(half, None)]
    split = np.concatenate(
        [
            al.allocate(
                mech, dyn.J[s], dyn.b[s], dyn.theta_dot[s], t=traj.t[s], tiebreak=eps, **kw
            ).tau
            for s in parts
        ]
    )
    atol = EXACT_REL * np.abs(whole.tau).max()
    np.testing.assert_allclose(split, whole.tau, rtol=0, atol=atol)
    own = al.allocate(mech, dyn.J[parts[0]], dyn.b[parts[0]], dyn.theta_dot[parts[0]],
                      t=traj.t[parts[0]], **kw)  # fmt: skip
    assert np.abs(own.tau - whole.tau[parts[0]]).max() > atol
    assert al.power_tiebreak(np.zeros((3, mech.n))) == 1.0  # a batch at rest: plain min-norm


def test_summarize_against_direct_formulas():
    """The summary's trapezoid integrals against scipy's trapezoid on an allocation's output
    (a second implementation of the documented definitions), the preload floor it was run
    with, and the sample count."""
    mech, traj, dyn = case("4rrr", "circle")
    r = run("4rrr", "circle", method="power")
    s = al.summarize(r, dyn.theta_dot, traj.t)
    tau, t = r.tau, traj.t
    energy = trapezoid(np.abs(tau * dyn.theta_dot).sum(axis=1), t)
    assert s["energy_J"] == pytest.approx(energy, rel=SUMMARY_REL)
    assert s["peak_abs_tau"] == pytest.approx(np.abs(tau).max(0).tolist(), rel=SELECTION_REL)
    assert s["min_abs_tau"] == pytest.approx(np.abs(tau).min(0).tolist(), rel=SELECTION_REL)
    assert s["mu_min"] >= al.PAPER_PRELOAD_MIN - FEAS  # the default floor of 'power'
    assert s["n_infeasible"] == 0 and s["n_samples"] == t.size
    rms = np.sqrt(trapezoid(tau**2, t, axis=0) / (t[-1] - t[0]))
    assert s["rms_tau"] == pytest.approx(rms.tolist(), rel=SUMMARY_REL)
    # sign changes counted by hand: + 0 - - + has two (a zero is not a change of its own).
    assert al.sign_changes(np.array([[1.0], [0.0], [-1.0], [-2.0], [3.0]])).tolist() == [2]


def test_summarize_on_constructed_torques_with_known_integrals():
    """Torques linear in t that keep their sign, at constant motor rates, on an uneven grid:
    the trapezoid rule is exact on a linear integrand, so energy_J is the closed form
    sum_i |thetadot_i| |a_i T + c_i T^2 / 2| and the peaks, minima and the last motor's
    (constant-torque) RMS are the end values; none of the library's formulas enter."""
    r0 = run("4rrr", "circle", method="power")
    t = np.cumsum(np.r_[0.0, np.linspace(0.01, 0.05, 40)])  # uneven steps
    T = t[-1]
    a = np.array([1.0, -2.0, 0.5, 3.0])  # N m at t = 0
    c = np.array([0.5, 1.0, -0.2, 0.0])  # N m / s: no sign change on [0, T] (T < 2.5 s)
    assert np.all(np.sign(a) == np.sign(a + c * T))
    tau = a + c * t[:, None]
    rate = np.array([2.0, -1.0, 0.0, 4.0])  # rad/s
    n = t.size
    fake = dataclasses.replace(
        r0,
        t=t,
        tau=tau,
        mu=np.full(n, 0.3),
        pattern=np.full(n, "+-++"),
        cost=np.ones(n),
        status=np.full(n, "ok"),
        feasible=np.ones((n, 16), bool),
        binding=np.full(n, ""),
        B=np.ones((n, 4)) / 2,
        switches=[],
        certificate=None,
    )
    s = al.summarize(fake, np.tile(rate, (n, 1)), t)
    per_motor = np.abs(rate) * np.abs(a * T + c * T**2 / 2)
    np.testing.assert_allclose(s["energy_per_motor_J"], per_motor, rtol=SUMMARY_REL, atol=0)
    assert s["energy_J"] == pytest.approx(per_motor.sum(), rel=SUMMARY_REL)
    ends = np.abs(np.stack((a, a + c * T)))
    assert s["peak_abs_tau"] == ends.max(0).tolist()
    assert s["min_abs_tau"] == ends.min(0).tolist()
    assert s["rms_tau"][3] == pytest.approx(abs(a[3]), rel=SUMMARY_REL)
    assert s["sign_changes"] == [0, 0, 0, 0]
    assert (s["mu_min"], s["mu_max"], s["n_samples"]) == (0.3, 0.3, n)


# --------------------------------------------------------------------------- CLI


def test_cli_allocate_writes_the_contract_csv(tmp_path, capsys):
    out = tmp_path / "alloc.csv"
    rc = main(["allocate", "-m", "4rrr", "-t", "circle", "--method", "power", "--backend",
               "closed-form", "--out", str(out)])  # fmt: skip
    assert rc == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "t,tau_1,tau_2,tau_3,tau_4,mu,pattern,cost,status"
    assert len(lines) == 1 + load_trajectory("circle").n_samples
    row = lines[1].split(",")
    assert row[-1] == "ok" and set(row[6]) <= {"+", "-"} and len(row[6]) == 4
    text = capsys.readouterr().out
    assert "peak |tau|" in text and "energy" in text and "sign changes" in text
    assert f"all {load_trajectory('circle').n_samples} samples feasible" in text


def test_cli_allocate_infeasible_exits_1(tmp_path, capsys):
    out = tmp_path / "alloc.csv"
    rc = main(["allocate", "-m", "3rrr", "-t", "paper", "--tau-max", "12", "--backend",
               "closed-form", "-o", str(out)])  # fmt: skip
    assert rc == 1
    text = capsys.readouterr().out
    assert "INFEASIBLE:" in text and "t = " in text
    assert "infeasible" in out.read_text()


@pytest.mark.parametrize(
    "args,match",
    [
        (["--tau-min", "3", "--tau-max", "2"], "exceeds tau_max"),
        (["--tau-max", "-5"], "must be positive"),
        (["-m", "3rrr", "--method", "power"], "no internal force"),
        (["--preload-sign", "negative"], "needs a preload"),
        (["--method", "weighted", "--weights", "1,2"], "expected 4 numbers"),
    ],
)
def test_cli_allocate_bad_input_one_line_exit_2(tmp_path, capsys, args, match):
    out = tmp_path / "alloc.csv"
    rc = main(["allocate", "--backend", "closed-form", "-o", str(out)] + args)
    assert rc == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1
    assert not out.exists()


#: At rest mu* = 0, so with preload sign 'either' both branches tie exactly; the tie must be
#: broken toward the neighbouring sample's branch, so mu keeps its sign across the first step.
def test_either_keeps_the_branch_across_a_rest_tie():
    from rrr_drake.description.mechanism import load_mechanism
    from rrr_drake.description.trajectory import load_trajectory
    from rrr_drake.dynamics.screw import inverse_dynamics

    mech, traj = load_mechanism("4rrr"), load_trajectory("paper")
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    for backend in ("closed-form", "mp"):
        res = al.allocate(
            mech,
            dyn.J[:5],
            dyn.b[:5],
            dyn.theta_dot[:5],
            method="power",
            preload_sign="either",
            backend=backend,
            t=traj.t[:5],
        )
        assert np.all(np.sign(res.mu) == np.sign(res.mu[1])), backend
