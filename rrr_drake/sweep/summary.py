"""The end of a sweep: the best design by each metric, and the Pareto plot.

The Pareto plot shows every design whose rows are all ``ok``: its worst (largest) min-norm
peak torque over the spec's trajectories against its usable workspace fraction, one marker per
chain count, and the non-dominated designs (least torque for their workspace) joined.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow as pa

from rrr_drake.sweep.store import UNITS
from rrr_drake.text import counted

#: Each metric and whether smaller ("min") or larger ("max") is better.
GOALS = {
    "peak_tau_min_norm": "min",
    "rms_tau_min_norm": "min",
    "peak_tau_power": "min",
    "energy_power": "min",
    "sim_max_error": "min",
    "sim_max_loop_gap": "min",
    "min_sigma_jx": "max",
    "usable_workspace_fraction": "max",
    "accel_capability": "max",
    "accel_capability_preload": "max",
}
#: Metrics of the design alone (the same on each of its rows): ranked once, not per trajectory.
DESIGN_METRICS = (
    "min_sigma_jx",
    "usable_workspace_fraction",
    "accel_capability",
    "accel_capability_preload",
)


def any_ok(table: pa.Table) -> bool:
    """Some row of the sweep has status ``ok``."""
    return "ok" in set(table.column("status").to_pylist())


def _fmt(v) -> str:
    return f"{v:.5g}" if isinstance(v, float) else str(v)


def best_designs(table: pa.Table, parameter_names) -> list[dict]:
    """One entry per metric (and per trajectory for the trajectory metrics): the best ok row."""
    rows = table.to_pylist()
    ok = [r for r in rows if r["status"] == "ok"]
    trajectories = list(dict.fromkeys(r["trajectory"] for r in rows))
    out = []
    for metric, goal in GOALS.items():
        if metric not in table.column_names:
            continue
        groups = [None] if metric in DESIGN_METRICS else trajectories
        for tr in groups:
            cand = [r for r in ok if (tr is None or r["trajectory"] == tr)]
            cand = [r for r in cand if r[metric] is not None and math.isfinite(r[metric])]
            if not cand:
                continue
            sign = 1.0 if goal == "min" else -1.0
            best = min(cand, key=lambda r, m=metric, s=sign: s * r[m])
            out.append(
                {
                    "metric": metric,
                    "goal": goal,
                    "unit": UNITS[metric],
                    "trajectory": tr or "(design)",
                    "value": best[metric],
                    "design": best["design"],
                    "base": best["base"],
                    "parameters": {p: best[p] for p in parameter_names},
                }
            )
    return out


def summary_text(table: pa.Table, parameter_names) -> str:
    """Counts and the table of best designs, as plain text."""
    rows = table.to_pylist()
    n_designs = len({r["design"] for r in rows})
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    lines = [
        f"{counted(n_designs, 'design')}, {counted(len(rows), 'row')}; status: "
        + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items()))
    ]
    if not any(r["status"] == "ok" for r in rows):
        first = next((r for r in rows if r.get("reason")), None)
        lines.append(
            "no design was ok ("
            + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items()))
            + ")"
            + (f"; first reason ({first['design']}, {first['trajectory']}): {first['reason']}"
               if first else "")
        )  # fmt: skip
        return "\n".join(lines) + "\n"
    pf = [r["preload_feasible"] for r in rows if r.get("preload_feasible") is not None]
    if pf:
        lines.append(
            "preload feasible (n >= 4 chains, power allocation): "
            f"{sum(pf)} of {counted(len(pf), 'row')}"
        )
    head = ["metric", "best", "value", "unit", "trajectory", "design", "base", *parameter_names]
    body = [
        [
            b["metric"],
            b["goal"],
            _fmt(b["value"]),
            b["unit"],
            b["trajectory"],
            b["design"],
            b["base"],
            *(_fmt(b["parameters"][p]) for p in parameter_names),
        ]  # fmt: skip
        for b in best_designs(table, parameter_names)
    ]
    widths = [max(len(str(x)) for x in col) for col in zip(head, *body)]
    for r in [head, ["-" * w for w in widths], *body]:
        lines.append("  ".join(str(x).ljust(w) for x, w in zip(r, widths)).rstrip())
    return "\n".join(lines) + "\n"


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the points no other beats in both (larger x, smaller y), by x."""
    order = np.lexsort((y, -x))  # x descending, then y ascending
    front, best_y = [], np.inf
    for i in order:
        if y[i] < best_y:
            front.append(i)
            best_y = y[i]
    return np.array(front[::-1], dtype=int)


def design_points(table: pa.Table) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per chain count: (usable workspace fraction, worst min-norm peak torque) of every design
    whose rows are all ok."""
    per: dict[str, dict] = {}
    for r in table.to_pylist():
        d = per.setdefault(r["design"], {"ok": True, "peak": -np.inf})
        d["ok"] &= r["status"] == "ok"
        d["peak"] = max(d["peak"], r["peak_tau_min_norm"] if r["status"] == "ok" else np.inf)
        d["ws"], d["chains"] = r["usable_workspace_fraction"], r["chains"]
    out: dict[int, list] = {}
    for d in per.values():
        if d["ok"]:
            out.setdefault(d["chains"], []).append((d["ws"], d["peak"]))
    return {n: tuple(np.array(v).T) for n, v in sorted(out.items())}


def pareto_figure(table: pa.Table, *, title: str = ""):
    """Peak torque against usable workspace, 3- and 4-chain designs distinguished."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 5), constrained_layout=True)
    markers = {3: ("^", "tab:orange"), 4: ("o", "tab:blue")}
    points = design_points(table)
    if not points:
        ax.text(0.5, 0.5, "no design was ok on every trajectory", ha="center", va="center",
                transform=ax.transAxes)  # fmt: skip
    for n, (ws, peak) in points.items():
        m, c = markers.get(n, ("s", "tab:green"))
        ax.scatter(ws, peak, marker=m, color=c, alpha=0.5, s=18, label=f"{n} chains")
        f = pareto_front(ws, peak)
        ax.step(ws[f], peak[f], where="post", color=c, lw=1.5, label=f"{n} chains: Pareto front")
    ax.set_xlabel("usable workspace fraction, cond(J) <= cond_limit (1)")
    ax.set_ylabel("peak min-norm torque, worst trajectory (N m)")
    ax.set_title(title or "designs: peak min-norm torque against usable workspace", fontsize=10)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # right of the axes, over none of the points
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return fig


def pareto_title(bases, trajectories) -> str:
    """The Pareto plot's title: what is plotted, and the spec's bases and trajectories."""
    return (
        "peak min-norm torque against usable workspace\n"
        f"base {', '.join(bases)}; trajectories {', '.join(trajectories)}"
    )


def write_pareto(table: pa.Table, path: str | Path, *, title: str = "") -> Path:
    """``pareto.png`` (atomically)."""
    from rrr_drake.studies.capability_plots import save_png

    return save_png(pareto_figure(table, title=title), path)
