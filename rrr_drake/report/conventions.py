"""Report section: conventions, the mechanisms' parameters and the trajectories."""

from __future__ import annotations

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.document import Para, Section, Table
from rrr_drake.report.common import fmt, fmt_desc


def _pair(v) -> str:
    return f"({fmt_desc(v[0])}, {fmt_desc(v[1])})"


def section_conventions(mechs: dict[str, Mechanism], trajs: dict[str, Trajectory]) -> Section:
    """Units and frames, one row per chain and platform, one row per trajectory."""
    s = Section("conventions", "Conventions, mechanisms and trajectories")
    s.blocks.append(
        Para(
            "SI units, radians. World frame W, motion in the x-y plane. Pose x = (x, y, phi) of "
            "the platform origin O'; twist xi_p = (vx, vy, omega) of O'; b = (fx, fy, mz) is the "
            "wrench at O' in W that the motors must supply, J^T tau = b, thetadot = J xi_p. "
            "theta_i1 is the absolute angle of link i1 from the x axis. The screw formulation is "
            "Gao & Zhang (2014) Eq. 1-19; the reference is a Drake MultibodyPlant of the same "
            "mechanism with one ball constraint per loop."
        )
    )
    rows = []
    for key, m in mechs.items():
        for i, c in enumerate(m.chains, start=1):
            l1, l2 = c.link1, c.link2
            rows.append(
                [
                    f"{key} chain {i}",
                    _pair(c.base),
                    _pair(c.attach),
                    f"{c.elbow:+d}",
                    f"{fmt_desc(l1.length)} / {fmt_desc(l2.length)}",
                    f"{fmt_desc(l1.mass)} / {fmt_desc(l2.mass)}",
                    f"{fmt_desc(l1.inertia)} / {fmt_desc(l2.inertia)}",
                    f"{fmt_desc(l1.com)} / {fmt_desc(l2.com)}",
                    "-" if c.torque_limit is None else fmt_desc(c.torque_limit),
                ]
            )
        p = m.platform
        rows.append(
            [
                f"{key} platform",
                "-",
                f"com {_pair(p.com)}",
                "-",
                "-",
                fmt_desc(p.mass),
                fmt_desc(p.inertia),
                "-",
                "-",
            ]
        )
    s.blocks.append(
        Table(
            [
                "element",
                "O_i (m)",
                "C_i in P (m)",
                "elbow",
                "l1 / l2 (m)",
                "m1 / m2 (kg)",
                "I1 / I2 (kg m^2)",
                "com1 / com2 (m)",
                "tau limit (N m)",
            ],
            rows,
            caption="Mechanism parameters (presets; values and their sources in the preset "
            "TOML), to 4 significant digits after rounding to 1e-9 (the presets' trigonometric "
            "round-off, ~1e-17, shows as 0).",
        )
    )
    rows = []
    for key, tr in trajs.items():
        disp = tr.x[-1] - tr.x[0]
        rows.append(
            [
                key,
                str(tr.n_samples),
                fmt_desc(tr.t[-1] - tr.t[0]),
                f"({fmt_desc(disp[0])}, {fmt_desc(disp[1])}, {fmt_desc(disp[2])})",
                fmt(np.abs(tr.xi[:, :2]).max()),
                fmt(np.abs(tr.xi_dot[:, :2]).max()),
            ]
        )
    s.blocks.append(
        Table(
            [
                "trajectory",
                "samples",
                "duration (s)",
                "displacement (m, m, rad)",
                "max |v| (m/s)",
                "max |a| (m/s^2)",
            ],
            rows,
            caption="Trajectories. 'paper': constant 10 g for 0.04 s from rest covers 78.4 mm "
            "(the paper rounds to 80 mm).",
        )
    )
    return s
