"""The paper's Fig. 2-5 reproduced, and its stated findings checked against our results.

* Fig. 2: 4-RRR min-norm torques (Eq. 19) on the ``paper`` trajectory (10 g, 0.04 s);
* Fig. 3: 3-RRR torques (unique, J^-T b) on the same trajectory;
* Fig. 4: the preload mu'(t) of the power-optimal allocation (Eq. 21-33) on the ``sway``
  trajectory with a dead band tau_min = 0.3 N m, in the paper's orientation of B (B' = -B,
  mu' = -mu >= 0.2 N m); beside it the tau_min = 0 counterpart on the ``preload`` move;
* Fig. 5: the torques of those two allocations.

The plotting functions take data (arrays, an :class:`~rrr_drake.allocation.AllocationResult`)
and an Axes, so that the report can reuse them; :func:`write_figures` makes the PNGs and
``summary.txt``. The findings are judged in :mod:`rrr_drake.studies.findings`. Matplotlib runs on
the Agg backend (no display needed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrr_drake.allocation import PAPER_PRELOAD_MIN, AllocationResult, allocate
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import load_trajectory
from rrr_drake.document import figure_png
from rrr_drake.dynamics.screw import inverse_dynamics
from rrr_drake.io import atomic_write_bytes, atomic_write_text
from rrr_drake.studies.findings import PAPER, paper_findings, paper_orientation

__all__ = [
    "FIGURES",
    "FIG45_PRELOAD_SIGN",
    "FIG45_TAU_MIN",
    "FIG45_TRAJECTORY",
    "PAPER",
    "SUMMARY",
    "FigureData",
    "figure_data",
    "paper_findings",
    "render_figures",
    "summary_text",
    "write_figures",
]

FIGURES = (
    "fig2_4rrr_min_norm.png",
    "fig3_3rrr.png",
    "fig4_preload_mu.png",
    "fig5_power_torques.png",
)
SUMMARY = "summary.txt"
#: Resolution of the PNGs that :func:`write_figures` writes.
FIGURE_DPI = 120

#: The motion of the Fig. 4-5 reproduction (a trajectory preset): one 6 s cycle of
#: y = -0.06 sin(2 pi t / 6) m through home at t = 0, 3 and 6 s. The paper describes no motion;
#: a 6 s cycle puts the trough of mu between its two peaks at t = 3 s, where Fig. 4 has it.
FIG45_TRAJECTORY = "sway"
#: Its dead band, N m: Eq. 33's tau_min <= s_i tau_i (the paper gives no value). It is what
#: shapes mu: the smallest internal force that keeps the worst-placed motor out of its band.
FIG45_TAU_MIN = 0.3
#: The paper's orientation of B: B' = -B against ours (det([J B]) > 0), so its mu' >= 0.2 N m
#: is our mu <= -0.2 N m. With it motors 1 and 3 are the negative ones, as in the paper.
FIG45_PRELOAD_SIGN = "negative"
#: The tau_min = 0 counterpart: the ``preload`` move, the same floor and orientation.
COUNTERPART_TRAJECTORY = "preload"


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class FigureData:
    """Everything the four figures and the findings are made of.

    Attributes:
        t_paper: times of the ``paper`` trajectory, s.
        tau_4rrr: 4-RRR min-norm torques there (the allocation, method min-norm), (N, 4) N m.
        tau_3rrr: 3-RRR torques there, (N, 3) N m.
        eq19_error: max |tau_4rrr - (J^T)^+ b|, the allocation against numpy's SVD
            pseudo-inverse (an independent evaluation of Eq. 19), N m.
        reproduction: the Fig. 4-5 allocation on :data:`FIG45_TRAJECTORY`: method power,
            mu' >= 0.2 N m in the paper's orientation, tau_min = :data:`FIG45_TAU_MIN`.
        min_norm_gap: max |tau| difference between ``reproduction`` and min-norm under the
            same bounds, N m (the power weighting plays no part where the dead band shapes mu).
        counterpart: the same settings with tau_min = 0 on :data:`COUNTERPART_TRAJECTORY`.
        unbounded: power-optimal there without bounds or preload (the unconstrained mu*).
        backend: the allocation backend used.
    """

    t_paper: np.ndarray
    tau_4rrr: np.ndarray
    tau_3rrr: np.ndarray
    eq19_error: float
    reproduction: AllocationResult
    min_norm_gap: float
    counterpart: AllocationResult
    unbounded: AllocationResult
    backend: str


def _pinv_torques(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(J^T)^+ b per sample through numpy's SVD pseudo-inverse, (N, n)."""
    return np.einsum("nij,nj->ni", np.linalg.pinv(np.swapaxes(J, 1, 2)), b)


def _dynamics(mech, name: str):
    tr = load_trajectory(name)
    return tr, inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot, tr.wrench, t=tr.t)


