"""The checks of one case: the screw formulation against the Drake reference, sample by sample.

Rows and their kinds (``independent``: the two sides share no solve; ``residual``: the residual
of a solve that produced one of its sides):

* ``J`` (independent): the screw Jacobian (Eq. 4-8) with Drake's actuated rows B^T V;
* ``b`` (independent): the screw/virtual-work wrench (Eq. 9-16) with Drake's V^T tau_tree;
* ``tau`` (independent): the min-norm torques of both;
* ``loop-pos`` (independent): the loop gap measured from Drake's frame poses at the IK angles;
* ``loop-vel``, ``loop-acc`` (residual): |A v|, |A vdot + Adot v| of the solves that gave v, vdot;
* ``force-balance`` (residual): tau_tree - B tau - A^T lambda after lambda was fitted;
* ``energy`` (independent): the screw torques' power sum(tau_i thetadot_i) against Drake's
  dT/dt - P_gravity - P_external, dT/dt by central differences of CalcKineticEnergy in time;
* ``loop-vel-fd``, ``loop-acc-fd``, ``vel-fd``, ``acc-fd``, ``working-mode`` (independent): from
  Drake's frame positions along the trajectory (:mod:`rrr_drake.verification.frame_checks`);
* ``cond`` (cases with ``expect_singular``): cond(J) reported, not hidden.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rrr_drake.checks import CheckResult, compare, scaled_error
from rrr_drake.kinematics import DEFAULT_COND_LIMIT, perp, platform_points
from rrr_drake.mechanism import Mechanism
from rrr_drake.trajectory import Trajectory
from rrr_drake.verification.cases import Case
from rrr_drake.verification.frame_checks import fd_rows, working_mode_row
from rrr_drake.verification.tolerances import (
    B_TOL,
    ENERGY_FD_STEP,
    ENERGY_TOL,
    FORCE_BALANCE_TOL,
    J_TOL,
    LOOP_ACCELERATION_TOL,
    LOOP_POSITION_TOL,
    LOOP_VELOCITY_TOL,
    REL_FLOOR,
    TAU_TOL,
)


@dataclass(frozen=True)
class CaseResult:
    """The checks of one case, and (for suite cases) the time series the report plots.

    Attributes:
        name, mechanism, trajectory, n_samples, description: as in the JSON.
        checks: the check rows.
        kind: ``"suite"`` for a case file, ``"sim_studies"`` for rows from that module.
        t, b_screw, b_drake, tau_screw, tau_drake, cond: per-sample arrays (suite cases only);
            b (N, 3), tau (N, n), cond (N,). Not written to the JSON.
        seconds: wall time of the case.
    """

    name: str
    mechanism: str | None
    trajectory: str | None
    n_samples: int | None
    description: str
    checks: tuple[CheckResult, ...]
    kind: str = "suite"
    t: np.ndarray | None = field(default=None, repr=False)
    b_screw: np.ndarray | None = field(default=None, repr=False)
    b_drake: np.ndarray | None = field(default=None, repr=False)
    tau_screw: np.ndarray | None = field(default=None, repr=False)
    tau_drake: np.ndarray | None = field(default=None, repr=False)
    cond: np.ndarray | None = field(default=None, repr=False)
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "mechanism": self.mechanism,
            "trajectory": self.trajectory,
            "n_samples": self.n_samples,
            "description": self.description,
            "checks": [c.to_dict() for c in self.checks],
        }


def _peak(*arrays: np.ndarray) -> float:
    return max(float(np.max(np.abs(a))) if np.size(a) else 0.0 for a in arrays)


def _point_kinematics(mech: Mechanism, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Speed and acceleration magnitudes of the points C_i from the platform motion, (N, n)."""
    _, r = platform_points(mech, traj.x)  # r = C_i - O' in W
    perp_r = perp(r)
    w, al = traj.xi[:, 2, None, None], traj.xi_dot[:, 2, None, None]
    v = traj.xi[:, None, :2] + w * perp_r
    a = traj.xi_dot[:, None, :2] + al * perp_r - w**2 * r
    return np.linalg.norm(v, axis=2), np.linalg.norm(a, axis=2)


