"""Rows measured from Drake's frame poses along the trajectory, independent of the reference's
solves: finite differences in time of the chain points, and the working mode.

The positions come from Drake's ``CalcPointsPositions`` at the tree coordinates of the
closed-form IK of the trajectory's pose at t + k h (never from the velocity or acceleration
solve). Points, in the world frame, per chain: O_i (joint i1's axis), B_i (joint i2's axis), the
tip of link i2 and the platform point C_i (the two sides of the ball constraint).
"""

from __future__ import annotations

import math

import numpy as np

from rrr_drake.checks import CheckResult, scaled_error
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.dynamics.kinematics import cross2
from rrr_drake.verification.tolerances import (
    FD_ACCELERATION_TOL,
    FD_SCALE_FLOOR,
    FD_STEP,
    FD_VELOCITY_TOL,
    acceleration_floor,
    speed_floor,
)

#: Offsets (in steps h) of the stencils: central inside the time range, one-sided at its ends.
_CENTRAL = (-2, -1, 0, 1, 2)
_FORWARD = (0, 1, 2, 3, 4, 5)
_WIDTH = 6


def fd_weights(offsets, order: int) -> np.ndarray:
    """Weights w with f^(order)(0) ~ sum_j w_j f(offsets_j h) / h^order (exact on polynomials
    of degree < len(offsets))."""
    o = np.asarray(offsets, dtype=float)
    V = np.array([o**m / math.factorial(m) for m in range(o.size)])
    e = np.zeros(o.size)
    e[order] = 1.0
    return np.linalg.solve(V, e)


def _stencils(t: np.ndarray, h: float, t_range: tuple[float, float] | None):
    """Per sample: offsets (N, 6) and first/second-derivative weights (N, 6) each.

    Samples closer than 2 h to an end of ``t_range`` use the one-sided 6-point stencil that
    stays inside it; the others the 5-point central one (its sixth entry has weight 0).
    """
    N = t.shape[0]
    offs = np.zeros((N, _WIDTH))
    w1, w2 = np.zeros((N, _WIDTH)), np.zeros((N, _WIDTH))
    central = (list(_CENTRAL) + [0], fd_weights(_CENTRAL, 1), fd_weights(_CENTRAL, 2))
    forward = (list(_FORWARD), fd_weights(_FORWARD, 1), fd_weights(_FORWARD, 2))
    backward = ([-o for o in _FORWARD], -forward[1], forward[2])
    for k in range(N):
        if t_range is not None and t[k] - 2 * h < t_range[0]:
            o, a, b = forward
        elif t_range is not None and t[k] + 2 * h > t_range[1]:
            o, a, b = backward
        else:
            o, a, b = central
        offs[k] = o
        w1[k, : len(a)], w2[k, : len(b)] = a, b
    return offs, w1, w2


def _norm_max(e: np.ndarray) -> np.ndarray:
    """(N, ..., 2) in-plane errors -> (N,) largest Euclidean norm per sample."""
    return np.linalg.norm(e, axis=-1).reshape(e.shape[0], -1).max(axis=1)


