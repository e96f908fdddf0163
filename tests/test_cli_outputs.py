"""Every command names each file it wrote, one ``wrote PATH`` line per file, and names
standard output "standard output" when an output option is ``-``. (``report`` is held to the
same in tests/test_report.py.)"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rrr_drake.cli import main

CASE = Path(__file__).resolve().parents[1] / "verify" / "cases" / "4rrr-paper.toml"

#: A two-design screw-only sweep (no simulation), small grid: the plumbing, not the metrics.
SWEEP_SPEC = """
base = ["4rrr"]
trajectories = ["paper"]
samples = 2
seed = 1
[workspace]
resolution = 5
[[parameters]]
name = "l1"
path = "chains.*.link1.length"
range = [0.18, 0.22]
"""

SIM = ["simulate", "-t", "circle", "--until", "0.01", "--time-step", "1e-3", "--no-cross-check"]

#: Each command with every file option it has pointed into the working directory.
TO_FILES = {
    "id": ["id", "-o", "id.csv"],
    "sdf": ["sdf", "-o", "m.sdf"],
    "trajectory": ["trajectory", "paper", "-o", "p.csv"],
    "allocate": ["allocate", "--backend", "closed-form", "-o", "a.csv", "--json", "a.json"],
    "simulate": [*SIM, "--out", "s.csv", "--html", "s.html"],
    "figures": ["figures", "--backend", "closed-form", "-o", "fig"],
    "verify": ["verify", "--quick", "--cases", str(CASE), "--json", "v.json"],
    "bench": ["bench", "--quick", "--json", "b.json"],
    "workspace": ["workspace", "--resolution", "9", "-o", "ws"],
    "sweep": ["sweep", "spec.toml", "--workers", "1", "-o", "sw"],
}

#: Each file option that takes ``-``, once.
TO_STDOUT = {
    "id": ["id", "-o", "-"],
    "sdf": ["sdf", "-o", "-"],
    "trajectory": ["trajectory", "paper", "-o", "-"],
    "allocate --out": ["allocate", "--backend", "closed-form", "-o", "-"],
    "allocate --json": ["allocate", "--backend", "closed-form", "--json", "-"],
    "simulate --out": [*SIM, "--out", "-"],
    "verify --json": ["verify", "--quick", "--cases", str(CASE), "--json", "-"],
    "bench --json": ["bench", "--quick", "--json", "-"],
}

WROTE = re.compile(r"^\s*wrote (standard output|\S+)", re.M)


@pytest.mark.parametrize("name", list(TO_FILES))
def test_every_written_file_is_named(name, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "spec.toml").write_text(SWEEP_SPEC)
    assert main(TO_FILES[name]) == 0
    out = capsys.readouterr().out
    named = [Path(p) for p in WROTE.findall(out)]
    on_disk = {p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file()}
    on_disk.discard(Path("spec.toml"))
    assert len(named) == len(set(named)), f"a file named twice: {named}"
    assert set(named) == on_disk


@pytest.mark.parametrize("name", list(TO_STDOUT))
def test_standard_output_is_named_standard_output(name, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(TO_STDOUT[name]) == 0
    captured = capsys.readouterr()
    assert WROTE.findall(captured.err) == ["standard output"]
    assert "wrote" not in captured.out and captured.out  # the data alone on stdout
    assert not list(tmp_path.iterdir())


def test_counts_of_one_are_singular(tmp_path, capsys):
    # a one-sample trajectory: every count the commands print is 1
    assert main(["trajectory", "paper", "--out", str(tmp_path / "p.csv")]) == 0
    one = tmp_path / "one.csv"
    one.write_text("\n".join((tmp_path / "p.csv").read_text().splitlines()[:2]) + "\n")
    capsys.readouterr()
    assert main(["trajectory", str(one), "--out", str(tmp_path / "t.csv")]) == 0
    assert main(["id", "-m", "4rrr", "-t", str(one), "--out", str(tmp_path / "o.csv")]) == 0
    out = capsys.readouterr().out
    assert "trajectory one: 1 sample over 0 s" in out and "(1 sample, 0 s)" in out
    assert out.count("(1 row)") == 2
    assert not re.search(r"\b1 (samples|rows)\b", out)
