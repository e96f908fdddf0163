"""Arguments and loaders shared by the sub-commands."""

from __future__ import annotations

import argparse
import math
import sys

from rrr_drake.description.mechanism import PRESETS as MECHANISM_PRESETS
from rrr_drake.description.mechanism import Mechanism, load_mechanism
from rrr_drake.description.trajectory import PRESETS as TRAJECTORY_PRESETS
from rrr_drake.description.trajectory import Trajectory, load_trajectory
from rrr_drake.errors import InputError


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
    add_consistency_check(p)


def add_consistency_check(p: argparse.ArgumentParser) -> None:
    """``--no-consistency-check``: accept a CSV whose columns contradict each other."""
    p.add_argument(
        "--no-consistency-check",
        action="store_true",
        help="do not check that a CSV's positions, velocities and accelerations agree "
        "(trapezoidal integrals)",
    )


def mechanism(args: argparse.Namespace) -> Mechanism:
    return load_mechanism(args.mechanism)


def trajectory(args: argparse.Namespace) -> Trajectory:
    return load_trajectory(
        args.trajectory, check_columns=not getattr(args, "no_consistency_check", False)
    )


def wrote(path: str, detail: str | None = None, *, indent: str = "  ") -> None:
    """Print the summary line naming a file a command wrote: ``  wrote PATH (detail)``.

    ``-`` is named "standard output". The line goes to stdout, which the CLI sends to stderr
    when an output is ``-``, so it never mixes with the data.
    """
    from rrr_drake.io import is_stdout

    name = "standard output" if is_stdout(path) else str(path)
    print(f"{indent}wrote {name}" + (f" ({detail})" if detail else ""), file=sys.stdout)


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text!r}")
    return v


def add_allocation_bounds(p: argparse.ArgumentParser) -> None:
    """The bound, preload and weight options shared by ``allocate`` and ``simulate``."""
    from rrr_drake.allocation import PAPER_PRELOAD_MIN, PRELOAD_SIGNS

    p.add_argument(
        "--tau-min",
        type=finite_float,
        default=0.0,
        metavar="N_M",
        help="dead band: every |tau_i| >= this, N m (default 0)",
    )
    p.add_argument(
        "--tau-max",
        type=finite_float,
        default=None,
        metavar="N_M",
        help="torque limit of every motor, N m (default: the mechanism's torque_limit)",
    )
    p.add_argument(
        "--preload-min",
        type=finite_float,
        default=None,
        metavar="N_M",
        help=f"preload bound mu_min, N m (default {PAPER_PRELOAD_MIN:g} for power, "
        "none otherwise; 0 disables)",
    )
    p.add_argument(
        "--preload-sign",
        choices=PRELOAD_SIGNS,
        default=None,
        help="mu >= mu_min (positive, default), mu <= -mu_min (negative) or the better (either)",
    )
    p.add_argument(
        "--weights",
        default=None,
        metavar="W1,W2,..",
        help="diagonal weights W, one per motor (weighted, power, power-unbounded)",
    )
    p.add_argument(
        "--hold-pattern",
        action="store_true",
        help="backlash-safe: keep one sign pattern for the whole move (fewest switches)",
    )


def check_preload_sign(args: argparse.Namespace, method: str, flag: str) -> None:
    """``--preload-sign`` means something only when a preload is asked for."""
    if args.preload_sign is not None and not (
        (args.preload_min is not None and args.preload_min > 0)
        or (args.preload_min is None and method == "power")
    ):
        raise InputError(f"--preload-sign needs a preload (--preload-min > 0, or {flag} power)")


def weights(text: str | None, n: int) -> tuple[float, ...] | None:
    """Parse ``--weights`` into n numbers."""
    if text is None:
        return None
    try:
        w = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--weights {text!r}: expected {n} comma-separated numbers") from None
    if len(w) != n:
        raise InputError(f"--weights {text!r}: expected {n} numbers (one per motor), got {len(w)}")
    return w


def cond_limit(text: str) -> float:
    """argparse type for ``--max-cond``: cond(J) >= 1 always, so a limit must exceed 1."""
    v = finite_float(text)
    if not v > 1.0:
        raise argparse.ArgumentTypeError(f"must exceed 1 (cond(J) >= 1 always), got {text!r}")
    return v


def add_max_cond(p: argparse.ArgumentParser, what: str = "stop at a pose") -> None:
    """``--max-cond C``: the cond(J) above which a pose counts as singular."""
    from rrr_drake.dynamics.kinematics import DEFAULT_COND_LIMIT

    p.add_argument(
        "--max-cond",
        type=cond_limit,
        default=DEFAULT_COND_LIMIT,
        metavar="C",
        help=f"{what} whose cond(J) exceeds C (default {DEFAULT_COND_LIMIT:g})",
    )
