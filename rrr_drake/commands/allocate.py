"""``rrr-drake allocate``: distribute the motor torques of an n-RRR along a trajectory."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
from types import SimpleNamespace

import numpy as np

from rrr_drake import allocation
from rrr_drake.allocation.motor import apply_motor_torque_limits, motor_torques_of
from rrr_drake.allocation.problem import ACTIVE_TOL
from rrr_drake.commands import _common
from rrr_drake.dynamics.drives import has_drives
from rrr_drake.dynamics.kinematics import check_conditioning
from rrr_drake.io import atomic_write_text, csv_header, csv_rows, numbered, streamed_write
from rrr_drake.progress import Progress
from rrr_drake.text import counted

#: The library's parameters that options of this command set: its errors name the option.
OPTION_OF_PARAMETER = {"preload_min": "--preload-min"}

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


#: From this many samples on, the mp backend's run says first how long it will take and how
#: much faster the closed form is.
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
    if result.hold_pattern:
        for line in zero_torque_notes(result):
            print(f"  note: {line}")


def zero_torque_notes(result: allocation.AllocationResult) -> list[str]:
    """One line per motor whose held torque touches zero: a zero torque holds no sign for the
    gear's backlash, whatever the sign pattern says (only a dead band tau_min > 0 keeps it off).

    A torque touches zero when |tau_i| <= ACTIVE_TOL, the tolerance that names a bound active.
    """
    tau = np.asarray(result.tau)[result.ok]
    lines = []
    for i in range(result.n):
        k = int(np.count_nonzero(np.abs(tau[:, i]) <= ACTIVE_TOL))
        if k:
            lines.append(
                f"motor {i + 1} touches zero torque at {counted(k, 'sample')}: give --tau-min > 0 "
                "to keep it off the gear's dead band"
            )
    return lines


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


#: Samples per block of a streamed run: the sub-problems of a block (2^n patterns x branches
#: x n torques per sample) stay within tens of MB for the 4-RRR, and a block is long enough
#: that its fixed costs (one batched closed form, one progress label) do not show.
BLOCK_SAMPLES = 20_000
#: A long MathematicalProgram run first solves the first 64 and 256 samples with both backends
#: (after one sample that loads the solver): the difference of the two times is the cost of
#: 192 samples without a call's fixed cost. It says, before the run, how long the run will
#: take and how much faster the closed form is (a probe of about a second).
HINT_SAMPLES = (64, 256)


def speed_hint(small: allocation.Certificate, large: allocation.Certificate, n_total: int) -> str:
    """One line before a long MathematicalProgram run: both backends' time per sample,
    measured as the difference between two probes of the first samples (HINT_SAMPLES), so a
    call's fixed cost does not count, and the time the solver will take for all ``n_total``."""
    extra = HINT_SAMPLES[1] - HINT_SAMPLES[0]
    s_mp = max(large.mp_seconds - small.mp_seconds, 0.0) / extra
    s_cf = max(large.closed_form_seconds - small.closed_form_seconds, 1e-12) / extra
    same = (
        "gives the same answer"
        if large.agrees
        else f"gives torques within {large.max_chosen_tau_gap:.2g} N m"
    )
    ratio = s_mp / s_cf
    speed = f"about {ratio:.0f}x faster" if ratio >= 1 else f"about {1 / ratio:.1f}x slower"
    return (
        f"  note: the MathematicalProgram takes about {format_seconds(s_mp * n_total)} for "
        f"{counted(n_total, 'sample')}; --backend closed-form {same} {speed} "
        f"(measured on the first {HINT_SAMPLES[1]}: {per_sample(s_cf)} vs "
        f"{per_sample(s_mp)})"
    )


def per_sample(s: float) -> str:
    """Seconds per sample in the unit that reads best: ``122 us/sample``, ``1.4 ms/sample``."""
    return f"{s * 1e6:.3g} us/sample" if s < 1e-3 else f"{s * 1e3:.3g} ms/sample"


def format_seconds(s: float) -> str:
    """A duration for a person: seconds under two minutes, else minutes."""
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min"


