"""Bad input to every sub-command: one clear stderr line, a non-zero exit, no traceback and
no output file left behind (issue 7)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rrr_drake.cli import main
from rrr_drake.mechanism import preset_path

PRESET = preset_path("4rrr").read_text()
HEADER = "t,x,y,phi,vx,vy,omega,ax,ay,alpha\n"
REST = "0,0,0,0,0,0,0,0,0,0\n"

#: name -> (file name, content) of the bad input files.
FILES = {
    "truncated_toml": ("truncated.toml", PRESET[: PRESET.index("[[chains]]") + 30]),
    "malformed_toml": ("malformed.toml", 'name = "x"\n[platform\nmass = 1\n'),
    "wrong_type": ("wrong_type.toml", PRESET.replace("mass = 0.5", 'mass = "heavy"', 1)),
    "negative_mass": ("negative_mass.toml", PRESET.replace("mass = 0.5", "mass = -0.5", 1)),
    "missing_key": ("missing_key.toml", PRESET.replace("inertia = 9.0e-4\n", "", 1)),
    "two_chains": ("two_chains.toml", PRESET[: PRESET.index("[[chains]]   # chain at 225")]),
    "nan_csv": ("nan.csv", HEADER + REST + "0.1,nan,0,0,0,0,0,0,0,0\n"),
    "inf_csv": ("inf.csv", HEADER + REST + "0.1,0,0,0,inf,0,0,0,0,0\n"),
    "unsorted_csv": ("unsorted.csv", HEADER + "0.2,0,0,0,0,0,0,0,0,0\n" + REST),
    "repeated_csv": ("repeated.csv", HEADER + REST + REST),
    "missing_column_csv": ("missing.csv", "t,x,y,phi\n0,0,0,0\n"),
    "unreachable_csv": ("far.csv", HEADER + "0,0,0,0,5,0,0,0,0,0\n0.1,0.5,0,0,5,0,0,0,0,0\n"),
}

#: (case id, argv template, expected exit code). {f:NAME} is the bad file, {out} the output.
CASES = [
    ("id-truncated-toml", "id -m {f:truncated_toml} -o {out}.csv", 2),
    ("id-malformed-toml", "id -m {f:malformed_toml} -o {out}.csv", 2),
    ("id-wrong-type", "id -m {f:wrong_type} -o {out}.csv", 2),
    ("id-negative-mass", "id -m {f:negative_mass} -o {out}.csv", 2),
    ("id-missing-key", "id -m {f:missing_key} -o {out}.csv", 2),
    ("id-two-chains", "id -m {f:two_chains} -o {out}.csv", 2),
    ("id-nan", "id -t {f:nan_csv} -o {out}.csv", 2),
    ("id-inf", "id -t {f:inf_csv} -o {out}.csv", 2),
    ("id-unsorted", "id -t {f:unsorted_csv} -o {out}.csv", 2),
    ("id-repeated", "id -t {f:repeated_csv} -o {out}.csv", 2),
    ("id-missing-column", "id -t {f:missing_column_csv} -o {out}.csv", 2),
    ("id-unreachable", "id -t {f:unreachable_csv} -o {out}.csv", 2),
    ("id-singular", "id --max-cond 5 -o {out}.csv", 2),
    ("id-drake-unreachable", "id --formulation drake -t {f:unreachable_csv} -o {out}.csv", 2),
    ("id-no-such-mechanism", "id -m no_such_preset -o {out}.csv", 2),
    ("sdf-negative-mass", "sdf -m {f:negative_mass} -o {out}.sdf", 2),
    ("sdf-truncated", "sdf -m {f:truncated_toml} -o {out}.sdf", 2),
    ("allocate-wrong-type", "allocate -m {f:wrong_type} -o {out}.csv", 2),
    ("allocate-nan", "allocate -t {f:nan_csv} -o {out}.csv", 2),
    ("allocate-unreachable", "allocate -t {f:unreachable_csv} -o {out}.csv", 2),
    ("allocate-bounds-crossed", "allocate --method power --tau-min 5 --tau-max 1 -o {out}.csv", 2),
    ("allocate-negative-limit", "allocate --method power --tau-max -1 -o {out}.csv", 2),
    ("allocate-3rrr-preload", "allocate -m 3rrr --method power -o {out}.csv", 2),
    ("simulate-nan", "simulate -t {f:nan_csv} -o {out}.csv", 2),
    ("simulate-repeated", "simulate -t {f:repeated_csv} -o {out}.csv", 2),
    ("simulate-negative-mass", "simulate -m {f:negative_mass} -o {out}.csv", 2),
    ("simulate-bad-step", "simulate --time-step -1 -o {out}.csv", 2),
    ("simulate-html-missing-dir", "simulate --html {missing}/a.html -o {out}.csv", 2),
    ("verify-bad-case", "verify --cases {f:malformed_toml} --json {out}.json", 2),
    ("verify-missing-dir", "verify --json {missing}/v.json", 2),
    ("report-bad-json", "report --out {out} --from-json {f:nan_csv}", 2),
    ("figures-out-is-file", "figures --out {f:nan_csv}", 2),
    ("bench-missing-dir", "bench --json {missing}/b.json", 2),
]


@pytest.fixture()
def bad_files(tmp_path: Path) -> dict[str, Path]:
    out = {}
    for key, (name, text) in FILES.items():
        p = tmp_path / name
        p.write_text(text)
        out[key] = p
    return out


def _argv(template: str, files: dict[str, Path], out: Path, missing: Path) -> list[str]:
    argv = []
    for tok in template.split():
        if tok.startswith("{f:"):
            tok = str(files[tok[3:-1]])
        tok = tok.replace("{out}", str(out)).replace("{missing}", str(missing))
        argv.append(tok)
    return argv


@pytest.mark.parametrize(("case", "template", "code"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_one_line_no_output(case, template, code, bad_files, tmp_path, capsys):
    out = tmp_path / "result"
    missing = tmp_path / "no_such_dir"
    before = set(tmp_path.iterdir())
    rc = main(_argv(template, bad_files, out, missing))
    err = capsys.readouterr().err.strip()
    assert rc == code, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "error:" in lines[0] and "Traceback" not in err
    assert set(tmp_path.iterdir()) == before, "an output file was left behind"


def test_infeasible_allocation_is_a_result(tmp_path, capsys):
    """No feasible pattern is a result: the CSV marks the samples, the command exits 1."""
    out = tmp_path / "a.csv"
    rc = main(["allocate", "--method", "power", "--tau-max", "1", "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 1
    assert "INFEASIBLE" in text
    rows = out.read_text().splitlines()
    assert rows[0].startswith("t,tau_1,tau_2,tau_3,tau_4,mu,pattern,cost,status")
    assert all(r.endswith(",infeasible") for r in rows[1:])
