"""Report section: 3-RRR against 4-RRR on the paper trajectory."""

from __future__ import annotations

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.document import Figure, Para, Section, Table, figure_png
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques
from rrr_drake.report.common import fmt
from rrr_drake.studies.figures import legend_outside, pyplot


def section_3v4(mechs: dict[str, Mechanism], traj: Trajectory) -> Section:
    """Motor torques of both presets, peak and RMS per motor, and the paper's claim."""
    plt = pyplot()
    s = Section("rrr3-vs-rrr4", "3-RRR against 4-RRR on the paper trajectory")
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    rows = []
    peaks = {}
    for ax, key in zip(axes, ("3rrr", "4rrr")):
        m = mechs[key]
        dyn = inverse_dynamics(m, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
        tau = min_norm_torques(dyn.J, dyn.b)
        for i in range(m.n):
            ax.plot(traj.t * 1e3, tau[:, i], label=f"motor {i + 1}")
        ax.set_title(f"{key}: {'unique J^-T b' if m.n == 3 else 'min-norm (J^T)^+ b'}")
        ax.set_xlabel("t (ms)")
        ax.grid(alpha=0.3)
        legend_outside(ax)
        peak = np.abs(tau).max(axis=0)
        rms = np.sqrt((tau**2).mean(axis=0))
        peaks[key] = peak.max()
        for i in range(m.n):
            rows.append([f"{key} motor {i + 1}", fmt(peak[i]), fmt(rms[i])])
    axes[0].set_ylabel("tau (N m)")
    fig.tight_layout()
    s.blocks.append(
        Figure(
            "torques_3rrr_vs_4rrr.png",
            figure_png(fig),
            "Motor torques on the paper trajectory (10 g along +x for 0.04 s).",
        )
    )
    s.blocks.append(Table(["motor", "peak |tau| (N m)", "RMS tau (N m)"], rows))
    red = 100.0 * (1.0 - peaks["4rrr"] / peaks["3rrr"])
    s.blocks.append(
        Para(
            f"Paper's claim (Sec. 3.1, Fig. 2-3): the peak single-motor torque of the optimised "
            f"4-RRR is lower than that of the 3-RRR. Our number: peak {peaks['4rrr']:.4g} N m "
            f"(4-RRR) against {peaks['3rrr']:.4g} N m (3-RRR), a reduction of {red:.1f} %: "
            + ("the claim holds." if red > 0 else "the claim does NOT hold for these presets.")
        )
    )
    return s
