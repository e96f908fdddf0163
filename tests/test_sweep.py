"""Sweep specs and metrics: validation before any work, and the rows of a Dask run against the
same metrics computed directly (hand-built mechanisms, the MathematicalProgram allocation, the
report's conditioning map), without Dask.

These are checks of the sweep's plumbing (spec paths, workers, the stored table), not of the
metrics themselves: those are held to independent computations in test_screw,
test_allocation, test_capability and test_simulation. Only the mechanisms (built by hand with
dataclasses) and the allocation backend (the MathematicalProgram here, the closed form in the
sweep) differ between the two sides."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from sweep_rows import assert_same_rows

from rrr_drake.allocation import allocate
from rrr_drake.cli import main
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import load_trajectory
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques
from rrr_drake.errors import SweepError
from rrr_drake.studies.capability import acceleration_capability
from rrr_drake.studies.workspace import conditioning_map
from rrr_drake.sweep import designs, parse_spec, read_results, run_sweep

#: Closed-form against MathematicalProgram allocation: the interior-point torques agree with
#: the exact ones to sqrt(solver tolerance) = 1e-5 of the sample's torque scale at worst (a
#: degenerate optimum); at the peak sample that scale is the peak itself.
ALLOC_RTOL = 1.0e-5
#: The same numpy computation in two processes (or one): only the evaluation order of sums
#: could differ, so a few ulps.
SAME_RTOL = 1.0e-12

SPEC = """
base = ["3rrr", "4rrr"]
trajectories = ["paper"]
samples = 3
seed = 1
[workspace]
resolution = 9
[[parameters]]
name = "l1"
path = "chains.*.link1.length"
range = [0.18, 0.22]
[[parameters]]
name = "mp"
path = "platform.mass"
values = [0.4, 0.7]
[[parameters]]
name = "rb"
path = "base_radius"
range = [0.23, 0.27]
"""


def _by_hand(base: str, l1: float, mp: float, rb: float):
    """The design built from the preset with dataclasses, not through the spec's dict paths."""
    mech = load_mechanism(base)
    chains = []
    for c in mech.chains:
        ang = math.atan2(c.base[1], c.base[0])
        chains.append(
            dataclasses.replace(
                c,
                base=(rb * math.cos(ang), rb * math.sin(ang)),
                link1=dataclasses.replace(c.link1, length=l1),
            )
        )
    return dataclasses.replace(
        mech, chains=tuple(chains), platform=dataclasses.replace(mech.platform, mass=mp)
    )


def test_dask_rows_equal_a_direct_computation(tmp_path):
    spec = parse_spec(SPEC, source="spec")
    res = run_sweep(spec, tmp_path / "out", workers=1)
    rows = res.table.to_pylist()
    assert res.n_designs == 6 and len(rows) == 6
    assert [r["base"] for r in rows] == ["3rrr"] * 3 + ["4rrr"] * 3
    traj = load_trajectory("paper")
    ws = spec.workspace
    for r in rows:
        mech = _by_hand(r["base"], r["l1"], r["mp"], r["rb"])
        dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot)
        tau = min_norm_torques(dyn.J, dyn.b)
        assert r["status"] == "ok"
        assert r["chains"] == mech.n
        assert r["peak_tau_min_norm"] == pytest.approx(np.abs(tau).max(), rel=SAME_RTOL)
        power = allocate(
            mech, dyn.J, dyn.b, dyn.theta_dot, method="power", backend="mp", t=traj.t,
            preload_min=None if mech.n == 4 else 0.0,
        )  # fmt: skip
        if np.all(power.ok):
            assert r["peak_tau_power"] == pytest.approx(np.abs(power.tau).max(), rel=ALLOC_RTOL)
        else:
            assert math.isnan(r["peak_tau_power"])
        assert r["preload_feasible"] == (bool(np.all(power.ok)) if mech.n == 4 else None)
        cm = conditioning_map(mech, half_width=ws.half_width, resolution=ws.resolution)
        usable = cm.cond <= ws.cond_limit
        assert r["usable_workspace_fraction"] == usable.mean()
        assert r["min_sigma_jx"] == pytest.approx(np.nanmin(cm.sigma_min_Jx), rel=SAME_RTOL)
        X, Y = np.meshgrid(cm.xs, cm.ys)
        poses = np.stack((X[usable], Y[usable], np.zeros(usable.sum())), -1)
        cap = acceleration_capability(mech, poses).min()
        assert r["accel_capability"] == pytest.approx(cap, rel=SAME_RTOL)
        if mech.n == 4:
            cap_mu = acceleration_capability(mech, poses, mu_min=ws.preload_min).min()
            assert r["accel_capability_preload"] == pytest.approx(cap_mu, rel=SAME_RTOL)
    # the files hold the same table; the parts are gone after the merge
    assert_same_rows(read_results(tmp_path / "out").to_pylist(), rows)
    assert (tmp_path / "out" / "results.csv").read_text().count("\n") == 7
    assert not list((tmp_path / "out" / "parts").iterdir())


