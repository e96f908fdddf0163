"""Drake says the retimed motion is real: ``rrr-drake simulate`` (computed torque) of a short
move retimed with ``--margin 0.05`` tracks within 0.5 mm with every motor inside its limit.

Independent: the Drake MultibodyPlant with its loop-closing constraints integrates the motion
under the controller's torques; nothing of the retiming enters it but the planned trajectory.
"""

from __future__ import annotations

import re

import numpy as np
from cli_runner import run_cli

from rrr_drake.description.trajectory import point_to_point, trajectory_to_csv

#: The contract: tracking within 0.5 mm.
TRACKING_MM = 0.5
#: The presets' output torque limit, N m: with 5 % kept free the computed-torque correction has
#: 1 N m of room.
LIMIT = 20.0
#: The plant's step, about the default 1e-4 s, adjusted to divide the retimed duration.
STEP = 1.0e-4


def test_retimed_short_move_tracks_in_drake_with_motors_in_their_limits(tmp_path):
    move = point_to_point(start=(0.0, 0.0, 0.0), end=(0.02, 0.01, 0.05), duration=1.0)
    (tmp_path / "move.csv").write_text(trajectory_to_csv(move))
    r = run_cli(
        "retime", "-m", "4rrr", "-t", "move.csv", "-o", "fast.csv", "--margin", "0.05",
        "--grid", "100",
        cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    T = np.loadtxt(tmp_path / "fast.csv", delimiter=",", skiprows=1)[-1, 0]
    h = float(T / round(T / STEP))
    s = run_cli(
        "simulate", "-m", "4rrr", "-t", "fast.csv", "-o", "sim.csv", "-c", "computed-torque",
        "--allocation", "min-max", "-H", repr(h),
        cwd=tmp_path,
    )  # fmt: skip
    assert s.returncode == 0, s.stdout + s.stderr
    err_mm = float(re.search(r"position error\s+max ([0-9.e-]+) mm", s.stdout).group(1))
    assert err_mm < TRACKING_MM
    rows = np.genfromtxt(tmp_path / "sim.csv", delimiter=",", names=True)
    tau = np.stack([rows[f"tau_{i}"] for i in range(1, 5)], axis=1)
    assert np.abs(tau).max() <= LIMIT
    assert np.abs(tau).max() >= 0.9 * LIMIT  # the move does use the motors
