"""Arguments and loaders shared by the sub-commands."""

from __future__ import annotations

import argparse

from rrr_drake.mechanism import PRESETS as MECHANISM_PRESETS
from rrr_drake.mechanism import Mechanism, load_mechanism
from rrr_drake.trajectory import PRESETS as TRAJECTORY_PRESETS
from rrr_drake.trajectory import Trajectory, load_trajectory


def add_mechanism(p: argparse.ArgumentParser, default: str = "4rrr") -> None:
    p.add_argument(
        "--mechanism",
        "-m",
        default=default,
        metavar="M",
        help=f"preset ({', '.join(MECHANISM_PRESETS)}) or mechanism TOML path (default {default})",
    )


def add_trajectory(p: argparse.ArgumentParser, default: str = "paper") -> None:
    p.add_argument(
        "--trajectory",
        "-t",
        default=default,
        metavar="T",
        help=f"preset ({', '.join(TRAJECTORY_PRESETS)}) or trajectory CSV path (default {default})",
    )


def mechanism(args: argparse.Namespace) -> Mechanism:
    return load_mechanism(args.mechanism)


def trajectory(args: argparse.Namespace) -> Trajectory:
    return load_trajectory(args.trajectory)


def fmt_row(values, fmt: str = "{:9.4f}") -> str:
    return " ".join(fmt.format(v) for v in values)