def fd_rows(
    name: str, traj: Trajectory, ref, dr, *, time_scale: float, length: float
) -> list[CheckResult]:
    """vel-fd, acc-fd for a trajectory with an evaluator.

    (The loop velocity and acceleration by finite differences are not rows: the IK closes every
    loop at every t, so they differ from zero only by the gap that ``loop-pos`` bounds.)

    Args:
        ref: the :class:`~rrr_drake.reference.drake_reference.DrakeReference` of the case.
        dr: its solve along ``traj`` (for the Drake velocities and accelerations of the points
            at the solved v, vdot).
        time_scale: s; the step is FD_STEP times this.
        length: m, the mechanism's longest link: the scales are floored at FD_SCALE_FLOOR of
            length / time_scale (speed) and length / time_scale^2 (acceleration), so that a
            pose at rest (every speed zero) is measured against the motion's own scale.
    """
    h = FD_STEP * time_scale
    N = traj.n_samples
    t_range = (float(traj.t[0]), float(traj.t[-1])) if N > 1 else None
    if t_range is not None and t_range[1] - t_range[0] < 6 * h:
        t_range = None  # a very short range: the evaluator is used on both sides
    offs, w1, w2 = _stencils(traj.t, h, t_range)
    x, _, _ = traj.at((traj.t[:, None] + offs * h).reshape(-1))
    P = ref.chain_points(ref.positions(x, continuous=False))
    S = ref.chain_points(dr.q, dr.v, dr.vdot)
    # The three points (B_i, tip of link i2, C_i) along axis 1, in-plane components only.
    p = np.stack((P.p_WB, P.p_Wtip, P.p_WC), axis=1)[..., :2].reshape(N, _WIDTH, 3, -1, 2)
    vel_fd = np.einsum("nj,nj...->n...", w1, p) / h
    acc_fd = np.einsum("nj,nj...->n...", w2, p) / h**2
    vel = np.stack((S.v_WB, S.v_Wtip, S.v_WC), axis=1)[..., :2]
    acc = np.stack((S.a_WB, S.a_Wtip, S.a_WC), axis=1)[..., :2]
    stencil = f"h = {h:.3g} s ({FD_STEP:.0e} x {time_scale:.3g} s), 5-point central stencil" + (
        ", 6-point one-sided at the ends" if t_range is not None else ""
    )
    pts = "B_i, the tip of link i2 and C_i"
    return [
        scaled_error(
            name,
            "vel-fd",
            _norm_max(vel - vel_fd),
            scale=max(
                float(np.max(np.linalg.norm(vel_fd, axis=-1))),
                speed_floor(length, time_scale),
            ),
            tol=FD_VELOCITY_TOL,
            unit="m/s",
            note=f"Drake's velocities Jv v of {pts} at the reference's solved v against "
            f"finite differences of their positions ({stencil}); rel. to their peak speed (at "
            f"least {FD_SCALE_FLOOR:g} x longest link / time scale)",
        ),
        scaled_error(
            name,
            "acc-fd",
            _norm_max(acc - acc_fd),
            scale=max(
                float(np.max(np.linalg.norm(acc_fd, axis=-1))),
                acceleration_floor(length, time_scale),
            ),
            tol=FD_ACCELERATION_TOL,
            unit="m/s^2",
            note=f"Drake's accelerations Jv vdot + Jdot v of {pts} at the solved v, vdot "
            f"against finite differences of their positions ({stencil}); rel. to their peak "
            f"acceleration (at least {FD_SCALE_FLOOR:g} x longest link / time scale^2)",
        ),
    ]


def working_mode_row(name: str, elbow, points) -> CheckResult:
    """Every chain on every sample in its described working mode, measured on Drake's frames.

    The side of B_i with respect to the directed line O_i -> C_i is the sign of
    (C_i - O_i) x (B_i - O_i) with O_i, B_i the joint axes and C_i the tip of link i2 in
    Drake's model (``points``: :class:`~rrr_drake.reference.drake_reference.ChainPoints` at the
    samples); ``elbow`` (n,) says +1 (left) or -1 (right): the suite passes the mechanism file's own
    values, read without the loader (:func:`~rrr_drake.verification.audit.described_elbow`).
    """
    elbow = np.asarray(elbow, dtype=float)
    d_C = points.p_Wtip[..., :2] - points.p_WO[..., :2]
    d_B = points.p_WB[..., :2] - points.p_WO[..., :2]
    # sin of the angle at O_i from O_i -> C_i to O_i -> B_i, signed by the elbow: > 0 in mode.
    margin = (
        elbow * cross2(d_C, d_B) / (np.linalg.norm(d_C, axis=-1) * np.linalg.norm(d_B, axis=-1))
    )
    wrong = ~(margin > 0.0)
    count = int(np.count_nonzero(wrong))
    k, i = np.unravel_index(int(np.argmin(margin)), margin.shape)
    note = (
        f"side of B_i w.r.t. O_i -> C_i from Drake's joint frames and the tip of link i2 "
        f"against the described elbow {elbow.astype(int).tolist()}: "
        f"{count} of {margin.size} chain-samples in the other mode; smallest margin "
        f"elbow sin(angle C_i O_i B_i) = {margin[k, i]:.3g} (chain {i + 1}, sample {k})"
    )
    return CheckResult(
        name,
        "working-mode",
        float(count),
        count / margin.size,
        0.0,
        count == 0,
        note,
        kind="independent",
        unit="count",
        tol_on="abs",
    )
