"""``rrr-drake verify``: the screw formulation against the Drake reference, case by case."""

from __future__ import annotations

import argparse

from rrr_drake.commands._common import wrote
from rrr_drake.io import atomic_write_text

HELP = "run the verification suite (screw theory vs the Drake reference); exit 1 on a failure"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", metavar="FILE", help="write the results as JSON")
    p.add_argument(
        "--cases",
        metavar="DIR",
        action="append",
        help="a case directory or file (repeatable; default verify/cases)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="subsample every case (about 41 samples each) and run quick simulation studies",
    )
    p.add_argument("--notes", action="store_true", help="print every row's note")


def run(args: argparse.Namespace) -> int:
    from rrr_drake.verification import format_summary, format_table, run_verification

    report = run_verification(args.cases, quick=args.quick, progress=True)
    print(format_table(report, notes=args.notes))
    print(format_summary(report))
    if args.json:
        atomic_write_text(args.json, report.to_json())
        wrote(args.json, "the check rows as JSON", indent="")
    return 0 if report.passed else 1
