"""The closed-form certificate of the MathematicalProgram, its CLI lines and JSON, the progress bar.

The certificate's numbers are checked on constructed inputs whose answer is known by
construction (a torque moved by a known amount, a verdict flipped), not against a second copy
of its own formulas; on the presets it must agree with the independent backend comparison of
test_allocation.py.
"""

from __future__ import annotations

import dataclasses
import json
from functools import cache

import numpy as np
import pytest

from rrr_drake import allocation as al
from rrr_drake.cli import main
from rrr_drake.commands import allocate as allocate_cmd
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import load_trajectory
from rrr_drake.dynamics.screw import inverse_dynamics

#: A torque moved by DELTA N m must come out of the certificate as DELTA: adding 1e-3 to a float
#: of size <= 20 N m and subtracting it back loses at most one ulp of 20 (3.6e-15 N m), i.e.
#: ~4e-12 of DELTA; 1e-9 relative keeps a wide margin and still fails on any other gap.
DELTA = 1.0e-3
DELTA_REL = 1.0e-9

SUB = 8  # subsampling keeps the MathematicalProgram runs short


@cache
def case(traj_name: str = "paper"):
    mech = load_mechanism("4rrr")
    traj = load_trajectory(traj_name).subsample(SUB)
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    return mech, traj, dyn


def problem(**kw) -> al.AllocationProblem:
    mech, traj, dyn = case()
    return al.prepare_problem(mech, dyn.J, dyn.b, dyn.theta_dot, t=traj.t, **kw)


def chosen(sol: al.PatternSolutions):
    """(tau, pattern, ok) of the first feasible pattern per sample (any choice will do here)."""
    p = np.argmax(sol.feasible, axis=1)
    ok = sol.feasible.any(axis=1)
    return np.where(ok[:, None], sol.tau[np.arange(p.size), p], np.nan), p, ok


def test_certificate_of_identical_answers_is_zero():
    """Exact identity: the closed form certified against itself has every gap exactly 0."""
    pr = problem(method="power")
    cf = al.solve_problem(pr, "closed-form")
    cert = al.certify(pr, cf, cf, chosen(cf), chosen(cf), residual=0, violation=0, cf_seconds=0)
    assert cert.agrees and cert.n_disagreements == 0 and cert.disagreements == ()
    assert cert.max_tau_gap == 0 and cert.max_cost_gap == 0 and cert.max_chosen_tau_gap == 0
    assert cert.n_subproblems == pr.N * 16 and cert.cost_unit == "W^2"


