"""``rrr-drake id``: inverse dynamics and min-norm torques along a trajectory."""

from __future__ import annotations

import argparse
import contextlib

import numpy as np

from rrr_drake.commands import _common
from rrr_drake.dynamics.drives import has_drives, motor_torques
from rrr_drake.dynamics.kinematics import check_conditioning
from rrr_drake.io import csv_header, csv_rows, numbered, streamed_write
from rrr_drake.progress import Progress
from rrr_drake.reference import formulations
from rrr_drake.reference.formulations import torque_profile_blocks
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


class _Peaks:
    """Running peaks over the blocks: per column the largest |value| and the time it occurs."""

    def __init__(self) -> None:
        self.value: np.ndarray | None = None
        self.t: np.ndarray | None = None

    def update(self, a: np.ndarray, t: np.ndarray) -> None:
        a = np.abs(a.reshape(a.shape[0], -1))
        k = np.argmax(a, axis=0)
        v, tk = a[k, np.arange(a.shape[1])], t[k]
        if self.value is None:
            self.value, self.t = v, tk
        else:
            better = v > self.value
            self.value = np.where(better, v, self.value)
            self.t = np.where(better, tk, self.t)


def run(args: argparse.Namespace) -> int:
    mech = _common.mechanism(args)
    traj = _common.trajectory(args)
    geared = has_drives(mech)
    blocks = torque_profile_blocks(mech, traj, formulation=args.formulation)
    n_blocks = -(-traj.n_samples // formulations.BLOCK_SAMPLES)
    tau_peak, motor_peak, cond_peak = _Peaks(), _Peaks(), _Peaks()
    with contextlib.ExitStack() as stack:
        out = stack.enter_context(streamed_write(args.out)) if args.out else None
        if out is not None:
            out.write(csv_header(id_columns(mech.n, drives=geared)))
        bar = stack.enter_context(Progress(n_blocks, "id"))
        start = 0
        for prof in blocks:  # one block of samples at a time: memory bounded in the length
            check_conditioning(prof.cond, t=traj.t, limit=args.max_cond, offset=start)
            start += prof.t.shape[0]
            cols = [prof.t, prof.theta, prof.theta_dot, prof.b + 0.0, prof.tau + 0.0, prof.cond]
            if geared:
                cols.append(motor_torques(mech, prof.tau, prof.theta_dot, prof.theta_ddot) + 0.0)
                motor_peak.update(cols[-1], prof.t)
            if out is not None:
                out.write(csv_rows(cols))
            tau_peak.update(prof.tau, prof.t)
            cond_peak.update(prof.cond, prof.t)
            bar.update()
        if out is not None:
            out.finish()
    print(
        f"mechanism {mech.name} ({mech.n} chains), trajectory {traj.name} "
        f"({counted(traj.n_samples, 'sample')}, {traj.t[-1] - traj.t[0]:.4g} s), "
        f"formulation {args.formulation}"
    )
    peak = tau_peak.value
    for i, v in enumerate(peak, start=1):
        print(f"  peak |tau_{i}| = {v:.4g} N m at t = {tau_peak.t[i - 1]:.4g} s")
    print(f"  peak single-motor |tau| = {peak.max():.4g} N m (motor {int(np.argmax(peak)) + 1})")
    if geared:
        print("  peak |tau_motor| = " + ", ".join(f"{v:.4g}" for v in motor_peak.value) + " N m")
    print(f"  worst cond(J) = {cond_peak.value[0]:.4g} at t = {cond_peak.t[0]:.4g} s")
    if args.out:
        _common.wrote(args.out, counted(traj.n_samples, "row"))
    return 0