def test_unreachable_design_is_a_row_not_a_crash(tmp_path):
    # links of 0.1 m cannot reach from a base radius of 0.3 m to the platform at 0.05 m
    spec = parse_spec(
        """
base = "4rrr"
trajectories = ["paper"]
grid = true
[workspace]
resolution = 5
[[parameters]]
name = "l1"
path = "chains.*.link1.length"
values = [0.1, 0.2]
[[parameters]]
name = "l2"
path = "chains.*.link2.length"
values = [0.1]
""",
        source="spec",
    )
    rows = run_sweep(spec, tmp_path / "o", workers=1).table.to_pylist()
    assert [r["status"] for r in rows] == ["unreachable", "ok"]
    assert "chain" in rows[0]["reason"]
    assert math.isnan(rows[0]["peak_tau_min_norm"]) and rows[1]["peak_tau_min_norm"] > 0


def test_sweep_where_no_design_is_ok_says_so_and_exits_1(tmp_path, capsys):
    # links of 0.1 m cannot reach from a base radius of 0.3 m to the platform at 0.05 m
    path = tmp_path / "spec.toml"
    path.write_text(
        "base = '4rrr'\ntrajectories = ['paper']\ngrid = true\n[workspace]\nresolution = 5\n"
        "[[parameters]]\nname = 'l1'\npath = 'chains.*.link1.length'\nvalues = [0.1]\n"
        "[[parameters]]\nname = 'l2'\npath = 'chains.*.link2.length'\nvalues = [0.1]\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1"]) == 1
    text = capsys.readouterr().out
    assert text.startswith("1 design x 1 trajectory: computed 1,")
    assert "1 design, 1 row; status: unreachable 1" in text
    (line,) = [x for x in text.splitlines() if x.startswith("no design was ok")]
    reason = read_results(out).to_pylist()[0]["reason"]
    assert line.startswith("no design was ok (unreachable 1); first reason") and reason in line
    assert "metric" not in text  # no empty table of best designs
    assert (out / "pareto.png").exists() and (out / "summary.txt").read_text() in text


BAD = [
    ("samples = 4\nbase = '4rrr'\ntrajectories = ['paper']\ncolour = 1\n", "unknown key 'colour'"),
    ("samples = 4\nbase = '4rrr'\ntrajectories = ['paper']\n"
     "[[parameters]]\nname = 'x'\npath = 'chains.*.link3.length'\nrange = [0, 1]\n",
     "does not exist"),
    ("samples = 4\nbase = '4rrr'\ntrajectories = ['paper']\n"
     "[[parameters]]\nname = 'x'\npath = 'chains.5.link1.length'\nrange = [0.1, 0.2]\n",
     "chain 5 does not exist"),
    ("samples = 4\nbase = '4rrr'\ntrajectories = ['paper']\n"
     "[[parameters]]\nname = 'x'\npath = 'platform.mass'\nrange = [-1.0, 0.5]\n",
     "must be positive"),
    ("samples = 4\nbase = '4rrr'\ntrajectories = ['nowhere.csv']\n", "nowhere.csv"),
    ("grid = true\nsamples = 4\nbase = '4rrr'\ntrajectories = ['paper']\n", "samples"),
    ("samples = 4\nbase = '4rrr'\ntrajectories = ['paper']\n"
     "[[parameters]]\nname = 'x'\npath = 'chains.*.elbow'\nvalues = [1, -1]\n",
     "not a number of the mechanism"),
]  # fmt: skip


@pytest.mark.parametrize("text,needle", BAD)
def test_bad_spec_is_one_line_before_any_work(tmp_path, capsys, text, needle):
    with pytest.raises(SweepError, match=needle):
        parse_spec(text, source="spec.toml", base_dir=tmp_path)
    path = tmp_path / "spec.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err
    assert not out.exists()