def test_certificate_reports_a_moved_torque_and_lists_a_flipped_verdict():
    pr = problem(method="power", tau_min=0.5, tau_max=12.3)
    cf = al.solve_problem(pr, "closed-form")
    feas = np.argwhere(cf.feasible_branches)
    infeas = np.argwhere(~cf.feasible_branches)
    assert len(feas) > 1 and len(infeas) > 0
    k0, p0, b0 = feas[len(feas) // 2]
    k1, p1, b1 = feas[len(feas) // 3]
    k2, p2, b2 = infeas[0]
    tau = cf.tau_branches.copy()
    tau[k0, p0, b0, 1] += DELTA
    ok = cf.feasible_branches.copy()
    ok[k1, p1, b1] = False  # the "solver" calls a feasible sub-problem infeasible ...
    ok[k2, p2, b2] = True  # ... and an infeasible one feasible
    tau[k2, p2, b2] = 0.0
    failed = np.zeros_like(ok)
    failed[k1, p1, b1] = True
    fake = dataclasses.replace(
        cf, tau_branches=tau, feasible_branches=ok, failed_branches=failed, solver="fake"
    )
    cert = al.certify(pr, fake, cf, chosen(cf), chosen(cf), residual=0, violation=0, cf_seconds=0)
    assert cert.max_tau_gap == pytest.approx(DELTA, rel=DELTA_REL)
    assert cert.max_tau_gap_rel == pytest.approx(DELTA / pr.scale[k0], rel=DELTA_REL)
    assert cert.worst_tau_gap == (pr.names[p0], int(k0), float(pr.t[k0]))
    assert not cert.agrees and cert.n_disagreements == 2
    got = {(d.pattern, d.sample, d.t, d.mp, d.closed_form) for d in cert.disagreements}
    assert got == {
        (pr.names[p1], int(k1), float(pr.t[k1]), "failed", "feasible"),
        (pr.names[p2], int(k2), float(pr.t[k2]), "feasible", "infeasible"),
    }
    d = cert.as_dict(max_listed=1)
    assert d["n_disagreements"] == 2 and len(d["disagreements"]) == 1
    json.dumps(d)  # plain values only


@pytest.mark.parametrize("hold", [False, True])
@pytest.mark.parametrize("traj_name", ["paper", "preload"])
def test_allocate_mp_carries_its_certificate(traj_name, hold):
    mech, traj, dyn = case(traj_name)
    r = al.allocate(mech, dyn.J, dyn.b, dyn.theta_dot, method="power", hold_pattern=hold, t=traj.t)
    cert = r.certificate
    assert cert is not None and cert.n_subproblems == traj.t.size * 16
    assert cert.agrees and cert.disagreements == ()
    assert cert.n_pattern_differs == 0 and cert.n_status_differs == 0
    assert cert.max_chosen_tau_gap <= cert.max_tau_gap + cert.agree_rel * r.tau_max.max()
    s = al.summarize(r, dyn.theta_dot, traj.t)
    assert s["certificate"]["n_disagreements"] == 0
    assert s["certificate"]["max_tau_gap_N_m"] == cert.max_tau_gap


class _Recorder:
    """Stands in for rrr_drake.progress.Progress and records how it is used."""

    made: list = []

    def __init__(self, total, label="", **kw):
        self.total, self.label, self.done = total, label, 0
        _Recorder.made.append(self)

    def update(self, k=1):
        self.done += k

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def test_allocate_shows_one_progress_bar_per_call(monkeypatch):
    from rrr_drake.allocation import solve

    monkeypatch.setattr(solve, "Progress", _Recorder)
    _Recorder.made = []
    mech, traj, dyn = case()
    al.allocate(mech, dyn.J, dyn.b, dyn.theta_dot, method="power", t=traj.t)
    assert len(_Recorder.made) == 1
    bar = _Recorder.made[0]
    assert bar.total == traj.t.size and bar.done == traj.t.size
    assert bar.label.startswith("allocate power (Clarabel")
    al.allocate(mech, dyn.J, dyn.b, dyn.theta_dot, method="power", backend="closed-form")
    assert len(_Recorder.made) == 1  # the closed form is instant: no bar


def test_cli_allocate_prints_the_certificate_and_writes_json(tmp_path, capsys):
    out = tmp_path / "alloc.json"
    rc = main(["allocate", "-m", "4rrr", "-t", "paper", "--method", "power", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    n = load_trajectory("paper").n_samples
    assert "certificate, Clarabel vs the closed form: agree" in text
    assert f"feasibility disagreements: 0 of {16 * n} (pattern x sample)" in text
    assert "torque gap max" in text and "cost gap max" in text
    assert n < allocate_cmd.LARGE_N  # so no hint to use the closed form
    assert "closed-form gives the same answer" not in text
    doc = json.loads(out.read_text())
    assert doc["backend"] == "mp" and doc["summary"]["n_samples"] == n
    cert = doc["summary"]["certificate"]
    for key in ("max_tau_gap_N_m", "max_cost_gap", "n_disagreements", "disagreements", "agrees"):
        assert key in cert
    assert cert["n_disagreements"] == 0 and cert["disagreements"] == []


def test_cli_allocate_names_the_faster_backend_when_n_is_large(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(allocate_cmd, "LARGE_N", 400)
    assert main(["allocate", "-m", "4rrr", "-t", "paper", "--method", "power"]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if "--backend closed-form" in x]
    assert len(lines) == 1
    assert "gives the same answer about" in lines[0] and "us/sample" in lines[0]


#: A torque limit this far (relative) below the min-max peak cuts the peak sample's pattern
#: segment by ~1e-10 of the torque scale: the closed form (exact to ROUND_TOL = 1e-12) rules
#: the pattern out, Clarabel (tol_feas 1e-10) may not. Either way the certificate must list
#: exactly the sub-problems on which the two allocations' verdicts differ.
BOUNDARY_REL = 1.0e-10


def test_certificate_lists_the_verdicts_that_differ_at_a_feasibility_boundary():
    mech = load_mechanism("4rrr")
    traj = load_trajectory("paper")
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    args = (mech, dyn.J, dyn.b, dyn.theta_dot)
    peak = np.abs(al.allocate(*args, method="min-max", backend="closed-form").tau).max()
    kw = dict(method="min-max", tau_max=peak * (1 - BOUNDARY_REL), t=traj.t)
    rm = al.allocate(*args, backend="mp", **kw)
    rc = al.allocate(*args, backend="closed-form", **kw)
    assert rc.n_infeasible >= 1  # the exact answer: the peak sample is just out of reach
    differ = {(rm.patterns[p], int(k)) for k, p in zip(*np.nonzero(rm.feasible != rc.feasible))}
    cert = rm.certificate
    assert {(d.pattern, d.sample) for d in cert.disagreements} == differ
    assert cert.n_disagreements == len(differ)
    assert cert.n_status_differs == int(np.count_nonzero(rm.ok != rc.ok))
    for d in cert.disagreements:
        p = al.pattern_index(d.pattern)
        assert d.t == traj.t[d.sample]
        assert (d.mp == "feasible") == rm.feasible[d.sample, p]
        assert (d.closed_form == "feasible") == rc.feasible[d.sample, p]
    if differ:
        assert not cert.agrees
