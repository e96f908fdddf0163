"""Bad input to every sub-command: one clear stderr line, a non-zero exit, no traceback and
no output file left behind."""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_runner import run_cli

from rrr_drake.cli import main
from rrr_drake.description.mechanism import preset_path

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


# --------------------------------------------------- through the installed entry point

import re  # noqa: E402
import subprocess  # noqa: E402

from rrr_drake.description.trajectory import preset, trajectory_to_csv  # noqa: E402

_CHAIN = PRESET[PRESET.index("[[chains]]") :].split("[[chains]]")[1]
MESSY = {
    "bom.csv": "\ufeff" + trajectory_to_csv(preset("paper", n_samples=5)),
    "semicolon.csv": trajectory_to_csv(preset("paper", n_samples=5)).replace(",", ";"),
    "upper.csv": HEADER.upper() + REST,
    "load.csv": HEADER.strip() + ",Fx,Fy,Mz\n" + REST.strip() + ",100,0,0\n",
    "omgea.csv": HEADER.replace("omega", "omgea") + REST,
    # x and vx exchanged under an unchanged header
    "swapped.csv": HEADER
    + "\n".join(
        ",".join(f[:1] + f[4:5] + f[2:4] + f[1:2] + f[5:])
        for f in (ln.split(",") for ln in trajectory_to_csv(preset("preload")).splitlines()[1:])
    )
    + "\n",
    "twice.toml": PRESET + "\n[[chains]]" + _CHAIN,
    "origin.toml": re.sub(r"attach = \[[^]]*\]", "attach = [0.0, 0.0]", PRESET),
}

#: (case id, argv, words the one stderr line must contain).
CLI_CASES = [
    ("negative-step", "simulate --time-step -1e-4 -o {out}.csv", ["--time-step", "positive"]),
    ("negative-max-cond", "id --max-cond -1e-4 -o {out}.csv", ["--max-cond", "must exceed 1"]),
    ("semicolon", "id -t {semicolon.csv} -o {out}.csv", ["uses ';' as separator; expected ','"]),
    ("upper-case", "id -t {upper.csv} -o {out}.csv", ["'T'", "lower case", "did you mean 't'"]),
    ("unknown-load", "id -t {load.csv} -o {out}.csv", ["'Fx'", "did you mean 'fx'"]),
    ("near-miss", "allocate -t {omgea.csv} -o {out}.csv", ["'omgea'", "did you mean 'omega'"]),
    ("swapped", "id -t {swapped.csv} -o {out}.csv", ["columns x and vx disagree", "sample"]),
    ("swapped-sim", "simulate -t {swapped.csv} -o {out}.csv", ["columns x and vx disagree"]),
    ("chain-twice", "id -m {twice.toml} -o {out}.csv", ["chains[1] and chains[5]", "twice"]),
    ("origin-id", "id -m {origin.toml} -o {out}.csv", ["same point", "not controllable"]),
    ("origin-sim", "simulate -m {origin.toml} -o {out}.csv", ["same point", "not controllable"]),
    ("device-full", "id -o /dev/full", ["/dev/full", "No space left on device"]),
]


def _cli(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return run_cli(*argv, cwd=cwd)


@pytest.fixture()
def messy(tmp_path: Path) -> Path:
    d = tmp_path / "in"
    d.mkdir()
    for name, text in MESSY.items():
        (d / name).write_text(text, encoding="utf-8")
    return d


@pytest.mark.parametrize(("case", "template", "words"), CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_rejects_with_the_real_reason(case, template, words, messy, tmp_path):
    out = tmp_path / "out" / "result"
    out.parent.mkdir()
    argv = [
        re.sub(r"\{(\w+\.\w+)\}", lambda m: str(messy / m.group(1)), tok)
        for tok in template.split()
    ]
    argv = [tok.replace("{out}", str(out)) for tok in argv]
    if case == "device-full" and not Path("/dev/full").exists():
        pytest.skip("no /dev/full on this system")
    proc = _cli(argv, tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert list(out.parent.iterdir()) == [], "an output file was left behind"
    if case == "device-full":
        assert Path("/dev/full").is_char_device()  # written in place, not replaced
        assert proc.stdout == ""  # nothing else said


def test_cli_common_attach_point_is_one_reason_everywhere(messy, tmp_path):
    """id and simulate refuse the mechanism with the same words (it is the description's
    property, found where the description is loaded)."""
    reasons = []
    for cmd in ("id", "simulate", "allocate"):
        proc = _cli([cmd, "-m", str(messy / "origin.toml"), "-o", "r.csv"], tmp_path)
        assert proc.returncode == 2
        reasons.append(proc.stderr.split("error: ", 1)[1])
    assert len(set(reasons)) == 1, reasons


def test_cli_bom_file_is_accepted(messy, tmp_path):
    proc = _cli(["id", "-t", str(messy / "bom.csv")], tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_cli_no_consistency_check_accepts_the_swapped_file(messy, tmp_path):
    proc = _cli(["id", "--no-consistency-check", "-t", str(messy / "swapped.csv")], tmp_path)
    assert proc.returncode == 0, proc.stderr