def test_out_holding_a_sweep_needs_resume_and_the_same_spec(tmp_path):
    spec = parse_spec(SPEC.replace("samples = 3", "samples = 1"), source="spec")
    out = tmp_path / "out"
    first = run_sweep(spec, out, workers=1)
    with pytest.raises(SweepError, match="--resume"):
        run_sweep(spec, out, workers=1)
    again = run_sweep(spec, out, workers=1, resume=True)  # nothing left: no cluster started
    assert again.computed == 0
    assert_same_rows(again.table.to_pylist(), first.table.to_pylist())
    other = parse_spec(SPEC.replace("samples = 3", "samples = 2"), source="spec")
    with pytest.raises(SweepError, match="another spec"):
        run_sweep(other, out, workers=1, resume=True)


def test_designs_are_stable_and_distinct():
    spec = parse_spec(SPEC, source="spec")
    a, b = designs(spec), designs(parse_spec(SPEC, source="elsewhere"))
    assert [d.key for d in a] == [d.key for d in b]
    assert len({d.key for d in a}) == len(a)
    # a grid of repeated values gives each distinct mechanism once
    grid = parse_spec(
        "base = '4rrr'\ntrajectories = ['paper']\ngrid = true\n"
        "[[parameters]]\nname = 'mp'\npath = 'platform.mass'\nvalues = [0.5, 0.5, 0.6]\n",
        source="spec",
    )
    assert len(designs(grid)) == 2


#: The same Drake run in a worker and here: SAP is deterministic, so only round-off differs.
SIM_RTOL = 1.0e-9


def test_simulate_columns_are_the_drake_run(tmp_path):
    from rrr_drake.simulation import simulate

    spec = parse_spec(
        """
base = "4rrr"
trajectories = ["paper"]
samples = 1
simulate = true
[simulation]
time_step = 1.0e-3
[workspace]
resolution = 5
[[parameters]]
name = "mp"
path = "platform.mass"
range = [0.4, 0.6]
""",
        source="spec",
    )
    (row,) = run_sweep(spec, tmp_path / "o", workers=1).table.to_pylist()
    base = load_mechanism("4rrr")
    mech = dataclasses.replace(base, platform=dataclasses.replace(base.platform, mass=row["mp"]))
    run = simulate(mech, load_trajectory("paper"), controller="computed-torque", time_step=1e-3)
    assert row["status"] == "ok"
    assert row["sim_max_error"] == pytest.approx(run.max_position_error, rel=SIM_RTOL)
    assert row["sim_max_loop_gap"] == pytest.approx(run.max_loop_gap, rel=SIM_RTOL)


def test_five_and_six_chain_bases_give_every_metric():
    # The direct (no-Dask) rows of the 5- and 6-chain verification articles against independent
    # computations: the power allocation with every mu_j >= 0.2 N m by MathematicalProgram
    # (Clarabel) where the sweep uses the exact enumeration, and both capability columns
    # against the radial LP (HiGHS, no half-spaces) at every usable grid point: the minimum of
    # the rays lies in [column, column (1 + c / K^2)].
    from pathlib import Path

    from rrr_drake.allocation import reference_chains
    from rrr_drake.studies.capability import rest_dynamics
    from rrr_drake.studies.capability_certificate import LP_RTOL, radial_certificate
    from rrr_drake.sweep import sweep_rows

    root = Path(__file__).resolve().parent.parent
    spec = parse_spec(
        """
base = ["verify/mechanisms/asym5.toml", "verify/mechanisms/asym6.toml"]
trajectories = ["paper"]
grid = true
[workspace]
resolution = 3
half_width = 0.02
""",
        source="spec",
        base_dir=root,
    )
    rows = sweep_rows(spec)
    assert [r["chains"] for r in rows] == [5, 6]
    traj = load_trajectory("paper")
    ws = spec.workspace
    for r in rows:
        mech = load_mechanism(root / r["base"])
        assert r["status"] == "ok"
        dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot)
        power = allocate(mech, dyn.J, dyn.b, dyn.theta_dot, method="power", backend="mp", t=traj.t)
        assert np.all(power.ok) and r["preload_feasible"] is True
        assert np.all(power.mu >= 0.2 * (1 - ALLOC_RTOL))  # every component of the preload
        assert r["peak_tau_power"] == pytest.approx(np.abs(power.tau).max(), rel=ALLOC_RTOL)
        cm = conditioning_map(mech, half_width=ws.half_width, resolution=ws.resolution)
        usable = cm.cond <= ws.cond_limit
        X, Y = np.meshgrid(cm.xs, cm.ys)
        rd = rest_dynamics(mech, np.stack((X[usable], Y[usable], np.zeros(usable.sum())), -1))
        ref = reference_chains(rd.J)  # the preload's coordinates, as the map measures them
        for col, mu in (("accel_capability", None), ("accel_capability_preload", ws.preload_min)):
            cert = radial_certificate(
                mech, rd, np.full(len(rd.J), r[col]), mu_min=mu, directions=360, reference=ref
            )
            assert cert.t_min.min() >= r[col] * (1 - LP_RTOL)
            assert cert.t_min.min() <= r[col] * (1 + cert.bound + LP_RTOL)
        assert r["accel_capability_preload"] < r["accel_capability"]