def _merge_certificates(certs: list, offsets: list[int]) -> allocation.Certificate | None:
    """One certificate of the blocks' (their sample indices moved to the whole run's)."""
    if not certs or certs[0] is None:
        return None
    worst = max(range(len(certs)), key=lambda j: certs[j].max_tau_gap_rel)
    out = {}
    for f in dataclasses.fields(certs[0]):
        vals = [getattr(c, f.name) for c in certs]
        if f.name.startswith("n_") or f.name.endswith("_seconds"):
            out[f.name] = sum(vals)
        elif f.name == "disagreements":
            out[f.name] = tuple(
                dataclasses.replace(d, sample=d.sample + off)
                for c, off in zip(certs, offsets)
                for d in c.disagreements
            )
        elif f.name == "max_tau_gap_rel":
            out[f.name] = vals[worst]
        elif f.name == "worst_tau_gap":
            w = vals[worst]
            out[f.name] = None if w is None else (w[0], w[1] + offsets[worst], *w[2:])
        elif f.name.startswith("max_"):
            out[f.name] = max(vals)
        elif f.name in ("agree_rel", "cost_unit", "reference"):
            out[f.name] = vals[0]
        else:  # a new figure: say how it combines over blocks before it is reported
            raise AssertionError(f"Certificate.{f.name}: no rule to merge it over blocks")
    return allocation.Certificate(**out)


class _Blocks:
    """The allocation of a run done in blocks, put together as one result.

    Each block keeps only its per-sample arrays (views into the solve's work arrays copied
    out), and the text columns as one object per distinct text; the merge concatenates one
    field at a time, freeing the blocks' copies as it goes.
    """

    def __init__(self) -> None:
        self.first: allocation.AllocationResult | None = None
        self.columns: list[dict[str, np.ndarray]] = []
        self.rest: list[
            tuple
        ] = []  # (switches, solver_failures, certificate, offset, t, ok, pattern)
        self.n_samples = 0
        self._texts: dict[str, str] = {}

    def _compact(self, a: np.ndarray) -> np.ndarray:
        if a.dtype.kind == "U":  # few distinct texts (pattern, status, binding)
            return np.array([self._texts.setdefault(v, v) for v in a.tolist()], dtype=object)
        return np.array(a)

    def add(self, result: allocation.AllocationResult, theta_dot: np.ndarray) -> None:
        N = result.t.shape[0]
        cols = {}
        for f in dataclasses.fields(result):
            v = getattr(result, f.name)
            if f.name == "B":  # the null directions: in the CSV's mu, not needed for the summary
                continue
            if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == N:
                cols[f.name] = self._compact(v)
        cols["theta_dot"] = np.array(theta_dot)
        self.columns.append(cols)
        ok = np.flatnonzero(result.ok)
        ends = (
            (result.pattern[ok[0]], result.pattern[ok[-1]], float(result.t[ok[0]]))
            if ok.size
            else None
        )
        self.rest.append(
            (result.switches, result.solver_failures, result.certificate, self.n_samples, ends)
        )
        if self.first is None:
            self.first = result
        self.n_samples += N

    def result(self) -> tuple[allocation.AllocationResult, np.ndarray]:
        """The whole run's result and theta_dot (N, n)."""
        joined = {}
        for key in list(self.columns[0]):
            joined[key] = np.concatenate([c.pop(key) for c in self.columns])
        theta_dot = joined.pop("theta_dot")
        switches, last = [], None
        for block_switches, _, _, _, ends in self.rest:
            if ends is not None and last is not None and ends[0] != last:
                switches.append((ends[2], str(last), str(ends[0])))
            switches += block_switches
            last = ends[1] if ends is not None else last
        merged = dataclasses.replace(
            self.first,
            **joined,
            B=None,  # not kept over the blocks (see add)
            switches=switches,
            solver_failures=sum(r[1] for r in self.rest),
            certificate=_merge_certificates([r[2] for r in self.rest], [r[3] for r in self.rest]),
        )
        return merged, theta_dot


def _block_starts(n_samples: int, *, hold: bool) -> list[int]:
    """First sample of each block; one block when a pattern is held (its path runs over the
    whole move)."""
    return [0] if hold else list(range(0, n_samples, BLOCK_SAMPLES))


def _dynamics(mech, traj, start, stop, max_cond):
    from rrr_drake.dynamics.screw import inverse_dynamics

    part = traj.window(start, stop)
    dyn = inverse_dynamics(mech, part.x, part.xi, part.xi_dot, part.wrench, t=traj.t, offset=start)
    check_conditioning(dyn.cond, t=traj.t, limit=max_cond, offset=start)
    return part, dyn


