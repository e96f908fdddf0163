"""The paper's Fig. 2-5 reproduced, and its stated findings checked against our results.

* Fig. 2: 4-RRR min-norm torques (Eq. 19) on the ``paper`` trajectory (10 g, 0.04 s);
* Fig. 3: 3-RRR torques (unique, J^-T b) on the same trajectory;
* Fig. 4: the preload mu(t) of the power-optimal allocation (Eq. 21-33), ``preload`` trajectory;
* Fig. 5: the power-optimal torques of that allocation.

The plotting functions take data (arrays, an :class:`~rrr_drake.allocation.AllocationResult`)
and an Axes, so that the report can reuse them; :func:`write_figures` makes the PNGs and
``summary.txt``. Matplotlib runs on the Agg backend (no display needed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrr_drake.allocation import AllocationResult, allocate, sign_changes
from rrr_drake.document import figure_png
from rrr_drake.io import atomic_write_bytes, atomic_write_text
from rrr_drake.mechanism import load_mechanism
from rrr_drake.screw import inverse_dynamics
from rrr_drake.text import counted
from rrr_drake.trajectory import load_trajectory

FIGURES = (
    "fig2_4rrr_min_norm.png",
    "fig3_3rrr.png",
    "fig4_preload_mu.png",
    "fig5_power_torques.png",
)
SUMMARY = "summary.txt"
#: Resolution of the PNGs that :func:`write_figures` writes.
FIGURE_DPI = 120

#: A local extremum of mu counts as a peak or trough when its prominence exceeds this fraction
#: of the range of mu (so that rounding wiggles on a flat curve are not counted).
PEAK_PROMINENCE = 0.05

#: mu is "flat" when its range is below this (N m): the floor binds everywhere.
FLAT_MU = 1.0e-9

#: The paper's statements (Gao & Zhang 2014, Sec. 3, Fig. 2-5).
PAPER = {
    "peak_reduction": "the peak single-motor torque of the optimised 4-RRR is lower than that of "
    "the 3-RRR on the same trajectory (Fig. 2 vs Fig. 3)",
    "motor_signs": "power-optimal preload case: the torques of motors 1 and 3 stay negative, "
    "those of motors 2 and 4 stay positive (Fig. 5)",
    "swing": "motors 2 and 4 swing more (carry more load) than motors 1 and 3 (Fig. 5)",
    "mu_shape": "mu has two peaks (as motors 2 and 1, then 4 and 3 rise) and a trough near "
    "t = 3 s where all four torques fall (Fig. 4)",
}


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
        t_preload: times of the ``preload`` trajectory, s.
        theta_dot_preload: motor rates there, (N, 4) rad/s.
        power: the power-optimal allocation there (method power, preload >= 0.2 N m).
        unbounded: power-optimal without bounds or preload (its mu is the unconstrained optimum).
        backend: the allocation backend used.
    """

    t_paper: np.ndarray
    tau_4rrr: np.ndarray
    tau_3rrr: np.ndarray
    eq19_error: float
    t_preload: np.ndarray
    theta_dot_preload: np.ndarray
    power: AllocationResult
    unbounded: AllocationResult
    backend: str