def run_case(
    case: Case, *, max_samples: int | None = None, references: dict | None = None
) -> CaseResult:
    """Run every check of one case.

    Args:
        max_samples: subsample the trajectory to at most this many samples (None: all).
        references: a cache {mechanism: DrakeReference} shared between cases.

    Raises:
        RRRError: the case cannot be evaluated (unreachable pose, model error, ...).
    """
    from rrr_drake.drake_reference import DrakeReference
    from rrr_drake.drive import has_drives, rotor_wrench
    from rrr_drake.screw import inverse_dynamics, min_norm_torques

    t0 = time.perf_counter()
    mech, traj, name = case.mechanism, case.sampled(max_samples), case.name
    refs = {} if references is None else references
    ref = refs.get(mech)
    if ref is None:
        ref = refs[mech] = DrakeReference(mech)

    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    b_s = dyn.b  # with drives, plus the rotors' reflected inertia that Drake's model carries:
    if has_drives(mech):
        b_s = dyn.b + rotor_wrench(mech, dyn.J, dyn.theta_ddot)
    tau_s = min_norm_torques(dyn.J, b_s)
    dr = ref.solve_trajectory(traj)
    worst_cond = float(np.max(dr.cond))
    L = float(max(np.max(mech.l1), np.max(mech.l2)))
    v_C, a_C = _point_kinematics(mech, traj)
    rows = [
        compare(
            name,
            "J",
            dyn.J,
            dr.J,
            tol=J_TOL,
            scale=REL_FLOOR * _peak(dr.J),
            unit="rad/m, 1",
            note=f"screw J (Eq. 4-8) vs Drake B^T V; worst cond(J) = {worst_cond:.3g}",
        ),
        compare(
            name,
            "b",
            b_s,
            dr.b,
            tol=B_TOL,
            scale=REL_FLOOR * _peak(dr.b),
            unit="N, N m",
            note=f"virtual-work b (Eq. 9-16) vs Drake V^T tau_tree; peak |b| = {_peak(dr.b):.4g}",
        ),
        compare(
            name,
            "tau",
            tau_s,
            dr.tau,
            tol=TAU_TOL,
            scale=REL_FLOOR * _peak(dr.tau),
            unit="N m",
            note=f"min-norm torques, screw vs Drake; peak |tau| = {_peak(dr.tau):.4g} N m",
        ),
        scaled_error(
            name,
            "loop-pos",
            dr.loop_position_residual,
            scale=L,
            tol=LOOP_POSITION_TOL,
            unit="m",
            note=f"max |p_W(tip of link i2) - p_W(C_i)| from Drake's frame poses at the IK "
            f"angles; rel. to the longest link, {L:g} m",
        ),
        scaled_error(
            name,
            "loop-vel",
            dr.loop_velocity_residual,
            scale=_peak(v_C),
            tol=LOOP_VELOCITY_TOL,
            kind="residual",
            unit="m/s",
            note=f"max |A_i v| with v from the solve A v = 0 (a residual); rel. to the peak "
            f"speed of C_i, {_peak(v_C):.3g} m/s",
        ),
        scaled_error(
            name,
            "loop-acc",
            dr.loop_acceleration_residual,
            scale=_peak(a_C),
            tol=LOOP_ACCELERATION_TOL,
            kind="residual",
            unit="m/s^2",
            note=f"max |A_i vdot + Adot_i v| with vdot from that solve (a residual); rel. to "
            f"the peak acceleration of C_i, {_peak(a_C):.3g} m/s^2",
        ),
        scaled_error(
            name,
            "force-balance",
            dr.force_residual,
            scale=_peak(dr.tau_tree),
            tol=FORCE_BALANCE_TOL,
            kind="residual",
            unit="N, N m",
            note="max |tau_tree - B tau - A^T lambda| after lambda was fitted to the chain rows "
            "(a residual); rel. to the peak |tau_tree|",
        ),
    ]
    energy = _energy_row(case, traj, ref, tau_s, dyn.theta_dot, dr)
    if energy is not None:
        rows.append(energy)
    if traj.evaluator is not None:
        rows += fd_rows(
            name,
            traj,
            ref,
            dr,
            time_scale=case.time_scale,
            v_scale=_peak(v_C),
            a_scale=_peak(a_C),
        )
    rows.append(working_mode_row(name, mech, ref.chain_points(dr.q)))
    if case.expect_singular:
        rows.append(_cond_row(case, dr.cond, rows))
    return CaseResult(
        name=name,
        mechanism=mech.name,
        trajectory=case.trajectory_spec or traj.name,
        n_samples=traj.n_samples,
        description=case.description,
        checks=tuple(rows),
        t=traj.t,
        b_screw=b_s,
        b_drake=dr.b,
        tau_screw=tau_s,
        tau_drake=dr.tau,
        cond=dr.cond,
        seconds=time.perf_counter() - t0,
    )


