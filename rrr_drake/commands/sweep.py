"""``rrr-drake sweep``: a design study on Dask (local cluster or an existing scheduler)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rrr_drake.commands._common import positive_int, wrote
from rrr_drake.text import counted

#: ``--out`` names a directory.
OUTPUT_DIRS = ("out",)

HELP = (
    "run a design sweep (SPEC.toml) on Dask: results.parquet/csv, summary.txt and pareto.png "
    "in DIR; --resume continues a stopped sweep"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC.toml", help="the sweep spec (see docs/sweeps.md)")
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="results directory")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="tcp://host:port of a running Dask scheduler (default: a local cluster)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        metavar="N",
        help="processes of the local cluster (default: the number of cores)",
    )
    p.add_argument("--resume", action="store_true", help="skip the designs already in DIR")
    p.add_argument(
        "--chunk",
        type=positive_int,
        default=None,
        metavar="K",
        help="designs per Dask task (default: about 4 tasks per worker, at most 50)",
    )


def run(args: argparse.Namespace) -> int:
    from rrr_drake.errors import InputError
    from rrr_drake.io import atomic_write_text
    from rrr_drake.sweep import load_spec, run_sweep
    from rrr_drake.sweep.summary import any_ok, pareto_title, summary_text, write_pareto

    if args.scheduler is not None and args.workers is not None:
        raise InputError("--workers sets the local cluster; it cannot go with --scheduler")
    spec = load_spec(args.spec)
    out = Path(args.out)
    t0 = time.perf_counter()
    if args.scheduler is not None:
        from rrr_drake.sweep.run import SCHEDULER_TIMEOUT

        print(
            f"connecting to the Dask scheduler at {args.scheduler} (waiting up to "
            f"{SCHEDULER_TIMEOUT:g} s for it to answer)",
            flush=True,
        )
    try:
        res = run_sweep(
            spec, out, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
            chunk=args.chunk,
        )  # fmt: skip
    except KeyboardInterrupt:
        print(
            f"rrr-drake sweep: finished rows are kept in {out}; --resume continues", file=sys.stderr
        )
        raise
    wall = time.perf_counter() - t0
    text = summary_text(res.table, spec.parameter_names)
    atomic_write_text(out / "summary.txt", text)
    pareto = write_pareto(
        res.table, out / "pareto.png", title=pareto_title(spec.bases, spec.trajectories)
    )
    rate = res.computed / wall if wall > 0 else float("inf")
    print(
        f"{counted(res.n_designs, 'design')} x "
        f"{counted(len(spec.trajectories), 'trajectory', 'trajectories')}: computed "
        f"{res.computed}, skipped {res.skipped} (already in {out}), {wall:.1f} s "
        f"({rate:.1f} designs/s)"
    )
    print(text, end="")
    from rrr_drake.sweep.store import RESULTS, RESULTS_CSV, SPEC_JSON

    for p in (out / SPEC_JSON, out / RESULTS, out / RESULTS_CSV, out / "summary.txt", pareto):
        wrote(p, indent="")
    return 0 if any_ok(res.table) else 1
