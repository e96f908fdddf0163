"""Per-design metrics of a sweep: one result row per design x trajectory.

Everything here is plain numpy on one design at a time (batched over the trajectory samples and
the workspace grid); :mod:`rrr_drake.sweep.run` only distributes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.errors import RRRError, SingularityError, UnreachablePoseError
from rrr_drake.sweep.spec import Design, SweepSpec, WorkspaceGrid

#: Status of a row: every metric computed; a chain cannot reach a pose of the trajectory; the
#: trajectory passes a singular pose (cond(J) above the inverse-dynamics limit); the Drake run
#: stopped or could not start (no plan within the limits, a bad time step; its metrics NaN,
#: the screw metrics kept).
STATUSES = ("ok", "unreachable", "singular", "sim_failed")


@dataclass(frozen=True)
class Study:
    """What every task needs: the spec's settings and loaded trajectories (sent once)."""

    trajectories: tuple[str, ...]
    trajectory_data: tuple[Trajectory, ...]
    parameter_names: tuple[str, ...]
    workspace: WorkspaceGrid
    simulate: bool
    sim_time_step: float | None
    retime: bool = False

    @classmethod
    def from_spec(cls, spec: SweepSpec) -> Study:
        return cls(
            trajectories=spec.trajectories,
            trajectory_data=spec.trajectory_data,
            parameter_names=spec.parameter_names,
            workspace=spec.workspace,
            simulate=spec.simulate,
            sim_time_step=spec.sim_time_step,
            retime=spec.retime,
        )


def _trapezoid_rms(t: np.ndarray, tau: np.ndarray) -> float:
    """max over motors of sqrt(integral tau_i^2 dt / duration) (trapezoid rule), N m."""
    duration = float(t[-1] - t[0])
    if duration <= 0:
        return float(np.abs(tau[0]).max())
    return float(np.sqrt(np.trapezoid(tau**2, t, axis=0) / duration).max())


def workspace_metrics(mech: Mechanism, ws: WorkspaceGrid) -> dict:
    """min_sigma_jx, usable_workspace_fraction, accel_capability(_preload) over the grid.

    ``min_sigma_jx``: over the reachable grid points; ``usable_workspace_fraction``: grid points
    with cond(J) <= cond_limit over all grid points; the capabilities: their minimum over the
    usable points (the acceleration every usable pose guarantees), m/s^2, NaN if none.
    """
    from rrr_drake.studies.capability import capability_map

    m = capability_map(
        mech, half_width=ws.half_width, resolution=ws.resolution, phi=ws.phi,
        mu_min=ws.preload_min, cond_limit=ws.cond_limit,
    )  # fmt: skip
    usable = m.cond <= ws.cond_limit

    def low(a):
        v = a[usable]
        return float(v.min()) if v.size else math.nan

    reach = np.isfinite(m.sigma_min_Jx)
    return {
        "min_sigma_jx": float(m.sigma_min_Jx[reach].min()) if reach.any() else math.nan,
        "usable_workspace_fraction": float(usable.mean()),
        "accel_capability": low(m.capability),
        "accel_capability_preload": low(m.capability_preload) if mech.n >= 4 else math.nan,
    }


def trajectory_metrics(mech: Mechanism, traj: Trajectory) -> dict:
    """Torque metrics of one trajectory: min-norm (Eq. 19, no limits) and the paper's
    power-optimal allocation (the exact backend, within the torque limits, every preload
    mu_j >= 0.2 N m for n >= 4 chains).

    Raises:
        UnreachablePoseError, SingularityError: the design cannot move this trajectory.
    """
    from rrr_drake.allocation import allocate, summarize
    from rrr_drake.dynamics.kinematics import check_conditioning
    from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques

    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    check_conditioning(dyn.cond, t=traj.t)
    tau = min_norm_torques(dyn.J, dyn.b)
    res = allocate(
        mech, dyn.J, dyn.b, dyn.theta_dot, method="power", backend="closed-form", t=traj.t,
        preload_min=None if mech.n >= 4 else 0.0,
    )  # fmt: skip
    feasible = bool(np.all(res.ok))
    s = summarize(res, dyn.theta_dot)
    return {
        "peak_tau_min_norm": float(np.abs(tau).max()),
        "rms_tau_min_norm": _trapezoid_rms(traj.t, tau),
        "peak_tau_power": float(max(s["peak_abs_tau"])) if feasible else math.nan,
        "preload_feasible": feasible if mech.n >= 4 else None,
        "energy_power": float(s["energy_J"]) if feasible else math.nan,
    }


