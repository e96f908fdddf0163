"""``rrr-drake simulate``: the mechanism in a Drake Diagram, driven by the allocated torques.

Output CSV (a contract): ``t,x_ref,y_ref,phi_ref,x,y,phi,tau_1..tau_n,loop_gap,mu`` (with drives
followed by ``play_1..n,flank_1..n,tau_mesh_1..n``), one row per time step, streamed to a
temporary file beside ``--out`` as the run goes and renamed onto it at the end. A run that the
mechanism stops early (a singular configuration, a chain passing through alignment, a torn loop)
still writes the complete rows logged up to then, prints their summary and exits 2 with one line
naming the time. A run with drives under feedback that diverges (its tracking error grows past
the monitor's bound) keeps its rows up to then, followed by one line ``# diverged at t = ...``,
prints no figures and exits 1. With drives and feedback, a ``--bandwidth`` at which the
linearised closed loop is unstable is refused before the run (exit 2); without the option the
bandwidth is half the largest stable one (printed). A plan that cannot be simulated at all
(unreachable or singular planned pose, infeasible allocation, bad options, a time step that does
not divide the duration or makes too many steps) writes nothing.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from rrr_drake.commands import _common
from rrr_drake.errors import InputError, SimulationError
from rrr_drake.io import atomic_write_text, streamed_write
from rrr_drake.text import counted

HELP = (
    "simulate the closed-chain mechanism in Drake under feedforward, feedforward-pd or "
    "computed-torque control"
)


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


def _offset(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected DX,DY,DPHI (m, m, rad), got {text!r}")
    return tuple(_common.finite_float(p) for p in parts)


#: The library's parameters that options of this command set: its errors name the option.
OPTION_OF_PARAMETER = {
    "time_step": "--time-step",
    "bandwidth_hz": "--bandwidth",
    "damping_ratio": "--damping",
    "t_end": "--until",
    "disturbance": "--pulse",
    "max_steps": "--max-steps",
    "preload_min": "--preload-min",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from rrr_drake.simulation import (
        CONTROLLERS,
        DEFAULT_BANDWIDTH_HZ,
        DEFAULT_DAMPING_RATIO,
        DEFAULT_MAX_STEPS,
        DEFAULT_TIME_STEP,
    )

    _common.add_mechanism(p)
    _common.add_trajectory(p)
    p.add_argument(
        "--controller",
        "-c",
        choices=CONTROLLERS,
        default="computed-torque",
        help="feedforward: the planned allocated torques, open loop; feedforward-pd: plus a "
        "task-space PD through the planned inertia; computed-torque: the inverse dynamics at "
        "the measured state every step, keeping the planned preload (default computed-torque)",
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
        help=f"time step of the discrete plant, s; must divide the duration (default "
        f"{DEFAULT_TIME_STEP:g})",
    )
    p.add_argument(
        "--max-steps",
        type=_common.positive_int,
        default=DEFAULT_MAX_STEPS,
        metavar="N",
        help=f"refuse a run of more steps (default {DEFAULT_MAX_STEPS})",
    )
    p.add_argument(
        "--bandwidth",
        type=_common.finite_float,
        default=None,
        metavar="HZ",
        help=f"task-space PD bandwidth, Hz (default {DEFAULT_BANDWIDTH_HZ:g}; with drives half "
        "the largest stable bandwidth of the linearised loop, at most that, printed; an "
        "unstable one is refused)",
    )
    p.add_argument(
        "--damping",
        type=_common.finite_float,
        default=DEFAULT_DAMPING_RATIO,
        metavar="ZETA",
        help=f"task-space PD damping ratio (default {DEFAULT_DAMPING_RATIO:g})",
    )
    p.add_argument(
        "--control-period",
        type=_common.finite_float,
        default=None,
        metavar="T",
        help="feedback controllers compute a command every T s (a multiple of the time step) "
        "and hold it in between, a servo loop slower than the plant's step (default: every "
        "step)",
    )
    p.add_argument(
        "--initial-offset",
        type=_offset,
        default=(0.0, 0.0, 0.0),
        metavar="DX,DY,DPHI",
        help="start at the plan's first pose plus this offset (m, m, rad), assembled with "
        "loop-consistent velocities (write --initial-offset=-0.002,0,0 for a negative DX)",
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
        help="skip rebuilding the motor torques from Drake's joint reaction forces each step",
    )
    p.add_argument("--html", metavar="FILE", help="write a self-contained Meshcat replay")
    p.add_argument(
        "--out", "-o", required=True, metavar="FILE.csv", help="one row per step ('-': stdout)"
    )


def _um(v: float) -> str:
    return f"{v * 1e6:.4g} um"


def summary_lines(res, *, gains=None) -> list[str]:
    """The printed summary of a run (from its running figures: no series needed)."""
    from rrr_drake.simulation import FEEDBACK_CONTROLLERS

    s = res.summary
    stop = []
    if not res.completed:
        stop = [
            f"stopped at t = {res.stopped_at:.6g} s after {counted(res.steps_taken, 'step')}: "
            f"{res.stop_reason}"
        ]
    lines = stop + [
        f"mechanism {res.mechanism}, trajectory {res.trajectory}, controller {res.controller}"
        + (
            f" ({gains.bandwidth_hz:g} Hz, zeta {gains.damping_ratio:g})"
            if gains is not None and res.controller in FEEDBACK_CONTROLLERS
            else ""
        )
        + f", allocation {res.allocation}",
        (
            f"  time step {res.time_step:g} s, {counted(max(res.rows - 1, 0), 'step')}, "
            f"{res.simulated_time:.6g} s simulated"
        )
        if res.completed
        else (
            f"  time step {res.time_step:g} s, {counted(res.rows, 'row')} logged over "
            f"{res.simulated_time:.6g} s of {res.planned_duration:.6g} s planned (stopped)"
        ),
    ]
    if res.rows == 0:
        return lines + ["  nothing was logged"]
    lines += [
        f"  position error     max {s.max_position_error * 1e3:.4g} mm "
        f"(t = {s.t_max_position_error:.4g} s), RMS {s.rms_position_error * 1e3:.4g} mm",
        f"  orientation error  max {s.max_orientation_error:.3g} rad",
        f"  loop-closure gap   max {_um(s.max_loop_gap)} (from Drake's frame poses)",
    ]
    if res.n_motors == 4:
        lines.append(
            f"  preload mu         commanded B(x)^T u {s.mu_min:.4g} .. {s.mu_max:.4g} N m (plan "
            f"{s.mu_plan_min:.4g} .. {s.mu_plan_max:.4g})"
            + (
                f"; from Drake's joint reactions B(x)^T tau_r {s.mu_reaction_min:.4g} .. "
                f"{s.mu_reaction_max:.4g} N m"
                if math.isfinite(s.mu_reaction_min)
                else ""
            )
        )
    if math.isfinite(s.max_reaction_mismatch):
        lines.append(
            (
                f"  joint reactions    max |u - tau| {s.max_reaction_mismatch:.2g} N m (motor "
                "torques rebuilt from Drake's joint reactions and accelerations)"
            )
            if s.backlash is None
            else (
                f"  joint reactions    max |tau_mesh - tau| {s.max_reaction_mismatch:.2g} N m "
                "(the torques on links i1 rebuilt from Drake's joint reactions and accelerations)"
            )
        )
    if s.backlash is not None:
        lines += backlash_lines(s.backlash)
    dV = s.potential_last - s.potential_first
    dT = s.kinetic_last - s.kinetic_first
    lines += [
        f"  energy balance     supplied {res.energy_supplied:.6g} J (motors {s.motor_work:.6g}"
        f" J, external wrench {s.external_work:.6g} J) against a change of stored energy"
        f" {res.energy_stored:.6g} J (kinetic {dT:.6g} J, potential {dV:.6g} J); difference "
        f"{res.energy_supplied - res.energy_stored:.3g} J (SAP's time stepping dissipates O(h)"
        + (
            "; with drives also friction, mesh damping and the mesh springs' energy)"
            if s.backlash is not None
            else ")"
        ),
        f"  real-time factor   {res.realtime_factor:.3g} ({res.simulated_time:.4g} s simulated "
        f"in {res.wall_time:.3g} s of stepping)",
    ]
    return lines


def backlash_lines(bl) -> list[str]:
    """Per motor: backlash crossings, time inside the gap, largest mesh impact torque."""
    lines = [
        "  backlash           per motor: flank crossings (+1 <-> -1), time inside the gap, "
        "largest impact torque (within one mesh period of a contact from the gap)"
    ]
    for i, (c, t, imp) in enumerate(
        zip(bl.crossings_per_motor, bl.time_in_gap, bl.impact_torque, strict=True), start=1
    ):
        if math.isnan(c):
            lines.append(f"    motor {i}: direct drive (no play)")
            continue
        lines.append(
            f"    motor {i}: {int(c)} crossings, {t:.4g} s in the gap, impact {imp:.4g} N m"
        )
    lines.append(f"    total {bl.total_crossings} crossings")
    return lines


def saturation_lines(bl, limits) -> list[str]:
    """Per motor with a limit: the steps at which the amplifier saturated its command."""
    parts = [
        f"motor {i}: {counted(int(k), 'step')}"
        for i, (k, lim) in enumerate(zip(bl.saturated_steps, limits, strict=True), start=1)
        if math.isfinite(lim)
    ]
    return [f"  motor saturation   {', '.join(parts)} at motor_torque_limit"]


def run(args: argparse.Namespace) -> int:
    from rrr_drake.dynamics.drives import motor_torque_limits
    from rrr_drake.progress import Progress
    from rrr_drake.simulation import (
        AllocationSettings,
        InfeasiblePlanError,
        build_simulation,
        check_drive_step,
        export_html,
        external_urls,
        hold_steps,
        make_plan,
        replay_stride,
    )
    from rrr_drake.simulation import run as run_simulation
    from rrr_drake.simulation.drives import drive_step_warning
    from rrr_drake.simulation.plan import planned_steps
    from rrr_drake.simulation.stability import gains_for, validated_gains

    mech = _common.mechanism(args)
    traj = _common.trajectory(args)
    validated_gains(args.bandwidth, args.damping)  # bad gains are refused before the plan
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
    check_drive_step(mech, args.time_step)
    hold_steps(args.control_period, args.time_step)
    # a step that does not divide the run is refused before the accuracy warning: one line
    planned_steps(traj, args.time_step, t_end=args.until, max_steps=args.max_steps)
    warning = drive_step_warning(mech, args.time_step)
    if warning:
        print(f"rrr-drake simulate: {warning}", file=sys.stderr)
    try:
        plan = make_plan(
            mech,
            traj,
            time_step=args.time_step,
            allocation=settings,
            t_end=args.until,
            cond_limit=args.max_cond,
            with_inertia=args.controller == "feedforward-pd",
            max_steps=args.max_steps,
        )
    except InfeasiblePlanError as exc:
        print(f"rrr-drake simulate: {exc}", file=sys.stderr)
        return 1
    out = sys.stderr if args.out == "-" else sys.stdout
    gains, stability = gains_for(
        mech, plan, controller=args.controller, bandwidth_hz=args.bandwidth,
        damping_ratio=args.damping, hold_steps=hold_steps(args.control_period, args.time_step),
    )  # fmt: skip
    if stability is not None and args.bandwidth is None:
        print(stability.default_note(), file=out)
    with streamed_write(args.out) as stream:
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
                offset=args.initial_offset,
                stream=stream,
                keep_series=False,
                replay_stride=replay_stride(plan.steps, plan.duration) if args.html else None,
                control_period=args.control_period,
            )
            res = run_simulation(setup)
        if res.rows == 0:
            raise SimulationError(f"{res.stopped}; nothing was logged, no file written")
        if setup.monitor.diverged:
            stream.write(f"# {res.stopped}\n")
        stream.finish(keep=True)
    if setup.monitor.diverged:
        where = "standard output" if args.out == "-" else args.out
        print(
            f"rrr-drake simulate: {res.stopped}; the {counted(res.rows, 'row')} up to then are "
            f"in {where}, marked by its last line",
            file=sys.stderr,
        )
        return 1
    html_note = None
    if args.html:
        html, slowdown = export_html(mech, res)
        bad = external_urls(html)
        if bad:
            raise InputError(f"{args.html}: the page would load {bad[0]}; not written")
        atomic_write_text(args.html, html)
        html_note = (
            f"a Meshcat replay of the run in one HTML page, no server; plays offline, "
            f"{slowdown:g}x slower than real time"
        )
    lines = summary_lines(res, gains=gains)
    limits = motor_torque_limits(mech)
    if res.summary.backlash is not None and np.isfinite(limits).any():
        lines[-2:-2] = saturation_lines(res.summary.backlash, limits)
    for line in lines:
        print(line, file=out)
    where = "standard output" if args.out == "-" else args.out
    _common.wrote(args.out, f"{counted(res.rows, 'row')}{'' if res.completed else ', partial'}")
    if html_note:
        _common.wrote(args.html, html_note)
    if not res.completed:
        raise SimulationError(
            f"{res.stopped}; the {counted(res.rows, 'row')} logged up to then "
            f"{'is' if res.rows == 1 else 'are'} in {where}"
        )
    return 0
