"""The compare-formulations report: one self-contained HTML page and a Markdown twin.

Sections: conventions and parameters; formulation agreement per verification case; 3-RRR
against 4-RRR; allocation strategies; workspace conditioning; simulated runs; environment.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrr_drake.document import Figure, Para, Section, Table, figure_png, write_document
from rrr_drake.mechanism import Mechanism, load_mechanism
from rrr_drake.progress import Progress
from rrr_drake.screw import inverse_dynamics, min_norm_torques
from rrr_drake.trajectory import Trajectory
from rrr_drake.trajectory import preset as trajectory_preset


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _g(v: float, digits: int = 4) -> str:
    return f"{v:.{digits}g}"


@dataclass(frozen=True)
class ReportOutcome:
    """What :func:`build_report` wrote and whether every check passed."""

    out_dir: Path
    passed: bool
    failures: list[str]
    files: list[Path]


# ------------------------------------------------------------------ sections


def section_conventions(mechs: dict[str, Mechanism], trajs: dict[str, Trajectory]) -> Section:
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
            rows.append(
                [
                    f"{key} chain {i}",
                    f"({_g(c.base[0])}, {_g(c.base[1])})",
                    f"({_g(c.attach[0])}, {_g(c.attach[1])})",
                    f"{c.elbow:+d}",
                    f"{_g(c.link1.length)} / {_g(c.link2.length)}",
                    f"{_g(c.link1.mass)} / {_g(c.link2.mass)}",
                    f"{_g(c.link1.inertia)} / {_g(c.link2.inertia)}",
                    f"{_g(c.link1.com)} / {_g(c.link2.com)}",
                    "-" if c.torque_limit is None else _g(c.torque_limit),
                ]
            )
        p = m.platform
        rows.append(
            [
                f"{key} platform",
                "-",
                f"com ({_g(p.com[0])}, {_g(p.com[1])})",
                "-",
                "-",
                _g(p.mass),
                _g(p.inertia),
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
            caption="Mechanism parameters (presets; values and their sources in the preset TOML)",
        )
    )
    rows = []
    for key, tr in trajs.items():
        disp = tr.x[-1] - tr.x[0]
        rows.append(
            [
                key,
                str(tr.n_samples),
                _g(tr.t[-1] - tr.t[0]),
                f"({_g(disp[0])}, {_g(disp[1])}, {_g(disp[2])})",
                _g(np.abs(tr.xi[:, :2]).max()),
                _g(np.abs(tr.xi_dot[:, :2]).max()),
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


def _load_verification(verify_json, quick: bool):
    """A VerificationReport (fresh run) or the dict of a ``verify --json`` file."""
    if verify_json is not None:
        import json

        from rrr_drake.errors import InputError

        try:
            data = json.loads(Path(verify_json).read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{verify_json}: cannot read a verify JSON result: {exc}") from None
        if not isinstance(data, dict) or "cases" not in data:
            raise InputError(f"{verify_json}: not a `rrr-drake verify --json` result (no 'cases')")
        return data
    from rrr_drake.verification import run_verification

    return run_verification(quick=quick, progress=False)


def section_agreement(ver) -> tuple[Section, list[str]]:
    """Formulation agreement per case; returns the section and the failed check names."""
    from rrr_drake.checks import CheckResult

    plt = _plt()
    s = Section("agreement", "Formulation agreement: screw theory against Drake")
    if isinstance(ver, dict):
        cases = [
            (
                c["name"],
                c.get("description", ""),
                c.get("n_samples"),
                [CheckResult.from_dict(r) for r in c["checks"]],
                None,
            )
            for c in ver["cases"]
        ]
        tolerances = ver.get("tolerances", {})
        s.blocks.append(
            Para(
                "Read from a verify --json result: the tables are as recorded "
                "there; the time-series plots need a fresh run and are omitted."
            )
        )
    else:
        cases = [(c.name, c.description, c.n_samples, list(c.checks), c) for c in ver.cases]
        tolerances = ver.tolerances
    failures = []
    rows, failed_rows = [], []
    for name, _desc, n, checks, _ in cases:
        for r in checks:
            if not r.passed:
                failures.append(f"{name}/{r.check}")
                failed_rows.append(len(rows))
            rows.append(
                [
                    name,
                    r.check,
                    "" if n is None else str(n),
                    _g(r.max_abs, 3),
                    _g(r.max_rel, 3),
                    _g(r.tol, 3),
                    "PASS" if r.passed else "FAIL",
                ]
            )
    s.blocks.append(
        Para(
            "For every sample of every case: J, b and the min-norm tau of the paper's screw / "
            "virtual-work formulation against the Drake MultibodyPlant reference (loop-constraint "
            "Jacobians, CalcInverseDynamics on the tree, projection on the platform coordinates); "
            "loop-closure residuals; an energy balance that uses neither formulation's dynamics "
            "(motor power against dT/dt of Drake's kinetic energy minus gravity and external "
            "power); and the simulation studies. Relative errors are per sample."
        )
    )
    summary, summary_failed = [], []
    for name, _desc, n, checks, _ in cases:
        by = {r.check: r for r in checks}
        ok = all(r.passed for r in checks)
        if not ok:
            summary_failed.append(len(summary))

        def rel(key, by=by):
            return _g(by[key].max_rel, 2) if key in by else "-"

        loops = [by[k].max_rel for k in ("loop-pos", "loop-vel", "loop-acc") if k in by]
        summary.append(
            [
                name,
                "" if n is None else str(n),
                rel("J"),
                rel("b"),
                rel("tau"),
                rel("energy"),
                _g(max(loops), 2) if loops else "-",
                str(len(checks)),
                "PASS" if ok else "FAIL",
            ]
        )
    s.blocks.append(
        Table(
            [
                "case",
                "samples",
                "J max rel",
                "b max rel",
                "tau max rel",
                "energy max rel",
                "loops max rel",
                "checks",
                "result",
            ],
            summary,
            failed_rows=tuple(summary_failed),
            caption="Per case: largest relative error over the samples (tolerances below)",
        )
    )
    s.blocks.append(
        Table(
            ["case", "check", "samples", "max abs", "max rel", "tol", "result"],
            rows,
            failed_rows=tuple(failed_rows),
            folded=f"every check row ({len(rows)} rows, {len(failed_rows)} failed)",
        )
    )
    if tolerances:
        s.blocks.append(
            Table(
                ["tolerance", "value and reason"],
                [[k, str(v)] for k, v in tolerances.items()],
                caption="Tolerances, as the verification suite states them",
            )
        )
    for name, desc, _n, _checks, res in cases:
        if res is None or res.b_screw is None:
            continue
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.3))
        labels = ("b_fx (N)", "b_fy (N)", "b_mz (N m)")
        for k in range(3):
            ax1.plot(res.t, res.b_screw[:, k], label=f"{labels[k]} screw")
            ax1.plot(res.t, res.b_drake[:, k], "--", label=f"{labels[k]} Drake")
            diff = np.abs(res.b_screw[:, k] - res.b_drake[:, k])
            ax2.semilogy(res.t, np.maximum(diff, 1e-18), label=labels[k])
        ax1.set_xlabel("t (s)")
        ax1.set_ylabel("b")
        ax1.legend(fontsize=7, ncol=2)
        ax1.grid(alpha=0.3)
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel("|b_screw - b_Drake| (N, N m)")
        ax2.set_ylim(1e-18, 1e-8)
        ax2.legend(fontsize=7)
        ax2.grid(alpha=0.3, which="both")
        fig.suptitle(f"{name}: {desc}", fontsize=9)
        s.blocks.append(
            Figure(
                f"b_{name}.png",
                figure_png(fig, dpi=90),
                f"{name}: b of both formulations (left) and their difference "
                "(right, log scale; values below 1e-18 drawn at 1e-18).",
            )
        )
    return s, failures


def section_3v4(mechs: dict[str, Mechanism], traj: Trajectory) -> Section:
    plt = _plt()
    s = Section("rrr3-vs-rrr4", "3-RRR against 4-RRR on the paper trajectory")
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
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
        ax.legend(fontsize=8)
        peak = np.abs(tau).max(axis=0)
        rms = np.sqrt((tau**2).mean(axis=0))
        peaks[key] = peak.max()
        for i in range(m.n):
            rows.append([f"{key} motor {i + 1}", _g(peak[i]), _g(rms[i])])
    axes[0].set_ylabel("tau (N m)")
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


#: Weights of the 'weighted' strategy in the report: motors 2 and 4 count double, to show
#: how W1 moves load between motors (any positive diagonal is allowed).
REPORT_WEIGHTS = (1.0, 2.0, 1.0, 2.0)


#: The loaded preload case of the report: the platform moving in a vertical plane, and a dead
#: band (Eq. 33's tau_min) that the preload must keep every motor out of.
LOADED_GRAVITY = (0.0, -9.81)
LOADED_TAU_MIN = 0.2


def _loaded_preload_figure(mech: Mechanism, traj: Trajectory) -> Figure:
    """mu(t) and tau(t) of the power allocation when the loads are large against the floor."""
    import dataclasses

    from rrr_drake.allocation import allocate

    plt = _plt()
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
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.4))
    a1.plot(traj.t, res.mu, label="mu = B^T tau")
    a1.axhline(0.2, color="C3", ls="--", lw=0.8, label="floor 0.2 N m")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("mu (N m)")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    for i in range(m.n):
        a2.plot(traj.t, res.tau[:, i], label=f"motor {i + 1}")
    a2.set_xlabel("t (s)")
    a2.set_ylabel("tau (N m)")
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    return Figure(
        "allocation_preload_loaded.png",
        figure_png(fig),
        "The preload when the loads matter: the same 6 s move in a vertical plane (gravity "
        f"{LOADED_GRAVITY[1]:g} m/s^2 along y) with a dead band tau_min = {LOADED_TAU_MIN:g} N m "
        "(Eq. 33). mu now rises above the 0.2 N m floor wherever a motor's load would pull it "
        f"into the dead band (mu in [{np.nanmin(res.mu):.3g}, {np.nanmax(res.mu):.3g}] N m; "
        f"{int(np.sum(res.status == 'ok'))}/{traj.n_samples} samples feasible).",
    )


def section_allocation(mech: Mechanism, trajs: dict[str, Trajectory]) -> tuple[Section, str]:
    """Allocation strategies side by side and the paper's Fig. 2-5; returns the solver name."""
    from rrr_drake.allocation import allocate, summarize
    from rrr_drake.figures import figure_data, paper_findings, render_figures

    plt = _plt()
    s = Section("allocation", "Allocation strategies")
    strategies = [
        ("min-norm", {"method": "min-norm"}),
        ("weighted W1 = diag(1, 2, 1, 2)", {"method": "weighted", "weights": REPORT_WEIGHTS}),
        ("min-max (LP)", {"method": "min-max"}),
        ("power, preload >= 0.2, per sample", {"method": "power"}),
        ("power, preload >= 0.2, held pattern", {"method": "power", "hold_pattern": True}),
    ]
    rows, solver = [], ""
    for tname in ("paper", "preload"):
        tr = trajs[tname]
        dyn = inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot, tr.wrench, t=tr.t)
        fig, axes = plt.subplots(1, len(strategies), figsize=(15, 3.2), sharey=True)
        for ax, (label, kw) in zip(axes, strategies):
            res = allocate(mech, dyn.J, dyn.b, dyn.theta_dot, t=tr.t, backend="mp", **kw)
            solver = res.solver
            sm = summarize(res, dyn.theta_dot, tr.t)
            feas = f"{sm['n_samples'] - sm['n_infeasible']}/{sm['n_samples']}"
            peak = sm["peak_abs_tau"]
            rows.append(
                [
                    tname,
                    label,
                    "-" if peak is None else _g(max(peak)),
                    "-" if sm["rms_tau"] is None else _g(max(sm["rms_tau"])),
                    "-" if sm["energy_J"] is None else _g(sm["energy_J"]),
                    str(sum(sm.get("sign_changes", []) or [0])),
                    _g(min(sm["min_abs_tau"])) if sm.get("min_abs_tau") is not None else "-",
                    "-" if sm["mu_min"] is None else f"[{sm['mu_min']:.3g}, {sm['mu_max']:.3g}]",
                    feas,
                    str(sm["n_switches"]),
                ]
            )
            for i in range(mech.n):
                ax.plot(tr.t, res.tau[:, i], label=f"motor {i + 1}")
            ax.set_title(label, fontsize=8)
            ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("tau (N m)")
        axes[0].legend(fontsize=7)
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
    s.blocks.append(_loaded_preload_figure(mech, trajs["preload"]))
    data = figure_data(backend="closed-form")
    for name, fig in render_figures(data).items():
        s.blocks.append(
            Figure(f"paper_{name}", figure_png(fig), f"Paper figure reproduced: {name}")
        )
    findings = paper_findings(
        tau_4rrr=data.tau_4rrr, tau_3rrr=data.tau_3rrr, power=data.power, unbounded=data.unbounded
    )
    s.blocks.append(
        Table(
            ["finding", "paper", "ours", "reproduced", "why"],
            [[f["id"], f["paper"], f["ours"], f["reproduced"], f.get("why", "")] for f in findings],
            caption="The paper's stated findings against our numbers",
        )
    )
    return s, solver


