"""Report section: the simulated runs in Drake (tracking, loop gap, convergence in h, the
disturbance response, the preload, the decay of an initial offset, and the replays)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrr_drake.document import Figure, Link, Para, Section, Table, figure_png
from rrr_drake.report.common import fmt, plain
from rrr_drake.studies.figures import legend_outside, pyplot

#: Scale of the preload plot's axis: mu - mu_min is shown in nN m (1e-9 N m). On the preload
#: move the plan holds mu on its floor and the simulated preload stays within ~1 nN m of it.
PRELOAD_AXIS_SCALE = 1.0e-9


@dataclass(frozen=True)
class DecayRun:
    """The error of one controller's run started off the plan.

    Attributes:
        controller: its name.
        t: times, s.
        error_x: x - x_ref, m.
        error_y: y - y_ref, m.
        error_phi: phi - phi_ref, rad.
    """

    controller: str
    t: np.ndarray
    error_x: np.ndarray
    error_y: np.ndarray
    error_phi: np.ndarray

    def error(self, axis: str) -> np.ndarray:
        """The error along ``axis`` (one of :data:`DECAY_AXES`' names)."""
        return getattr(self, f"error_{axis}")


#: The controller the decay check holds to the closed form; any other run is for comparison.
CHECKED = "computed-torque"

#: The pose axes of a decay run and their units, in the order of the offset e0.
DECAY_AXES = (("x", "m"), ("y", "m"), ("phi", "rad"))


def decay_runs(histories: Mapping) -> list[DecayRun]:
    """The runs of an offset-decay study: ``histories`` has ``t`` (s from the start) and, per
    controller, a dict whose ``error`` is x - x_ref, y - y_ref, phi - phi_ref, (K, 3)."""
    t = np.asarray(histories["t"], dtype=float)
    return [
        DecayRun(name, t, *np.asarray(v["error"], dtype=float).T)
        for name, v in histories.items()
        if isinstance(v, Mapping) and "error" in v
    ]


def _offset_axes(e0) -> list[tuple[str, str, float]]:
    """(name, unit, e0) of each axis the run starts off: an axis with e0 = 0 has no decay."""
    e0 = np.asarray(e0, dtype=float)
    return [(n, u, float(e)) for (n, u), e in zip(DECAY_AXES, e0, strict=True) if e != 0.0]


def decay_figure(runs: Sequence[DecayRun], *, w: float, e0):
    """The matplotlib Figure of :func:`decay_blocks`: each run's error / e0 against the closed
    form (top), their difference in % of e0 with the check's band (bottom), one column per
    axis x, y, phi the run starts off."""
    from rrr_drake.studies.sim_studies import DECAY_TOL
    from rrr_drake.studies.sim_studies import critically_damped_decay as decay

    axes_e0 = _offset_axes(e0)
    plt = pyplot()
    fig, axes = plt.subplots(
        2, len(axes_e0), figsize=(4 + 4 * len(axes_e0), 6.3), sharex=True, sharey="row",
        squeeze=False,
    )  # fmt: skip
    t_ref = max(runs, key=lambda r: r.t[-1]).t
    for col, (comp, unit, e0c) in enumerate(axes_e0):
        top, bottom = axes[0, col], axes[1, col]
        top.plot(t_ref * 1e3, decay(t_ref, w), "k--", lw=1.0,
                 label="(1 + w t) exp(-w t)")  # fmt: skip
        for r in runs:
            e = r.error(comp)
            top.plot(r.t * 1e3, e / e0c, label=r.controller)
            bottom.plot(r.t * 1e3, 100 * (e - e0c * decay(r.t, w)) / e0c,
                        label=r.controller)  # fmt: skip
        for lim in (-DECAY_TOL, DECAY_TOL):
            bottom.axhline(100 * lim, color="C3", ls=":", lw=0.8,
                           label=f"±{100 * DECAY_TOL:g} %: {CHECKED}'s check"
                           if lim > 0 else None)  # fmt: skip
        top.set_title(f"{comp} - {comp}_ref, e0 = {e0c:g} {unit}")
        bottom.set_xlabel("t (ms)")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("error / e0 (1)")
    axes[1, 0].set_ylabel("(error - closed form) / e0 (%)")
    legend_outside(axes[0, -1])
    legend_outside(axes[1, -1])
    others = sorted({r.controller for r in runs} - {CHECKED})
    fig.suptitle(
        f"the ±{100 * DECAY_TOL:g} % band is the check on {CHECKED} (sim-ct-decay)"
        + (f"; {', '.join(others)} drawn for comparison" if others else ""),
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def decay_blocks(runs: Sequence[DecayRun], *, w: float, e0) -> list:
    """Each run's error against the closed-form decay: a figure and a table of deviations.

    The closed form is :func:`rrr_drake.studies.sim_studies.critically_damped_decay`, the band the
    simulation's check allows :data:`rrr_drake.studies.sim_studies.DECAY_TOL` (of e0).

    Args:
        runs: one per controller (e.g. computed-torque and feedforward-pd).
        w: the closed loop's natural frequency, rad/s.
        e0: the initial offset in x (m), y (m) and phi (rad); an axis with e0 = 0 is left out.
    """
    from rrr_drake.studies.sim_studies import DECAY_TOL
    from rrr_drake.studies.sim_studies import critically_damped_decay as decay

    axes_e0 = _offset_axes(e0)
    fig = decay_figure(runs, w=w, e0=e0)
    rows = []
    for r in runs:
        devs = [
            float(np.max(np.abs(r.error(n) - e0c * decay(r.t, w))) / abs(e0c))
            for n, _, e0c in axes_e0
        ]
        rows.append(
            [r.controller, *(f"{100 * d:.3g} %" for d in devs)]
            + ["yes" if max(devs) <= DECAY_TOL else "no"]
        )
    return [
        Figure(
            "sim_decay.png",
            figure_png(fig),
            f"Runs started off the plan by e0: the error against the critically damped decay "
            f"e0 (1 + w t) exp(-w t), w = {w:.4g} rad/s.",
        ),
        Table(
            ["controller"]
            + [f"max |e_{n} - closed form| / e0" for n, _, _ in axes_e0]
            + [f"within {100 * DECAY_TOL:g} %"],
            rows,
            caption="Largest deviation from the closed form over every step, relative to e0. "
            f"The check sim-ct-decay holds computed-torque within {100 * DECAY_TOL:g} %; "
            "feedforward-pd, drawn for comparison, keeps the plan's inverse dynamics and a PD "
            "scaled by the planned inertia, so its error follows the closed form only "
            "approximately.",
        ),
    ]


def plot_preload_deviation(ax, pl: dict) -> float:
    """Planned, commanded and reaction-rebuilt preload as mu - mu_min, in nN m; returns mu_min.

    Args:
        pl: the ``preload`` entry of :func:`rrr_drake.studies.sim_checks.study_data` (t, mu_plan,
            mu, mu_reaction).
    """
    mu_min = float(np.nanmin(pl["mu_plan"]))
    k = PRELOAD_AXIS_SCALE
    ax.plot(pl["t"], (np.asarray(pl["mu_plan"]) - mu_min) / k, label="planned mu")
    ax.plot(pl["t"], (np.asarray(pl["mu"]) - mu_min) / k, "--", label="commanded: B(x)^T u")
    ax.plot(pl["t"], (np.asarray(pl["mu_reaction"]) - mu_min) / k, ":",
            label="rebuilt: B(x)^T tau_r, Drake's joint reactions")  # fmt: skip
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"mu - {mu_min:.6g} N m (nN m)")
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return mu_min


def _preload_figure(pl: dict) -> Figure:
    fig, ax = pyplot().subplots(figsize=(8, 3.5))
    mu_min = plot_preload_deviation(ax, pl)
    return Figure(
        "sim_preload.png",
        figure_png(fig),
        f"Preload trajectory, power allocation: the preload in the simulation against the "
        f"plan, as mu - mu_min with mu_min = {mu_min:.6g} N m, in nN m. Commanded: "
        f"{pl['mu_how']}. Rebuilt: {pl['mu_reaction_how']} (the joint-reaction consistency "
        f"check). Motor sign changes {plain(pl['sign_changes'])} "
        f"(planned {plain(pl['plan_sign_changes'])}).",
    )


def _replays(out_dir: Path) -> tuple[list, list[Path]]:
    """One offline Meshcat replay per controller on the paper move: links and the files."""
    from rrr_drake.description.mechanism import load_mechanism
    from rrr_drake.description.trajectory import preset as trajectory_preset
    from rrr_drake.io import atomic_write_text
    from rrr_drake.simulation import CONTROLLERS, export_html, simulate

    mech = load_mechanism("4rrr")
    traj = trajectory_preset("paper")
    blocks, files = [], []
    for ctrl in CONTROLLERS:
        res = simulate(mech, traj, controller=ctrl)
        html_text, _ = export_html(mech, res)
        path = out_dir / f"run_{ctrl}.html"
        atomic_write_text(path, html_text)
        files.append(path)
        blocks.append(Link(path.name, f"Meshcat replay of the {ctrl} run (plays offline)"))
    return blocks, files


def section_simulation(
    out_dir: Path, *, quick: bool, animations: bool
) -> tuple[Section, list[Path]]:
    """Simulated runs; returns the section and the replay files it wrote.

    The studies come from :func:`rrr_drake.studies.sim_checks.study_data`; where it has a ``decay``
    entry (t, e0 (m, m, rad), w (rad/s) and per controller ``error``, see :func:`decay_runs`),
    the decay of that offset start is drawn against the closed form after the disturbance.
    """
    from rrr_drake.studies.sim_checks import study_data
    from rrr_drake.studies.sim_studies import LOOP_GAP_MAX, LOOP_PREDICTION_TOL

    plt = pyplot()
    s = Section("simulation", "Simulated runs in Drake")
    d = study_data(quick=quick)
    tr, cv, ds = d["tracking"], d["convergence"], d["disturbance"]
    ctrl = tr.get("controller", "computed-torque")
    s.blocks.append(
        Para(
            "The allocated torques drive Drake's discrete (SAP) simulation of the closed-chain "
            "mechanism (the project's SDF, one ball constraint per loop), started from a "
            "loop-consistent state. 4-RRR preset, paper trajectory (10 g for 0.04 s)."
        )
    )
    fig, axes = plt.subplots(1, 2, figsize=(13, 3.5))
    t_ms = tr["t"] * 1e3
    axes[0].plot(t_ms, tr["error"] * 1e3, color="C0", label=f"{ctrl}")
    axes[0].axhline(tr["predicted_peak"] * 1e3, color="C0", ls="--", lw=1.0,
                    label=f"{ctrl}: predicted start peak")  # fmt: skip
    axes[0].plot(t_ms, tr["pd_error"] * 1e3, color="C1", label="feedforward-pd")
    axes[0].axhline(tr["predicted_error"] * 1e3, color="C1", ls="--", lw=1.0,
                    label="feedforward-pd: predicted lag a h / w")  # fmt: skip
    axes[0].set_xlabel("t (ms)")
    axes[0].set_ylabel("|p - p_ref| (mm)")
    axes[0].set_title(f"position error at h = {tr['h']:g} s")
    axes[0].grid(alpha=0.3)
    legend_outside(axes[0])
    axes[1].plot(t_ms, tr["loop_gap"] * 1e6, label=f"{ctrl}: largest loop gap")
    axes[1].plot(t_ms, tr["predicted_gap"] * 1e6, "--", label="predicted h^2 |a_rel|")
    axes[1].axhline(LOOP_GAP_MAX * 1e6, color="C3", ls=":", lw=0.8,
                    label=f"check bound {LOOP_GAP_MAX * 1e6:g} um")  # fmt: skip
    axes[1].set_xlabel("t (ms)")
    axes[1].set_ylabel("gap (um)")
    axes[1].set_title("loop-closure gap")
    axes[1].grid(alpha=0.3)
    legend_outside(axes[1])
    fig.tight_layout()
    s.blocks.append(
        Figure(
            "sim_tracking.png",
            figure_png(fig),
            f"Position error of {ctrl} and feedforward-pd on the same move, each against its "
            "prediction: computed-torque's start transient (|a(t0)| h / 2) / (e w), "
            "feedforward-pd's steady lag a h / w; and computed-torque's loop-closure gap.",
        )
    )
    gap = float(np.max(tr["loop_gap"]))
    s.blocks.append(
        Table(
            ["measure", "value"],
            [
                [f"{ctrl}: max position error (mm)", fmt(float(np.max(tr["error"])) * 1e3)],
                [f"{ctrl}: predicted start peak (mm)", fmt(tr["predicted_peak"] * 1e3)],
                [
                    f"{ctrl}: max orientation error (rad)",
                    fmt(np.max(np.abs(tr["orientation_error"]))),
                ],
                ["feedforward-pd: final position error (mm)", fmt(tr["pd_error"][-1] * 1e3)],
                ["feedforward-pd: predicted lag a h / w (mm)", fmt(tr["predicted_error"] * 1e3)],
                [f"{ctrl}: max loop gap (um)", fmt(gap * 1e6)],
                [
                    "predicted h^2 |a_rel|, largest (um)",
                    fmt(float(np.max(tr["predicted_gap"])) * 1e6),
                ],
                [f"{ctrl}: real-time factor", fmt(tr["realtime_factor"], 3)],
            ],
            caption=f"At h = {tr['h']:g} s. The gap is SAP's constraint compliance, h^2 times "
            "the relative tip acceleration (Drake 1.51 fixes the ball constraint's relaxation "
            "time at one step); the check sim-ct-loop-gap holds it within "
            f"{100 * LOOP_PREDICTION_TOL:g} % of that prediction and at most "
            f"{LOOP_GAP_MAX * 1e6:g} um.",
        )
    )
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.loglog(cv["h"], np.asarray(cv["max_error"]) * 1e3, "o-", label="feedforward max error")
    ax.loglog(cv["h"], np.asarray(cv["leading_term"]) * 1e3, "--", label="a h T / 2")
    ax.loglog(cv["h"], np.asarray(cv["max_loop_gap"]) * 1e3, "s-",
              label="max loop gap (second order)")  # fmt: skip
    ax.set_xlabel("h (s)")
    ax.set_ylabel("error, gap (mm)")
    ax.set_title(
        f"convergence: observed order {cv['order']:.3f} (predicted {cv['predicted_order']:g})"
    )
    legend_outside(ax)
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
                [fmt(h), fmt(e * 1e3), fmt(lt * 1e3), fmt(g * 1e6)]
                for h, e, lt, g in zip(
                    cv["h"], cv["max_error"], cv["leading_term"], cv["max_loop_gap"]
                )
            ],
            caption="First order predicted: each torque is held over its step (zero-order hold) "
            "and SAP's time stepping is first order.",
        )
    )
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(ds["t"] * 1e3, ds["deviation"] * 1e3, label=f"{ctrl}, simulated")
    ax.plot(ds["t"] * 1e3, ds["predicted"] * 1e3, "--", label="linear error dynamics")
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("deviation (mm)")
    p = ds["pulse"]
    ax.set_title(
        f"wrench pulse {plain(p['wrench'])} (N, N, N m) for {p['duration'] * 1e3:g} ms "
        f"at {p['start'] * 1e3:g} ms",
        fontsize=9,
    )
    legend_outside(ax)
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
    if "decay" in d:
        dc = d["decay"]
        s.blocks.extend(decay_blocks(decay_runs(dc), w=dc["w"], e0=dc["e0"]))
    if "preload" in d:
        s.blocks.append(_preload_figure(d["preload"]))
    files: list[Path] = []
    if animations:
        links, files = _replays(out_dir)
        s.blocks.extend(links)
    return s, files
