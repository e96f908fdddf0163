"""``rrr-drake retime``: the time-optimal motion along a path under the motor limits."""

from __future__ import annotations

import argparse
import sys

from rrr_drake.commands import _common
from rrr_drake.io import atomic_write_text
from rrr_drake.text import counted

HELP = (
    "time-optimal path parameterisation (TOPP-RA, certified by a convex programme) under the "
    "torque, motor and speed limits, with the preload held if asked"
)


#: The library's parameter names and the options that set them (for the error lines).
OPTION_OF_PARAMETER = {"preload_min": "--preload-min", "tau_min": "--tau-min", "margin": "--margin"}


def _margin(text: str) -> float:
    v = _common.finite_float(text)
    if not 0.0 <= v < 1.0:
        raise argparse.ArgumentTypeError(
            f"must be in [0, 1) (a fraction of every limit), got {text!r}"
        )
    return v


def _grid(text: str) -> int:
    from rrr_drake.retime.path import GRID_MAX, GRID_MIN

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not GRID_MIN <= v <= GRID_MAX:
        raise argparse.ArgumentTypeError(
            f"must be between {GRID_MIN} and {GRID_MAX} stages, got {text!r}"
        )
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    from rrr_drake.allocation import PAPER_PRELOAD_MIN
    from rrr_drake.retime.path import GRID_DEFAULT
    from rrr_drake.retime.solve import ALLOCATIONS, HOLD_TAU_MIN

    _common.add_mechanism(p)
    _common.add_trajectory(p)
    p.add_argument("--out", "-o", required=True, metavar="F.csv", help="the retimed trajectory CSV")
    p.add_argument(
        "--allocation",
        choices=ALLOCATIONS,
        default="feasible",
        help="feasible: any torques in the limits (default); power: with the preload "
        "(mu >= --preload-min, or --hold-pattern)",
    )
    p.add_argument(
        "--preload-min",
        type=_common.finite_float,
        default=None,
        metavar="MU",
        help=f"preload bound mu_min, N m (default {PAPER_PRELOAD_MIN:g} under power)",
    )
    p.add_argument(
        "--tau-min",
        type=_common.finite_float,
        default=None,
        metavar="T",
        help=f"dead band of the held pattern, |tau_i| >= T, N m (default {HOLD_TAU_MIN:g})",
    )
    p.add_argument(
        "--hold-pattern",
        action="store_true",
        help="hold one torque sign pattern along the whole path (no planned torque crosses zero)",
    )
    p.add_argument(
        "--margin",
        type=_margin,
        default=0.0,
        metavar="F",
        help="keep the fraction F of every limit free (default 0: the exact optimum)",
    )
    from rrr_drake.retime.shaping import SHAPERS

    p.add_argument(
        "--shape",
        choices=SHAPERS,
        default=None,
        help="for compliant gears: convolve the optimum with a zero-vibration shaper on each "
        "mesh mode of the drives (zv; zvd: each twice, robust to the modes' spread, twice the "
        "delay), so that its torque steps do not ring the meshes; the shaped motion is written",
    )
    p.add_argument(
        "--grid",
        type=_grid,
        default=GRID_DEFAULT,
        metavar="N",
        help=f"number of stages along the path (default {GRID_DEFAULT})",
    )


def _mm(v: float) -> str:
    return f"{1e3 * v:.4g}"


def run(args: argparse.Namespace) -> int:
    from rrr_drake.description.trajectory import trajectory_to_csv
    from rrr_drake.errors import InfeasibleRetimeError, TrajectoryError
    from rrr_drake.retime.solve import AGREE_REL, RetimeSettings, active_runs, certify, retime

    mech = _common.mechanism(args)
    traj = _common.trajectory(args)
    if traj.n_samples < 2:
        raise TrajectoryError(
            f"{args.trajectory}: one row only; a path to retime needs at least two poses"
        )
    settings = RetimeSettings(
        allocation=args.allocation,
        preload_min=args.preload_min,
        tau_min=args.tau_min,
        hold_pattern=args.hold_pattern,
        margin=args.margin,
        grid=args.grid,
        shape=args.shape,
    )
    limits = settings.limits(mech.n)
    try:
        result = retime(mech, traj, settings)
    except InfeasibleRetimeError as exc:  # an infeasible result, not bad input
        print(f"rrr-drake retime: {exc}", file=sys.stderr)
        return 1
    T_cvx, gap = certify(result)
    out = result.trajectory if result.shaped is None else result.shaped.trajectory
    what = "any torques in the limits"
    if settings.hold_pattern:
        signs = "".join("+" if v > 0 else "-" for v in result.pattern)
        what = f"held sign pattern {signs}, |tau_i| >= {limits.tau_min:g} N m"
        if limits.preload_min:
            what += f", preload mu >= {limits.preload_min:g} N m"
    elif limits.preload_min:
        what = f"preload mu >= {limits.preload_min:g} N m"
    print(
        f"mechanism {mech.name} ({mech.n} chains), path of {traj.name} "
        f"({_mm(result.path.length)} mm of arc, {result.path.stages} stages), {what}, "
        f"margin {settings.margin:g}"
    )
    print(f"  original time {traj.t[-1] - traj.t[0]:.6g} s")
    print(f"  minimum time {result.time:.6g} s (TOPP-RA)")
    print(
        f"  convex programme {T_cvx:.6g} s (Drake MathematicalProgram, Clarabel): "
        f"{'agrees' if gap <= AGREE_REL else 'DISAGREES'} to {100 * gap:.3g} % "
        f"(tolerance {100 * AGREE_REL:g} %)"
    )
    print("  active along the path (s in mm of arc):")
    runs = active_runs(result)
    shown = runs if len(runs) <= 12 else runs[:11]
    for s0, s1, label in shown:
        print(f"    s = {_mm(s0)} .. {_mm(s1)}: {label}")
    if len(runs) > len(shown):
        print(f"    ... {len(runs) - len(shown)} more runs")
    ok = gap <= AGREE_REL
    if result.shaped is not None:
        held = settings.limits(mech.n, result.pattern)
        ok = _print_shaped(mech, result, held, settings.margin) and ok
    if not ok:
        print("  nothing written")
        return 1
    atomic_write_text(args.out, trajectory_to_csv(out))
    _common.wrote(args.out, counted(out.n_samples, "sample"))
    return 0


def _print_shaped(mech, result, limits, margin: float) -> bool:
    """The shaped motion's lines; whether it keeps inside the limits."""
    from rrr_drake.retime.shaping import shaped_excess

    sh = result.shaped
    modes = ", ".join(f"{m.frequency_hz:.1f}" for m in sh.shaper.modes)
    extra = sh.time / result.time - 1.0
    print(
        f"  shaped for the mesh modes {modes} Hz ({sh.shaper.kind.upper()}, "
        f"{len(sh.shaper.t)} impulses over {1e3 * sh.shaper.duration:.3g} ms): "
        f"time {sh.time:.6g} s (+{100 * extra:.3g} %)"
    )
    if sh.margin_kept < 0:
        where = shaped_excess(mech, result.path, sh.profile, limits)
        print(
            f"  the shaped motion EXCEEDS the limits, most the {where} (a larger --margin "
            "leaves it room)"
        )
        return False
    print(
        f"  the shaped motion keeps {100 * sh.margin_kept:.3g} % of every limit free "
        f"(asked {100 * margin:g} %)"
    )
    return True
