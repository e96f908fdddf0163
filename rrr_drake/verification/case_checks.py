"""The checks of one case: the screw formulation against the Drake reference, sample by sample.

Rows and their kinds (:data:`rrr_drake.checks.KINDS`; ``independent``: the two sides share no
solve, no formula and no data beyond the inputs; ``residual``: the residual of a solve that
produced one of its sides; ``expectation``: one figure against a stated target):

* ``J`` (independent): the screw Jacobian (Eq. 4-8) with Drake's actuated rows B^T V;
* ``b`` (independent): the screw/virtual-work wrench (Eq. 9-16) with Drake's V^T tau_tree;
* ``tau`` (independent): the min-norm torques of both;
* ``loop-pos`` (independent): the loop gap measured from Drake's frame poses at the IK angles;
* ``loop-vel``, ``loop-acc`` (residual): |A v|, |A vdot + Adot v| of the solves that gave v, vdot;
* ``force-balance`` (residual): tau_tree - B tau - A^T lambda after lambda was fitted;
* ``vel-fd``, ``acc-fd`` (independent): Drake's solved velocities and accelerations against
  finite differences of its frame positions (:mod:`rrr_drake.verification.frame_checks`);
* ``audit-*``, ``working-mode`` (independent): the plant as built against the mechanism file as
  written (:mod:`rrr_drake.verification.audit`);
* ``tau-expected`` (independent, cases with ``expect_tau``): both formulations' torques
  against the values the case file derives by hand;
* ``cond`` (expectation, cases with ``expect_singular``): cond(J) reported, not hidden.

Two rows that earlier versions had are gone because another row implies them: the loop
velocity and acceleration by finite differences (the IK closes every loop at every t, so they
differ from zero only by the gap ``loop-pos`` bounds), and the energy balance sum(tau_i
thetadot_i) = dT/dt - P_g - P_ext (with theta_dot = J xi it is xi . b, which the ``b`` row
already holds sample by sample).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rrr_drake.checks import CheckResult, compare, scaled_error
from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.dynamics.kinematics import DEFAULT_COND_LIMIT, perp, platform_points
from rrr_drake.verification.audit import audit_rows, described_elbow
from rrr_drake.verification.cases import Case
from rrr_drake.verification.frame_checks import fd_rows, working_mode_row
from rrr_drake.verification.tolerances import (
    B_TOL,
    FD_SCALE_FLOOR,
    FORCE_BALANCE_TOL,
    HAND_TAU_TOL,
    J_TOL,
    LOOP_ACCELERATION_TOL,
    LOOP_POSITION_TOL,
    LOOP_VELOCITY_TOL,
    REL_FLOOR,
    TAU_TOL,
    acceleration_floor,
    speed_floor,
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
    case: Case,
    *,
    max_samples: int | None = None,
    references: dict | None = None,
    audited: set | None = None,
) -> CaseResult:
    """Run every check of one case.

    Args:
        max_samples: subsample the trajectory to at most this many samples (None: all).
        references: a cache {mechanism: DrakeReference} shared between cases.
        audited: keys of the plant audit rows already reported by earlier cases (updated; see
            :func:`~rrr_drake.verification.audit.audit_rows`); None: report them all.

    Raises:
        RRRError: the case cannot be evaluated (unreachable pose, model error, ...).
    """
    from rrr_drake.dynamics.drives import has_drives, rotor_wrench
    from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques
    from rrr_drake.reference.drake_reference import DrakeReference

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
    v_floor = speed_floor(L, case.time_scale)
    a_floor = acceleration_floor(L, case.time_scale)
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
            scale=max(_peak(v_C), v_floor),
            tol=LOOP_VELOCITY_TOL,
            kind="residual",
            unit="m/s",
            note=f"max |A_i v| with v from the solve A v = 0 (a residual); rel. to the peak "
            f"speed of C_i, {_peak(v_C):.3g} m/s (at least {FD_SCALE_FLOOR:g} x longest link / "
            f"time scale, {v_floor:.3g} m/s)",
        ),
        scaled_error(
            name,
            "loop-acc",
            dr.loop_acceleration_residual,
            scale=max(_peak(a_C), a_floor),
            tol=LOOP_ACCELERATION_TOL,
            kind="residual",
            unit="m/s^2",
            note=f"max |A_i vdot + Adot_i v| with vdot from that solve (a residual); rel. to "
            f"the peak acceleration of C_i, {_peak(a_C):.3g} m/s^2 (at least "
            f"{FD_SCALE_FLOOR:g} x longest link / time scale^2, {a_floor:.3g} m/s^2)",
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
    if traj.evaluator is not None:
        rows += fd_rows(name, traj, ref, dr, time_scale=case.time_scale, length=L)
    points = ref.chain_points(dr.q)
    if case.mechanism_file is not None:  # a case built in code has no file to audit against
        rows += audit_rows(name, ref, case, dr.q, points, wrench=traj.wrench, seen=audited)
    rows.append(working_mode_row(name, _elbow(case), points))
    if case.expect_tau is not None:
        rows.append(_expected_tau_row(case, tau_s, dr.tau))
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


def _elbow(case: Case) -> np.ndarray:
    """The working modes to hold Drake's model to: the file's own, else the mechanism's."""
    return case.mechanism.elbow if case.mechanism_file is None else described_elbow(case)


def _expected_tau_row(case: Case, tau_s: np.ndarray, tau_d: np.ndarray) -> CheckResult:
    """Both formulations' min-norm torques against the case file's ``expect_tau``."""
    want = np.broadcast_to(np.asarray(case.expect_tau, dtype=float), tau_s.shape)
    err = np.maximum(np.abs(tau_s - want), np.abs(tau_d - want)).max(axis=1)
    peak = _peak(want)
    return scaled_error(
        case.name,
        "tau-expected",
        err,
        scale=peak,
        tol=HAND_TAU_TOL,
        unit="N m",
        note=f"screw and Drake min-norm torques against the case file's expect_tau (statics or "
        f"Newton-Euler of the platform by hand from the mechanism file's numbers, see the case "
        f"file); rel. to the peak {peak:.4g} N m",
    )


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
        kind="expectation",
        unit="",
        tol_on="abs",
    )
