"""``rrr-drake trajectory``: presets and CSVs written as complete trajectory CSVs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cli_runner import run_cli

from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import ALLOWED_COLUMNS, PRESETS, load_trajectory, preset
from rrr_drake.reference.formulations import torque_profile

#: The file holds every value to 17 significant digits, so the trajectory read back is the
#: preset's bit for bit and id on it agrees to rounding: 1e-12 of each quantity's scale.
ID_RTOL = 1e-12

#: The id CSVs print 12 significant digits: 1e-11 of a value, or of its column's scale for
#: values that pass through zero.
CSV_RTOL = 1e-11

#: Cubic Hermite on the preload quintic (d = 0.08 m over T = 6 s, samples every 10 ms):
#: h^4 / 384 max|x^(4)| = 1e-8 / 384 x 360 d / T^4 = 5.7e-13 m (5.2e-13 m measured); 1e-11 m.
HERMITE_ATOL = 1e-11  # m


def _csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    return lines[0].split(","), np.loadtxt(lines[1:], delimiter=",", ndmin=2)


@pytest.mark.parametrize("name", PRESETS)
def test_preset_file_gives_the_presets_id_numbers(name, tmp_path):
    proc = run_cli("trajectory", name, "--out", "p.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "wrote p.csv" in proc.stdout
    header, data = _csv(tmp_path / "p.csv")
    assert tuple(header) == ALLOWED_COLUMNS  # every column, the wrench too
    np.testing.assert_array_equal(data[:, 10:], 0.0)
    mech = load_mechanism("4rrr")
    got = torque_profile(mech, load_trajectory(tmp_path / "p.csv"))
    want = torque_profile(mech, preset(name))
    fields = ("theta", "theta_dot", "theta_ddot", "b", "tau", "cond")
    for g, w in ((getattr(got, f), getattr(want, f)) for f in fields):
        scale = max(np.abs(w).max(), 1e-300)
        np.testing.assert_allclose(g, w, rtol=0, atol=ID_RTOL * scale)
    # and through the CLI: the two id CSVs agree to their print precision
    assert run_cli("id", "-t", name, "-o", "a.csv", cwd=tmp_path).returncode == 0
    assert run_cli("id", "-t", "p.csv", "-o", "b.csv", cwd=tmp_path).returncode == 0
    ha, a = _csv(tmp_path / "a.csv")
    hb, b = _csv(tmp_path / "b.csv")
    assert ha == hb
    scale = np.abs(a).max(axis=0)  # per column
    assert np.all(np.abs(b - a) <= CSV_RTOL * (np.abs(a) + scale)), np.abs(b - a).max(axis=0)


def test_dt_resamples_and_the_file_passes_the_check(tmp_path):
    proc = run_cli("trajectory", "circle", "--dt", "0.01", "-o", "c.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    traj = load_trajectory(tmp_path / "c.csv")  # runs the consistency check
    assert traj.n_samples == 201 and traj.t[-1] == 2.0
    x, xi, xi_dot = preset("circle").at(traj.t)
    np.testing.assert_array_equal(traj.x, x)  # a preset is evaluated, not interpolated


def test_csv_input_is_resampled(tmp_path):
    assert run_cli("trajectory", "preload", "-o", "p.csv", cwd=tmp_path).returncode == 0
    # 48 ms is not a multiple of the file's 10 ms: the new samples are interpolated
    proc = run_cli("trajectory", "p.csv", "--dt", "0.048", "-o", "q.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    traj = load_trajectory(tmp_path / "q.csv")
    assert traj.n_samples == 126  # 6 s / 48 ms + 1
    np.testing.assert_allclose(traj.x, preset("preload").at(traj.t)[0], rtol=0, atol=HERMITE_ATOL)


def test_default_output_is_stdout(tmp_path):
    proc = run_cli("trajectory", "paper", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == ",".join(ALLOWED_COLUMNS)
    assert len(proc.stdout.splitlines()) == 402
    assert "wrote standard output" in proc.stderr


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["paper", "--dt", "3e-4", "-o", "x.csv"], ["does not divide", "nearest steps"]),
        (["paper", "--dt", "-1e-3", "-o", "x.csv"], ["--dt", "positive"]),
        (["nowhere.csv", "-o", "x.csv"], ["no such trajectory file or preset"]),
    ],
)
def test_bad_input(argv, words, tmp_path):
    proc = run_cli("trajectory", *argv, cwd=tmp_path)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and all(w in line for w in words), line
    assert list(tmp_path.iterdir()) == []
