"""Report section: how fast, with the gears held (``rrr-drake retime``).

The minimum times of the 3-RRR and 4-RRR presets with the same motors on the paper's path and
the circle, what the preload costs, the phase plane and the torques of the optimum, and Drake's
check of a retimed motion (tracking, saturation, backlash crossings).
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from rrr_drake.document import Figure, Para, Section, Table, figure_png

#: Stages of the report's retimings: the command's default, and a coarse grid for ``--quick``
#: (the presets' times move by < 0.1 % from 100 to 400 stages on the paper path, < 0.2 % on
#: the circle; docs/retime.md).
GRID_FULL = 400
GRID_QUICK = 100
#: The plant's step of the Drake checks, about the simulator's default, adjusted per run so
#: that it divides the retimed duration; the full report repeats the shaped run at half of it.
STEP = 1.0e-4
#: The Drake checks' margin (the contract: 5 % of every limit free for the feedback).
MARGIN = 0.05
#: The held pattern's dead band for the geared run, N m: with the shaper, 3 N m already
#: crossed no backlash on the paper path but tracked to 0.62 mm; 5 N m tracks within 0.5 mm.
HELD_TAU_MIN = 5.0
#: The contract: tracking within 0.5 mm; the two algorithms agree within 0.5 %.
TRACKING_MM = 0.5
AGREE_REL = 5.0e-3


def _times(quick: bool):
    from rrr_drake.description.mechanism import load_mechanism
    from rrr_drake.description.trajectory import preset
    from rrr_drake.retime import RetimeSettings, certify, retime

    grid = GRID_QUICK if quick else GRID_FULL
    settings = {
        "free": RetimeSettings(grid=grid),
        "preload": RetimeSettings(allocation="power", grid=grid),
        "held": RetimeSettings(allocation="power", hold_pattern=True, grid=grid),
    }
    out, rows, failed = {}, [], []
    for path in ("paper", "circle"):
        for name in ("3rrr", "4rrr"):
            mech, traj = load_mechanism(name), preset(path)
            free = retime(mech, traj, settings["free"])
            _, gap = certify(free)
            if gap > AGREE_REL:
                failed.append(f"retime/{name}-{path}: the convex programme is {gap:.2%} off")
            out[(name, path, "free")] = free
            cells = [path, name, f"{1e3 * free.time:.3f}", f"{100 * gap:.2g}"]
            for key in ("preload", "held"):
                if name == "3rrr" and key == "preload":
                    cells.append("- (no internal force)")
                    continue
                from rrr_drake.errors import AllocationError

                try:
                    r = retime(mech, traj, settings[key])
                except AllocationError:
                    cells.append("infeasible")
                    continue
                out[(name, path, key)] = r
                signs = "" if r.pattern is None else " " + "".join("+-"[v < 0] for v in r.pattern)
                cells.append(f"{1e3 * r.time:.3f} (+{100 * (r.time / free.time - 1):.1f} %){signs}")
            rows.append(cells)
    return out, rows, failed, grid


def _figures(results, quick: bool) -> list[Figure]:
    import matplotlib.pyplot as plt

    from rrr_drake.description.mechanism import load_mechanism
    from rrr_drake.description.trajectory import preset
    from rrr_drake.retime import RetimeSettings, retime
    from rrr_drake.retime.plots import phase_plane, torques_figure

    fig, (ax, ax_c) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    phase_plane(
        ax,
        {"4-RRR": results[("4rrr", "paper", "free")], "3-RRR": results[("3rrr", "paper", "free")]},
    )
    ax.set_title("paper path, presets (20 N m motors)")
    curves = {"4-RRR free": results[("4rrr", "circle", "free")]}
    if ("4rrr", "circle", "held") in results:
        curves["4-RRR held"] = results[("4rrr", "circle", "held")]
    phase_plane(ax_c, curves)
    ax_c.set_title("circle, 4-RRR: free and held sign pattern")
    fig.tight_layout()
    phase = Figure(
        "retime_phase_plane.png",
        figure_png(fig),
        "Path speed s' against the arc parameter s, with the velocity limit curve (dashed, the "
        "largest s' any s'' admits; above the plot on the paper's line) and the switching "
        "points (circles).",
    )
    mech = load_mechanism("4rrr-geared")
    grid = GRID_QUICK if quick else GRID_FULL
    r = retime(mech, preset("paper"), RetimeSettings(grid=grid))
    fig = torques_figure(mech, r, title="4rrr-geared, time-optimal paper path")
    torques = Figure(
        "retime_torques.png",
        figure_png(fig),
        f"Torques of the time-optimal paper move on 4rrr-geared ({r.time * 1e3:.2f} ms, the "
        "convex programme's torques) against the output limits (left) and the motor-shaft "
        "limits (right).",
    )
    return [phase, torques]


#: The position loop's bandwidth of the Drake check, Hz. A time-optimal motion loads the meshes
#: hard and fast, and their deflection is what the loop corrects, an error that falls as the
#: square of the bandwidth: the default (half the largest stable bandwidth, about 24 Hz on
#: 4rrr-geared) leaves about 0.5 mm on the shaped held motion, 40 Hz (inside the linearised
#: loop's stability limit of about 48 Hz there, which the simulation checks) about 0.37 mm.
CHECK_BANDWIDTH_HZ = 40.0


def _drake_run(mech, traj, allocation, *, factor: float = 1.0):
    """Simulate ``traj`` with computed torque at about STEP / factor: (h, result)."""
    from rrr_drake.simulation import Gains, simulate

    T = float(traj.t[-1] - traj.t[0])
    h = T / round(T / (STEP / factor))
    with open(os.devnull, "w") as sink:
        res = simulate(
            mech, traj, controller="computed-torque", time_step=h, allocation=allocation,
            gains=Gains(bandwidth_hz=CHECK_BANDWIDTH_HZ), cross_check=False, stream=sink,
        )  # fmt: skip
    return h, res


def _drake(quick: bool):
    from rrr_drake.description.mechanism import load_mechanism
    from rrr_drake.description.trajectory import preset
    from rrr_drake.retime import RetimeSettings, retime
    from rrr_drake.simulation import AllocationSettings

    grid = GRID_QUICK if quick else GRID_FULL
    held = RetimeSettings(
        allocation="power", hold_pattern=True, tau_min=HELD_TAU_MIN, margin=MARGIN, grid=grid
    )
    held_alloc = AllocationSettings(
        method="power", hold_pattern=True, tau_min=HELD_TAU_MIN, preload_min=0.0
    )
    cases = []
    if not quick:
        m4 = load_mechanism("4rrr")
        r = retime(m4, preset("paper"), RetimeSettings(margin=MARGIN, grid=grid))
        cases.append(
            (
                "4rrr, free, min-max",
                m4,
                r.trajectory,
                r.time,
                AllocationSettings(method="min-max"),
                1.0,
                False,
            )
        )
    geared = load_mechanism("4rrr-geared")
    r = retime(geared, preset("paper"), dataclasses.replace(held, shape="zv"))
    zv = r.shaped
    if not quick:
        cases.append(
            ("4rrr-geared, held, optimum", geared, r.trajectory, r.time, held_alloc, 1.0, True)
        )
    for factor in (1.0,) if quick else (1.0, 2.0):
        cases.append(("4rrr-geared, held, --shape zv", geared, zv.trajectory, zv.time,
                      held_alloc, factor, True))  # fmt: skip
    if not quick:
        zvd = retime(geared, preset("paper"), dataclasses.replace(held, shape="zvd")).shaped
        cases.append(("4rrr-geared, held, --shape zvd", geared, zvd.trajectory, zvd.time,
                      held_alloc, 1.0, True))  # fmt: skip
    rows, failed, geared_runs = [], [], []
    for label, mech, traj, T, alloc, factor, gear in cases:
        h, res = _drake_run(mech, traj, alloc, factor=factor)
        lim = mech.torque_limits
        tau = np.asarray(res.tau)
        over = int(np.count_nonzero(np.any(np.abs(tau) > lim, axis=1)))
        use = float(np.max(np.abs(tau) / lim))
        err_mm = 1e3 * float(res.max_position_error)
        bl = res.summary.backlash
        cross = bl.total_crossings if gear else None
        gap = f"{1e3 * max(bl.time_in_gap):.3g}" if gear else "-"
        if gear:
            open_s = np.asarray(bl.time_in_gap)
            geared_runs.append(
                GearedRun(label, h, cross, int(np.count_nonzero(open_s > 0)), float(open_s.max()))
            )
        rows.append([
            label, f"{1e3 * T:.2f}", f"{h:.4g}", f"{err_mm:.3g}", f"{100 * use:.1f} %",
            f"{over} of {len(tau)}", "-" if cross is None else str(cross), gap,
        ])  # fmt: skip
        meant = "optimum" not in label  # the unshaped optimum is shown as the failure it is
        if meant and (err_mm >= TRACKING_MM or over > 0 or (cross or 0) > 0 or res.stopped):
            failed.append(f"retime/Drake {label} at h = {h:.3g} s")
    if not math.isfinite(r.shaped.margin_kept) or r.shaped.margin_kept < 0:
        failed.append("retime/--shape: the shaped motion exceeds the limits")
    return rows, failed, r, geared_runs


@dataclasses.dataclass(frozen=True)
class GearedRun:
    """What one geared Drake run did to the meshes."""

    label: str
    h: float  # s
    crossings: int  # flank changes over all meshes
    meshes_opened: int  # meshes that spent some time in the gap
    longest_gap: float  # s, the most time one mesh spent in the gap


def geared_prose(runs: list[GearedRun]) -> str:
    """One sentence per geared run on what its meshes did, read from the runs themselves."""
    out = []
    for g in runs:
        crosses = (
            "crosses no backlash" if g.crossings == 0 else f"crosses backlash {g.crossings} times"
        )
        if g.meshes_opened == 0:
            opened = "keeps every mesh closed"
        else:
            opened = (
                f"{g.meshes_opened} mesh{'es' if g.meshes_opened > 1 else ''} "
                f"open{'' if g.meshes_opened > 1 else 's'} for up to {1e3 * g.longest_gap:.3g} ms"
            )
        out.append(f"In Drake, {g.label} (h = {g.h:.4g} s) {crosses}; {opened}.")
    return " ".join(out)


def section_retime(*, quick: bool = False) -> tuple[Section, list[str]]:
    """The retime section and the names of its failed checks.

    Args:
        quick: 100 stages instead of 400, and only the shaped geared Drake run at one step.
    """
    results, rows, failed, grid = _times(quick)
    figures = _figures(results, quick)
    drake_rows, drake_failed, shaped, geared_runs = _drake(quick)
    failed += drake_failed
    t = {k: v.time for k, v in results.items()}
    faster = {p: 1 - t[("4rrr", p, "free")] / t[("3rrr", p, "free")] for p in ("paper", "circle")}
    sh = shaped.shaped
    modes = ", ".join(f"{m.frequency_hz:.1f}" for m in sh.shaper.modes)
    return (
        Section(
            id="retime",
            title="How fast: time-optimal motion with the gears held",
            blocks=[
                Para(
                    "`rrr-drake retime` keeps a path and finds the fastest rest-to-rest motion "
                    "along it under the motor limits (TOPP-RA, certified by the convex programme "
                    f"in MathematicalProgram), here on {grid} stages"
                    + (" (--quick: a coarse grid)" if quick else "")
                    + f". With the same 20 N m motors the 4-RRR is {100 * faster['paper']:.1f} % "
                    f"faster than the 3-RRR on the paper's path and {100 * faster['circle']:.1f} "
                    "% on the circle. The preload columns are the price of the backlash-free "
                    "preload in cycle time."
                ),
                Table(
                    header=[
                        "path",
                        "mechanism",
                        "T free (ms)",
                        "convex programme gap (%)",
                        "T with mu >= 0.2 N m (ms)",
                        "T held sign pattern, |tau| >= 0.2 N m (ms)",
                    ],
                    rows=rows,
                    caption="Minimum times on the presets (free: any torques in the limits).",
                ),  # fmt: skip
                *figures,
                Para(
                    "Drake (computed torque, margin 0.05). The time-optimal torques jump at the "
                    "switching point, and on compliant gears that step rings the mesh modes: the "
                    "held-pattern optimum can cross the backlash although no planned torque does. "
                    f"`--shape zv` convolves the optimum with one zero-vibration shaper per mesh "
                    f"mode of the drives' linearisation (here {modes} Hz, "
                    f"+{1e3 * sh.shaper.duration:.1f} ms), so the steps leave the meshes at "
                    f"rest; the shaped motion keeps {100 * sh.margin_kept:.2f} % of every limit "
                    "free (`--shape zvd`, each shaper twice, is robust to the modes' spread at "
                    f"twice the delay). Dead band |tau_i| >= {HELD_TAU_MIN:g} N m. "
                    + geared_prose(geared_runs)
                ),
                Table(
                    header=[
                        "retimed motion",
                        "T (ms)",
                        "h (s)",
                        "tracking max (mm)",
                        "largest |tau| / limit",
                        "steps above a limit",
                        "backlash crossings",
                        "most time one mesh is in the gap (ms)",
                    ],
                    rows=drake_rows,
                    caption="The retimed motions in Drake (steps above a limit: steps where some "
                    "commanded |tau_i| exceeds its output torque limit).",
                ),  # fmt: skip
            ],
        ),
        failed,
    )
