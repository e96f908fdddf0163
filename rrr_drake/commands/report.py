"""``rrr-drake report``: the compare-formulations report (HTML page + Markdown + PNGs)."""

from __future__ import annotations

import argparse

from rrr_drake.commands._common import wrote
from rrr_drake.text import counted

#: ``--out`` names a directory.
OUTPUT_DIRS = ("out",)
#: The library's parameters that options of this command set: its errors name the option.
OPTION_OF_PARAMETER = {"out_dir": "--out", "cases": "--cases"}

HELP = (
    "run the suite and write the compare-formulations report (index.html, report.md, PNGs, "
    "Meshcat replays)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="output directory")
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--from-json",
        metavar="FILE",
        help="read a `rrr-drake verify --json` result instead of running the verification cases",
    )
    source.add_argument(
        "--cases",
        metavar="DIR",
        action="append",
        help="a verification case directory or file (repeatable; default the suite's verify/cases)",
    )
    p.add_argument("--quick", action="store_true", help="subsample cases and grids (faster)")
    p.add_argument(
        "--drive-bisection",
        action="store_true",
        help="add the smallest preload that keeps the gears loaded, by bisection (minutes)",
    )
    p.add_argument(
        "--no-html-runs",
        action="store_true",
        help="do not write the Meshcat HTML animations of the simulated runs",
    )


def run(args: argparse.Namespace) -> int:
    from rrr_drake.report import build_report, describe_counts

    res = build_report(
        args.out,
        quick=args.quick,
        verify_json=args.from_json,
        animations=not args.no_html_runs,
        drive_bisection=args.drive_bisection,
        cases=args.cases,
    )
    for f in res.files:
        wrote(f, indent="")
    if not res.passed:
        print(f"{counted(len(res.failures), 'check')} failed:")
        for f in res.failures:
            print(f"  FAIL {f}")
        return 1
    print(f"all checks passed: {describe_counts(res.counts)}")
    return 0
