"""``rrr-drake id``: the CSV contract, the 4-RRR vs 3-RRR result, and bad input."""

from __future__ import annotations

import csv
import re
import subprocess
import sys

import numpy as np
import pytest

from rrr_drake.cli import EXIT_BROKEN_PIPE, main
from rrr_drake.description.mechanism import load_mechanism, mechanism_to_toml
from rrr_drake.description.trajectory import preset, trajectory_to_csv
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques

#: The CSV holds 12 significant digits (%.12g): values agree with a direct library call to
#: 5e-12 relative of each column's largest magnitude.
CSV_RTOL = 5e-12

#: J^T tau = b on the CSV's rounded tau and b, relative to max |b|: |J| |tau| x 5e-12 from the
#: 12 digits, |J| |tau| / |b| a few on the paper move (5.6e-12 on the 4-RRR, 7.3e-12 on the
#: 3-RRR measured).
CSV_RESIDUAL_RTOL = 1e-10

#: The printed summary has 4 significant digits: half a unit of the 4th digit is at most
#: 5e-4 of the value.
PRINT_RTOL = 5e-4


def _header(n):
    return (
        ["t"]
        + [f"theta_{i}" for i in range(1, n + 1)]
        + [f"theta_dot_{i}" for i in range(1, n + 1)]
        + ["b_fx", "b_fy", "b_mz"]
        + [f"tau_{i}" for i in range(1, n + 1)]
        + ["cond_J"]
    )


