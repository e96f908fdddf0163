"""``rrr-drake simulate``: the mechanism in a Drake Diagram, driven by the allocated torques.

Output CSV (a contract): ``t,x_ref,y_ref,phi_ref,x,y,phi,tau_1..tau_n,loop_gap,mu``, one row
per time step. A run that the mechanism stops early (a singular configuration, a chain passing
through alignment, a torn loop) still writes the complete rows logged up to then, prints their
summary and exits 2 with one line naming the time; a plan that cannot be simulated at all
(unreachable or singular planned pose, infeasible allocation, bad options) writes nothing.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from rrr_drake.commands import _common
from rrr_drake.errors import InputError, SimulationError
from rrr_drake.io import atomic_write_text, csv_text, numbered

HELP = "simulate the closed-chain mechanism in Drake under feedforward or computed-torque control"


def _allocation_methods() -> tuple[str, ...]:
    try:
        from rrr_drake.allocation import METHODS
    except ImportError:
        return ("min-norm",)
    return tuple(METHODS)


def _pulse(text: str):
    from rrr_drake.simulation import Disturbance

    parts = text.split(",")
    if len(parts) != 5:
        raise argparse.ArgumentTypeError(
            f"expected START,DURATION,FX,FY,MZ (s, s, N, N, N m), got {text!r}"
        )
    v = [_common.finite_float(p) for p in parts]
    try:
        return Disturbance(start=v[0], duration=v[1], wrench=(v[2], v[3], v[4]))
    except SimulationError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    from rrr_drake.simulation import (
        CONTROLLERS,
        DEFAULT_BANDWIDTH_HZ,
        DEFAULT_DAMPING_RATIO,
        DEFAULT_TIME_STEP,
    )

    _common.add_mechanism(p)
    _common.add_trajectory(p)
    p.add_argument(
        "--controller",
        "-c",
        choices=CONTROLLERS,
        default="computed-torque",
        help="feedforward: the planned allocated torques, open loop; computed-torque: plus a "
        "task-space PD mapped through (J^T)^+ (adds no internal force) (default computed-torque)",
    )
    p.add_argument(
        "--allocation",
        choices=_allocation_methods(),
        default="min-norm",
        metavar="METHOD",
        help=f"allocation of the planned torques ({', '.join(_allocation_methods())}; "
        "default min-norm), as in `rrr-drake allocate`",
    )
    _common.add_allocation_bounds(p)
    p.add_argument(
        "--allocation-backend",
        choices=("closed-form", "mp"),
        default="closed-form",
        help="closed-form (batched, default) or mp (MathematicalProgram per sample and pattern)",
    )
    p.add_argument(
        "--time-step",
        "-H",
        type=_common.finite_float,
        default=DEFAULT_TIME_STEP,
        metavar="h",
        help=f"time step of the discrete plant, s (default {DEFAULT_TIME_STEP:g})",
    )
    p.add_argument(
        "--bandwidth",
        type=_common.finite_float,
        default=DEFAULT_BANDWIDTH_HZ,
        metavar="HZ",
        help=f"computed-torque PD bandwidth, Hz (default {DEFAULT_BANDWIDTH_HZ:g})",
    )
    p.add_argument(
        "--damping",
        type=_common.finite_float,
        default=DEFAULT_DAMPING_RATIO,
        metavar="ZETA",
        help=f"computed-torque PD damping ratio (default {DEFAULT_DAMPING_RATIO:g})",
    )
    p.add_argument(
        "--pulse",
        type=_pulse,
        default=None,
        metavar="T0,DT,FX,FY,MZ",
        help="an unplanned external wrench pulse on the platform at O' (world frame)",
    )
    _common.add_max_cond(p, "refuse a planned pose, or stop the run at a simulated one,")
    p.add_argument(
        "--until",
        type=_common.finite_float,
        default=None,
        metavar="T",
        help="stop at trajectory time T, s",
    )
    p.add_argument(
        "--no-cross-check",
        action="store_true",
        help="skip rebuilding the preload from Drake's joint reaction forces each step",
    )
    p.add_argument("--html", metavar="FILE", help="write a self-contained Meshcat replay")
    p.add_argument("--out", "-o", required=True, metavar="FILE.csv", help="one row per step")


def simulate_columns(n: int) -> list[str]:
    """The ``simulate`` CSV header (a contract)."""
    return (
        ["t", "x_ref", "y_ref", "phi_ref", "x", "y", "phi"]
        + numbered("tau", n)
        + ["loop_gap", "mu"]
    )


def result_csv(res) -> str:
    return csv_text(
        simulate_columns(res.tau.shape[1]),
        [res.t, res.x_ref, res.x, res.tau, res.loop_gap, res.mu],
    )


def _um(v: float) -> str:
    return f"{v * 1e6:.4g} um"


def summary_lines(res, *, gains=None) -> list[str]:
    """The printed summary of a run."""
    lines = [
        f"mechanism {res.mechanism}, trajectory {res.trajectory}, controller {res.controller}"
        + (
            f" ({gains.bandwidth_hz:g} Hz, zeta {gains.damping_ratio:g})"
            if gains is not None and res.controller == "computed-torque"
            else ""
        )
        + f", allocation {res.allocation}",
        f"  time step {res.time_step:g} s, {max(res.rows - 1, 0)} steps, "
        f"{res.simulated_time:.6g} s simulated"
        + ("" if res.completed else f" of {res.planned_duration:.6g} s planned (stopped)"),
    ]
    if res.rows == 0:
        return lines + ["  nothing was logged"]
    e = res.position_error
    k = int(np.argmax(e))
    lines += [
        f"  position error     max {e[k] * 1e3:.4g} mm (t = {res.t[k]:.4g} s), "
        f"RMS {res.rms_position_error * 1e3:.4g} mm",
        f"  orientation error  max {res.max_orientation_error:.3g} rad",
        f"  loop-closure gap   max {_um(res.max_loop_gap)}",
    ]
    mu = res.mu[np.isfinite(res.mu)]
    if mu.size and res.tau.shape[1] == 4:
        line = (
            f"  preload mu         min {mu.min():.4g}, max {mu.max():.4g} N m "
            f"(plan {np.nanmin(res.mu_plan):.4g} .. {np.nanmax(res.mu_plan):.4g})"
        )
        d = res.max_mu_reaction_mismatch
        if math.isfinite(d):
            line += f"; vs Drake joint reactions: max |diff| {d:.2g} N m"
        lines.append(line)
    lines += [
        f"  energy supplied    {res.energy[-1]:.6g} J (kinetic energy change "
        f"{res.kinetic[-1] - res.kinetic[0]:.6g} J)",
        f"  real-time factor   {res.realtime_factor:.3g} ({res.simulated_time:.4g} s simulated "
        f"in {res.wall_time:.3g} s of stepping)",
    ]
    return lines


def run(args: argparse.Namespace) -> int:
    from rrr_drake.progress import Progress
    from rrr_drake.simulation import (
        AllocationSettings,
        Gains,
        InfeasiblePlanError,
        build_simulation,
        export_html,
        external_urls,
        make_plan,
    )
    from rrr_drake.simulation import run as run_simulation

    mech = _common.mechanism(args)
    traj = _common.trajectory(args)
    gains = Gains(bandwidth_hz=args.bandwidth, damping_ratio=args.damping)
    _common.check_preload_sign(args, args.allocation, "--allocation")
    settings = AllocationSettings(
        method=args.allocation,
        tau_min=args.tau_min,
        tau_max=args.tau_max,
        preload_min=args.preload_min,
        preload_sign=args.preload_sign or "positive",
        weights=_common.weights(args.weights, mech.n),
        hold_pattern=args.hold_pattern,
        backend=args.allocation_backend,
    )
    try:
        plan = make_plan(
            mech,
            traj,
            time_step=args.time_step,
            allocation=settings,
            t_end=args.until,
            cond_limit=args.max_cond,
        )
    except InfeasiblePlanError as exc:
        print(f"rrr-drake simulate: {exc}", file=sys.stderr)
        return 1
    with Progress(plan.steps + 1, "simulate") as bar:
        setup = build_simulation(
            mech,
            plan,
            controller=args.controller,
            gains=gains,
            disturbance=args.pulse,
            cross_check=not args.no_cross_check,
            cond_limit=args.max_cond,
            progress=bar,
        )
        res = run_simulation(setup)
    if res.rows == 0:
        raise SimulationError(f"{res.stopped}; nothing was logged, no file written")
    atomic_write_text(args.out, result_csv(res))
    html_note = None
    if args.html:
        html, slowdown = export_html(mech, res)
        bad = external_urls(html)
        if bad:
            raise InputError(f"{args.html}: the page would load {bad[0]}; not written")
        atomic_write_text(args.html, html)
        html_note = f"  wrote {args.html} (plays offline, {slowdown:g}x slower than real time)"
    for line in summary_lines(res, gains=gains):
        print(line)
    print(f"  wrote {args.out} ({res.rows} rows{'' if res.completed else ', partial'})")
    if html_note:
        print(html_note)
    if not res.completed:
        raise SimulationError(
            f"{res.stopped}; the {res.rows} rows logged up to then are in {args.out}"
        )
    return 0