def _energy_row(case, traj, ref, tau, theta_dot, dr) -> CheckResult | None:
    """Motor power against dT/dt - P_gravity - P_external (None for a sampled trajectory)."""
    if traj.evaluator is None:
        return None
    h = ENERGY_FD_STEP * case.time_scale

    def T_at(dt: float) -> np.ndarray:
        x, xi, _ = traj.at(traj.t + dt)
        return ref.kinetic_energy(x, xi)

    T = {k: T_at(k * h) for k in (-4, -2, -1, 1, 2, 4)}

    def d5(m: int) -> np.ndarray:  # 5-point central difference with step m h, O(h^4)
        return (8.0 * (T[m] - T[-m]) - (T[2 * m] - T[-2 * m])) / (12.0 * m * h)

    dT = d5(1)
    fd_err = np.abs(d5(2) - dT) / 15.0  # Richardson: the O(h^4) error of dT
    P_motor = np.einsum("ni,ni->n", tau, theta_dot)
    expected = dT - dr.gravity_power - dr.external_power
    scale = _peak(dT, dr.gravity_power, dr.external_power)
    row = compare(
        case.name,
        "energy",
        P_motor[:, None],
        expected[:, None],
        tol=ENERGY_TOL,
        scale=scale,
        unit="W",
    )
    note = (
        f"the screw torques' power sum tau_i thetadot_i vs Drake's dT/dt - P_g - P_ext (T from "
        f"CalcKineticEnergy, 5-point central difference, h = {h:.3g} s); rel. to the peak "
        f"power {scale:.3g} W; Richardson estimate of the FD error "
        f"{(float(np.max(fd_err)) / scale if scale > 0 else 0.0):.1e}"
    )
    return dataclasses.replace(row, note=note)


def _cond_row(case: Case, cond: np.ndarray, rows: Sequence[CheckResult]) -> CheckResult:
    """cond(J) of Drake's J: at least the case's expect_cond_min, at most what ``id`` accepts."""
    worst = float(np.max(cond))
    tau_rel = next((r.max_rel for r in rows if r.check == "tau"), math.nan)
    reached = worst >= case.expect_cond_min
    note = (
        f"near-singular pose reported, not hidden: cond(J) = {worst:.3g} "
        f"({'>=' if reached else 'BELOW'} the expected {case.expect_cond_min:.3g}; the "
        f"tolerance is the limit above which `rrr-drake id` stops, {DEFAULT_COND_LIMIT:.0e}); "
        f"relative errors grow with cond(J): tau agrees to {tau_rel:.1e} here (a few 1e-15 on "
        "well-conditioned poses)"
    )
    return CheckResult(
        case.name,
        "cond",
        worst,
        math.nan,
        DEFAULT_COND_LIMIT,
        bool(reached and worst <= DEFAULT_COND_LIMIT),
        note,
        kind="independent",
        unit="",
        tol_on="abs",
    )
