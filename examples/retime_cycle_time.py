"""Minimum cycle time of the 3-RRR and 4-RRR presets with the same motors, and what holding the
backlash-free preload costs: ``python examples/retime_cycle_time.py`` (figures go to the cwd).

Prints a table of minimum times (TOPP-RA, each certified by the convex programme) on the
paper's path and on the circle, and writes ``retime_phase_plane.png`` (s' against s with the
velocity limit curves and switching points) and ``retime_torques.png`` (the torques of the
4-RRR's time-optimal paper move against the limits, from the convex programme's torques).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rrr_drake import load_mechanism  # noqa: E402
from rrr_drake.description.trajectory import preset  # noqa: E402
from rrr_drake.retime import RetimeSettings, certify, retime  # noqa: E402
from rrr_drake.retime.plots import phase_plane, torques_figure  # noqa: E402

FREE = RetimeSettings()
PRELOAD = RetimeSettings(allocation="power")  # mu >= 0.2 N m
HELD = RetimeSettings(allocation="power", hold_pattern=True)  # one sign pattern, |tau| >= 0.2


def main() -> None:
    rows = []
    kept = {}
    for path in ("paper", "circle"):
        for name in ("3rrr", "4rrr"):
            mech = load_mechanism(name)
            traj = preset(path)
            r_free = retime(mech, traj, FREE)
            T_cvx, gap = certify(r_free)
            kept[(name, path)] = r_free
            cells = [f"{1e3 * r_free.time:.3f}", f"{100 * gap:.1e}"]
            for settings in (PRELOAD, HELD):
                if name == "3rrr" and not settings.hold_pattern:
                    cells.append("-")  # no internal force to preload with 3 chains
                    continue
                try:
                    r = retime(mech, traj, settings)
                    extra = (
                        f" ({''.join('+' if v > 0 else '-' for v in r.pattern)})"
                        if r.pattern
                        else ""
                    )
                    cells.append(
                        f"{1e3 * r.time:.3f} (+{100 * (r.time / r_free.time - 1):.1f} %){extra}"
                    )
                except Exception as exc:  # an infeasible hold is a result, not a failure
                    cells.append(f"infeasible ({type(exc).__name__})")
            rows.append((path, name, *cells))
    head = ("path", "mechanism", "T free (ms)", "convex gap (%)", "T mu>=0.2 (ms)", "T held (ms)")
    print(" | ".join(head))
    for row in rows:
        print(" | ".join(row))

    fig, (ax, ax_c) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    phase_plane(ax, {"4-RRR": kept[("4rrr", "paper")], "3-RRR": kept[("3rrr", "paper")]})
    ax.set_title("paper path, presets (20 N m motors)")
    held = retime(load_mechanism("4rrr"), preset("circle"), HELD)
    phase_plane(ax_c, {"4-RRR free": kept[("4rrr", "circle")], "4-RRR held": held})
    ax_c.set_title("circle, 4-RRR: free and held sign pattern")
    fig.tight_layout()
    fig.savefig("retime_phase_plane.png", dpi=120)
    print("wrote retime_phase_plane.png")

    mech = load_mechanism("4rrr-geared")
    r = retime(mech, preset("paper"), FREE)
    fig = torques_figure(mech, r, title="4rrr-geared, time-optimal paper path")
    fig.savefig("retime_torques.png", dpi=120)
    print("wrote retime_torques.png")


if __name__ == "__main__":
    main()
