"""What a user reads: commands listed and options named as typed, no silent no-op, no numpy
repr or ``nan``, the energy line's wording, a tour that leaves the clone clean, and docs that
quote the commands' output as it is."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from cli_runner import run_cli

import rrr_drake.report.build as report_build
from rrr_drake.cli import COMMANDS, main
from rrr_drake.document import render_markdown
from rrr_drake.report.agreement import section_agreement
from rrr_drake.verification import DEFAULT_CASES_DIR, run_verification

ROOT = Path(__file__).resolve().parents[1]
#: A short simulation: the 0.04 s paper move at h = 1 ms.
SIM = ["simulate", "-t", "paper", "--time-step", "1e-3"]


def _one_line(r):
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


def test_bare_command_lists_the_commands(tmp_path):
    r = run_cli(cwd=tmp_path)
    assert r.returncode == 2
    line = _one_line(r)
    assert all(name in line for name in COMMANDS)
    assert "rrr-drake COMMAND --help" in line


def test_an_unrecognized_argument_names_the_command_and_the_nearest_option(tmp_path):
    r = run_cli("allocate", "--tau-mx", "3", cwd=tmp_path)
    assert r.returncode == 2
    line = _one_line(r)
    assert line.startswith("rrr-drake allocate: error: unrecognized")
    assert "(did you mean --tau-max?)" in line
    # no option near it: the line says where the options are
    r = run_cli(*SIM, "--duration", "1e9", "-o", "s.csv", cwd=tmp_path)
    assert "`rrr-drake simulate --help` lists its options" in _one_line(r)


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--bandwidth", "0"], "--bandwidth 0: the gains' bandwidth must be > 0 Hz"),
        (["--damping", "-1"], "--damping -1: the gains' damping ratio must be >= 0"),
        (["--time-step", "0"], "--time-step 0: the time step"),
        (["-H", "0"], "-H 0: the time step"),
        (["--time-step=1.5e-4"], "--time-step 1.5e-4 s does not divide"),
    ],
)
def test_cli_errors_name_the_option_and_value_as_typed(tmp_path, argv, needle):
    r = run_cli("simulate", "-t", "paper", *argv, "-o", "s.csv", cwd=tmp_path)
    assert r.returncode == 2
    assert needle in _one_line(r)
    assert not (tmp_path / "s.csv").exists()


@pytest.mark.parametrize(
    "argv,needle,internal",
    [
        (["simulate", "-t", "paper", "-H", "1e-9", "-o", "s.csv"],
         "exceed the limit of 2000000 steps (raise it with --max-steps)", "max_steps"),
        (["allocate", "-m", "3rrr", "--method", "power", "-o", "s.csv"],
         "no actuation redundancy); set --preload-min to 0", "preload_min"),
    ],
)  # fmt: skip
def test_a_remedy_names_the_option_not_the_parameter(tmp_path, argv, needle, internal):
    r = run_cli(*argv, cwd=tmp_path)
    assert r.returncode == 2
    line = _one_line(r)
    assert needle in line and internal not in line
    assert not (tmp_path / "s.csv").exists()


def test_a_step_that_does_not_divide_the_run_is_one_line_without_the_accuracy_warning(tmp_path):
    """3.3e-4 s is stable on 4rrr-geared but above its mesh's accuracy step and does not
    divide the 0.04 s move: the refusal is the only line."""
    r = run_cli("simulate", "-m", "4rrr-geared", "-H", "3.3e-4", "-o", "s.csv", cwd=tmp_path)
    assert r.returncode == 2
    assert "-H 3.3e-4 s does not divide" in _one_line(r)
    assert not (tmp_path / "s.csv").exists()


def test_api_errors_name_the_parameter(tmp_path):
    import rrr_drake as rd
    from rrr_drake.description.trajectory import preset

    with pytest.raises(rd.RRRError, match=r"^time_step -1: "):
        rd.simulate(rd.load_mechanism("4rrr"), preset("paper"), time_step=-1)
    with pytest.raises(rd.RRRError, match=r"^bandwidth_hz 0: "):
        rd.Gains(bandwidth_hz=0.0)
    with pytest.raises(rd.RRRError, match=r"\(raise it with max_steps\)$"):
        rd.simulate(rd.load_mechanism("4rrr"), preset("paper"), time_step=1e-9)
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(rd.RRRError, match=r"^out_dir .*: exists and is not a directory"):
        rd.build_report(f)


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--until", "1e9"], "--until 1e9: after the end of the trajectory (t = 0.04 s)"),
        (["--pulse", "1,0.01,0,1,0"], "--pulse 1,0.01,0,1,0: starts at t = 1 s, when the run"),
    ],
)
def test_options_that_would_do_nothing_are_refused(tmp_path, argv, needle):
    r = run_cli(*SIM, *argv, "-o", "s.csv", cwd=tmp_path)
    assert r.returncode == 2
    assert needle in _one_line(r)
    assert not (tmp_path / "s.csv").exists()


def test_messages_carry_plain_numbers_and_the_time_of_a_failed_step(tmp_path):
    r = run_cli(*SIM, "--initial-offset", "0.5,0,0", "-o", "s.csv", cwd=tmp_path)
    line = _one_line(r)
    assert "start pose (0.5, 0, 0): chain" in line and "np.float64" not in line
    # a pulse that throws the platform out of reach at t = 5.1 ms: the stop names the time,
    # and no "sample 0" of the one-pose kinematics inside the step
    r = run_cli(*SIM[:3], "--pulse", "0.005,0.01,0,3e9,0", "-o", "s.csv", cwd=tmp_path)
    text = r.stdout + r.stderr
    assert re.search(r"stopped at t = 0\.00[5-6]\d* s", text), text
    assert "cannot reach the pose:" in text and "sample 0" not in text


def test_the_energy_line_speaks_of_the_change_of_stored_energy(tmp_path):
    r = run_cli(*SIM, "-o", "s.csv", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (line,) = [ln for ln in r.stdout.splitlines() if "energy balance" in ln]
    assert "against a change of stored energy" in line and "against stored " not in line


def test_the_report_prints_n_a_where_verify_does(tmp_path):
    # the near-singular case has a cond row whose relative error does not apply (NaN)
    ver = run_verification([DEFAULT_CASES_DIR / "3rrr-near-singular.toml"], quick=True)
    assert any(r.max_rel != r.max_rel for r in ver.checks)  # a NaN is there to show
    sec, _ = section_agreement(ver)
    text = render_markdown("t", None, [sec])
    assert "n/a" in text and not re.search(r"\bnan\b", text)


def test_an_interrupted_report_leaves_no_directory(tmp_path, monkeypatch, capsys):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(report_build, "section_conventions", interrupt)
    out = tmp_path / "report"
    assert main(["report", "--out", str(out), "--quick"]) == 130
    assert not out.exists()


def test_the_readme_tour_writes_under_one_ignored_directory():
    readme = (ROOT / "README.md").read_text()
    tour = readme.split("## A tour", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    outputs = re.findall(r"(?:--out|--html|-o)\s+(\S+)", tour)
    outputs += re.findall(r"--out\s+(\S+)", readme.split("## A design study", 1)[1])
    assert outputs and all(p.startswith("out/") for p in outputs), outputs
    assert "/out/" in (ROOT / ".gitignore").read_text().splitlines()


def test_docs_quote_the_infeasible_allocation_as_printed(tmp_path):
    argv = ["allocate", "-m", "4rrr", "-t", "paper", "--method", "power", "--tau-min", "0.5"]
    argv += ["--tau-max", "12.3"]
    r = run_cli(*argv, cwd=tmp_path)
    assert r.returncode == 1
    doc = (ROOT / "docs" / "allocation.md").read_text()
    assert f"$ rrr-drake {' '.join(argv)}" in doc
    for line in r.stdout.splitlines():
        if "INFEASIBLE" in line or line.startswith("    t = "):
            assert line in doc, line


def test_the_readme_sweep_excerpt_starts_with_the_commands_first_line():
    readme = (ROOT / "README.md").read_text()
    excerpt = readme.split("$ rrr-drake sweep docs/sweeps/example.toml", 1)[1].splitlines()
    # the counts line (sweep's own first line), then the summary's first line
    assert re.match(r"^\d+ designs x \d+ trajectories: computed \d+, skipped \d+", excerpt[1])
    assert re.match(r"^\d+ designs, \d+ rows; status:", excerpt[2])