#: Half width of the conditioning map, m: the presets reach about 0.2 m from the centre.
CONDITIONING_HALF_WIDTH = 0.2


def section_conditioning(mechs: dict[str, Mechanism], *, resolution: int) -> Section:
    from rrr_drake.workspace import conditioning_map

    plt = _plt()
    s = Section("conditioning", "Workspace conditioning")
    maps = {
        k: conditioning_map(m, half_width=CONDITIONING_HALF_WIDTH, resolution=resolution)
        for k, m in mechs.items()
    }
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    sing = maps["3rrr"]
    rows = []
    for ax, key in zip(axes, ("3rrr", "4rrr")):
        cm = maps[key]
        im = ax.pcolormesh(
            cm.xs * 1e3,
            cm.ys * 1e3,
            np.log10(cm.cond),
            vmin=1,
            vmax=4,
            cmap="viridis",
            shading="auto",
        )
        ax.contour(
            sing.xs * 1e3, sing.ys * 1e3, sing.det_Jx, levels=[0.0], colors="red", linewidths=1.2
        )
        ax.set_title(f"{key}: log10 cond(J), phi = 0 (red: 3-RRR det J_x = 0)")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_aspect("equal")
        fig.colorbar(im, ax=ax, shrink=0.8)
        finite = np.isfinite(cm.cond)
        rows.append(
            [
                key,
                _g(np.nanmin(cm.cond)),
                _g(np.nanmedian(cm.cond)),
                _g(np.nanmax(cm.cond)),
                _g(np.nanmin(cm.sigma_min_Jx)),
                f"{100 * finite.mean():.1f} %",
            ]
        )
    s.blocks.append(
        Figure(
            "conditioning_map.png",
            figure_png(fig),
            "Condition number of J over the workspace at phi = 0; the red curves "
            "are the parallel singularities of the 3-RRR (det J_x = 0).",
        )
    )
    s.blocks.append(
        Table(
            ["mechanism", "min cond(J)", "median", "max", "min sigma_min(J_x)", "reachable"],
            rows,
            caption="Over the map grid. The 4-RRR's J_x keeps full rank where the 3-RRR's drops: "
            "its smallest singular value stays away from zero.",
        )
    )
    return s


