"""Simulate the closed-chain 4-RRR in Drake on the paper's 10 g move and write an offline replay.

Run: python examples/simulate_replay.py [OUT_DIR]   (default: the current directory)
Writes OUT_DIR/replay.html, a self-contained Meshcat page that plays without a network.
"""

import sys
from pathlib import Path

import numpy as np

import rrr_drake as rd


def main(out_dir: Path) -> None:
    mech = rd.load_mechanism("4rrr")
    traj = rd.load_trajectory("paper")
    result = rd.simulate(mech, traj, controller="computed-torque", time_step=1.0e-4)
    error = np.abs(result.x[:, :2] - result.x_ref[:, :2]).max()
    print(
        f"{result.controller} at h = {result.time_step:g} s: platform within {error * 1e3:.3f} mm "
        f"of the plan, loops closed within {result.loop_gap.max() * 1e6:.2f} um"
    )
    html, _ = rd.export_html(mech, result)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / "replay.html"
    out.write_text(html)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path.cwd())
