"""Report section: the allocation strategies side by side, and the paper's Fig. 2-5."""

from __future__ import annotations

import dataclasses

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.document import Figure, Para, Section, Table, figure_png
from rrr_drake.dynamics.screw import inverse_dynamics
from rrr_drake.report.common import fmt
from rrr_drake.studies.figures import legend_outside, pyplot

#: Weights of the 'weighted' strategy in the report: motors 2 and 4 count double, to show
#: how W1 moves load between motors (any positive diagonal is allowed).
REPORT_WEIGHTS = (1.0, 2.0, 1.0, 2.0)

#: The loaded preload case of the report: the platform moving in a vertical plane, and a dead
#: band (Eq. 33's tau_min) that the preload must keep every motor out of.
LOADED_GRAVITY = (0.0, -9.81)
LOADED_TAU_MIN = 0.2

#: The MathematicalProgram backend's own answers against the closed form, as the ``certificate``
#: of an allocation summary (:func:`rrr_drake.allocation.summarize` of an ``mp`` result)
#: carries them: (column header, certificate key). Shown when a summary has a certificate.
MP_CERTIFICATE = (
    ("max |tau_mp - tau_cf| (N m)", "max_tau_gap_N_m"),
    ("worst cost gap", "max_cost_gap"),
    ("feasibility disagreements", "n_disagreements"),
    ("sub-problems compared", "n_subproblems"),
)


_STRATEGIES = (
    ("min-norm", {"method": "min-norm"}),
    ("weighted W1 = diag(1, 2, 1, 2)", {"method": "weighted", "weights": REPORT_WEIGHTS}),
    ("min-max (LP)", {"method": "min-max"}),
    ("power, preload >= 0.2 N m, per sample", {"method": "power"}),
    ("power, preload >= 0.2 N m, held pattern", {"method": "power", "hold_pattern": True}),
)
#: Panels of the strategy figure that share a y-axis when the scales differ: the strategies
#: without a preload carry only the move's load (about 1 mN m on the preload move), the preload
#: ones about 0.1 N m, so one shared scale would flatten the first group.
_SCALE_GROUPS = ((0, 1, 2), (3, 4))
#: Above this ratio of the groups' peak |tau| the groups get a y-scale each; below it every
#: panel shares one, so that equal heights mean equal torques.
_SCALE_RATIO = 10.0


def scale_groups(peaks: list[float]) -> tuple[tuple[int, ...], ...]:
    """The panels that share a y-axis, given each panel's peak |tau|: the
    :data:`_SCALE_GROUPS` when their peaks differ by more than :data:`_SCALE_RATIO`, else one
    group of all."""
    top = [max(peaks[k] for k in g) for g in _SCALE_GROUPS]
    if max(top) > _SCALE_RATIO * max(min(top), 1e-300):
        return _SCALE_GROUPS
    return (tuple(range(len(peaks))),)


def mp_certificate_cells(summary: dict) -> list[str]:
    """The :data:`MP_CERTIFICATE` figures of one summary, ``"-"`` where one is absent."""
    cert = summary.get("certificate") or {}
    cells = []
    for _, key in MP_CERTIFICATE:
        v = cert.get(key)
        cells.append("-" if v is None else str(v) if isinstance(v, int) else fmt(v, 3))
    if cert.get("cost_unit") and cells[1] != "-":
        cells[1] += f" {cert['cost_unit']}"
    return cells


def _disagreements(label: str, summary: dict) -> list[list[str]]:
    """One row per listed feasibility disagreement of a summary's certificate."""
    cert = summary.get("certificate") or {}
    return [
        [
            label,
            str(d.get("pattern", "")),
            fmt(d.get("t", float("nan"))),
            str(d.get("mp", "")),
            str(d.get("closed_form", "")),
        ]  # fmt: skip
        for d in cert.get("disagreements") or []
    ]