def section_simulation(out_dir: Path, *, quick: bool, animations: bool) -> Section:
    """Simulated runs: tracking, loop gap, convergence in h, preload, animations."""
    from rrr_drake.document import Link
    from rrr_drake.sim_studies import study_data

    plt = _plt()
    s = Section("simulation", "Simulated runs in Drake")
    d = study_data(quick=quick)
    tr, cv, ds = d["tracking"], d["convergence"], d["disturbance"]
    s.blocks.append(
        Para(
            "The allocated torques drive Drake's discrete (SAP) simulation of the closed-chain "
            "mechanism (the project's SDF, one ball constraint per loop), started from a "
            "loop-consistent state. 4-RRR preset, paper trajectory (10 g for 0.04 s)."
        )
    )
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.5))
    axes[0].plot(tr["t"] * 1e3, tr["error"] * 1e3, label="computed-torque, position error")
    axes[0].plot(
        tr["t"] * 1e3,
        np.full_like(tr["t"], tr["predicted_error"]) * 1e3,
        "--",
        label="predicted a h / w",
    )
    axes[0].set_xlabel("t (ms)")
    axes[0].set_ylabel("|p - p_ref| (mm)")
    axes[0].set_title(f"tracking at h = {tr['h']:g} s")
    axes[0].legend(fontsize=8)
    axes[0].grid(alpha=0.3)
    axes[1].plot(tr["t"] * 1e3, tr["loop_gap"] * 1e6, label="largest loop gap")
    axes[1].plot(tr["t"] * 1e3, tr["predicted_gap"] * 1e6, "--", label="predicted h^2 |a_rel|")
    axes[1].axhline(1.0, color="red", lw=0.8, label="1 um target")
    axes[1].set_xlabel("t (ms)")
    axes[1].set_ylabel("gap (um)")
    axes[1].legend(fontsize=8)
    axes[1].grid(alpha=0.3)
    s.blocks.append(
        Figure(
            "sim_tracking.png",
            figure_png(fig),
            "Computed-torque run: tracking error and loop-closure gap.",
        )
    )
    gap = float(np.max(tr["loop_gap"]))
    s.blocks.append(
        Table(
            ["measure", "value"],
            [
                ["max position error (mm)", _g(float(np.max(tr["error"])) * 1e3)],
                ["max orientation error (rad)", _g(float(np.max(np.abs(tr["orientation_error"]))))],
                ["max loop gap (um)", _g(gap * 1e6)],
                ["real-time factor", _g(tr["realtime_factor"], 3)],
            ],
            caption="Computed-torque at h = 1e-4 s. The gap is SAP's constraint compliance, "
            "h^2 times the relative tip acceleration (Drake 1.51 fixes the ball constraint's "
            "relaxation time at one step)"
            + ("; it exceeds the 1 um target." if gap > 1e-6 else "."),
        )
    )
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(cv["h"], np.asarray(cv["max_error"]) * 1e3, "o-", label="feedforward max error")
    ax.loglog(cv["h"], np.asarray(cv["leading_term"]) * 1e3, "--", label="a h T / 2")
    ax.loglog(
        cv["h"], np.asarray(cv["max_loop_gap"]) * 1e3, "s-", label="max loop gap (second order)"
    )
    ax.set_xlabel("h (s)")
    ax.set_ylabel("error, gap (mm)")
    ax.set_title(
        f"convergence: observed order {cv['order']:.3f} (predicted {cv['predicted_order']:g})"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    s.blocks.append(
        Figure(
            "sim_convergence.png",
            figure_png(fig),
            "Feedforward tracking error against the time step.",
        )
    )
    s.blocks.append(
        Table(
            ["h (s)", "max error (mm)", "a h T / 2 (mm)", "max loop gap (um)"],
            [
                [_g(h), _g(e * 1e3), _g(lt * 1e3), _g(g * 1e6)]
                for h, e, lt, g in zip(
                    cv["h"], cv["max_error"], cv["leading_term"], cv["max_loop_gap"]
                )
            ],
            caption="First order predicted: each torque is held over its step (zero-order hold) "
            "and SAP's time stepping is first order.",
        )
    )
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(ds["t"] * 1e3, ds["deviation"] * 1e3, label="computed-torque, simulated")
    ax.plot(ds["t"] * 1e3, ds["predicted"] * 1e3, "--", label="linear error dynamics")
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("deviation (mm)")
    p = ds["pulse"]
    ax.set_title(
        f"wrench pulse {p['wrench']} for {p['duration'] * 1e3:g} ms at {p['start'] * 1e3:g} ms"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    s.blocks.append(
        Figure(
            "sim_disturbance.png",
            figure_png(fig),
            f"Disturbance rejection: peak {ds['peak'] * 1e3:.4g} mm, back "
            f"below 10 % of the peak {ds['recovery_time'] * 1e3:.3g} ms after "
            "the pulse.",
        )
    )
    if "preload" in d:
        pl = d["preload"]
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(pl["t"], pl["mu_plan"], label="planned mu")
        ax.plot(pl["t"], pl["mu"], "--", label="measured mu = B(x)^T u")
        ax.plot(pl["t"], pl["mu_reaction"], ":", label="from Drake's reaction forces")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("mu (N m)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        s.blocks.append(
            Figure(
                "sim_preload.png",
                figure_png(fig),
                "Preload trajectory, power allocation: preload in the "
                f"simulation against the plan; motor sign changes "
                f"{list(pl['sign_changes'])}.",
            )
        )
    if animations:
        from rrr_drake.io import atomic_write_text
        from rrr_drake.simulation import export_html, simulate

        mech = load_mechanism("4rrr")
        traj = trajectory_preset("paper")
        for ctrl in ("feedforward", "computed-torque"):
            res = simulate(mech, traj, controller=ctrl)
            html_text, _ = export_html(mech, res)
            name = f"run_{ctrl}.html"
            atomic_write_text(out_dir / name, html_text)
            s.blocks.append(Link(name, f"Meshcat animation of the {ctrl} run (plays offline)"))
    return s


def section_environment(extra: dict[str, str] | None = None) -> Section:
    from rrr_drake.bench import machine_info, versions

    m = machine_info()
    rows = [["date", _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")]]
    rows += [[k, v] for k, v in versions().items()]
    rows.append(["machine", f"{m['cpu']}, {m['cores']} cores"])
    for k, v in (extra or {}).items():
        rows.append([k, v])
    s = Section("environment", "Environment")
    s.blocks.append(Table(["what", "value"], rows))
    return s


# ------------------------------------------------------------------ driver


def build_report(
    out_dir: str | Path,
    *,
    quick: bool = False,
    verify_json: str | Path | None = None,
    progress: bool | None = None,
    animations: bool = True,
) -> ReportOutcome:
    """Run what the report needs and write ``out_dir/index.html``, ``report.md`` and PNGs."""
    out_dir = Path(out_dir)
    verification = _load_verification(verify_json, quick) if verify_json is not None else None
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from rrr_drake.errors import InputError

        raise InputError(f"--out {out_dir}: cannot create the directory: {exc.strerror}") from None
    mechs = {k: load_mechanism(k) for k in ("3rrr", "4rrr")}
    trajs = {k: trajectory_preset(k) for k in ("paper", "preload", "circle")}
    sections: list[Section] = []
    failures: list[str] = []
    extra_env: dict[str, str] = {}

    def agreement():
        ver = verification if verification is not None else _load_verification(None, quick)
        sec, failed = section_agreement(ver)
        failures.extend(failed)
        return sec

    def allocation():
        sec, solver = section_allocation(mechs["4rrr"], trajs)
        extra_env["allocation solver"] = solver
        return sec

    steps = [
        ("conventions", lambda: section_conventions(mechs, trajs)),
        ("agreement", agreement),
        ("3-RRR vs 4-RRR", lambda: section_3v4(mechs, trajs["paper"])),
        ("allocation", allocation),
        ("conditioning", lambda: section_conditioning(mechs, resolution=61 if quick else 161)),
        ("simulation", lambda: section_simulation(out_dir, quick=quick, animations=animations)),
    ]
    with Progress(len(steps) + 1, "report", enabled=progress) as bar:
        for _, fn in steps:
            sections.append(fn())
            bar.update()
        sections.append(section_environment(extra_env))
        bar.update()
    passed = not failures
    banner = Para(
        "All checks passed."
        if passed
        else f"{len(failures)} check(s) FAILED: " + "; ".join(failures[:10]),
        css="banner-pass" if passed else "banner-fail",
    )
    files = write_document(out_dir, "rrr_drake: compare-formulations report", banner, sections)
    return ReportOutcome(out_dir, passed, failures, files)
