"""Describe a 4-RRR in code, check its Jacobian's conditioning and its torques on a move.

Run: python examples/own_mechanism.py
"""

import numpy as np

import rrr_drake as rd


def square_4rrr(*, base_radius: float, platform_radius: float, link: float) -> rd.Mechanism:
    """A symmetric 4-RRR with chains at 45/135/225/315 deg and thin-rod links (m l^2 / 12)."""
    chains = []
    for angle in np.deg2rad([45.0, 135.0, 225.0, 315.0]):
        u = np.array([np.cos(angle), np.sin(angle)])
        rod = {"length": link, "mass": 0.3, "inertia": 0.3 * link**2 / 12, "com": link / 2}
        chains.append(
            {
                "base": (base_radius * u).tolist(),
                "attach": (platform_radius * u).tolist(),
                "elbow": 1,
                "torque_limit": 20.0,
                "link1": rod,
                "link2": dict(rod, mass=0.2, inertia=0.2 * link**2 / 12),
            }
        )
    return rd.mechanism_from_dict(
        {
            "name": f"4-RRR r_b={base_radius} m",
            "platform": {"mass": 0.5, "inertia": 9.0e-4},
            "chains": chains,
        }
    )


def main() -> None:
    traj = rd.load_trajectory("paper")  # Gao & Zhang Sec. 3.1: 10 g along +x for 0.04 s
    for base_radius in (0.22, 0.25, 0.28):
        mech = square_4rrr(base_radius=base_radius, platform_radius=0.05, link=0.2)
        prof = rd.torque_profile(mech, traj)
        print(
            f"{mech.name}: peak |tau| = {prof.peak_torque.max():.3f} N m, "
            f"worst cond(J) = {prof.cond.max():.3g}"
        )
    print(rd.mechanism_to_toml(mech).splitlines()[0], "... (the last design, as TOML)")


if __name__ == "__main__":
    main()
