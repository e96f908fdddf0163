"""``rrr-drake id``: inverse dynamics and min-norm torques along a trajectory."""

from __future__ import annotations

import argparse

import numpy as np

from rrr_drake.commands import _common
from rrr_drake.drive import has_drives, motor_torques
from rrr_drake.formulations import torque_profile
from rrr_drake.io import atomic_write_text, csv_text, numbered
from rrr_drake.kinematics import check_conditioning
from rrr_drake.text import counted

HELP = "inverse dynamics (paper's screw formulation or the Drake reference), min-norm torques"


def add_arguments(p: argparse.ArgumentParser) -> None:
    _common.add_mechanism(p)
    _common.add_trajectory(p)
    p.add_argument(
        "--out", "-o", metavar="FILE.csv", help="write one row per sample (- for stdout)"
    )
    p.add_argument(
        "--formulation",
        choices=("screw", "drake"),
        default="screw",
        help="screw: Gao & Zhang's screw theory + virtual work (default); drake: the "
        "independent MultibodyPlant reference",
    )
    _common.add_max_cond(p)


def id_columns(n: int, *, drives: bool = False) -> list[str]:
    """The ``id`` CSV header (a contract); ``tau_motor_1..n`` only for a mechanism with drives."""
    return (
        ["t"]
        + numbered("theta", n)
        + numbered("theta_dot", n)
        + ["b_fx", "b_fy", "b_mz"]
        + numbered("tau", n)
        + ["cond_J"]
        + (numbered("tau_motor", n) if drives else [])
    )


def run(args: argparse.Namespace) -> int:
    mech = _common.mechanism(args)
    traj = _common.trajectory(args)
    prof = torque_profile(mech, traj, formulation=args.formulation)
    theta1, theta_dot, b, tau, cond = prof.theta, prof.theta_dot, prof.b, prof.tau, prof.cond
    theta_ddot = prof.theta_ddot
    check_conditioning(cond, t=traj.t, limit=args.max_cond)
    geared = has_drives(mech)
    cols = [traj.t, theta1, theta_dot, b + 0.0, tau + 0.0, cond]
    if geared:
        cols.append(motor_torques(mech, tau, theta_dot, theta_ddot) + 0.0)
    if args.out:
        atomic_write_text(args.out, csv_text(id_columns(mech.n, drives=geared), cols))
    peak = np.abs(tau).max(axis=0)
    print(
        f"mechanism {mech.name} ({mech.n} chains), trajectory {traj.name} "
        f"({counted(traj.n_samples, 'sample')}, {traj.t[-1] - traj.t[0]:.4g} s), "
        f"formulation {args.formulation}"
    )
    for i, v in enumerate(peak, start=1):
        k = int(np.argmax(np.abs(tau[:, i - 1])))
        print(f"  peak |tau_{i}| = {v:.4g} N m at t = {traj.t[k]:.4g} s")
    print(f"  peak single-motor |tau| = {peak.max():.4g} N m (motor {int(np.argmax(peak)) + 1})")
    if geared:
        peak_m = np.abs(cols[-1]).max(axis=0)
        print("  peak |tau_motor| = " + ", ".join(f"{v:.4g}" for v in peak_m) + " N m")
    k = int(np.argmax(cond))
    print(f"  worst cond(J) = {cond[k]:.4g} at t = {traj.t[k]:.4g} s")
    if args.out:
        _common.wrote(args.out, counted(traj.n_samples, "row"))
    return 0
