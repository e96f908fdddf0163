"""``rrr-drake allocate``: distribute the motor torques of an n-RRR along a trajectory."""

from __future__ import annotations

import argparse
import json

import numpy as np

from rrr_drake import allocation
from rrr_drake.allocation.motor import apply_motor_torque_limits, motor_torques_of
from rrr_drake.commands import _common
from rrr_drake.drive import has_drives
from rrr_drake.io import atomic_write_text, csv_text, numbered
from rrr_drake.kinematics import check_conditioning
from rrr_drake.text import counted

HELP = (
    "torque allocation: min-norm (Eq. 19), weighted, min-max, power-optimal with preload over "
    "all sign patterns (Eq. 21-33)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    _common.add_mechanism(p)
    _common.add_trajectory(p)
    p.add_argument(
        "--method",
        choices=allocation.METHODS,
        default="min-norm",
        help="objective (default min-norm; power is the paper's Sec. 3.2 allocation)",
    )
    _common.add_allocation_bounds(p)
    p.add_argument(
        "--backend",
        choices=allocation.BACKENDS,
        default="mp",
        help="mp: Drake MathematicalProgram + Clarabel (default); closed-form: exact, batched",
    )
    _common.add_max_cond(p)
    p.add_argument("--out", "-o", metavar="FILE.csv", help="write one row per sample")
    p.add_argument(
        "--json",
        metavar="FILE",
        help="write the summary (and, for mp, the closed-form certificate) as one JSON object",
    )


#: From this many samples on, the mp backend's run prints how much faster the closed form is.
#: The MathematicalProgram costs about 0.6-1.1 ms per sample on a 2-vCPU machine (16 Clarabel
#: solves; see ``rrr-drake bench``), so 10,000 samples take 6-11 s, a wait worth avoiding; the
#: presets (401-601 samples, under a second) stay quiet.
LARGE_N = 10_000


def allocate_columns(n: int, *, drives: bool = False) -> list[str]:
    """The ``allocate`` CSV header (a contract): t, tau_1..tau_n, mu, pattern, cost, status
    (for n > 4 mu_1..mu_{n-3}, the preload's coordinates in the null basis, in place of mu);
    with drives followed by tau_motor_1..n (the motor-shaft torques)."""
    mu = ["mu"] if n <= 4 else numbered("mu", n - 3)
    cols = ["t"] + numbered("tau", n) + mu + ["pattern", "cost", "status"]
    return cols + (numbered("tau_motor", n) if drives else [])


def _fmt(values, fmt="{:10.4g}") -> str:
    return "".join(fmt.format(v) for v in values)


def print_summary(result: allocation.AllocationResult, s: dict) -> None:
    """The summary table of :func:`rrr_drake.allocation.summarize`."""
    n = result.n
    print(f"  {'motor':<22}" + "".join(f"{i:>10d}" for i in range(1, n + 1)))
    if s["peak_abs_tau"] is None:
        print("  no feasible sample")
        return
    rows = [
        ("peak |tau| (N m)", s["peak_abs_tau"]),
        ("  at t (s)", s["t_peak"]),
        ("RMS tau (N m)", s["rms_tau"]),
        ("energy (J)", s["energy_per_motor_J"]),
        ("min |tau| (N m)", s["min_abs_tau"]),
        ("limit margin (N m)", s["limit_margin"]),
    ]
    for label, v in rows:
        print(f"  {label:<22}" + _fmt(v))
    print(f"  {'sign changes':<22}" + "".join(f"{v:>10d}" for v in s["sign_changes"]))
    print(
        f"  energy {s['energy_J']:.6g} J (integral of sum_i |tau_i thetadot_i| dt, "
        "no credit for regeneration)"
    )
    if n == 4:
        print(f"  preload mu = B^T tau in [{s['mu_min']:.6g}, {s['mu_max']:.6g}] N m")
    elif n > 4:
        ref = result.reference
        others = [c + 1 for c in range(n) if c not in ref]
        against = ", ".join(str(c + 1) for c in ref)
        which = ", ".join(f"mu_{j + 1}: chain {c}" for j, c in enumerate(others))
        print(
            f"  preload mu_1..mu_{n - 3} (tau = tau0 + N mu; {which}, against chains {against}) "
            f"in [{s['mu_min']:.6g}, {s['mu_max']:.6g}] N m"
        )
    pats = ", ".join(f"{k} x{v}" for k, v in sorted(s["patterns"].items(), key=lambda kv: -kv[1]))
    print(f"  sign patterns used: {pats}")
    if result.switches:
        first = "; ".join(f"t = {t:.6g} s {a} -> {b}" for t, a, b in result.switches[:5])
        more = f" (+{len(result.switches) - 5} more)" if len(result.switches) > 5 else ""
        print(f"  pattern switches: {len(result.switches)}: {first}{more}")
    else:
        print("  pattern switches: none")
    binds = [b for b in result.binding[result.ok] if b]
    if binds:
        vals, counts = np.unique(binds, return_counts=True)
        top = ", ".join(f"{v} x{c}" for v, c in sorted(zip(vals, counts), key=lambda x: -x[1])[:4])
        print(f"  binding constraints: {top}")


def print_certificate(cert: allocation.Certificate, solver: str, max_listed: int = 10) -> None:
    """The closed form's certificate of the MathematicalProgram's answer, raw figures."""
    where = ""
    if cert.worst_tau_gap is not None:
        pat, k, t = cert.worst_tau_gap
        where = f", at {pat} sample {k}, t = {t:.6g} s"
    verdict = "agree" if cert.agrees else "DISAGREE"
    unit = "torque scale" if cert.reference == "closed form" else "torque scale or |tau|"
    print(
        f"  certificate, {solver} vs the {cert.reference}: {verdict} (tolerance "
        f"{cert.agree_rel:g} of the {unit})"
    )
    print(
        f"    feasibility disagreements: {cert.n_disagreements} of {cert.n_subproblems} "
        f"(pattern x sample)"
    )
    print(
        f"    torque gap max {cert.max_tau_gap:.3g} N m ({cert.max_tau_gap_rel:.2g} of the "
        f"{unit}{where}); cost gap max {cert.max_cost_gap:.3g} {cert.cost_unit} "
        f"({cert.max_cost_gap_rel:.2g} relative)"
    )
    print(
        f"    returned torques vs the {cert.reference}'s allocation: max "
        f"{cert.max_chosen_tau_gap:.3g}"
        f" N m, cost excess {cert.max_chosen_cost_excess:.3g} {cert.cost_unit}, pattern differs "
        f"at {cert.n_pattern_differs} samples; |J^T tau - b| <= {cert.max_residual:.2g}, bound "
        f"violation <= {cert.max_violation:.2g} N m"
    )
    for d in cert.disagreements[:max_listed]:
        branch = f" branch {d.branch}" if d.branch else ""
        print(
            f"    disagreement: pattern {d.pattern}{branch} sample {d.sample} (t = {d.t:.6g} s): "
            f"solver {d.mp}, {cert.reference} {d.closed_form}"
        )
    if cert.n_disagreements > max_listed:
        print(f"    ... {cert.n_disagreements - max_listed} more (all listed in --json)")


def speed_hint(cert: allocation.Certificate, n: int) -> str:
    """One line: the closed form's time on this very problem against the solver's."""
    us_mp = 1e6 * cert.mp_seconds / n
    us_cf = 1e6 * cert.closed_form_seconds / n
    ratio = cert.mp_seconds / max(cert.closed_form_seconds, 1e-9)
    same = (
        "gives the same answer"
        if cert.agrees
        else f"gives torques within {cert.max_chosen_tau_gap:.2g} N m"
    )
    speed = f"about {ratio:.0f}x faster" if ratio >= 1 else f"about {1 / ratio:.1f}x slower"
    return (
        f"  note: --backend closed-form {same} {speed} (measured in this run: "
        f"{us_cf:.3g} us/sample vs {us_mp:.3g} us/sample for the MathematicalProgram)"
    )


def run(args: argparse.Namespace) -> int:
    mech = _common.mechanism(args)
    traj = _common.trajectory(args)
    _common.check_preload_sign(args, args.method, "--method")
    from rrr_drake.screw import inverse_dynamics

    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    check_conditioning(dyn.cond, t=traj.t, limit=args.max_cond)
    result = allocation.allocate(
        mech,
        dyn.J,
        dyn.b,
        dyn.theta_dot,
        method=args.method,
        tau_min=args.tau_min,
        tau_max=args.tau_max,
        preload_min=args.preload_min,
        preload_sign=args.preload_sign or "positive",
        weights=_common.weights(args.weights, mech.n),
        hold_pattern=args.hold_pattern,
        backend=args.backend,
        t=traj.t,
    )
    drives = has_drives(mech)
    result = apply_motor_torque_limits(result, mech, dyn.theta_dot, dyn.theta_ddot)
    if args.out:
        cols = [result.t, result.tau, result.mu, result.pattern, result.cost, result.status]
        if drives:
            cols.append(motor_torques_of(result, mech, dyn.theta_dot, dyn.theta_ddot))
        atomic_write_text(args.out, csv_text(allocate_columns(mech.n, drives=drives), cols))
    s = allocation.summarize(result, dyn.theta_dot, traj.t)
    mode = "hold one pattern" if result.hold_pattern else "best pattern per sample"
    print(
        f"mechanism {mech.name} ({mech.n} chains), trajectory {traj.name} "
        f"({counted(traj.n_samples, 'sample')}, {traj.t[-1] - traj.t[0]:.4g} s), "
        f"method {result.method}, "
        f"{mode}, solver {result.solver}"
    )
    pre = "none"
    if result.preload:
        mu_min, sign = result.preload
        pre = {"positive": "mu >= {}", "negative": "mu <= -{}", "either": "|mu| >= {}"}[sign]
        pre = pre.format(f"{mu_min:g}") + " N m"
        if result.n > 4:
            every = {"positive": "every", "negative": "every", "either": "all of one sign,"}
            pre = f"{every[sign]} mu_j, j = 1..{result.n - 3}: " + pre.replace("mu", "mu_j")
    print(
        f"  bounds: tau_min {_fmt(result.tau_min, '{:g} ').strip()} N m, "
        f"tau_max {_fmt(result.tau_max, '{:g} ').strip()} N m; preload {pre}"
    )
    print_summary(result, s)
    if result.solver_failures:
        print(f"  solver failures (counted infeasible): {result.solver_failures}")
    if result.certificate is not None:
        print_certificate(result.certificate, result.solver)
        if traj.n_samples >= LARGE_N:
            print(speed_hint(result.certificate, traj.n_samples))
    if args.out:
        _common.wrote(args.out, counted(traj.n_samples, "row"))
    if args.json:
        doc = {
            "mechanism": mech.name,
            "trajectory": traj.name,
            "backend": args.backend,
            "summary": s,
        }
        atomic_write_text(args.json, json.dumps(doc, indent=2) + "\n")
        _common.wrote(args.json, "the summary as JSON")
    if result.n_infeasible:
        runs = allocation.infeasible_ranges(result)
        print(
            f"  INFEASIBLE: {result.n_infeasible} of {counted(traj.n_samples, 'sample')}, in "
            f"{counted(len(runs), 'run')}:"
        )
        for t0, t1, count, why in runs[:10]:
            span = f"t = {t0:.6g} s" if count == 1 else f"t = {t0:.6g} .. {t1:.6g} s"
            print(f"    {span} ({counted(count, 'sample')}): {why}")
        if len(runs) > 10:
            print(f"    ... {len(runs) - 10} more runs")
        return 1
    print(f"  all {counted(traj.n_samples, 'sample')} feasible")
    return 0