def _loaded_preload_figure(mech: Mechanism, traj: Trajectory) -> Figure:
    """mu(t) and tau(t) of the power allocation when the loads are large against the floor."""
    from rrr_drake.allocation import allocate

    plt = pyplot()
    m = dataclasses.replace(mech, gravity=LOADED_GRAVITY, name=f"{mech.name} (vertical)")
    dyn = inverse_dynamics(m, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    res = allocate(
        m,
        dyn.J,
        dyn.b,
        dyn.theta_dot,
        method="power",
        tau_min=LOADED_TAU_MIN,
        backend="closed-form",
        t=traj.t,
    )
    floor = res.preload[0]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 3.4))
    a1.plot(traj.t, res.mu, label="mu = B^T tau")
    a1.axhline(floor, color="C3", ls="--", lw=0.8, label=f"floor {floor:g} N m")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("mu (N m)")
    legend_outside(a1)
    a1.grid(alpha=0.3)
    for i in range(m.n):
        a2.plot(traj.t, res.tau[:, i], label=f"motor {i + 1}")
    a2.set_xlabel("t (s)")
    a2.set_ylabel("tau (N m)")
    legend_outside(a2)
    a2.grid(alpha=0.3)
    fig.tight_layout()
    return Figure(
        "allocation_preload_loaded.png",
        figure_png(fig),
        "The preload when the loads matter: the same 6 s move in a vertical plane (gravity "
        f"{LOADED_GRAVITY[1]:g} m/s^2 along y) with a dead band tau_min = {LOADED_TAU_MIN:g} N m "
        f"(Eq. 33). mu now rises above the {floor:g} N m floor wherever a motor's load would "
        f"pull it into the dead band (mu in [{np.nanmin(res.mu):.3g}, {np.nanmax(res.mu):.3g}] "
        f"N m; {int(np.sum(res.status == 'ok'))}/{traj.n_samples} samples feasible).",
    )


