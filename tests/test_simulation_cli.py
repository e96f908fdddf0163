"""``rrr-drake simulate``: the CSV contract, streaming, stops, refusals, the decay, the replay."""

from __future__ import annotations

import base64
import csv
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from rrr_drake.cli import main
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset, trajectory_to_csv
from rrr_drake.simulation import AllocationSettings, external_urls, simulate
from rrr_drake.studies.sim_studies import (
    DECAY_GAINS,
    DECAY_OFFSET,
    DECAY_TOL,
    critically_damped_decay,
)

#: The printed max position error has 4 significant digits (:.4g): <= 5e-4 relative.
PRINTED_RTOL = 1e-3
#: CSV values are written with 12 significant digits.
CSV_RTOL = 5e-12
#: The decay from the study's large offset start (m, m, rad) against e0 (1 + w t) exp(-w t),
#: relative to e0 at every step, within the study's DECAY_TOL (where it is reasoned); CSV
#: values carry 12 digits, so their rounding on the errors (~1e-14 m) is far below it.
DECAY_BANDWIDTH_HZ = DECAY_GAINS.bandwidth_hz


def _read(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def _columns(n):
    return (
        ["t", "x_ref", "y_ref", "phi_ref", "x", "y", "phi"]
        + [f"tau_{i}" for i in range(1, n + 1)]
        + ["loop_gap", "mu"]
    )


def test_cli_writes_the_contract_csv_and_summary(tmp_path, capsys):
    out = tmp_path / "run.csv"
    args = ["simulate", "--controller", "computed-torque", "--time-step", "1e-3", "--out", str(out)]
    assert main(args) == 0
    stdout = capsys.readouterr().out
    header, data = _read(out)
    assert header == _columns(4)
    r = simulate(load_mechanism("4rrr"), preset("paper"), controller="computed-torque",
                 time_step=1e-3)  # fmt: skip
    ref = np.column_stack((r.t, r.x_ref, r.x, r.tau, r.loop_gap, r.mu))
    assert data.shape == ref.shape == (41, 13)
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
    assert np.all(np.abs(data - ref) <= CSV_RTOL * scale + 1e-300)
    for what in ("position error", "RMS", "orientation error", "loop-closure gap",
                 "real-time factor", "preload mu", "energy balance", "potential",
                 "joint reactions"):  # fmt: skip
        assert what in stdout
    m = re.search(r"position error\s+max ([0-9.e+-]+) mm", stdout)
    assert float(m.group(1)) == pytest.approx(r.max_position_error * 1e3, rel=PRINTED_RTOL)
    assert not list(tmp_path.glob(".run.csv.*"))  # the temporary file was renamed


#: A number as the summary prints it (:.4g).
_NUM = r"(-?[0-9.]+(?:e[+-]?[0-9]+)?)"


def test_cli_preload_line_says_commanded_and_prints_the_reaction_rebuilt_preload(tmp_path, capsys):
    # B(x)^T u is computed-torque's command (mu_plan by construction); what the mechanism
    # carries is B(x)^T tau_r, tau_r rebuilt from Drake's joint reactions. The line names
    # the first as commanded and prints the second's range, which must be the range of the
    # run's own mu_reaction series (the library's run of the same case, to printed digits).
    args = ["simulate", "--trajectory", "paper", "--allocation", "power", "--time-step", "1e-3",
            "--out", str(tmp_path / "run.csv")]  # fmt: skip
    assert main(args) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "preload mu" in ln)
    m = re.search(
        rf"commanded B\(x\)\^T u {_NUM} \.\. {_NUM} N m \(plan {_NUM} \.\. {_NUM}\); "
        rf"from Drake's joint reactions B\(x\)\^T tau_r {_NUM} \.\. {_NUM} N m$",
        line,
    )
    assert m, line
    r = simulate(load_mechanism("4rrr"), preset("paper"), controller="computed-torque",
                 allocation=AllocationSettings(method="power"),
                 time_step=1e-3)  # fmt: skip
    printed = [float(g) for g in m.groups()]
    expected = [r.mu.min(), r.mu.max(), r.mu_plan.min(), r.mu_plan.max(),
                r.mu_reaction.min(), r.mu_reaction.max()]  # fmt: skip
    np.testing.assert_allclose(printed, expected, rtol=PRINTED_RTOL)
    # Without the joint-reaction check there is no rebuilt preload to print.
    assert main([*args, "--no-cross-check"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "preload mu" in ln)
    assert "commanded B(x)^T u" in line and "joint reactions" not in line


def test_cli_stopped_run_writes_the_partial_log_and_exits_2(tmp_path, capsys):
    out = tmp_path / "ff.csv"
    h = 1e-4
    args = ["simulate", "--controller", "feedforward", "--pulse", "0.005,0.01,0,3000,0",
            "--time-step", str(h), "--out", str(out)]  # fmt: skip
    assert main(args) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and str(out) in err[0]
    t_stop = float(re.search(r"stopped at t = ([0-9.e+-]+) s", err[0]).group(1))
    _, data = _read(out)
    assert data.shape[0] == round(t_stop / h) and np.all(np.isfinite(data))
    assert data[-1, 0] == pytest.approx(t_stop - h, abs=1e-12)
    assert "partial" in captured.out
    first = captured.out.splitlines()[0]
    steps = round(t_stop / h)  # the rows 0..steps-1 and the step that ended at t_stop
    assert first.startswith(f"stopped at t = {t_stop:.6g} s after {steps} steps: ")
    assert first.split(": ", 1)[1] in err[0]  # the reason of the stderr line


def test_cli_run_stopped_at_its_first_step_says_so(tmp_path, capsys):
    """The paper move (0.04 s) in one 0.04 s step tears the loops at the first step: the
    summary opens with the stop, the one row logged is counted in the singular."""
    out = tmp_path / "one.csv"
    assert main(["simulate", "--time-step", "0.04", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines, err = captured.out.splitlines(), captured.err.strip().splitlines()
    assert len(err) == 1 and "the 1 row logged up to then is in" in err[0]
    assert lines[0].startswith("stopped at t = 0.04 s after 1 step: a loop came apart")
    assert lines[0].split(": ", 1)[1] in err[0]
    assert "1 row logged over 0 s of 0.04 s planned (stopped)" in lines[2]
    assert lines[-1].endswith("(1 row, partial)")
    _, data = _read(out)
    assert data.shape[0] == 1 and data[0, 0] == 0.0


def test_cli_bad_plans_write_nothing(tmp_path, capsys):
    out = tmp_path / "x.csv"
    # 20 N m limits (the preset's) cannot give the 10 g move 1 N m motors: infeasible -> 1.
    assert main(["simulate", "--tau-max", "1", "--time-step", "1e-3", "--out", str(out)]) == 1
    assert "infeasible at t = 0 s" in capsys.readouterr().err
    assert not out.exists()
    far = preset("paper", acceleration=(400.0, 0.0, 0.0))
    path = tmp_path / "far.csv"
    path.write_text(trajectory_to_csv(far))
    assert main(["simulate", "-t", str(path), "--time-step", "1e-3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach" in err[0]
    for bad in ("-1", "0"):
        assert main(["simulate", f"--time-step={bad}", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "positive number of seconds" in err[0]
    assert not out.exists() and not list(tmp_path.glob(".x.csv.*"))


def _run_cli(args, tmp_path):
    return subprocess.run(
        [sys.executable, "-m", "rrr_drake", *args], capture_output=True, text=True, cwd=tmp_path
    )


def test_cli_refuses_too_many_steps_in_one_line(tmp_path):
    out = tmp_path / "tiny.csv"
    p = _run_cli(["simulate", "--time-step", "1e-9", "--out", str(out)], tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "4e+07 steps" in lines[0] and "--max-steps" in lines[0]
    assert re.search(r"limit of \d+ steps", lines[0])
    assert not out.exists()


def test_cli_refuses_a_step_that_does_not_divide_the_duration(tmp_path, capsys):
    out = tmp_path / "h.csv"
    assert main(["simulate", "--time-step", "3e-4", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not divide" in err[0] and "fixed-step" in err[0]
    near = [float(v) for v in re.search(r"are ([0-9.e-]+) s and ([0-9.e-]+) s", err[0]).groups()]
    for h in near:  # the steps it names do divide the 0.04 s move
        assert abs(0.04 / h - round(0.04 / h)) <= 1e-9 * 0.04 / h
    assert not out.exists()


def test_cli_computed_torque_decays_from_an_offset_start(tmp_path, capsys):
    """x - x_ref, y - y_ref and phi - phi_ref follow e0 (1 + w t) exp(-w t) within 1 % of e0,
    every step, from (20 mm, 10 mm, 0.1 rad) off the plan.

    The closed form is the critically damped error dynamics e'' + 2 w e' + w^2 e = 0 that
    the inverse dynamics at the measured state leaves; nothing in it comes from Drake.
    """
    out = tmp_path / "decay.csv"
    offset = ",".join(f"{v:g}" for v in DECAY_OFFSET)
    args = ["simulate", "--controller", "computed-torque", "--initial-offset", offset,
            "--bandwidth", f"{DECAY_BANDWIDTH_HZ:g}", "--damping", "1", "--time-step", "1e-4",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    capsys.readouterr()
    header, data = _read(out)
    col = {name: j for j, name in enumerate(header)}
    t = data[:, col["t"]] - data[0, col["t"]]
    closed = critically_damped_decay(t, 2 * math.pi * DECAY_BANDWIDTH_HZ)
    for axis, e0 in zip(("x", "y", "phi"), DECAY_OFFSET, strict=True):
        e = data[:, col[axis]] - data[:, col[f"{axis}_ref"]]
        assert e[0] == pytest.approx(e0, rel=1e-9)
        assert np.abs(e - e0 * closed).max() <= DECAY_TOL * e0, axis


def _commands(html):
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [base64.b64decode(b) for b in blobs]


def test_cli_html_is_self_contained_titled_and_quiet(tmp_path):
    out, page = tmp_path / "run.csv", tmp_path / "run.html"
    p = _run_cli(["simulate", "--time-step", "1e-3", "--out", str(out), "--html", str(page)],
                 tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "plays offline, 100x slower" in p.stdout
    assert "Meshcat listening" not in p.stdout + p.stderr
    html = page.read_text()
    assert external_urls(html) == []
    assert re.search(r"<title>[^<]*4rrr, paper, computed-torque</title>", html)
    cmds = _commands(html)
    assert any(c.startswith(b"\x83\xa4type\xadset_animation") for c in cmds)
    objects = b"".join(c for c in cmds if b"set_object" in c)
    assert b"/paths/plan" in objects and b"/paths/simulated" in objects


def test_external_urls_finds_loaded_sources():
    html = (
        '<script src="https://cdn.example.com/x.js"></script>'
        '<link rel="stylesheet" href="http://example.com/s.css">'
        "<script>import('https://example.com/m.js'); fetch(\"data:application/x;base64,AA\");"
        "// see https://developer.mozilla.org/docs</script>"
    )
    assert external_urls(html) == [
        "http://example.com/s.css",
        "https://cdn.example.com/x.js",
        "https://example.com/m.js",
    ]


def test_cli_out_dash_writes_the_csv_to_stdout(capsys):
    args = ["simulate", "-t", "circle", "--until", "0.01", "--time-step", "1e-3", "--out", "-"]
    assert main(args) == 0
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert lines[0].split(",") == _columns(4) and len(lines) == 1 + 11
    assert "position error" in captured.err and "wrote standard output (11 rows)" in captured.err
