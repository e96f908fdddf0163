"""``rrr-drake simulate`` with drives: rotors, gear meshes with play, the backlash columns.

The runs are short (0.5 s of the circle, 1000-2000 steps) so that the file stays cheap.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from rrr_drake.cli import main
from rrr_drake.drive import motor_torques
from rrr_drake.mechanism import load_mechanism
from rrr_drake.simulation import csv_columns, make_plan
from rrr_drake.trajectory import preset

HERE = Path(__file__).resolve().parent
ASYM = str(HERE / "mechanisms" / "asym4-geared-all.toml")
#: The held sign pattern with a preload of at least 0.2 N m and a 0.1 N m dead band.
HELD = ["--allocation", "power", "--preload-min", "0.2", "--tau-min", "0.1", "--hold-pattern"]
MIN_NORM = ["--allocation", "min-norm"]
#: The runs: (mechanism, time step, PD bandwidth). 4rrr-geared at h = 2.5e-4 s is below its
#: smooth Coulomb law's step limit (3.5e-4 s) and its mesh's accuracy step (2.9e-4 s), and
#: 40 Hz below its largest stable bandwidth (about 50 Hz); the asymmetric one's stiffest mesh
#: (8e3 N m/rad on 2e-2 kg m^2 reflected) needs h <= 3.9e-4 s, and 15 Hz is below its largest
#: stable bandwidth (28 Hz, :mod:`rrr_drake.simulation.stability`; the 40 Hz of the presets
#: rings there: the platform's share raises the inertia the meshes drive).
RUNS = {
    "4rrr-geared": ("4rrr-geared", "2.5e-4", "40"),
    "asym4-geared-all": (ASYM, "2.5e-4", "15"),
}
#: CSV values carry 12 significant digits: the start's mesh torque equals the first command to
#: that rounding of torques below 20 N m.
CSV_ABS_TORQUE = 1e-9


def _simulate(tmp_path, key: str, alloc: list[str], capsys) -> tuple[dict, list[str]]:
    mech, h, bw = RUNS[key]
    out = tmp_path / f"{key}.csv"
    args = ["simulate", "-m", mech, "-t", "circle", "--until", "0.5", "-H", h]
    args += ["--bandwidth", bw, *alloc, "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out.splitlines()
    data = np.genfromtxt(out, delimiter=",", names=True)
    header = out.read_text().splitlines()[0].split(",")
    return {"data": data, "header": header, "mech": load_mechanism(mech)}, text


def _flanks(run) -> np.ndarray:
    d, n = run["data"], run["mech"].n
    return np.column_stack([d[f"flank_{i}"] for i in range(1, n + 1)])


def _crossings(flank: np.ndarray) -> np.ndarray:
    """Flank changes +1 <-> -1 per column, steps inside the gap skipped (from the CSV)."""
    out = []
    for col in flank.T:
        loaded = col[col != 0]
        out.append(int(np.count_nonzero(np.diff(loaded) != 0)))
    return np.array(out)


def _printed_crossings(lines: list[str]) -> tuple[list[int], int]:
    per = [int(m.group(1)) for ln in lines if (m := re.match(r"\s+motor \d: (\d+) crossings", ln))]
    total = [int(m.group(1)) for ln in lines if (m := re.match(r"\s+total (\d+) crossings", ln))]
    return per, total[0]


@pytest.mark.parametrize("key", list(RUNS))
def test_cli_held_preload_never_crosses_the_play_and_min_norm_does(tmp_path, capsys, key):
    held, held_lines = _simulate(tmp_path, key, HELD, capsys)
    mn, mn_lines = _simulate(tmp_path, key, MIN_NORM, capsys)
    n = held["mech"].n
    assert held["header"] == csv_columns(n, drives=True)
    assert held["header"][: len(csv_columns(n))] == csv_columns(n)
    for run, lines in ((held, held_lines), (mn, mn_lines)):
        per, total = _printed_crossings(lines)
        # The summary's running count against a count from the CSV's flank columns.
        assert per == list(_crossings(_flanks(run))) and total == sum(per)
    assert sum(_printed_crossings(held_lines)[0]) == 0
    assert sum(_printed_crossings(mn_lines)[0]) >= 1


@pytest.mark.parametrize("key", list(RUNS))
def test_cli_drive_columns_follow_the_mesh_law(tmp_path, capsys, key):
    """Inside the gap (|play| <= b/2) the flank is 0 and no torque passes; on a flank the
    mesh pushes the link the flank's way; the run starts on the loaded flank of its first
    command, carrying exactly that torque (no start transient)."""
    run, _ = _simulate(tmp_path, key, MIN_NORM, capsys)
    d, mech = run["data"], run["mech"]
    for i, c in enumerate(mech.chains, start=1):
        half = 0.5 * c.drive.backlash
        play, flank, tau_m = d[f"play_{i}"], d[f"flank_{i}"], d[f"tau_mesh_{i}"]
        inside = np.abs(play) <= half
        assert np.array_equal(flank == 0, inside)
        assert np.all(tau_m[inside] == 0.0)
        assert np.all(np.sign(tau_m[~inside]) * flank[~inside] >= 0)
        assert np.all(np.sign(play[~inside]) == flank[~inside])
        assert abs(tau_m[0] - d[f"tau_{i}"][0]) <= CSV_ABS_TORQUE


def test_cli_plain_mechanism_keeps_the_plain_header(tmp_path, capsys):
    out = tmp_path / "plain.csv"
    assert main(["simulate", "--time-step", "1e-3", "--until", "0.01", "--out", str(out)]) == 0
    assert out.read_text().splitlines()[0].split(",") == csv_columns(4)
    assert "backlash" not in capsys.readouterr().out


def test_cli_refuses_a_step_above_the_mesh_stability_limit(tmp_path, capsys):
    out = tmp_path / "coarse.csv"
    args = ["simulate", "-m", "4rrr-geared", "-t", "circle", "-H", "1e-3", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # 1e-3 s is above both the mesh's limit (9.2e-4 s) and the friction's (3.5e-4 s): the
    # friction's is checked first and names its own limit
    assert len(err) == 1 and "smooth Coulomb law" in err[0] and "drive 1" in err[0]
    assert not out.exists() and not list(tmp_path.glob(".coarse.csv.*"))


#: The refusal prints |tau_motor| with 4 significant digits (:.4g): <= 5e-4 relative.
PRINTED_TORQUE_RTOL = 5e-4


def test_plan_over_a_motor_torque_limit_is_refused(tmp_path, capsys):
    """A motor too weak for the plan (chain 3 at 0.3 N m) is refused before anything is
    simulated: exit 1, one line naming the motor, the time and its torque against the limit.
    The figure is the motor torque of the same plan on the preset (whose 1.11 N m motors
    carry it: the output-side allocation does not depend on the motor limit)."""
    weak = str(HERE / "mechanisms" / "4rrr-geared-weak-motor3.toml")
    out = tmp_path / "weak.csv"
    h = 2.5e-4
    assert main(["simulate", "-m", weak, "-H", str(h), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists()
    m = re.search(r"t = ([0-9.e+-]+) s .*motor (\d) \|tau_motor\| = ([0-9.e+-]+) N m > 0\.3 N m",
                  err[0])  # fmt: skip
    assert m is not None, err[0]
    t, motor, torque = float(m.group(1)), int(m.group(2)), float(m.group(3))
    preset_mech = load_mechanism("4rrr-geared")
    plan = make_plan(preset_mech, preset("paper"), time_step=h)
    u = motor_torques(preset_mech, plan.tau, plan.theta_dot, plan.theta_ddot)
    k = int(np.argmin(np.abs(plan.t - t)))
    assert motor == 3 and np.abs(u[:, [0, 1, 3]]).max() <= 1.11  # only chain 3 is too weak
    assert torque == pytest.approx(abs(u[k, 2]), rel=PRINTED_TORQUE_RTOL) and torque > 0.3
    assert main(["simulate", "-m", "4rrr-geared", "-H", str(h), "--until", "0.002",
                 "--out", str(out)]) == 0  # fmt: skip
