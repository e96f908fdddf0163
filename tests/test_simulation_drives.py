"""``rrr-drake simulate`` with drives: rotors, gear meshes with play, the backlash columns.

The runs are short (0.5 s of the circle, 1000-2000 steps) so that the file stays cheap.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from rrr_drake.cli import main
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset
from rrr_drake.dynamics.drives import motor_torques
from rrr_drake.simulation import csv_columns, make_plan
from rrr_drake.studies.sim_studies import ENERGY_TOL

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


#: The energy balance's residual (motor work minus the kinetic energy change, the friction and
#: mesh-damping dissipation and the mesh springs' stored energy) is held to ENERGY_TOL of the
#: motor work: SAP's implicit step dissipates O(h), the bound of the direct-drive row sim-energy
#: (rrr_drake.studies.sim_studies.ENERGY_TOL, 1 %; measured 0.28 % here at h = 1e-4 s).
#: Halving h must halve that residual (first order): R(h / 2) / R(h) within 0.5 +- 0.05, i.e. a
#: second-order part at most 10 % of the first at h, so the balance extrapolated to h -> 0,
#: 2 R(h / 2) - R(h), is at most 10 % of R(h). Measured 0.5008 (h = 1e-4 s -> 5e-5 s).
FIRST_ORDER_RATIO, FIRST_ORDER_SLACK = 0.5, 0.05
#: The run: 4rrr-geared on the paper move (0.04 s), computed-torque, at h and h / 2.
ENERGY_STEP = 1.0e-4


def _energy_balance(h: float) -> dict:
    """The energy terms of one simulated geared run, J, each from its own source:

    * motor work: the run log's sum u_m . (theta_m,k+1 - theta_m,k) (the actuation is held
      over each step, theta_m the rotor angles);
    * kinetic (and potential) energy change: Drake's plant (links, platform and rotors);
    * friction: the torques the gear system applied to the rotors over each step (Drake's
      logger of its ``tau_friction`` port) times the rotor-angle steps, dissipated = -work;
    * the mesh springs' stored energy: k/2 (|delta| - b/2)^2 beyond the flank, from the logged
      play delta at the first and last rows;
    * mesh damping: the logged mesh torque minus its spring part k (delta -+ b/2), times the
      play's step, on the steps in contact (tau_mesh != 0).
    """
    from rrr_drake.simulation import build_simulation, run

    mech = load_mechanism("4rrr-geared")
    plan = make_plan(mech, preset("paper"), time_step=h)
    setup = build_simulation(mech, plan, controller="computed-torque", log_steps=True)
    r = run(setup)
    assert r.completed
    iq_r, _, _, _ = setup.drives.indices()
    _, tau_f = setup.logged("tau_friction")
    assert tau_f.shape == (r.t.size, mech.n)
    d_theta_r = np.diff(r.q[:, iq_r], axis=0)
    drives = setup.drives.drives
    k = np.array([d.mesh_stiffness for d in drives])
    half = 0.5 * np.array([d.backlash for d in drives])
    delta, tau_mesh = r.play, r.tau_mesh
    beyond = np.maximum(np.abs(delta) - half, 0.0)
    spring = k * np.sign(delta) * beyond
    contact = tau_mesh[:-1] != 0.0
    terms = {
        "motor work": r.summary.motor_work,
        "kinetic": r.kinetic[-1] - r.kinetic[0],
        "potential": r.potential[-1] - r.potential[0],
        "friction": -float(np.sum(tau_f[:-1] * d_theta_r)),
        "mesh spring": float(np.sum(0.5 * k * (beyond[-1] ** 2 - beyond[0] ** 2))),
        "mesh damping": float(
            np.sum(np.where(contact, (tau_mesh - spring)[:-1] * np.diff(delta, axis=0), 0.0))
        ),
    }
    terms["residual"] = terms["motor work"] - sum(
        terms[c] for c in ("kinetic", "potential", "friction", "mesh spring", "mesh damping")
    )
    return terms


def test_geared_run_balances_motor_work_against_drakes_energy_and_the_drive_losses():
    """The work the motors supply equals the change of Drake's kinetic energy (rotors, links,
    platform) plus what friction and mesh damping dissipate plus the mesh springs' stored
    energy, up to SAP's O(h) dissipation: within ENERGY_TOL of the motor work at h, and first
    order in h (halving h halves the residual). Friction (~4 % of the motor work) is above the
    tolerance and the springs' energy (~0.06 %) above what the first-order check admits, so
    leaving either out fails; the mesh damping (~3e-6 of it) is too small to be checked here."""
    coarse, fine = _energy_balance(ENERGY_STEP), _energy_balance(ENERGY_STEP / 2)
    W = coarse["motor work"]
    assert W > 0.0 and coarse["friction"] > 0.0 and coarse["mesh damping"] >= 0.0
    assert abs(coarse["residual"]) <= ENERGY_TOL * W, coarse
    ratio = fine["residual"] / coarse["residual"]
    assert abs(ratio - FIRST_ORDER_RATIO) <= FIRST_ORDER_SLACK, (ratio, coarse, fine)
    # the terms the checks above rely on are as large as the docstring says
    assert coarse["friction"] > ENERGY_TOL * W
    # (without the springs' energy E the ratio is (R / 2 + E) / (R + E): off by more than the
    # slack s once E > 2 s / (1 - 2 s) |R|)
    s = FIRST_ORDER_SLACK
    assert coarse["mesh spring"] > 2 * s / (1 - 2 * s) * abs(coarse["residual"])