def figure_data(*, backend: str = "mp") -> FigureData:
    """Compute the figures' data with the preset mechanisms and trajectories."""
    m4, m3 = load_mechanism("4rrr"), load_mechanism("3rrr")
    paper, d4 = _dynamics(m4, "paper")
    _, d3 = _dynamics(m3, "paper")
    r4 = allocate(m4, d4.J, d4.b, d4.theta_dot, method="min-norm", backend=backend, t=paper.t)
    r3 = allocate(m3, d3.J, d3.b, d3.theta_dot, method="min-norm", backend=backend, t=paper.t)
    preload = {"preload_min": PAPER_PRELOAD_MIN, "preload_sign": FIG45_PRELOAD_SIGN}
    sway, ds = _dynamics(m4, FIG45_TRAJECTORY)
    bounds = preload | {"tau_min": FIG45_TAU_MIN, "backend": backend, "t": sway.t}
    rs = allocate(m4, ds.J, ds.b, ds.theta_dot, method="power", **bounds)
    rn = allocate(m4, ds.J, ds.b, ds.theta_dot, method="min-norm", **bounds)
    pre, dp = _dynamics(m4, COUNTERPART_TRAJECTORY)
    rp = allocate(m4, dp.J, dp.b, dp.theta_dot, method="power", backend=backend, t=pre.t,
                  **preload)  # fmt: skip
    ru = allocate(m4, dp.J, dp.b, dp.theta_dot, method="power-unbounded", backend=backend, t=pre.t)
    return FigureData(
        t_paper=paper.t,
        tau_4rrr=r4.tau,
        tau_3rrr=r3.tau,
        eq19_error=float(np.nanmax(np.abs(r4.tau - _pinv_torques(d4.J, d4.b)))),
        reproduction=rs,
        min_norm_gap=float(np.nanmax(np.abs(rs.tau - rn.tau))),
        counterpart=rp,
        unbounded=ru,
        backend=backend,
    )


# --------------------------------------------------------------------------- plots


def legend_outside(ax, **kwargs) -> None:
    """The legend of ``ax`` to the right of its axes, where it covers no data.

    Saved with ``bbox_inches="tight"`` the figure grows to hold it.
    """
    opts = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}
    opts["fontsize"] = "small"
    ax.legend(**(opts | kwargs))


def plot_torques(
    ax,
    t,
    tau,
    title: str,
    *,
    ylabel: str = "motor torque $\\tau_i$ (N m)",
    tau_min: float | None = None,
) -> None:
    """One curve per motor against time, the legend outside the axes; with ``tau_min`` > 0 the
    dead band |tau| < tau_min shaded."""
    tau = np.asarray(tau, dtype=float)
    for i in range(tau.shape[1]):
        ax.plot(t, tau[:, i], label=f"motor {i + 1}")
    ax.axhline(0.0, color="0.6", lw=0.6)
    if tau_min:
        ax.axhspan(-tau_min, tau_min, color="0.9", zorder=0,
                   label=f"dead band $|\\tau| < {tau_min:g}$ N m")  # fmt: skip
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    legend_outside(ax)


def plot_preload(
    ax,
    t,
    mu,
    title: str,
    *,
    mu_min: float | None = None,
    label: str = "preload $\\mu = B^T\\tau$",
    symbol: str = "\\mu",
) -> None:
    """mu(t) on top of the floor mu_min (if given): a dashed grey line over a shaded band of
    the excluded mu < mu_min, so that a curve lying on the floor stays visible. ``symbol``
    (TeX) names the parameter on the axis and the band, e.g. ``\\mu'`` in the paper's
    orientation."""
    ax.plot(t, mu, lw=2.0, zorder=3, label=label)
    m = np.asarray(mu, dtype=float)
    m = m[np.isfinite(m)]
    if m.size:  # keep 0 (and the floor) in view; no offset axis for a flat curve
        lo = min(0.0, float(m.min()), mu_min if mu_min is not None else 0.0)
        hi = max(0.0, float(m.max()), mu_min if mu_min is not None else 0.0)
        pad = 0.1 * max(hi - lo, 1e-12)
        ax.set_ylim(lo - pad, hi + pad)
    if mu_min is not None:
        ax.axhspan(ax.get_ylim()[0], mu_min, color="0.9", zorder=0,
                   label=f"excluded ${symbol} < \\mu_{{min}}$")  # fmt: skip
        ax.axhline(mu_min, color="0.35", ls=(0, (6, 3)), lw=1.2, zorder=2,
                   label=f"floor $\\mu_{{min}}$ = {mu_min:g} N m")  # fmt: skip
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(f"internal force parameter ${symbol}$ (N m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    legend_outside(ax)


def _settings(res: AllocationResult) -> str:
    """'mu' >= 0.2 N m, tau_min = 0.3 N m' of a power allocation (mu' as the paper orients it)."""
    name = "mu'" if paper_orientation(res) < 0 else "mu"
    floor = f"{name} >= {res.preload[0]:g} N m" if res.preload else "no preload"
    tau_min = float(np.max(res.tau_min))
    return f"{floor}, tau_min = {tau_min:g}" + (" N m" if tau_min else "")


def render_figures(data: FigureData) -> dict:
    """The four figures as matplotlib Figures, by file name."""
    plt = pyplot()
    figs = {}
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_torques(ax, data.t_paper, data.tau_4rrr, "Fig. 2: 4-RRR, min-norm torques (Eq. 19)")
    figs[FIGURES[0]] = fig
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_torques(ax, data.t_paper, data.tau_3rrr, "Fig. 3: 3-RRR, same trajectory")
    figs[FIGURES[1]] = fig
    rs, rp = data.reproduction, data.counterpart
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6.5))
    for ax, res, move, head in (
        (a1, rs, FIG45_TRAJECTORY, "Fig. 4"),
        (a2, rp, COUNTERPART_TRAJECTORY, "tau_min = 0 counterpart"),
    ):
        sgn, sym = paper_orientation(res), ("\\mu'" if paper_orientation(res) < 0 else "\\mu")
        plot_preload(ax, res.t, sgn * res.mu, f"{head}: '{move}' move, {_settings(res)}",
                     mu_min=res.preload[0] if res.preload else None,
                     label=f"preload ${sym} = B'^T\\tau$" if sgn < 0 else "preload $\\mu$",
                     symbol=sym)  # fmt: skip
    fig.tight_layout()
    figs[FIGURES[2]] = fig
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6.5))
    plot_torques(a1, rs.t, rs.tau, f"Fig. 5: power-optimal torques, '{FIG45_TRAJECTORY}' move, "
                 f"{_settings(rs)}", tau_min=float(np.max(rs.tau_min)))  # fmt: skip
    plot_torques(a2, rp.t, rp.tau, f"tau_min = 0 counterpart: '{COUNTERPART_TRAJECTORY}' move, "
                 f"{_settings(rp)}")  # fmt: skip
    fig.tight_layout()
    figs[FIGURES[3]] = fig
    return figs


