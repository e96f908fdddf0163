"""Figures of a retimed motion: the phase plane (s' against s) and the torques against limits."""

from __future__ import annotations

import numpy as np

from rrr_drake.dynamics.drives import has_drives, motor_torque_limits, motor_torques
from rrr_drake.retime.solve import RetimeResult


def switching_points(result: RetimeResult) -> np.ndarray:
    """Indices of the grid points where s'' changes sign (acceleration <-> deceleration)."""
    u = result.u[:-1]
    sign = np.sign(np.where(np.abs(u) > 1e-9 * np.abs(u).max(), u, 0.0))
    nz = np.flatnonzero(sign)
    return nz[1:][np.diff(sign[nz]) != 0]


def phase_plane(ax, results: dict[str, RetimeResult]) -> None:
    """s' against s (mm of arc, mm/s) for each labelled result, with its velocity limit curve
    (the largest s' any s'' admits, from toppra's feasible sets) and switching points."""
    from rrr_drake.retime.topp_ra import velocity_limit

    top = 1.6e3 * max(float(np.max(r.sd)) for r in results.values())
    for i, (label, r) in enumerate(results.items()):
        color = f"C{i}"
        s_mm = 1e3 * r.path.s
        ax.plot(s_mm, 1e3 * r.sd, color=color, label=f"{label}: T = {1e3 * r.time:.2f} ms")
        mvc = velocity_limit(r.projection, r.path.s)
        finite = np.isfinite(mvc)
        if finite.any() and 1e3 * mvc[finite].min() < top:
            ax.plot(s_mm[finite], 1e3 * mvc[finite], color=color, ls="--", lw=1,
                    label=f"{label}: velocity limit curve")  # fmt: skip
        k = switching_points(r)
        ax.plot(s_mm[k], 1e3 * r.sd[k], "o", color=color, mfc="none", label=f"{label}: switching")
    ax.set_xlabel("arc parameter s (mm)")
    ax.set_ylabel("path speed s' (mm/s)")
    ax.set_ylim(0, top)
    ax.legend(fontsize=7)


def torques_against_limits(ax_out, ax_motor, mech, result: RetimeResult, tau: np.ndarray) -> None:
    """Output torques tau (K, n) along the motion, N m, with the limits; with drives also the
    motor-shaft torques (``ax_motor``, None to skip) against ``motor_torque_limit``."""
    t_ms = 1e3 * result.t[: tau.shape[0]]
    for i in range(mech.n):
        ax_out.plot(t_ms, tau[:, i], color=f"C{i}", label=f"motor {i + 1}")
        lim = mech.torque_limits[i]
        if np.isfinite(lim):
            ax_out.axhline(lim, color=f"C{i}", ls=":", lw=0.8)
            ax_out.axhline(-lim, color=f"C{i}", ls=":", lw=0.8)
    ax_out.set_xlabel("t (ms)")
    ax_out.set_ylabel("output torque tau_i (N m)")
    ax_out.legend(fontsize=7)
    if ax_motor is None or not has_drives(mech):
        return
    tr = result.trajectory
    from rrr_drake.dynamics.screw import inverse_dynamics

    dyn = inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot, tr.wrench)
    K = tau.shape[0]
    tau_m = motor_torques(mech, tau, dyn.theta_dot[:K], dyn.theta_ddot[:K])
    L = motor_torque_limits(mech)
    for i in range(mech.n):
        ax_motor.plot(t_ms, tau_m[:, i], color=f"C{i}", label=f"motor {i + 1}")
        if np.isfinite(L[i]):
            ax_motor.axhline(L[i], color=f"C{i}", ls=":", lw=0.8)
            ax_motor.axhline(-L[i], color=f"C{i}", ls=":", lw=0.8)
    ax_motor.set_xlabel("t (ms)")
    ax_motor.set_ylabel("motor-shaft torque tau_motor_i (N m)")


def torques_figure(mech, result: RetimeResult, *, title: str):
    """A figure of the motion's torques against their limits: output (left), motor shaft
    (right), from the convex programme's torques on the same stages."""
    import matplotlib.pyplot as plt

    from rrr_drake.retime.convex import solve_convex

    tau = solve_convex(result.constraints, result.path.s).tau
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.6, 3.8))
    torques_against_limits(ax1, ax2, mech, result, tau)
    ax1.set_title(f"{title}: output")
    ax2.set_title("motor shaft (dotted: limits)")
    fig.tight_layout()
    return fig
