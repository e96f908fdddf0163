"""``rrr-drake figures``: the paper's Fig. 2-5 as PNGs and a summary of its findings."""

from __future__ import annotations

import argparse
from pathlib import Path

from rrr_drake.allocation import BACKENDS
from rrr_drake.commands._common import wrote
from rrr_drake.errors import InputError

#: ``--out`` names a directory.
OUTPUT_DIRS = ("out",)

HELP = "write the paper's Fig. 2-5 (PNG) and summary.txt (its findings against ours)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="mp",
        help="allocation backend (default mp: MathematicalProgram + Clarabel)",
    )


def run(args: argparse.Namespace) -> int:
    from rrr_drake.studies.figures import write_figures

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create directory: {exc.strerror}") from None
    paths, findings = write_figures(out, backend=args.backend)
    for p in paths:
        wrote(p, indent="")
    for f in findings:
        print(f"  [{f['id']}] reproduced: {f['reproduced']} ({f['figures']}): {f['ours']}")
    return 0
