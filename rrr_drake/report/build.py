"""Build the report: run each section and write the page, its Markdown twin and the files."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset as trajectory_preset
from rrr_drake.document import Para, Section, write_document
from rrr_drake.errors import InputError
from rrr_drake.progress import Progress
from rrr_drake.report.agreement import (
    check_counts,
    describe_counts,
    load_verification,
    section_agreement,
)
from rrr_drake.report.allocation import section_allocation
from rrr_drake.report.comparison import section_3v4
from rrr_drake.report.conventions import section_conventions
from rrr_drake.report.drives import section_drives
from rrr_drake.report.environment import section_environment
from rrr_drake.report.retime import section_retime
from rrr_drake.report.simulation import section_simulation
from rrr_drake.report.workspace import section_conditioning
from rrr_drake.verification.cases import case_files

TITLE = "rrr_drake: compare-formulations report"


@dataclass(frozen=True)
class ReportOutcome:
    """What :func:`build_report` wrote and whether every check passed.

    Attributes:
        out_dir: the output directory.
        passed: every check row passed.
        failures: ``case/check`` of each failed row.
        files: every file written (figures, report.md, index.html, the replays).
        counts: check rows per kind (``independent``, ``residual``), see
            :func:`rrr_drake.report.check_counts`.
    """

    out_dir: Path
    passed: bool
    failures: list[str]
    files: list[Path]
    counts: dict[str, int] = field(default_factory=dict)


def build_report(
    out_dir: str | Path,
    *,
    quick: bool = False,
    verify_json: str | Path | None = None,
    progress: bool | None = None,
    animations: bool = True,
    drive_bisection: bool = False,
    cases: Sequence[str | Path] | None = None,
) -> ReportOutcome:
    """Run what the report needs and write ``out_dir/index.html``, ``report.md``, the PNGs and
    (with ``animations``) one ``run_<controller>.html`` replay per controller.

    Args:
        out_dir: output directory (created if missing).
        quick: subsample the verification cases and the map grids.
        verify_json: take the agreement tables from a ``rrr-drake verify --json`` result
            instead of running the verification.
        progress: show a progress bar (None: on a terminal).
        animations: write the Meshcat replays.
        drive_bisection: add the bisection of the smallest preload that keeps the gears
            loaded (about 50 geared simulations, several minutes).
        cases: verification case files or directories (default: the suite's ``verify/cases``);
            not with ``verify_json``.

    Raises:
        InputError: ``verify_json`` is unreadable, or ``out_dir`` cannot be created.
    """
    out_dir = Path(out_dir)
    if cases is not None and verify_json is not None:
        raise InputError("cases and verify_json exclude each other (the JSON holds the cases run)")
    if cases is not None:
        case_files(cases)  # a missing case file fails before anything is written
    verification = load_verification(verify_json, quick) if verify_json is not None else None
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(
            f"out_dir {out_dir}: exists and is not a directory", param="out_dir"
        ) from None
    except OSError as exc:
        raise InputError(
            f"out_dir {out_dir}: cannot create the directory: {exc.strerror}", param="out_dir"
        ) from None
    try:
        return _build(out_dir, quick, verification, cases, progress, animations, drive_bisection)
    except BaseException:  # an error or Ctrl-C: no half-written report in a directory of ours
        if created:
            shutil.rmtree(out_dir, ignore_errors=True)
        raise


def _build(out_dir, quick, verification, cases, progress, animations, drive_bisection):
    mechs = {k: load_mechanism(k) for k in ("3rrr", "4rrr")}
    trajs = {k: trajectory_preset(k) for k in ("paper", "preload", "circle")}
    sections: list[Section] = []
    failures: list[str] = []
    counts: dict[str, int] = {}
    extra_env: dict[str, str] = {}
    replays: list[Path] = []

    def agreement():
        ver = verification if verification is not None else load_verification(None, quick, cases)
        sec, failed = section_agreement(ver)
        failures.extend(failed)
        counts.update(check_counts(ver))
        return sec

    def allocation():
        sec, solver = section_allocation(mechs["4rrr"], trajs)
        extra_env["allocation solver"] = solver
        return sec

    def simulation():
        sec, files = section_simulation(out_dir, quick=quick, animations=animations)
        replays.extend(files)
        return sec

    def retime():
        sec, failed = section_retime(quick=quick)
        failures.extend(failed)
        return sec

    steps = [
        lambda: section_conventions(mechs, trajs),
        agreement,
        lambda: section_3v4(mechs, trajs["paper"]),
        allocation,
        lambda: section_conditioning(mechs, resolution=61 if quick else 161),
        simulation,
        lambda: section_drives(quick=quick, bisection=drive_bisection and not quick),
        retime,
    ]
    with Progress(len(steps) + 1, "report", enabled=progress) as bar:
        for fn in steps:
            sections.append(fn())
            bar.update()
        sections.append(section_environment(extra_env))
        bar.update()
    passed = not failures
    banner = Para(
        f"All checks passed ({describe_counts(counts)})."
        if passed
        else f"{len(failures)} check(s) FAILED: " + "; ".join(failures[:10]),
        css="banner-pass" if passed else "banner-fail",
    )
    files = write_document(out_dir, TITLE, banner, sections)
    return ReportOutcome(out_dir, passed, failures, files + replays, counts)