def _pinv_torques(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(J^T)^+ b per sample through numpy's SVD pseudo-inverse, (N, n)."""
    return np.einsum("nij,nj->ni", np.linalg.pinv(np.swapaxes(J, 1, 2)), b)


def figure_data(*, backend: str = "mp") -> FigureData:
    """Compute the figures' data with the preset mechanisms and trajectories."""
    m4, m3 = load_mechanism("4rrr"), load_mechanism("3rrr")
    paper, pre = load_trajectory("paper"), load_trajectory("preload")
    d4 = inverse_dynamics(m4, paper.x, paper.xi, paper.xi_dot, paper.wrench, t=paper.t)
    d3 = inverse_dynamics(m3, paper.x, paper.xi, paper.xi_dot, paper.wrench, t=paper.t)
    r4 = allocate(m4, d4.J, d4.b, d4.theta_dot, method="min-norm", backend=backend, t=paper.t)
    r3 = allocate(m3, d3.J, d3.b, d3.theta_dot, method="min-norm", backend=backend, t=paper.t)
    dp = inverse_dynamics(m4, pre.x, pre.xi, pre.xi_dot, pre.wrench, t=pre.t)
    rp = allocate(m4, dp.J, dp.b, dp.theta_dot, method="power", backend=backend, t=pre.t)
    ru = allocate(m4, dp.J, dp.b, dp.theta_dot, method="power-unbounded", backend=backend, t=pre.t)
    return FigureData(
        t_paper=paper.t,
        tau_4rrr=r4.tau,
        tau_3rrr=r3.tau,
        eq19_error=float(np.nanmax(np.abs(r4.tau - _pinv_torques(d4.J, d4.b)))),
        t_preload=pre.t,
        theta_dot_preload=dp.theta_dot,
        power=rp,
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


def plot_torques(ax, t, tau, title: str, *, ylabel: str = "motor torque $\\tau_i$ (N m)") -> None:
    """One curve per motor against time, the legend outside the axes."""
    tau = np.asarray(tau, dtype=float)
    for i in range(tau.shape[1]):
        ax.plot(t, tau[:, i], label=f"motor {i + 1}")
    ax.axhline(0.0, color="0.6", lw=0.6)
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
) -> None:
    """mu(t) on top of the floor mu_min (if given): a dashed grey line over a shaded band of
    the excluded mu < mu_min, so that a curve lying on the floor stays visible."""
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
                   label="excluded $\\mu < \\mu_{min}$")  # fmt: skip
        ax.axhline(mu_min, color="0.35", ls=(0, (6, 3)), lw=1.2, zorder=2,
                   label=f"floor $\\mu_{{min}}$ = {mu_min:g} N m")  # fmt: skip
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("internal force parameter $\\mu$ (N m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    legend_outside(ax)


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
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    mu_min = data.power.preload[0] if data.power.preload else None
    plot_preload(a1, data.t_preload, data.power.mu, "Fig. 4: preload, power-optimal with bounds",
                 mu_min=mu_min)  # fmt: skip
    plot_preload(a2, data.t_preload, data.unbounded.mu,
                 "unconstrained power optimum (no preload floor, no bounds)",
                 label="$\\mu^*$ of power-unbounded")  # fmt: skip
    a1.set_xlabel("")
    figs[FIGURES[2]] = fig
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_torques(ax, data.t_preload, data.power.tau, "Fig. 5: power-optimal torques with preload")
    figs[FIGURES[3]] = fig
    return figs


# --------------------------------------------------------------------------- findings


def _sign_class(x: np.ndarray) -> str:
    x = x[np.isfinite(x)]
    if x.size and np.all(x > 0):
        return "positive"
    if x.size and np.all(x < 0):
        return "negative"
    return "changes sign"


def _extrema(t: np.ndarray, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import find_peaks

    ok = np.isfinite(mu)
    t, mu = t[ok], mu[ok]
    rng = float(np.ptp(mu)) if mu.size else 0.0
    if rng <= FLAT_MU:
        return np.array([]), np.array([])
    pk, _ = find_peaks(mu, prominence=PEAK_PROMINENCE * rng)
    tr, _ = find_peaks(-mu, prominence=PEAK_PROMINENCE * rng)
    return t[pk], t[tr]


def paper_findings(
    *,
    tau_4rrr: np.ndarray,
    tau_3rrr: np.ndarray,
    power: AllocationResult,
    unbounded: AllocationResult | None = None,
) -> list[dict]:
    """The paper's findings against ours.

    Args:
        tau_4rrr, tau_3rrr: min-norm torques of the two mechanisms on one trajectory.
        power: the power-optimal allocation with preload (the paper's Fig. 4-5 case).
        unbounded: optionally, the same without bounds (for the shape of the unconstrained mu).

    Returns:
        One dict per finding: id, paper (the claim), ours (what we get, with numbers),
        reproduced ('yes', 'partly' or 'no') and why (the reason where it does not reproduce).
    """
    out = []
    p4, p3 = float(np.nanmax(np.abs(tau_4rrr))), float(np.nanmax(np.abs(tau_3rrr)))
    red = 100.0 * (p3 - p4) / p3
    m4 = int(np.nanargmax(np.nanmax(np.abs(tau_4rrr), axis=0))) + 1
    m3 = int(np.nanargmax(np.nanmax(np.abs(tau_3rrr), axis=0))) + 1
    out.append(
        {
            "id": "peak_reduction",
            "paper": PAPER["peak_reduction"],
            "ours": f"peak |tau| 4-RRR {p4:.4g} N m (motor {m4}) vs 3-RRR {p3:.4g} N m "
            f"(motor {m3}): {red:.1f} % lower",
            "reproduced": "yes" if red > 0 else "no",
            "why": "" if red > 0 else "the 4-RRR peak is not lower with our geometry",
            "value": red,
        }
    )

    tau = power.tau[power.ok]
    n = tau.shape[1]
    classes = [_sign_class(tau[:, i]) for i in range(n)]
    desc = ", ".join(f"motor {i + 1} {c}" for i, c in enumerate(classes))
    want = ["negative", "positive", "negative", "positive"]
    mirror = ["positive", "negative", "positive", "negative"]
    if classes == want:
        rep, why = "yes", ""
    elif classes == mirror:
        rep = "partly"
        why = (
            "same grouping (1 and 3 share a sign, 2 and 4 the other, none changes sign), mirrored: "
            "the paper does not fix the orientation of B; ours has det([J B]) > 0, which at the "
            "home pose is B = (+, -, +, -)/2, so mu >= 0.2 makes 1 and 3 positive (the paper's "
            "signs come out with preload_sign='negative')"
        )
    else:
        rep, why = "no", "our chain placement and numbering differ from the paper's (not given)"
    out.append(
        {
            "id": "motor_signs",
            "paper": PAPER["motor_signs"],
            "ours": desc + f"; sign changes per motor {sign_changes(tau).tolist()}",
            "reproduced": rep,
            "why": why,
            "value": classes,
        }
    )

    swing = np.ptp(tau, axis=0)
    sw = ", ".join(f"{i + 1}: {v:.3g}" for i, v in enumerate(swing))
    more = min(swing[1], swing[3]) > max(swing[0], swing[2])
    big = [int(i) + 1 for i in np.argsort(-swing)[:2]]
    # Split tau = tau0 + mu B: the load part tau0 (Eq. 19) and the internal-force part mu B.
    mu_ok, B_ok = power.mu[power.ok], power.B[power.ok]
    tau0 = tau - mu_ok[:, None] * B_ok
    sw_load, sw_int = np.ptp(tau0, axis=0), np.ptp(mu_ok[:, None] * B_ok, axis=0)
    if more:
        why = ""
    elif np.all(sw_int > sw_load):
        why = (
            f"the internal-force part mu B swings more ({np.round(sw_int, 3).tolist()} N m) "
            f"than the load part tau0 ({np.round(sw_load, 4).tolist()} N m): the swing is set "
            "by how B turns along the move, i.e. by our geometry, not by the load; the paper's "
            "chain placement and numbering are not given"
        )
    else:
        why = (
            "a different load distribution: the paper's chain placement and numbering are not given"
        )
    out.append(
        {
            "id": "swing",
            "paper": PAPER["swing"],
            "ours": f"swing max - min per motor (N m): {sw}; largest: motors {big[0]} and {big[1]}",
            "reproduced": "yes" if more else "no",
            "why": why,
            "value": swing.tolist(),
        }
    )

    mu = power.mu
    t = power.t
    rng = float(np.nanmax(mu) - np.nanmin(mu))
    pk, tr = _extrema(t, mu)
    floor = power.preload[0] if power.preload else None
    at_floor = int(np.count_nonzero(np.char.find(power.binding.astype(str), "mu>=") >= 0))
    if rng <= FLAT_MU and floor is not None:
        ours = (
            f"mu = {np.nanmin(mu):.6g} N m flat: the floor mu >= {floor:g} binds at {at_floor} of "
            f"{counted(mu.size, 'sample')}"
        )
        rep = "no"
        load = float(np.abs(tau0).max())
        why = (
            f"the load torques (Eq. 19) of this move peak at {load:.3g} N m, so the power "
            f"optimum lies below the {floor:g} N m floor everywhere and mu sits on it; the "
            f"paper's curve implies loads large against {floor:g} N m (its robot and "
            "trajectory are not given; ours are light links, no gravity in the plane)"
        )
    else:
        ours = (
            f"mu in [{np.nanmin(mu):.4g}, {np.nanmax(mu):.4g}] N m, peaks at t = "
            f"{np.round(pk, 3).tolist()} s, troughs at t = {np.round(tr, 3).tolist()} s"
        )
        two = pk.size == 2 and any(abs(x - 3.0) < 0.75 and pk[0] < x < pk[-1] for x in tr)
        rep = "yes" if two else "no"
        why = "" if two else "a different load history on our geometry and trajectory"
    if unbounded is not None:
        upk, utr = _extrema(unbounded.t, unbounded.mu)
        ours += (
            f"; the unconstrained optimum mu* spans [{np.nanmin(unbounded.mu):.3g}, "
            f"{np.nanmax(unbounded.mu):.3g}] N m with peaks at t = {np.round(upk, 2).tolist()} s "
            f"and troughs at t = {np.round(utr, 2).tolist()} s"
        )
    out.append(
        {
            "id": "mu_shape",
            "paper": PAPER["mu_shape"],
            "ours": ours,
            "reproduced": rep,
            "why": why,
            "value": {"peaks_t": pk.tolist(), "troughs_t": tr.tolist(), "range": rng},
        }
    )
    return out


def summary_text(data: FigureData, findings: list[dict]) -> str:
    """summary.txt: what was computed, then each finding: the paper, ours, reproduced, why."""
    lines = [
        "Gao & Zhang (2014), Fig. 2-5 reproduced with rrr_drake (our own preset geometry: the",
        "paper gives no numbers). Fig. 2-3: 'paper' trajectory (10 g along +x, 0.04 s);",
        "Fig. 4-5: 'preload' trajectory (quintic 80 mm in 6 s), power-optimal allocation",
        f"(Eq. 21-33) with mu >= {data.power.preload[0]:g} N m, tau_min = 0, tau_max = the motor",
        f"limits, all 16 sign patterns per sample; solver {data.power.solver}.",
        f"4-RRR min-norm allocation vs Eq. 19 by an SVD pseudo-inverse: max difference "
        f"{data.eq19_error:.3g} N m.",
        f"Power allocation: {data.power.n_infeasible} infeasible samples, "
        f"{len(data.power.switches)} pattern switches, tie-break eps = {data.power.tiebreak:.3g} "
        "(rad/s)^2.",
        "",
    ]
    for f in findings:
        lines += [
            f"[{f['id']}] reproduced: {f['reproduced']}",
            f"  paper: {f['paper']}",
            f"  ours:  {f['ours']}",
        ]
        if f["why"]:
            lines.append(f"  why:   {f['why']}")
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
    findings = paper_findings(
        tau_4rrr=data.tau_4rrr, tau_3rrr=data.tau_3rrr, power=data.power, unbounded=data.unbounded
    )
    atomic_write_text(out / SUMMARY, summary_text(data, findings))
    paths.append(out / SUMMARY)
    return paths, findings
