"""Terminal output of the suite: the table of rows and the summary with its counts."""

from __future__ import annotations

import math

from rrr_drake.checks import KINDS
from rrr_drake.text import counted
from rrr_drake.verification.suite import VerificationReport
from rrr_drake.verification.tolerances import B_TOL, J_TOL, TOLERANCE_NOTES

#: Short kind labels of the table, and how the summary counts each kind.
_KIND = {"independent": "indep", "residual": "resid", "expectation": "expect"}
_NOUN = {
    "independent": "independent check",
    "residual": "solver residual",
    "expectation": "expectation",
}


def _num(v: float) -> str:
    return f"{v:10.2e}" if math.isfinite(v) else f"{'n/a' if math.isnan(v) else v:>10}"


def format_table(report: VerificationReport, *, notes: bool = False) -> str:
    """One row per case and check: case, check, kind, max abs and its unit, max rel, the
    tolerance and the value it bounds (``rel`` or ``abs``), PASS/FAIL."""
    w = max([len("case")] + [len(c.name) for c in report.cases])
    wc = max([13] + [len(r.check) for r in report.checks])
    wu = max([4] + [len(r.unit) for r in report.checks])
    lines = [
        f"{'case':<{w}}  {'check':<{wc}} {'kind':<6} {'max abs':>10} {'unit':<{wu}} "
        f"{'max rel':>10} {'tol':>10} {'on':<3}  result"
    ]
    for c in report.cases:
        for r in c.checks:
            lines.append(
                f"{c.name:<{w}}  {r.check:<{wc}} {_KIND.get(r.kind, r.kind):<6} "
                f"{_num(r.max_abs)} {r.unit:<{wu}} {_num(r.max_rel)} {_num(r.tol)} "
                f"{r.tol_on:<3}  {'PASS' if r.passed else 'FAIL'}"
            )
            if r.note and (notes or not r.passed or r.kind == "expectation"):
                lines.append(f"{'':<{w}}    note: {r.note}")
    return "\n".join(lines)


def format_counts(report: VerificationReport) -> str:
    """``PASS: 64 independent checks, 33 solver residuals, 2 expectations`` (with the failures
    of each kind on a FAIL)."""
    counts = report.counts
    failed = {k: sum(not r.passed for r in report.checks if r.kind == k) for k in counts}
    if not any(failed.values()):
        return "PASS: " + ", ".join(counted(counts[k], _NOUN[k]) for k in KINDS)
    parts = [f"{failed[k]} of {counted(counts[k], _NOUN[k])}" for k in KINDS]
    return f"FAIL: {', '.join(parts[:-1])} and {parts[-1]} failed"


def format_summary(report: VerificationReport) -> str:
    """The J/b agreement statement, the tolerances and the verdict with the counts by kind."""
    lines = []
    wj, wb = report.worst("J"), report.worst("b")
    suite = [c for c in report.cases if c.kind == "suite"]
    n_samples = sum(c.n_samples or 0 for c in suite)
    if wj is not None and wb is not None:
        ok = wj.max_rel <= J_TOL and wb.max_rel <= B_TOL
        lines.append(
            "J and b, screw vs Drake, on every sample of every case "
            f"({counted(len(suite), 'case')}, {counted(n_samples, 'sample')}): "
            f"worst relative error J {wj.max_rel:.1e} ({wj.case}), "
            f"b {wb.max_rel:.1e} ({wb.case}); "
            + (
                f"both within {J_TOL:.0e}, i.e. about 1e-9 relative or better, as required."
                if ok
                else "NOT within the tolerance."
            )
        )
    lines.append("tolerances:")
    lines += [f"  {t}" for t in TOLERANCE_NOTES]
    lines.append(
        "kinds: independent = two computations that share no solve, no formula and no data "
        "beyond the inputs; residual = the residual of a solve that produced one of its sides; "
        "expectation = one figure against a stated target (each counted apart; neither of the "
        "last two is a cross-check)"
    )
    lines.append(f"verify: {format_counts(report)} ({counted(len(report.cases), 'case')})")
    return "\n".join(lines)