def test_capability_column_uses_the_motor_limits(tmp_path):
    # The geared preset with a motor limit that binds (0.5 N m) and its own (1.11 N m, where
    # the output limit binds): the column against the radial LP (HiGHS, no half-spaces) at every
    # usable grid point; its minimum over the grid lies in [column, column (1 + c / K^2)].
    from rrr_drake.studies.capability import rest_dynamics
    from rrr_drake.studies.capability_certificate import LP_RTOL, radial_certificate

    spec = parse_spec(
        """
base = "4rrr-geared"
trajectories = ["paper"]
grid = true
[workspace]
resolution = 3
half_width = 0.02
[[parameters]]
name = "motor_limit"
path = "chains.*.motor_torque_limit"
values = [0.5, 1.11]
""",
        source="spec",
    )
    rows = run_sweep(spec, tmp_path / "o", workers=1).table.to_pylist()
    assert [r["motor_limit"] for r in rows] == [0.5, 1.11]
    ws = spec.workspace
    caps = []
    for r in rows:
        base = load_mechanism("4rrr-geared")
        mech = dataclasses.replace(
            base,
            chains=tuple(
                dataclasses.replace(c, motor_torque_limit=r["motor_limit"]) for c in base.chains
            ),
        )
        cm = conditioning_map(mech, half_width=ws.half_width, resolution=ws.resolution)
        usable = cm.cond <= ws.cond_limit
        X, Y = np.meshgrid(cm.xs, cm.ys)
        poses = np.stack((X[usable], Y[usable], np.zeros(usable.sum())), -1)
        rd = rest_dynamics(mech, poses)
        for col, mu in (("accel_capability", None), ("accel_capability_preload", ws.preload_min)):
            cert = radial_certificate(
                mech, rd, np.full(len(poses), r[col]), mu_min=mu, directions=360
            )
            assert cert.t_min.min() >= r[col] * (1 - LP_RTOL)
            assert cert.t_min.min() <= r[col] * (1 + cert.bound + LP_RTOL)
        caps.append(r["accel_capability"])
        bound = cert.bound
    # The 0.5 N m motor limit lowers the column: the two values' certified intervals
    # [r (1 - LP_RTOL), r (1 + c / K^2 + LP_RTOL)] do not overlap (measured: 113.4 against
    # 170.7 m/s^2, a ratio of 0.66; the intervals are 4e-5 wide).
    assert caps[0] * (1 + bound + LP_RTOL) < caps[1] * (1 - LP_RTOL)


def test_retime_columns_are_the_minimum_times_of_the_design(tmp_path):
    # Plumbing, as above: the worker's cycle times against the retiming called here on the
    # design built by hand (the retiming itself is held to closed forms, a second algorithm
    # and per-sample LPs in test_retime). The held-pattern time can only be longer.
    from rrr_drake.retime import RetimeSettings, retime
    from rrr_drake.sweep.metrics import SWEEP_RETIME_GRID

    text = SPEC.replace("samples = 3", "samples = 1\nretime = true")
    spec = parse_spec(text, source="spec")
    rows = run_sweep(spec, tmp_path / "o", workers=1).table.to_pylist()
    assert len(rows) == 2  # one design per base x the paper path
    for row in rows:
        mech = _by_hand(row["base"], row["l1"], row["mp"], row["rb"])
        free = retime(mech, load_trajectory("paper"), RetimeSettings(grid=SWEEP_RETIME_GRID))
        assert row["cycle_time"] == pytest.approx(free.time, rel=SAME_RTOL)
        if row["chains"] == 3:  # torques must change sign on a rest-to-rest move
            assert math.isnan(row["cycle_time_preload"])
        else:
            assert row["cycle_time_preload"] > row["cycle_time"]
    plain = parse_spec(SPEC, source="spec")
    assert plain.fingerprint() != spec.fingerprint()
    assert "retime" not in plain.canonical()  # specs without it keep their fingerprint
    with pytest.raises(SweepError, match="retime: expected true or false"):
        parse_spec(SPEC.replace("samples = 3", "samples = 3\nretime = 1"), source="spec")
