"""The paper's claim: on the same move the redundant 4-RRR needs less peak torque than a 3-RRR.

Both presets are identical chain by chain; only the number and placement of the chains differ.
Run: python examples/three_vs_four.py
"""

import rrr_drake as rd


def main() -> None:
    traj = rd.load_trajectory("paper")
    peaks = {}
    for name in ("3rrr", "4rrr"):
        mech = rd.load_mechanism(name)
        screw = rd.torque_profile(mech, traj)
        drake = rd.torque_profile(mech, traj, formulation="drake")  # the independent reference
        gap = abs(screw.tau - drake.tau).max()
        peaks[name] = screw.peak_torque.max()
        print(f"{name}: peak single-motor |tau| = {peaks[name]:.4f} N m (vs Drake: {gap:.1e} N m)")
    saving = 1.0 - peaks["4rrr"] / peaks["3rrr"]
    print(f"the fourth chain lowers the peak torque by {100 * saving:.1f} %")


if __name__ == "__main__":
    main()
