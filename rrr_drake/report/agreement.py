"""Report section: formulation agreement, screw theory against Drake, per verification case.

Check rows carry a kind (:data:`rrr_drake.checks.KINDS`): ``independent`` when the two sides
share no solve, no formula and no data beyond the inputs, ``residual`` when the row is the
residual of a solve that produced one of its sides, ``expectation`` when it holds one figure
against a stated target. The section counts the three apart and never adds residuals or
expectations to the cross-checks.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrr_drake.checks import KINDS, CheckResult
from rrr_drake.document import Figure, Para, Section, Table, figure_png
from rrr_drake.errors import InputError
from rrr_drake.report.common import fmt
from rrr_drake.studies.figures import legend_outside, pyplot
from rrr_drake.text import counted

#: The kind shown for a row of a verify JSON written before rows had a kind.
UNCLASSIFIED = "unclassified"

#: Differences of b below this are drawn at it on the log axis (N, N m): b is a few N to a few
#: hundred N, so 1e-18 is below the round-off of any sample.
B_DIFF_FLOOR = 1.0e-18

_B_LABELS = ("fx (N)", "fy (N)", "mz (N m)")
_B_AXIS = "b: fx, fy (N); mz (N m)"


def load_verification(verify_json: str | Path | None, quick: bool, cases=None):
    """A fresh :class:`~rrr_drake.verification.VerificationReport`, or a ``verify --json`` dict.

    Raises:
        InputError: the file cannot be read or is not a ``verify --json`` result.
    """
    if verify_json is not None:
        try:
            data = json.loads(Path(verify_json).read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{verify_json}: cannot read a verify JSON result: {exc}") from None
        if not isinstance(data, dict) or "cases" not in data:
            raise InputError(f"{verify_json}: not a `rrr-drake verify --json` result (no 'cases')")
        return data
    from rrr_drake.verification import run_verification

    return run_verification(cases, quick=quick, progress=False)


@dataclass(frozen=True)
class _Case:
    name: str
    description: str
    n_samples: int | None
    checks: list[CheckResult]
    kinds: list[str]
    result: object  # CaseResult of a fresh run (for the time series), None from a JSON


def _cases(ver) -> list[_Case]:
    if isinstance(ver, dict):
        return [
            _Case(
                c["name"],
                c.get("description", ""),
                c.get("n_samples"),
                [CheckResult.from_dict(r) for r in c["checks"]],
                [r.get("kind", UNCLASSIFIED) for r in c["checks"]],
                None,
            )
            for c in ver["cases"]
        ]
    return [
        _Case(c.name, c.description, c.n_samples, list(c.checks), [r.kind for r in c.checks], c)
        for c in ver.cases
    ]


def check_counts(ver) -> dict[str, int]:
    """Rows per kind, read from each row's ``kind``: one entry per kind of
    :data:`~rrr_drake.checks.KINDS` (zero when there is none).

    A ``verify --json`` written before rows had a kind adds an ``unclassified`` count.
    """
    counts = Counter(k for c in _cases(ver) for k in c.kinds)
    out = {k: counts.pop(k, 0) for k in KINDS}
    if counts:
        out[UNCLASSIFIED] = sum(counts.values())
    return out


#: How each kind is counted in words.
KIND_NOUNS = {
    "independent": "independent check",
    "residual": "solver residual",
    "expectation": "expectation",
}


def describe_counts(counts: dict[str, int]) -> str:
    """``"64 independent checks, 33 solver residuals, 2 expectations"`` (and any unclassified
    rows)."""
    text = ", ".join(counted(counts.get(k, 0), KIND_NOUNS[k]) for k in KINDS)
    if counts.get(UNCLASSIFIED):
        text += f", {counted(counts[UNCLASSIFIED], 'row')} without a kind"
    return text


#: Below this many samples the b curves also get a marker per sample.
FEW_SAMPLES = 20


def plot_b(ax1, ax2, t, b_screw, b_drake) -> str:
    """b of both formulations (``ax1``) and their difference on a log scale (``ax2``).

    One sample (a single pose) is drawn as bars, a few samples with a marker each; legends sit
    outside the axes. Returns a phrase for the caption saying which it is.

    Args:
        t: times, (N,) s; b_screw, b_drake: (N, 3), N and N m.
    """
    t, b_screw, b_drake = np.asarray(t), np.asarray(b_screw), np.asarray(b_drake)
    if t.size == 1:
        x = np.arange(3)
        ax1.bar(x - 0.2, b_screw[0], 0.4, label="screw")
        ax1.bar(x + 0.2, b_drake[0], 0.4, label="Drake", hatch="//", alpha=0.7)
        ax1.set_xticks(x, _B_LABELS)
        ax1.axhline(0.0, color="0.5", lw=0.6)
        diff = np.abs(b_screw[0] - b_drake[0])
        ax2.bar(x, np.maximum(diff, B_DIFF_FLOOR), 0.5, bottom=B_DIFF_FLOOR / 10)
        ax2.set_yscale("log")
        ax2.set_xticks(x, _B_LABELS)
        where = f"the single pose, t = {fmt(t[0])} s"
    else:
        mk = "o" if t.size < FEW_SAMPLES else None
        for k in range(3):
            ax1.plot(t, b_screw[:, k], color=f"C{k}", marker=mk, label=f"{_B_LABELS[k]}, screw")
            diff = np.abs(b_screw[:, k] - b_drake[:, k])
            ax2.semilogy(t, np.maximum(diff, B_DIFF_FLOOR), color=f"C{k}", marker=mk,
                         label=_B_LABELS[k])  # fmt: skip
        for k in range(3):
            ax1.plot(t, b_drake[:, k], "--", color="k", lw=0.8, alpha=0.6,
                     label="Drake (each)" if k == 0 else None)  # fmt: skip
        ax1.set_xlabel("t (s)")
        ax2.set_xlabel("t (s)")
        legend_outside(ax2)
        where = counted(t.size, "sample")
    ax1.set_ylabel(_B_AXIS)
    legend_outside(ax1)
    ax1.grid(alpha=0.3)
    ax2.set_ylabel("|b_screw - b_Drake| (N; N m)")
    ax2.set_ylim(B_DIFF_FLOOR / 10, 1e-8)
    ax2.grid(alpha=0.3, which="both")
    return where


def _b_figure(case: _Case) -> Figure:
    res = case.result
    fig, (ax1, ax2) = pyplot().subplots(1, 2, figsize=(12, 3.4))
    where = plot_b(ax1, ax2, res.t, res.b_screw, res.b_drake)
    fig.suptitle(f"{case.name}: {case.description}", fontsize=9)
    fig.tight_layout()
    return Figure(
        f"b_{case.name}.png",
        figure_png(fig, dpi=90),
        f"{case.name} ({where}): b of both formulations (left) and their difference (right, "
        f"log scale; values below {B_DIFF_FLOOR:g} drawn at {B_DIFF_FLOOR:g}).",
    )


def _max_abs(r: CheckResult) -> str:
    return fmt(r.max_abs, 3) + (f" {r.unit}" if r.unit else "")


def section_agreement(ver) -> tuple[Section, list[str]]:
    """Formulation agreement per case; returns the section and the failed check names.

    Args:
        ver: a :class:`~rrr_drake.verification.VerificationReport` or a ``verify --json`` dict.
    """
    s = Section("agreement", "Formulation agreement: screw theory against Drake")
    cases = _cases(ver)
    if isinstance(ver, dict):
        tolerances = ver.get("tolerances", {})
        s.blocks.append(
            Para(
                "Read from a verify --json result: the tables are as recorded "
                "there; the time-series plots need a fresh run and are omitted."
            )
        )
    else:
        tolerances = ver.tolerances
    counts = check_counts(ver)
    s.blocks.append(
        Para(
            "For every sample of every case: J, b and the min-norm tau of the paper's screw / "
            "virtual-work formulation against the Drake MultibodyPlant reference (loop-constraint "
            "Jacobians, CalcInverseDynamics on the tree, projection on the platform coordinates); "
            "loop-closure residuals; Drake's velocities and accelerations against finite "
            "differences of its frame positions; the model audit (Drake's plant as built against "
            "the mechanism file as written, which the two formulations cannot check on each "
            "other since both read it); torques derived by hand on the hand cases; and the "
            "simulation studies. Relative errors are per sample. Each row has a kind: "
            "'independent' when its two sides share no solve, no formula and no data beyond the "
            "inputs, 'residual' when it is the residual of a solve that produced one of its "
            "sides (it can only fail through ill-conditioning or a solver bug), 'expectation' "
            "when it holds one figure against a stated target. In all: "
            f"{describe_counts(counts)}; residuals and expectations are not counted as "
            "cross-checks."
        )
    )
    failures, rows, failed_rows = [], [], []
    summary, summary_failed = [], []
    for c in cases:
        for r, kind in zip(c.checks, c.kinds):
            if not r.passed:
                failures.append(f"{c.name}/{r.check}")
                failed_rows.append(len(rows))
            rows.append(
                [
                    c.name,
                    r.check,
                    kind,
                    "" if c.n_samples is None else str(c.n_samples),
                    _max_abs(r),
                    fmt(r.max_rel, 3),
                    f"{fmt(r.tol, 3)} ({r.tol_on})",
                    "PASS" if r.passed else "FAIL",
                ]
            )
        by = {r.check: r for r in c.checks}
        ok = all(r.passed for r in c.checks)
        if not ok:
            summary_failed.append(len(summary))

        def rel(key, by=by):
            return fmt(by[key].max_rel, 2) if key in by else "-"

        loops = [r.max_rel for r in c.checks if r.check.startswith("loop")]
        kinds = Counter(c.kinds)
        summary.append(
            [
                c.name,
                "" if c.n_samples is None else str(c.n_samples),
                rel("J"),
                rel("b"),
                rel("tau"),
                fmt(max(loops), 2) if loops else "-",
                str(kinds.get("independent", 0)),
                str(kinds.get("residual", 0)),
                str(kinds.get("expectation", 0)),
                "PASS" if ok else "FAIL",
            ]
        )
    s.blocks.append(
        Table(
            [
                "case",
                "samples",
                "J max rel",
                "b max rel",
                "tau max rel",
                "loops max rel",
                "independent",
                "residuals",
                "expectations",
                "result",
            ],
            summary,
            failed_rows=tuple(summary_failed),
            caption="Per case: largest relative error over the samples (tolerances below), and "
            "the number of independent checks, of solver residuals and of expectations",
        )
    )
    s.blocks.append(
        Table(
            ["case", "check", "kind", "samples", "max abs", "max rel", "tol (on)", "result"],
            rows,
            failed_rows=tuple(failed_rows),
            folded=f"every check row ({counted(len(rows), 'row')}: {describe_counts(counts)}; "
            f"{len(failed_rows)} failed)",
        )
    )
    if tolerances:
        s.blocks.append(
            Table(
                ["tolerance", "value and reason"],
                [[k, str(v)] for k, v in tolerances.items()],
                caption="Tolerances, as the verification suite states them",
            )
        )
    for c in cases:
        if c.result is not None and getattr(c.result, "b_screw", None) is not None:
            s.blocks.append(_b_figure(c))
    return s, failures