def _findings(data: FigureData) -> list[dict]:
    return paper_findings(
        tau_4rrr=data.tau_4rrr,
        tau_3rrr=data.tau_3rrr,
        reproduction=data.reproduction,
        counterpart=data.counterpart,
        unbounded=data.unbounded,
    )


def summary_text(data: FigureData, findings: list[dict]) -> str:
    """summary.txt: what was computed, then each finding: the paper, ours, reproduced, why,
    and for the preload findings the tau_min = 0 counterpart and its reason."""
    rs, rp = data.reproduction, data.counterpart
    lines = [
        "Gao & Zhang (2014), Fig. 2-5 reproduced with rrr_drake (our own preset geometry: the",
        "paper gives no numbers). Fig. 2-3: 'paper' trajectory (10 g along +x, 0.04 s);",
        f"Fig. 4-5: '{FIG45_TRAJECTORY}' trajectory (y = -0.06 sin(2 pi t / 6 s) m, 6 s),",
        f"power-optimal allocation (Eq. 21-33) with {_settings(rs)} (the dead band of",
        "Eq. 33), tau_max = the motor limits, all 16 sign patterns per sample; solver "
        f"{rs.solver}.",
        "mu' = -mu is the internal force in the paper's orientation of B (B' = -B; ours has",
        "det([J B]) > 0).",
        f"tau_min = 0 counterpart: '{COUNTERPART_TRAJECTORY}' trajectory (quintic 80 mm in 6 s),",
        f"{_settings(rp)}.",
        f"4-RRR min-norm allocation vs Eq. 19 by an SVD pseudo-inverse: max difference "
        f"{data.eq19_error:.3g} N m.",
        f"Power allocation: {rs.n_infeasible} infeasible samples, {len(rs.switches)} pattern "
        f"switches, tie-break eps = {rs.tiebreak:.3g} (rad/s)^2;",
        f"min-norm under the same bounds gives the same torques within {data.min_norm_gap:.2g} "
        "N m.",
        "",
    ]
    for f in findings:
        lines += [
            f"[{f['id']}] reproduced: {f['reproduced']} ({f['figures']})",
            f"  paper: {f['paper']}",
            f"  ours:  {f['ours']}",
        ]
        if f["why"]:
            lines.append(f"  why:   {f['why']}")
        if "counterpart" in f:
            c = f["counterpart"]
            lines.append(f"  tau_min = 0: {c['reproduced']}: {c['ours']}")
            if c["why"]:
                lines.append(f"  reason: {c['why']}")
        lines.append("")
    return "\n".join(lines)


def write_figures(out_dir: str | Path, data: FigureData | None = None, *, backend: str = "mp"):
    """Write the four PNGs and summary.txt to ``out_dir`` (created if missing).

    Returns:
        (list of written paths, findings).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = figure_data(backend=backend) if data is None else data
    paths = []
    for name, fig in render_figures(data).items():
        atomic_write_bytes(out / name, figure_png(fig, dpi=FIGURE_DPI))
        paths.append(out / name)
    findings = _findings(data)
    atomic_write_text(out / SUMMARY, summary_text(data, findings))
    paths.append(out / SUMMARY)
    return paths, findings
