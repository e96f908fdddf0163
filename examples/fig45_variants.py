"""The paper's Fig. 4-5 reading (a dead band and the orientation of B) under variations.

The reproduction is the ``sway`` move (y = -0.06 sin(2 pi t / 6) m) on the ``4rrr`` preset,
power-optimal with mu' = -mu >= 0.2 N m and a dead band tau_min = 0.3 N m. Each row changes one
thing and prints the range of mu', the times of its peaks and troughs, the sign patterns used,
the swing of each motor and how many samples have sign(tau) = +-sign(B).
Run: python examples/fig45_variants.py
"""

from dataclasses import replace
from pathlib import Path

import numpy as np

import rrr_drake as rd
from rrr_drake.description.trajectory import Trajectory, sinusoid
from rrr_drake.studies.findings import extrema

FLOOR, DEAD_BAND, PERIOD, AMPLITUDE = 0.2, 0.3, 6.0, 0.06
#: An asymmetric design nobody tuned this on (irregular bases, mixed working modes).
ASYM4 = Path(__file__).resolve().parent.parent / "verify" / "mechanisms" / "asym4.toml"


def rest_to_rest(period: float = PERIOD, n_samples: int = 601) -> Trajectory:
    """y = -A (sin w t - sin 2 w t / 2): the same cycle starting and ending at rest."""
    w = 2 * np.pi / period
    t = np.linspace(0.0, period, n_samples)
    z = np.zeros_like(t)
    y = -AMPLITUDE * (np.sin(w * t) - np.sin(2 * w * t) / 2)
    vy = -AMPLITUDE * w * (np.cos(w * t) - np.cos(2 * w * t))
    ay = AMPLITUDE * w**2 * (np.sin(w * t) - 2 * np.sin(2 * w * t))
    return Trajectory(
        t=t,
        x=np.c_[z, y, z],
        xi=np.c_[z, vy, z],
        xi_dot=np.c_[z, ay, z],
        name="rest-to-rest sway",
    )


def row(label, mech, traj, *, tau_min=DEAD_BAND, sign="negative") -> None:
    prof = rd.torque_profile(mech, traj)
    kw = {"preload_min": FLOOR, "preload_sign": sign, "tau_min": tau_min, "t": traj.t}
    kw["backend"] = "closed-form"
    r = rd.allocate(mech, prof.J, prof.b, prof.theta_dot, method="power", **kw)
    mu_p = -r.mu if sign == "negative" else r.mu  # the paper's orientation of B
    peaks, troughs = extrema(traj.t, mu_p)
    s_tau, s_B = np.sign(r.tau), np.sign(r.B)
    along = np.all(s_tau == s_B, axis=1) | np.all(s_tau == -s_B, axis=1)
    swing = np.ptp(r.tau[r.ok], axis=0)
    patterns = " ".join(sorted(set(r.pattern[r.ok].tolist())))
    print(
        f"{label:<34} mu' [{np.nanmin(mu_p):.3f}, {np.nanmax(mu_p):.3f}] N m  "
        f"peaks {np.round(peaks, 2).tolist()} s  troughs {np.round(troughs, 2).tolist()} s  "
        f"patterns {patterns}  swing {np.round(swing, 3).tolist()} N m  "
        f"+-sign(B) at {int(np.count_nonzero(along & r.ok))}/{traj.n_samples}"
    )


def main() -> None:
    m4 = rd.load_mechanism("4rrr")
    sway = rd.load_trajectory("sway")
    row("reproduction (sway, tau_min 0.3)", m4, sway)
    row("our orientation (mu >= 0.2)", m4, sway, sign="positive")
    row("tau_min = 0.1 N m", m4, sway, tau_min=0.1)
    row("tau_min = 0 (no dead band)", m4, sway, tau_min=0.0)
    row("rest-to-rest cycle", m4, rest_to_rest())
    for period in (5.0, 7.0):
        row(f"period {period:g} s", m4, sinusoid(period=period, n_samples=int(100 * period) + 1))
    row("gravity -9.81 m/s^2 along y", replace(m4, gravity=(0.0, -9.81)), sway)
    asym = rd.load_mechanism(ASYM4)
    for n in (601, 1201):
        row(f"asym4, no gravity, {n} samples", replace(asym, gravity=(0.0, 0.0)),
            sinusoid(n_samples=n))  # fmt: skip


if __name__ == "__main__":
    main()
