"""``rrr-drake trajectory``: write a preset or a CSV (optionally resampled) as a trajectory
CSV with every column, a valid template to start from."""

from __future__ import annotations

import argparse

import numpy as np

from rrr_drake.commands import _common
from rrr_drake.description.trajectory import PRESETS, load_trajectory, resample, trajectory_to_csv
from rrr_drake.errors import InputError
from rrr_drake.io import atomic_write_text
from rrr_drake.text import counted

HELP = "write a trajectory preset (or a resampled CSV) as a trajectory CSV with every column"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "name",
        metavar="NAME",
        help=f"preset ({', '.join(PRESETS)}) or trajectory CSV path",
    )
    p.add_argument(
        "--out",
        "-o",
        default="-",
        metavar="FILE.csv",
        help="the CSV to write (default -: standard output)",
    )
    p.add_argument(
        "--dt",
        type=_common.finite_float,
        default=None,
        metavar="S",
        help="resample with this step, s (must divide the duration; default: as sampled)",
    )
    _common.add_consistency_check(p)


def run(args: argparse.Namespace) -> int:
    if args.dt is not None and not args.dt > 0:
        raise InputError(f"--dt: must be a positive number of seconds, got {args.dt:g}")
    traj = load_trajectory(args.name, check_columns=not args.no_consistency_check)
    if args.dt is not None:
        traj = resample(traj, dt=args.dt)
    if traj.wrench is None:
        traj = traj.with_wrench(np.zeros(3))
    atomic_write_text(args.out, trajectory_to_csv(traj))
    span = traj.t[-1] - traj.t[0]
    print(f"trajectory {traj.name}: {counted(traj.n_samples, 'sample')} over {span:.6g} s")
    _common.wrote(args.out, counted(traj.n_samples, "row"))
    return 0
