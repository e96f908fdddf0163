"""``rrr-drake bench``: per-sample cost of every formulation, with the targets beside."""

from __future__ import annotations

import argparse
import json

from rrr_drake.commands._common import wrote
from rrr_drake.io import atomic_write_text

HELP = "benchmark the screw ID, the Drake reference, the allocations and the simulation"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", metavar="FILE", help="write the figures as one JSON object")
    p.add_argument("--quick", action="store_true", help="small sizes (plumbing check only)")


def run(args: argparse.Namespace) -> int:
    from rrr_drake.bench import format_table, run_benchmarks

    res = run_benchmarks(quick=args.quick)
    print(format_table(res))
    if args.json:
        atomic_write_text(args.json, json.dumps(res, indent=2) + "\n")
        wrote(args.json, "the figures as JSON", indent="")
    return 0
