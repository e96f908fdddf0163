"""``rrr-drake retime`` as a user runs it: the CSV contract read back by ``allocate``, the
printed times, and bad input (one line, exit 2, no output written).

Independent check: the retimed CSV goes through ``rrr-drake allocate --method min-max`` (the
allocation's own solver, which shares nothing with the retiming's projection or TOPP-RA) in a
child process: feasible at every sample, and at >= 90 % of the interior samples some motor
within 2 % of its limit.
"""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest
from cli_runner import run_cli

from rrr_drake.description.trajectory import CSV_COLUMNS

#: The done-when: some motor within 2 % of its limit at >= 90 % of the interior samples.
NEAR_LIMIT = 0.98
NEAR_FRACTION = 0.90
#: The presets' output torque limit, N m.
LIMIT = 20.0


def test_retime_writes_the_trajectory_contract_that_allocate_reads(tmp_path):
    out = tmp_path / "fast.csv"
    r = run_cli("retime", "-m", "4rrr", "-t", "paper", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with open(out, newline="") as f:
        header = next(csv.reader(f))
    assert tuple(header) == CSV_COLUMNS
    T = float(re.search(r"minimum time ([0-9.e-]+) s", r.stdout).group(1))
    T_cvx = float(re.search(r"convex programme ([0-9.e-]+) s", r.stdout).group(1))
    assert "original time 0.04 s" in r.stdout
    assert abs(T - T_cvx) / T < 5e-3
    assert "active along the path" in r.stdout and "output torque limit" in r.stdout
    alloc = tmp_path / "alloc.csv"
    a = run_cli(
        "allocate", "-m", "4rrr", "-t", str(out), "--method", "min-max", "-o", str(alloc),
        cwd=tmp_path,
    )  # fmt: skip
    assert a.returncode == 0 and "all 401 samples feasible" in a.stdout, a.stdout + a.stderr
    rows = np.genfromtxt(alloc, delimiter=",", names=True, dtype=None, encoding=None)
    tau = np.stack([rows[f"tau_{i}"] for i in range(1, 5)], axis=1)
    peak = np.abs(tau).max(axis=1)[1:-1] / LIMIT
    assert np.mean(peak >= NEAR_LIMIT) >= NEAR_FRACTION


def test_retime_held_pattern_names_the_pattern(tmp_path):
    out = tmp_path / "held.csv"
    r = run_cli(
        "retime", "-m", "4rrr", "-t", "paper", "-o", str(out), "--allocation", "power",
        "--hold-pattern", "--grid", "100",
        cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert re.search(r"held sign pattern [+-]{4}, \|tau_i\| >= 0.2 N m", r.stdout)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--grid", "59"], "between 60 and"),
        (["--margin", "1"], "[0, 1)"),
        (["--margin", "-0.1"], "[0, 1)"),
        (["--tau-min", "0.5", "--allocation", "power"], "--hold-pattern"),
        (["--hold-pattern"], "--allocation power"),
        (["-m", "3rrr", "--allocation", "power"], "no internal force"),
        (["-m", "verify/mechanisms/asym4.toml"], "no torque limit"),
        (["-t", "nosuch.csv"], "no such trajectory"),
        (["--allocation", "power", "--preload-min", "-1"], "--preload-min -1 N m: must be >= 0"),
        (["-t", "sway"], "sway: the path reverses its direction at sample 150"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, args, words):
    import shutil
    from pathlib import Path

    verify = Path(__file__).parents[1] / "verify"
    shutil.copytree(verify / "mechanisms", tmp_path / "verify" / "mechanisms")
    out = tmp_path / "out.csv"
    r = run_cli("retime", "-o", str(out), *args, cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err and words in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--allocation", "power", "--hold-pattern", "--tau-min", "25"], "no sign pattern"),
        (["--allocation", "power", "--preload-min", "100"], "preload mu >= 100 N m is the cause"),
    ],
)
def test_an_infeasible_result_is_one_line_exit_1_and_nothing_written(tmp_path, args, words):
    """Limits no motion satisfies are an infeasible result (exit 1, as allocate), not bad
    input (exit 2)."""
    out = tmp_path / "out.csv"
    r = run_cli("retime", "-m", "4rrr", "-o", str(out), *args, cwd=tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err and words in err, err
    assert not out.exists()


def test_power_run_is_quiet_on_stderr_and_the_held_header_names_the_preload(tmp_path):
    """Clarabel's INFO lines through the drake logger do not reach stderr; a preload given
    with a held pattern changes the result, so the header says it."""
    out = tmp_path / "out.csv"
    common = ["-m", "4rrr", "-o", str(out), "--allocation", "power", "--preload-min", "5"]
    r = run_cli("retime", *common, "--grid", "60", cwd=tmp_path)
    assert r.returncode == 0 and r.stderr.strip() == "", r.stderr
    r = run_cli("retime", *common, "--grid", "60", "--hold-pattern", cwd=tmp_path)
    assert r.returncode == 0 and r.stderr.strip() == "", r.stderr
    assert "preload mu >= 5 N m" in r.stdout.splitlines()[0], r.stdout


def test_seven_chains_are_refused_by_size_before_allocating(tmp_path):
    """The free allocation's projection for 7 chains would need ~1e10 floats even at the
    fewest stages (before, numpy raised MemoryError): one line naming the chains and the
    size, exit 2, nothing written."""
    from pathlib import Path

    mech = Path(__file__).parent / "mechanisms" / "asym7.toml"
    out = tmp_path / "out.csv"
    r = run_cli("retime", "-m", str(mech), "--grid", "60", "-o", str(out), cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert re.search(r"7 chains: the projection for TOPP-RA needs .* floats, more than", err), err
    assert not out.exists()


def test_a_one_row_csv_is_refused_naming_the_file_and_the_cause(tmp_path):
    csv_path = tmp_path / "onerow.csv"
    csv_path.write_text(",".join(CSV_COLUMNS) + "\n" + ",".join(["0"] * len(CSV_COLUMNS)) + "\n")
    out = tmp_path / "out.csv"
    r = run_cli("retime", "-t", str(csv_path), "-o", str(out), cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"{csv_path}: one row only" in r.stderr and "\n" not in r.stderr.strip(), r.stderr
    assert not out.exists()