def _read(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def _run_id(tmp_path, mech, capsys):
    out = tmp_path / f"{mech}.csv"
    rc = main(["id", "--mechanism", mech, "--trajectory", "paper", "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0 and captured.err == ""
    return out, captured.out


@pytest.mark.parametrize("mech", ["4rrr", "3rrr"])
def test_id_writes_the_contract_csv(tmp_path, capsys, mech):
    out, stdout = _run_id(tmp_path, mech, capsys)
    m = load_mechanism(mech)
    header, data = _read(out)
    assert header == _header(m.n)
    traj = preset("paper")
    assert data.shape == (traj.n_samples, len(header))
    # Every column is where the header says: compare with a direct library call (a check of
    # the command's plumbing; the numbers themselves are held to independent references in
    # test_screw and test_drake_reference).
    dyn = inverse_dynamics(m, traj.x, traj.xi, traj.xi_dot, t=traj.t)
    tau = min_norm_torques(dyn.J, dyn.b)
    n = m.n
    expected = np.column_stack((traj.t, dyn.poses.theta1, dyn.theta_dot, dyn.b, tau, dyn.cond))
    scale = np.abs(expected).max(axis=0)
    assert np.all(np.abs(data - expected) <= CSV_RTOL * scale)
    # J^T tau = b holds in the file (to the 12 digits written): a residual.
    J = dyn.J
    resid = (
        np.einsum("nij,ni->nj", J, data[:, 1 + 2 * n + 3 : 1 + 3 * n + 3])
        - data[:, 1 + 2 * n : 1 + 2 * n + 3]
    )
    assert np.max(np.abs(resid)) <= CSV_RESIDUAL_RTOL * np.abs(dyn.b).max()
    assert f"wrote {out}" in stdout and f"({traj.n_samples} rows)" in stdout


def test_4rrr_peak_torque_is_lower_than_3rrr(tmp_path, capsys):
    peaks = {}
    for mech in ("4rrr", "3rrr"):
        out, stdout = _run_id(tmp_path, mech, capsys)
        header, data = _read(out)
        tau_cols = [j for j, h in enumerate(header) if h.startswith("tau_")]
        peaks[mech] = np.abs(data[:, tau_cols]).max()
        printed = float(
            re.search(r"peak single-motor \|tau\| = ([0-9.eE+-]+) N m", stdout).group(1)
        )
        assert printed == pytest.approx(peaks[mech], rel=PRINT_RTOL)
    # Gao & Zhang (2014), Fig. 2 vs Fig. 3: redundancy lowers the peak single-motor torque.
    assert peaks["4rrr"] < peaks["3rrr"], peaks


def test_id_without_out_prints_only(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["id", "-m", "3rrr", "-t", "circle"]) == 0
    out = capsys.readouterr().out
    assert "mechanism 3rrr (3 chains), trajectory circle" in out
    assert len(re.findall(r"peak \|tau_\d\|", out)) == 3 and "worst cond(J)" in out
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- bad input


def _write_traj(path, x_last=0.0, bad=None):
    traj = preset("paper", n_samples=6)
    text = trajectory_to_csv(traj).splitlines()
    if x_last:
        fields = text[-1].split(",")
        fields[1] = repr(x_last)
        text[-1] = ",".join(fields)
    if bad is not None:
        text[3] = bad
    path.write_text("\n".join(text) + "\n")
    return str(path)


def _bad_cases(tmp):
    bad_toml = tmp / "bad.toml"
    bad_toml.write_text("[platform\nmass = 0.5\n")
    neg_mass = tmp / "neg.toml"
    neg_mass.write_text(
        mechanism_to_toml(load_mechanism("4rrr")).replace("mass = 0.3", "mass = -0.3")
    )
    return {
        "malformed toml": (["-m", str(bad_toml)], ["bad.toml", "not valid TOML"]),
        "negative mass": (["-m", str(neg_mass)], ["chains[1].link1.mass", "must be positive"]),
        "unknown preset": (["-m", "5rrr"], ["5rrr", "no such mechanism file or preset"]),
        "unreachable": (
            # x jumps at the last sample, against vx: the columns disagree on purpose.
            ["--no-consistency-check", "-t", _write_traj(tmp / "far.csv", x_last=0.5)],
            ["chain", "cannot reach", "t = 0.04 s", "reach 0.4 m"],
        ),
        "singular": (["--max-cond", "1.5"], ["singularity", "sample 0", "cond(J)", "limit 1.5"]),
        "nan in csv": (
            ["-t", _write_traj(tmp / "nan.csv", bad="0.016,nan,0,0,0,0,0,98,0,0")],
            ["nan.csv", "row 3", "column x", "non-finite"],
        ),
        "non-numeric csv": (
            ["-t", _write_traj(tmp / "txt.csv", bad="0.016,0,0,0,0,0,zero,98,0,0")],
            ["row 3", "column omega", "not a number"],
        ),
        "unsorted csv": (
            ["-t", _write_traj(tmp / "uns.csv", bad="0.001,0,0,0,0,0,0,98,0,0")],
            ["row 3", "decreasing"],
        ),
        "missing column": (
            ["-t", str(_missing_column(tmp / "miss.csv"))],
            ["missing column", "alpha"],
        ),
    }


def _missing_column(path):
    text = trajectory_to_csv(preset("paper", n_samples=4))
    path.write_text("\n".join(line.rsplit(",", 1)[0] for line in text.splitlines()) + "\n")
    return path


CASE_NAMES = [
    "malformed toml",
    "negative mass",
    "unknown preset",
    "unreachable",
    "singular",
    "nan in csv",
    "non-numeric csv",
    "unsorted csv",
    "missing column",
]


@pytest.mark.parametrize("case", CASE_NAMES)
def test_bad_input_exit_2_one_line_no_output(tmp_path, capsys, case):
    inputs = tmp_path / "in"
    inputs.mkdir()
    args, words = _bad_cases(inputs)[case]
    outdir = tmp_path / "out"
    outdir.mkdir()
    out = outdir / "id.csv"
    rc = main(["id", *args, "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 2
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("rrr-drake id: error: ")
    assert "Traceback" not in captured.err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert list(outdir.iterdir()) == []  # no output, no temporary left over


def test_failed_run_leaves_an_existing_output_untouched(tmp_path, capsys):
    out = tmp_path / "id.csv"
    out.write_text("previous\n")
    assert main(["id", "--max-cond", "1.5", "--out", str(out)]) == 2
    capsys.readouterr()
    assert out.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["id.csv"]


def test_missing_output_directory(tmp_path, capsys):
    rc = main(["id", "--out", str(tmp_path / "no" / "id.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1 and "does not exist" in err


def test_subprocess_exit_status_and_stderr(tmp_path):
    """The real process: exit 2, one stderr line, no traceback, no file."""
    bad = tmp_path / "bad.toml"
    bad.write_text("name = ")
    out = tmp_path / "id.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "rrr_drake", "id", "-m", str(bad), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1 and "Traceback" not in proc.stderr
    assert "not valid TOML" in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("out", ["-", "/dev/stdout"])
def test_a_reader_closing_the_pipe_ends_the_command_quietly(out):
    """``rrr-drake id -o - | head -1``: the reader takes one line and closes the pipe while the
    CSV (~150 kB on the preload move, more than a pipe holds) is still being written. The
    command ends with 141 (128 + SIGPIPE, as ``cat`` would), no error line, no traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "rrr_drake", "id", "-t", "preload", "-o", out],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().startswith("t,theta_1,")
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == EXIT_BROKEN_PIPE
    assert "Traceback" not in err and "error" not in err.lower() and "pipe" not in err.lower()
    assert "wrote" not in err  # the write did not complete, so it is not announced


def test_small_torques_keep_their_significant_digits(tmp_path):
    """On the slow preload move the torques are ~1e-3 N m: each printed peak agrees with the
    CSV to 4 significant digits (a fixed 4 decimals would be off by up to 15 %)."""
    out = tmp_path / "id.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "rrr_drake", "id", "-t", "preload", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    header, data = _read(out)
    printed = re.findall(r"peak \|tau_(\d)\| = ([0-9.eE+-]+) N m", proc.stdout)
    assert len(printed) == 4
    for i, value in printed:
        peak = np.abs(data[:, header.index(f"tau_{i}")]).max()
        assert peak < 2e-3  # small: the case the format is for
        assert float(value) == pytest.approx(peak, rel=PRINT_RTOL)