def _tiebreak(mech, traj, args, weights, starts) -> float | None:
    """The power tie-break of the whole run (it is relative to the batch), by a first pass."""
    if args.method not in ("power", "power-unbounded") or len(starts) == 1:
        return None
    from rrr_drake.dynamics.screw import inverse_dynamics

    peak = 0.0
    for start, stop in zip(starts, starts[1:] + [traj.n_samples]):
        part = traj.window(start, stop)
        dyn = inverse_dynamics(
            mech, part.x, part.xi, part.xi_dot, t=traj.t, offset=start, with_cond=False
        )
        peak = max(peak, float(np.max(dyn.theta_dot**2 * (1.0 if weights is None else weights))))
    # power_tiebreak of one sample whose w thetadot^2 is the whole run's peak: the same eps
    return allocation.power_tiebreak(np.full((1, 1), np.sqrt(peak)))


def _reference(mech, traj, starts) -> tuple[int, int, int] | None:
    """The reference chains of the whole run (n > 4), by a first pass over its blocks, so that
    every block's mu_j are measured against the same three chains."""
    if mech.n <= 4 or len(starts) == 1:
        return None
    from rrr_drake.dynamics.kinematics import screw_jacobian

    return allocation.reference_chains_over(
        screw_jacobian(mech, traj.window(start, stop).x).J
        for start, stop in zip(starts, starts[1:] + [traj.n_samples])
    )


def run(args: argparse.Namespace) -> int:
    mech = _common.mechanism(args)
    traj = _common.trajectory(args)
    _common.check_preload_sign(args, args.method, "--method")
    weights = _common.weights(args.weights, mech.n)
    N = traj.n_samples
    starts = _block_starts(N, hold=args.hold_pattern)
    tiebreak = _tiebreak(mech, traj, args, weights, starts)
    settings = dict(
        method=args.method,
        tau_min=args.tau_min,
        tau_max=args.tau_max,
        preload_min=args.preload_min,
        preload_sign=args.preload_sign or "positive",
        weights=weights,
        hold_pattern=args.hold_pattern,
        tiebreak=tiebreak,
    )
    reference = _reference(mech, traj, starts)
    if reference is not None:
        settings["reference"] = reference
    if args.backend == "mp" and N >= LARGE_N:  # before the long run: how long, and the faster way
        part, dyn = _dynamics(mech, traj, 0, HINT_SAMPLES[1], args.max_cond)
        probes = [
            allocation.allocate(
                mech, dyn.J[:k], dyn.b[:k], dyn.theta_dot[:k], backend="mp", t=part.t[:k],
                **settings,
            ).certificate
            for k in (1, *HINT_SAMPLES)  # the first call loads the solver: not timed
        ]  # fmt: skip
        print(speed_hint(probes[1], probes[2], N), flush=True)
    drives = has_drives(mech)
    blocks = _Blocks()
    with contextlib.ExitStack() as stack:
        out = stack.enter_context(streamed_write(args.out)) if args.out else None
        if out is not None:
            out.write(csv_header(allocate_columns(mech.n, drives=drives)))
        bar = stack.enter_context(Progress(N, "allocate"))
        for start, stop in zip(starts, starts[1:] + [N]):
            part, dyn = _dynamics(mech, traj, start, stop, args.max_cond)
            res = allocation.allocate(
                mech, dyn.J, dyn.b, dyn.theta_dot, backend=args.backend, t=part.t, **settings
            )
            res = apply_motor_torque_limits(res, mech, dyn.theta_dot, dyn.theta_ddot)
            if out is not None:
                cols = [res.t, res.tau, res.mu, res.pattern, res.cost, res.status]
                if drives:
                    cols.append(motor_torques_of(res, mech, dyn.theta_dot, dyn.theta_ddot))
                out.write(csv_rows(cols))
            blocks.add(res, dyn.theta_dot)
            del dyn
            bar.update(stop - start)
        if out is not None:
            out.finish()
    # only the times are needed from here on: the poses, twists and accelerations (a quarter
    # of the peak memory of a long run) go before the blocks are put together
    traj = SimpleNamespace(t=np.array(traj.t), name=traj.name, n_samples=traj.n_samples)
    result, theta_dot = blocks.result()
    s = allocation.summarize(result, theta_dot, traj.t)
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