#: Metric columns filled by :func:`trajectory_metrics` (NaN / null when the row is not ok).
TRAJECTORY_METRICS = (
    "peak_tau_min_norm",
    "rms_tau_min_norm",
    "peak_tau_power",
    "preload_feasible",
    "energy_power",
)
WORKSPACE_METRICS = (
    "min_sigma_jx",
    "usable_workspace_fraction",
    "accel_capability",
    "accel_capability_preload",
)
SIM_METRICS = ("sim_max_error", "sim_max_loop_gap")
RETIME_METRICS = ("cycle_time", "cycle_time_preload")

#: Stages of a sweep's retiming. At 100 stages the presets' minimum times lie within 0.07 % of
#: their 800-stage values on the paper path and within 0.19 % on the circle (3rrr and 4rrr,
#: free and held pattern), at an eighth of the default grid's cost.
SWEEP_RETIME_GRID = 100


def retime_metrics(mech: Mechanism, traj: Trajectory) -> dict:
    """Minimum time of the trajectory's path, s: ``cycle_time`` with any torques in the
    limits, ``cycle_time_preload`` with one held sign pattern (|tau_i| >= 0.2 N m); NaN where
    no motion satisfies them (or the design has no torque limit)."""
    from rrr_drake.errors import AllocationError
    from rrr_drake.retime import RetimeSettings, retime

    out = {}
    for key, settings in (
        ("cycle_time", RetimeSettings(grid=SWEEP_RETIME_GRID)),
        (
            "cycle_time_preload",
            RetimeSettings(allocation="power", hold_pattern=True, grid=SWEEP_RETIME_GRID),
        ),
    ):
        try:
            out[key] = retime(mech, traj, settings).time
        except AllocationError:
            out[key] = math.nan
    return out


def evaluate_design(study: Study, design: Design) -> list[dict]:
    """The result rows of one design, one per trajectory of the study."""
    mech = design.mechanism()
    ws = workspace_metrics(mech, study.workspace)
    rows = []
    for name, traj in zip(study.trajectories, study.trajectory_data):
        row = {"design": design.key, "trajectory": name, "base": design.base, "chains": mech.n}
        row.update(zip(study.parameter_names, design.values))
        row.update(status="ok", reason="")
        row.update(dict.fromkeys(TRAJECTORY_METRICS, math.nan), preload_feasible=None)
        row.update(ws)
        if study.simulate:
            row.update(dict.fromkeys(SIM_METRICS, math.nan))
        if study.retime:
            row.update(dict.fromkeys(RETIME_METRICS, math.nan))
        try:
            row.update(trajectory_metrics(mech, traj))
        except UnreachablePoseError as exc:
            row.update(status="unreachable", reason=str(exc))
        except SingularityError as exc:
            row.update(status="singular", reason=str(exc))
        if study.retime and row["status"] == "ok":
            row.update(retime_metrics(mech, traj))
        if study.simulate and row["status"] == "ok":
            from rrr_drake.sweep.simulate import simulate_design

            try:
                row.update(simulate_design(mech, traj, time_step=study.sim_time_step))
            except RRRError as exc:  # any typed failure of the run is this row's result
                row.update(status="sim_failed", reason=str(exc))
        rows.append(row)
    return rows


def evaluate_designs(study: Study, designs: list[Design]) -> list[dict]:
    """Rows of several designs (one Dask task), in order."""
    rows = []
    for d in designs:
        rows.extend(evaluate_design(study, d))
    return rows