def section_allocation(mech: Mechanism, trajs: dict[str, Trajectory]) -> tuple[Section, str]:
    """Allocation strategies side by side and the paper's Fig. 2-5; returns the solver name."""
    from rrr_drake.allocation import allocate, summarize
    from rrr_drake.studies.figures import (
        COUNTERPART_TRAJECTORY,
        FIG45_TAU_MIN,
        FIG45_TRAJECTORY,
        figure_data,
        paper_findings,
        render_figures,
    )

    plt = pyplot()
    s = Section("allocation", "Allocation strategies")
    rows, certs, listed, solver = [], [], [], ""
    for tname in ("paper", "preload"):
        tr = trajs[tname]
        dyn = inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot, tr.wrench, t=tr.t)
        fig, axes = plt.subplots(1, len(_STRATEGIES), figsize=(16, 3.4))
        peaks = []
        for ax, (label, kw) in zip(axes, _STRATEGIES):
            res = allocate(mech, dyn.J, dyn.b, dyn.theta_dot, t=tr.t, backend="mp", **kw)
            solver = res.solver
            sm = summarize(res, dyn.theta_dot, tr.t)
            peak = sm["peak_abs_tau"]
            rows.append(
                [
                    tname,
                    label,
                    "-" if peak is None else fmt(max(peak)),
                    "-" if sm["rms_tau"] is None else fmt(max(sm["rms_tau"])),
                    "-" if sm["energy_J"] is None else fmt(sm["energy_J"]),
                    str(sum(sm.get("sign_changes") or [0])),
                    fmt(min(sm["min_abs_tau"])) if sm.get("min_abs_tau") is not None else "-",
                    "-" if sm["mu_min"] is None else f"[{sm['mu_min']:.3g}, {sm['mu_max']:.3g}]",
                    f"{sm['n_samples'] - sm['n_infeasible']}/{sm['n_samples']}",
                    str(sm["n_switches"]),
                ]
            )
            certs.append((rows[-1][:2], mp_certificate_cells(sm), "certificate" in sm))
            listed += _disagreements(f"{tname} / {label}", sm)
            peaks.append(float(np.nanmax(np.abs(res.tau))) if np.any(np.isfinite(res.tau)) else 0)
            for i in range(mech.n):
                ax.plot(tr.t, res.tau[:, i], label=f"motor {i + 1}")
            ax.set_title(label, fontsize=9)
            ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
        for group in scale_groups(peaks):
            for k in group[1:]:
                axes[k].sharey(axes[group[0]])
            axes[group[0]].set_ylabel("tau (N m)")
        legend_outside(axes[-1])
        fig.tight_layout()
        s.blocks.append(
            Figure(
                f"allocation_{tname}.png",
                figure_png(fig, dpi=90),
                f"4-RRR torques of each strategy on the '{tname}' trajectory.",
            )
        )
    s.blocks.insert(
        0,
        Para(
            f"4-RRR preset; every strategy through Drake's MathematicalProgram (solver {solver}), "
            "bounds 0 <= s_i tau_i <= torque limit for the bounded ones. Energy: sum over motors "
            "of the integral of |tau_i thetadot_i| dt (no regeneration). Sign changes: total over "
            "the motors (each is a gear crossing its backlash). Switches: pattern changes in hold "
            "mode."
        ),
    )
    s.blocks.append(
        Table(
            [
                "trajectory",
                "strategy",
                "peak |tau| (N m)",
                "max RMS tau (N m)",
                "energy (J)",
                "sign changes",
                "smallest |tau| (N m)",
                "preload range (N m)",
                "feasible samples",
                "switches",
            ],
            rows,
        )
    )
    if any(has for *_, has in certs):
        s.blocks.append(
            Table(
                ["trajectory", "strategy"] + [h for h, _ in MP_CERTIFICATE],
                [head + cells for head, cells, _ in certs],
                caption="The MathematicalProgram's own answers (its status decides feasibility, "
                "its torques are used as returned) against the closed form, a separate "
                "certificate over every sample x sign pattern sub-problem: the raw torque gap "
                "and the worst cost gap where both call it feasible, and the number of "
                "sub-problems on which their feasibility verdicts disagree.",
            )
        )
    if listed:
        s.blocks.append(
            Table(
                ["trajectory / strategy", "pattern", "t (s)", "MathematicalProgram", "closed form"],
                listed,
                caption="Every listed feasibility disagreement between the two backends",
            )
        )
    s.blocks.append(_loaded_preload_figure(mech, trajs["preload"]))
    data = figure_data(backend="closed-form")
    for name, fig in render_figures(data).items():
        s.blocks.append(
            Figure(f"paper_{name}", figure_png(fig), f"Paper figure reproduced: {name}")
        )
    findings = paper_findings(
        tau_4rrr=data.tau_4rrr,
        tau_3rrr=data.tau_3rrr,
        reproduction=data.reproduction,
        counterpart=data.counterpart,
        unbounded=data.unbounded,
    )

    def counterpart(f, key):
        return f["counterpart"][key] if "counterpart" in f else "-"

    s.blocks.append(
        Table(
            ["finding", "paper", "ours", "reproduced", "tau_min = 0", "there", "reason there"],
            [
                [
                    f["id"],
                    f["paper"],
                    f["ours"],
                    f"{f['reproduced']} ({f['figures']})" + (f": {f['why']}" if f["why"] else ""),
                    counterpart(f, "ours"),
                    counterpart(f, "reproduced"),
                    counterpart(f, "why"),
                ]
                for f in findings
            ],
            caption=f"The paper's stated findings against our numbers. Fig. 4-5 are reproduced "
            f"on the '{FIG45_TRAJECTORY}' move with a dead band tau_min = {FIG45_TAU_MIN:g} N m "
            "(Eq. 33), the internal force in the paper's orientation of B (mu' = -mu); the "
            f"tau_min = 0 counterpart is the '{COUNTERPART_TRAJECTORY}' move with the same "
            "floor, and its reason says why no setting without a dead band gives them.",
        )
    )
    return s, solver
