"""The suite: every case, then the simulation studies' rows; the report and its JSON."""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from rrr_drake.checks import KINDS, CheckResult
from rrr_drake.errors import RRRError
from rrr_drake.progress import Progress
from rrr_drake.verification.case_checks import CaseResult, run_case
from rrr_drake.verification.cases import case_files, load_case
from rrr_drake.verification.tolerances import TOLERANCES


@dataclass(frozen=True)
class VerificationReport:
    """Everything ``rrr-drake verify`` prints and writes."""

    cases: tuple[CaseResult, ...]
    tolerances: dict
    environment: dict

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.cases)

    @property
    def checks(self) -> list[CheckResult]:
        return [r for c in self.cases for r in c.checks]

    @property
    def counts(self) -> dict[str, int]:
        """Rows per kind, every kind of :data:`~rrr_drake.checks.KINDS` (each row has one)."""
        return {k: sum(r.kind == k for r in self.checks) for k in KINDS}

    def worst(self, check: str) -> CheckResult | None:
        """The row of ``check`` with the largest relative error over all suite cases."""
        rows = [r for c in self.cases if c.kind == "suite" for r in c.checks if r.check == check]
        return max(rows, key=lambda r: r.max_rel) if rows else None

    def to_dict(self) -> dict:
        return {
            "passed": self.passed,
            "counts": self.counts,
            "cases": [c.to_dict() for c in self.cases],
            "tolerances": dict(self.tolerances),
            "environment": dict(self.environment),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"


def environment() -> dict:
    """Versions (:func:`rrr_drake.bench.versions`) and date of this run."""
    from rrr_drake.bench import versions

    v = versions()
    env = {k: v[k] for k in ("drake", "numpy", "scipy", "python")}  # the JSON's keys, unchanged
    return {**env, "date": datetime.now(timezone.utc).isoformat(timespec="seconds")}


def sim_study_results(quick: bool) -> list[CaseResult]:
    """Rows of ``rrr_drake.studies.sim_checks.verification_checks``, grouped by case (if it
    exists)."""
    try:
        spec = importlib.util.find_spec("rrr_drake.studies.sim_checks")
    except (ImportError, ValueError):
        spec = None
    if spec is None:
        return []
    try:
        module = importlib.import_module("rrr_drake.studies.sim_checks")
        rows = list(module.verification_checks(quick=quick))
    except Exception as exc:  # report a broken study as a failed row, do not hide it
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        rows = [
            CheckResult(
                "sim_studies",
                "run",
                math.nan,
                math.nan,
                0.0,
                False,
                f"{type(exc).__name__}: {msg}",
            )
        ]
    groups: dict[str, list[CheckResult]] = {}
    for r in rows:
        groups.setdefault(r.case, []).append(r)
    return [
        CaseResult(
            name=case,
            mechanism=None,
            trajectory=None,
            n_samples=None,
            description="simulation study (rrr_drake.studies.sim_studies)",
            checks=tuple(group),
            kind="sim_studies",
        )
        for case, group in groups.items()
    ]


def _merge(results: list[CaseResult], extra: list[CaseResult]) -> list[CaseResult]:
    """Append ``extra`` groups; a group named like a suite case joins that case's rows."""
    index = {c.name: k for k, c in enumerate(results)}
    out = list(results)
    for group in extra:
        if group.name in index:
            k = index[group.name]
            out[k] = dataclasses.replace(out[k], checks=out[k].checks + group.checks)
        else:
            index[group.name] = len(out)
            out.append(group)
    return out


def run_verification(
    case_paths: Iterable[str | Path] | None = None,
    *,
    quick: bool = False,
    progress: bool = True,
    max_samples: int | None = None,
    sim_studies: bool = True,
) -> VerificationReport:
    """Run the suite: every case, then the simulation studies' rows if that module exists.

    Simulation rows are grouped by their ``case``; a group named like a suite case is appended
    to that case's checks, any other becomes an entry of its own (``kind = "sim_studies"``).

    Args:
        case_paths: case files or directories (default ``verify/cases``).
        quick: subsample every case to its ``quick_samples`` and ask the simulation studies
            for their quick variant.
        progress: show a progress bar (on a terminal only).
        max_samples: subsample every case to at most this many samples (overrides ``quick``'s
            per-case count).
        sim_studies: include ``rrr_drake.studies.sim_checks.verification_checks``.

    Raises:
        RRRError: a case file is malformed or a case cannot be evaluated.
    """
    cases = [load_case(p) for p in case_files(case_paths)]
    results: list[CaseResult] = []
    refs: dict = {}
    audited: set = set()
    with Progress(
        len(cases) + int(sim_studies), "verify", enabled=None if progress else False
    ) as bar:
        for case in cases:
            limit = (
                max_samples if max_samples is not None else (case.quick_samples if quick else None)
            )
            try:
                results.append(run_case(case, max_samples=limit, references=refs, audited=audited))
            except RRRError as exc:
                raise type(exc)(f"case {case.name} ({case.source}): {exc}") from None
            bar.update()
        if sim_studies:
            results = _merge(results, sim_study_results(quick))
            bar.update()
    return VerificationReport(
        cases=tuple(results), tolerances=dict(TOLERANCES), environment=environment()
    )
